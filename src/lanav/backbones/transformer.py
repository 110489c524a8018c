"""The Transformer backbone (DAgRL's LLaMA decoder): the block stack with windowed RoPE attention.

Training form: one masked attention per layer over the whole sequence; token t attends to the tokens
of its own episode with ``t - tau < l`` (``lanav.layers.attention``).

Two acting modes, chosen with ``acting=``:

``"kv_cache"`` (default)
    Each layer keeps the rotated keys/values of the last l-1 tokens of the row's episode; one step
    attends over them plus itself. This is exactly the training form, token by token, for any
    episode length (every layer's key at tau was computed when tau saw its own window).

``"recompute"``
    The state keeps only the last l-1 backbone *inputs*; every step re-runs the whole window
    [x_{t-L+1} .. x_t] through all layers from scratch and returns the last output -- the paper's
    eq. (4)-(5), y_t = [Phi(Z_t)]_{L_t}, and how it counts Transformer cost (the full context is
    recomputed at every step). While the episode has at most l tokens, this equals the kv_cache /
    training form exactly. Beyond l tokens the two differ when n_layers > 1: a re-run window lets
    layer-2 keys see only the window, whereas the cached (and training-form) keys saw their own full
    windows. With n_layers = 1 they are always equal. ``forward`` in this mode uses the training
    form (prefixed by the stored inputs, which it re-runs from scratch) and returns this mode's state.

Recompute state: ``x`` [B, l-1, D] (right-aligned, zero where invalid), ``len`` [B] int64.
"""

from __future__ import annotations

import torch
from torch import Tensor

from lanav.backbones.stack import BlockStack
from lanav.backbones.state import State
from lanav.layers.attention import WindowedAttention

ACTING_MODES = ("kv_cache", "recompute")


class TransformerBackbone(BlockStack):
    def __init__(
        self,
        d_model: int,
        n_layers: int,
        *,
        num_heads: int = 8,
        mlp_hidden: int | None = None,
        context_length: int = 100,
        acting: str = "kv_cache",
        rope_theta: float = 10000.0,
    ):
        if acting not in ACTING_MODES:
            raise ValueError(f"acting must be one of {ACTING_MODES}, got {acting!r}")
        if not isinstance(context_length, int) or context_length < 1:
            raise ValueError(f"context_length must be a positive int, got {context_length!r}")

        def mixer(i: int) -> WindowedAttention:
            return WindowedAttention(d_model, num_heads, layer_idx=i, context_length=context_length, rope_theta=rope_theta)

        super().__init__(
            "transformer",
            d_model,
            n_layers,
            mixer,
            mlp_hidden or 2 * d_model,
            kind_tag=f"H={num_heads},l={context_length},{acting}",
            context_length=context_length,
        )
        self.num_heads = num_heads
        self.acting = acting

    # ------------------------------------------------------------------ state
    def _initial_state(self, batch_size, device, dtype):
        if self.acting == "kv_cache":
            return self._stack_initial_state(batch_size, device, dtype)
        W = self.context_length - 1
        return State(self.state_kind, {
            "x": torch.zeros(batch_size, W, self.d_model, device=device, dtype=dtype),
            "len": torch.zeros(batch_size, dtype=torch.long, device=device),
        })

    # ----------------------------------------------------------- recompute mode
    def _rerun(self, x_hist: Tensor, length: Tensor, x_new: Tensor, starts_new: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Run [stored inputs ; new tokens] from an empty cache; returns the new tokens' outputs [B, T, D],
        the inputs run [B, W+T, D] and the episode starts used [B, W+T] (for the next stored window).

        The stored inputs x_hist [B, W, D] hold ``length`` valid (right-aligned) tokens of the current
        episode; a synthetic episode start at the first valid one (or at the first new token when
        length is 0) keeps the zero padding out of every window.
        """
        B, W, _ = x_hist.shape
        T = x_new.shape[1]
        dev = x_new.device
        first = W - length  # [B] index of the first valid stored token (W = none)
        start_hist = torch.arange(W + T, device=dev)[None, :] == first[:, None]  # [B, W+T]
        starts = start_hist | torch.cat([torch.zeros(B, W, dtype=torch.bool, device=dev), starts_new], dim=1)
        x_full = torch.cat([x_hist, x_new], dim=1)
        y, _ = self._stack_forward(x_full, None, starts)  # None: no cache, only the window's tokens
        return y[:, W:], x_full, starts

    def _window_state(self, x_full: Tensor, starts: Tensor) -> State:
        """Keep the last W inputs of the last episode of each row (zero elsewhere)."""
        W = self.context_length - 1
        seg = starts.long().cumsum(1)
        keep = (seg == seg[:, -1:])[:, seg.shape[1] - W:]  # [B, W]
        xs = x_full[:, x_full.shape[1] - W:]
        return State(self.state_kind, {"x": torch.where(keep[..., None], xs, 0.0), "len": keep.sum(1)})

    def _forward(self, x, state, episode_start):
        if self.acting == "kv_cache":
            return self._stack_forward(x, state, episode_start)
        y, x_full, starts = self._rerun(state.get("x"), state.get("len"), x, episode_start)
        return y, self._window_state(x_full, starts)

    def _step(self, x_t, state, episode_start_t):
        if self.acting == "kv_cache":
            return self._stack_step(x_t, state, episode_start_t)
        length = torch.where(episode_start_t, 0, state.get("len"))
        x_hist = torch.where(episode_start_t[:, None, None], 0.0, state.get("x"))
        y, x_full, starts = self._rerun(x_hist, length, x_t[:, None], episode_start_t[:, None])
        return y[:, 0], self._window_state(x_full, starts)

    # -------------------------------------------------------------------- cost
    def flops_per_action(self, window: int | None = None) -> int:
        """Matmul FLOPs of one acting step for one row with a full window of ``window`` (default l) tokens.

        kv_cache: per layer 4*2*d^2 (q,k,v,o) + 2*2*n*d (scores and values over n keys) + 2*3*d*h (SwiGLU).
        recompute: the whole window through every layer: per layer n*(4*2*d^2 + 2*3*d*h) + 2*2*n*n*d
        (the attention computes the full n x n score matrix; the causal mask does not save work).
        Norms, RoPE, softmax, residual adds are not counted.
        """
        n = self.context_length if window is None else window
        d, h, L = self.d_model, self.mlp_hidden, self.n_layers
        if self.acting == "kv_cache":
            return L * (4 * 2 * d * d + 2 * 2 * n * d + 2 * 3 * d * h)
        return L * (n * (4 * 2 * d * d + 2 * 3 * d * h) + 2 * 2 * n * n * d)

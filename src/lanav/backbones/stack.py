"""The block stack shared by the Transformer and the linear-attention backbones.

    h = x
    for each layer:  h = h + mixer(RMSNorm(h));  h = h + SwiGLU(RMSNorm(h))     (pre-norm residual)
    y = RMSNorm(h)

The mixer is the only thing that differs between backbones (windowed softmax attention, linear
attention, DeltaNet, Gated DeltaNet, WSLA). Every mixer follows one interface::

    mixer = MixerClass(d_model, num_heads, layer_idx=i, **mixer_options)
    mixer.init_state(batch_size, device, dtype) -> dict[str, Tensor]       # batch-first tensors
    mixer(x [B,T,D], state, episode_start [B,T]) -> (y [B,T,D], state)    # chunked training form
    mixer.step(x [B,D], state, episode_start [B]) -> (y [B,D], state)     # one-token acting form
    mixer.flops_per_step() -> int

The stack's State is flat: layer i's mixer tensor ``name`` is stored under ``"{i}.{name}"``.
"""

from __future__ import annotations

from typing import Callable

from torch import Tensor, nn

from lanav.backbones.base import Backbone
from lanav.backbones.state import State
from lanav.layers.mlp import SwiGLU

RMS_EPS = 1e-6  # LLaMA's RMSNorm epsilon


class Block(nn.Module):
    """One pre-norm residual layer: RMSNorm -> mixer -> add, RMSNorm -> SwiGLU -> add."""

    def __init__(self, d_model: int, mixer: nn.Module, mlp_hidden: int):
        super().__init__()
        self.norm1 = nn.RMSNorm(d_model, eps=RMS_EPS)
        self.mixer = mixer
        self.norm2 = nn.RMSNorm(d_model, eps=RMS_EPS)
        self.mlp = SwiGLU(d_model, mlp_hidden)

    def forward(self, h: Tensor, state: dict[str, Tensor], episode_start: Tensor):
        """h [B, T, D] -> [B, T, D]."""
        y, state = self.mixer(self.norm1(h), state, episode_start)
        h = h + y
        return h + self.mlp(self.norm2(h)), state

    def step(self, h: Tensor, state: dict[str, Tensor], episode_start: Tensor):
        """h [B, D] -> [B, D]."""
        y, state = self.mixer.step(self.norm1(h), state, episode_start)
        h = h + y
        return h + self.mlp(self.norm2(h)), state


class BlockStack(Backbone):
    """n_layers Blocks and a final RMSNorm; ``mixer_factory(layer_idx)`` builds each layer's mixer.

    Args:
        name: backbone name (part of the state kind).
        d_model, n_layers: width and depth.
        mixer_factory: layer index -> mixer module.
        mlp_hidden: SwiGLU hidden width.
        kind_tag: options that change the state's layout (heads, window, expansion, ...), so that a
            state of one configuration is rejected by another.
        context_length: the context length l this backbone was configured with (see ``registry``).
    """

    def __init__(
        self,
        name: str,
        d_model: int,
        n_layers: int,
        mixer_factory: Callable[[int], nn.Module],
        mlp_hidden: int,
        kind_tag: str = "",
        context_length: int | None = None,
    ):
        super().__init__(d_model, n_layers)
        self.name = name
        self.mlp_hidden = mlp_hidden
        self.kind_tag = kind_tag
        self.context_length = context_length
        self.blocks = nn.ModuleList(Block(d_model, mixer_factory(i), mlp_hidden) for i in range(n_layers))
        self.norm = nn.RMSNorm(d_model, eps=RMS_EPS)

    @property
    def state_kind(self) -> str:
        tag = f",{self.kind_tag}" if self.kind_tag else ""
        return f"{self.name}(d={self.d_model},L={self.n_layers}{tag})"

    # ----------------------------------------------------------- per-layer state
    def _layer_states(self, state: State) -> list[dict[str, Tensor]]:
        out: list[dict[str, Tensor]] = [{} for _ in self.blocks]
        for key, t in state.tensors.items():
            i, name = key.split(".", 1)
            out[int(i)][name] = t
        return out

    def _pack(self, layer_states: list[dict[str, Tensor]]) -> State:
        return State(self.state_kind, {f"{i}.{k}": v for i, st in enumerate(layer_states) for k, v in st.items()})

    def _stack_initial_state(self, batch_size: int, device, dtype) -> State:
        return self._pack([b.mixer.init_state(batch_size, device, dtype) for b in self.blocks])

    def _stack_forward(self, x: Tensor, state: State | None, episode_start: Tensor) -> tuple[Tensor, State]:
        """``state=None`` passes None to every mixer (only mixers that accept it: the attention's
        "empty cache", used by the Transformer's recompute mode)."""
        h, new = x, []
        per_layer = self._layer_states(state) if state is not None else [None] * len(self.blocks)
        for blk, st in zip(self.blocks, per_layer):
            h, st = blk(h, st, episode_start)
            new.append(st)
        return self.norm(h), self._pack(new)

    def _stack_step(self, x_t: Tensor, state: State, episode_start_t: Tensor) -> tuple[Tensor, State]:
        h, new = x_t, []
        for blk, st in zip(self.blocks, self._layer_states(state)):
            h, st = blk.step(h, st, episode_start_t)
            new.append(st)
        return self.norm(h), self._pack(new)

    # ------------------------------------------------------- Backbone interface
    def _initial_state(self, batch_size, device, dtype):
        return self._stack_initial_state(batch_size, device, dtype)

    def _forward(self, x, state, episode_start):
        return self._stack_forward(x, state, episode_start)

    def _step(self, x_t, state, episode_start_t):
        return self._stack_step(x_t, state, episode_start_t)

    # -------------------------------------------------------------------- cost
    def flops_per_action(self) -> int:
        """Matmul FLOPs of one acting step for one row: each layer's mixer.flops_per_step() plus its
        SwiGLU (2*3*d*hidden). RMSNorms, residual adds and activations (elementwise) are not counted."""
        return sum(int(b.mixer.flops_per_step()) + b.mlp.flops_per_token() for b in self.blocks)

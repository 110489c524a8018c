"""The LANav policy (paper eq. 3-6).

    v_t = f_vis(I_t)                     image encoder (frozen SigLIP, or the trainable offline CNN)
    g   = f_text(G)                      frozen text encoder, one embedding per goal string (cached)
    e_t = Embedding(7, 32)(a_{t-1} + 1)  index 0 is the start token (a_{t-1} = -1 at an episode start)
    o_t = W_o [v_t; g; e_t] + b_o        projected to d
    y_t = backbone(o_{<=t})              over the context window (step form when acting, chunked when learning)
    pi(. | x_<=t) = softmax(W_a y_t + b_a) over 6 actions;   V(x_<=t) = w_v . y_t + b_v  (PPO's critic)

Acting (``act``) uses ``backbone.step``; learning (``evaluate_actions``) uses ``backbone.forward``
over [B, T] sequences. Both are exact forms of one function, so ``act`` step by step and
``evaluate_actions`` over the whole sequence give the same log-probs and values (tested).

Frozen encoders are held outside the module's parameter registry: they are not in ``state_dict``
(so checkpoints hold only what is trained) and not in ``parameters()`` (so no optimiser sees them),
but ``.to(device)`` still moves them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lanav.backbones.state import State
from lanav.encoders import CachedTextEncoder, ImageEncoder, TextEncoder, build_image_encoder, build_text_encoder
from lanav.encoders.text import vocabulary_names
from lanav.policy.inputs import PolicyInputs
from lanav.sim.types import NUM_ACTIONS


@dataclass
class ActOutput:
    """One acting step for B rows."""

    action: Tensor      # int64 [B]
    log_prob: Tensor    # [B] log pi(action)
    value: Tensor       # [B] critic
    entropy: Tensor     # [B]
    logits: Tensor      # [B, 6]
    state: State        # backbone state after this step
    inputs: PolicyInputs  # the encoded step (what a rollout stores)


@dataclass
class EvalOutput:
    """``evaluate_actions`` over [B, T]."""

    log_probs: Tensor   # [B, T]
    entropy: Tensor     # [B, T]
    values: Tensor      # [B, T]
    logits: Tensor      # [B, T, 6]
    state: State        # backbone state after the last step

    def __iter__(self):  # allows  log_probs, entropy, values, state = policy.evaluate_actions(...)
        return iter((self.log_probs, self.entropy, self.values, self.state))


def build_backbone(model_cfg) -> nn.Module:
    """``lanav.backbones.build`` with the config's name, sizes, context length and options."""
    from lanav.backbones import build

    return build(model_cfg.backbone, model_cfg.d_model, model_cfg.n_layers, context_length=model_cfg.context_length,
                 options=model_cfg.options)


def _check_prev_action(pa: Tensor) -> None:
    if pa.numel() and (int(pa.min()) < -1 or int(pa.max()) >= NUM_ACTIONS):
        raise ValueError(f"prev_action must lie in -1..{NUM_ACTIONS - 1}, got values in {int(pa.min())}..{int(pa.max())}")


class LANavPolicy(nn.Module):
    """Encoders -> fusion -> backbone -> action and critic heads.

    Args:
        config: a ``lanav.config.ModelConfig``.
        image_encoder / text_encoder / backbone: prebuilt parts (default: built from ``config``).
        device: where the encoders are loaded (the module itself follows ``.to``).
    """

    def __init__(self, config, *, image_encoder: ImageEncoder | None = None, text_encoder: TextEncoder | None = None,
                 backbone: nn.Module | None = None, device="cpu"):
        super().__init__()
        self.config = config
        txt = text_encoder if text_encoder is not None else build_text_encoder(config, device)
        img = image_encoder if image_encoder is not None else build_image_encoder(config, device, int(txt.out_dim))
        self.image_trainable = bool(img.trainable)
        if self.image_trainable:
            self.image_encoder = img
            self._frozen: list[nn.Module] = []
        else:
            img.requires_grad_(False)
            self._frozen = [img]          # a plain list: not registered, not in state_dict / parameters()
        prefetch = vocabulary_names() if getattr(config, "text_prefetch", "none") == "vocabulary" else ()
        self.text = CachedTextEncoder(txt, prefetch=prefetch)
        self.image_dim, self.text_dim = int(img.out_dim), int(self.text.out_dim)

        # an encoder whose last features are a grid of cells ([cells, k], e.g. the aligned tower with
        # aligned_features "grid") may have them projected cell by cell: v = [head; ReLU(W_c h_c + b_c)
        # for every cell c], one (W_c, b_c) shared by the cells, trained with the policy
        # (model.aligned_cell_dim is an option of the aligned encoder: other encoders ignore it, as the
        # aligned encoder ignores model.cnn; asking it to project the pooled features is an error)
        cell_dim = int(getattr(config, "aligned_cell_dim", 0) or 0)
        grid = getattr(img, "cell_grid", None)
        if cell_dim < 0:
            raise ValueError(f"model.aligned_cell_dim must be >= 0, got {cell_dim}")
        if cell_dim and grid is None and getattr(config, "image_encoder", None) == "aligned":
            raise ValueError(f"model.aligned_cell_dim={cell_dim} projects the cells of the aligned tower's hidden grid; "
                             f"model.aligned_features={getattr(config, 'aligned_features', None)!r} gives none "
                             "(use model.aligned_features=grid, or model.aligned_cell_dim=0)")
        self.cell_grid: tuple[int, int] | None = tuple(grid) if (cell_dim and grid is not None) else None
        if self.cell_grid is not None:
            cells, k = self.cell_grid
            self.cell_proj = nn.Linear(k, cell_dim)
            fused_image = self.image_dim - cells * k + cells * cell_dim
        else:
            fused_image = self.image_dim

        self.prev_action_embed = nn.Embedding(NUM_ACTIONS + 1, config.prev_action_dim)
        self.fuse = nn.Linear(fused_image + self.text_dim + config.prev_action_dim, config.d_model)
        self.backbone = backbone if backbone is not None else build_backbone(config)
        if getattr(self.backbone, "d_model", config.d_model) != config.d_model:
            raise ValueError(f"backbone d_model {self.backbone.d_model} != model.d_model {config.d_model}")
        self.action_head = nn.Linear(config.d_model, NUM_ACTIONS)
        self.critic = nn.Linear(config.d_model, 1)
        # PPO practice: a near-uniform initial policy and a unit-scale critic
        nn.init.orthogonal_(self.action_head.weight, gain=0.01)
        nn.init.zeros_(self.action_head.bias)
        nn.init.orthogonal_(self.critic.weight, gain=1.0)
        nn.init.zeros_(self.critic.bias)

    # ------------------------------------------------------------------ device handling
    def _apply(self, fn, recurse=True):
        super()._apply(fn, recurse)
        for m in self._frozen:
            m._apply(fn, recurse)
        return self

    @property
    def _image(self) -> ImageEncoder:
        return self.image_encoder if self.image_trainable else self._frozen[0]

    @property
    def device(self) -> torch.device:
        return self.fuse.weight.device

    @property
    def dtype(self) -> torch.dtype:
        return self.fuse.weight.dtype

    def initial_state(self, batch_size: int) -> State:
        return self.backbone.initial_state(batch_size, device=self.device, dtype=self.dtype)

    # ------------------------------------------------------------------ encoding
    def encode_obs(self, obs: Mapping[str, Any] | PolicyInputs) -> PolicyInputs:
        """Vector-env observations (``rgb`` uint8 [B, H, W, 3], ``goal`` str [B], ``prev_action`` [B],
        numpy or torch) -> ``PolicyInputs`` on the policy's device. Frozen image features are computed
        here (no grad); a trainable encoder's frames pass through as uint8."""
        if isinstance(obs, PolicyInputs):
            return obs.to(self.device)
        for k in ("rgb", "goal", "prev_action"):
            if k not in obs:
                raise ValueError(f"observation is missing {k!r}; expected keys rgb, goal, prev_action, got {sorted(obs)}")
        rgb = torch.as_tensor(obs["rgb"]).to(self.device)
        if rgb.dim() != 4 or rgb.shape[-1] != 3:
            raise ValueError(f"obs['rgb'] must have shape [B, H, W, 3], got {tuple(rgb.shape)}")
        goal = obs["goal"]
        goal_list = [str(g) for g in (goal.tolist() if isinstance(goal, np.ndarray) else list(goal))]
        prev = torch.as_tensor(np.asarray(obs["prev_action"]) if not isinstance(obs["prev_action"], Tensor)
                               else obs["prev_action"]).to(self.device, torch.long)
        B = rgb.shape[0]
        if len(goal_list) != B or tuple(prev.shape) != (B,):
            raise ValueError(
                f"obs batch sizes disagree: rgb {B}, goal {len(goal_list)}, prev_action {tuple(prev.shape)}"
            )
        return self.encode_with_goal(rgb, self.text(goal_list, device=self.device), prev)

    def encode_with_goal(self, rgb: Tensor, goal: Tensor, prev_action: Tensor) -> PolicyInputs:
        """``encode_obs`` with the goal text already embedded: rgb uint8 [B, H, W, 3], goal float [B, Dg]
        (``f_text(G)``, e.g. from a ``{category: vector}`` cache written with this policy's text
        encoder), prev_action int [B] (-1 at an episode start) -> ``PolicyInputs`` [B]."""
        rgb, prev = rgb.to(self.device), prev_action.to(self.device, torch.long)
        if rgb.dim() != 4 or rgb.shape[-1] != 3:
            raise ValueError(f"rgb must have shape [B, H, W, 3], got {tuple(rgb.shape)}")
        B = rgb.shape[0]
        if tuple(prev.shape) != (B,):
            raise ValueError(f"prev_action must have shape [B] = [{B}], got {list(prev.shape)}")
        if tuple(goal.shape) != (B, self.text_dim):
            raise ValueError(f"goal embeddings must have shape [B, {self.text_dim}] = {[B, self.text_dim]} "
                             f"(this policy's text encoder), got {list(goal.shape)}")
        g = goal.to(self.device, self.dtype)
        if self.image_trainable:
            image = rgb
        else:
            with torch.no_grad():
                # a goal-aligned tower (lanav.encoders.aligned) reads the goal's embedding too
                image = (self._image(rgb, g) if getattr(self._image, "goal_aligned", False) else self._image(rgb))
                image = image.to(self.dtype)
        return PolicyInputs(image, g, prev)

    def embed(self, inputs: PolicyInputs) -> Tensor:
        """o_t = W_o [v_t; g; e_t] + b_o for every step: PolicyInputs [*batch] -> [*batch, d]."""
        _check_prev_action(inputs.prev_action)
        return self._embed(inputs)

    def _embed(self, inputs: PolicyInputs) -> Tensor:
        """``embed`` without the check of prev_action's range (which reads its values back to Python)."""
        batch = inputs.batch_shape
        flat = inputs.flatten()
        pa = flat.prev_action
        if not self.image_trainable:
            v = flat.image
        elif getattr(self._image, "conditioned", False):   # goal-conditioned CNN (FiLM)
            v = self._image(flat.image, flat.goal)
        else:
            v = self._image(flat.image)
        if self.cell_grid is not None:
            cells, k = self.cell_grid
            head, grid = v[:, : v.shape[-1] - cells * k], v[:, v.shape[-1] - cells * k:]
            proj = torch.relu(self.cell_proj(grid.reshape(-1, cells, k).to(self.cell_proj.weight.dtype)))
            v = torch.cat([head.to(proj.dtype), proj.flatten(1)], dim=-1)
        e = self.prev_action_embed(pa + 1)  # -1 (episode start) -> 0, the start token
        dt = self.fuse.weight.dtype
        o = self.fuse(torch.cat([v.to(dt), flat.goal.to(dt), e.to(dt)], dim=-1))
        return o.reshape(*batch, o.shape[-1])

    def _heads(self, y: Tensor) -> tuple[Tensor, Tensor]:
        """y [..., d] -> (logits [..., 6], values [...]); in the heads' own precision (fp32 under bf16 autocast)."""
        with torch.autocast(device_type=y.device.type, enabled=False):
            y = y.to(self.action_head.weight.dtype)
            return self.action_head(y), self.critic(y).squeeze(-1)

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def act(self, obs: Mapping[str, Any] | PolicyInputs, state: State | None = None,
            episode_start: Tensor | np.ndarray | None = None, deterministic: bool = False,
            generator: torch.Generator | None = None, core: Callable | None = None) -> ActOutput:
        """One step for B rows through the backbone's step form.

        ``episode_start`` bool [B] (None: where ``prev_action == -1``) resets those rows' memory.
        ``state`` None: a fresh state. Sampling uses ``generator`` (or torch's global RNG).
        ``core``: what computes ``act_core`` (None: ``act_core`` itself; e.g. a ``CompiledActCore`` of it).
        """
        inputs = self.encode_obs(obs)
        B = inputs.batch_shape[0]
        start = self._start_mask(episode_start, inputs, (B,))
        if state is None:
            state = self.initial_state(B)
        _check_prev_action(inputs.prev_action)   # embed's one check that reads values: not in act_core
        logp_all, value, logits, state = (core or self.act_core)(inputs, state, start)
        if deterministic:
            action = logp_all.argmax(-1)
        else:
            action = torch.multinomial(logp_all.exp(), 1, generator=generator).squeeze(-1)
        log_prob = logp_all.gather(-1, action[:, None]).squeeze(-1)
        entropy = -(logp_all.exp() * logp_all).sum(-1)
        return ActOutput(action, log_prob, value, entropy, logits, state, inputs)

    def act_core(self, inputs: PolicyInputs, state: State, episode_start: Tensor
                 ) -> tuple[Tensor, Tensor, Tensor, State]:
        """The deterministic part of one acting step: embed -> ``backbone.step`` -> heads.
        PolicyInputs [B] (prev_action already checked), state, episode_start bool [B] -> (log pi [B, 6], value [B],
        logits [B, 6], state). Nothing reads a tensor's values back (backbone.step's checks are of shapes,
        dtypes and devices) and nothing is sampled: what ``act(core=...)`` may run through ``torch.compile``
        (``lanav.policy.compiled.CompiledActCore``), which turns those checks into its guards."""
        y, state = self.backbone.step(self._embed(inputs), state, episode_start)
        logits, value = self._heads(y)
        return F.log_softmax(logits, dim=-1), value, logits, state

    # ------------------------------------------------------------------ learning
    def evaluate_actions(self, inputs: PolicyInputs, actions: Tensor, state0: State | None = None,
                         episode_start: Tensor | None = None) -> EvalOutput:
        """Log-probs, entropies and values of ``actions`` [B, T] over sequences through ``backbone.forward``.

        ``inputs``: PolicyInputs [B, T] (as stored from ``act`` / ``encode_obs``); ``state0``: the
        backbone state before step 0 (what the actor had); ``episode_start`` bool [B, T] (None: where
        ``prev_action == -1``).
        """
        if not isinstance(inputs, PolicyInputs):
            raise ValueError(f"evaluate_actions expects PolicyInputs [B, T], got {type(inputs).__name__}")
        inputs = inputs.to(self.device)
        if len(inputs.batch_shape) != 2:
            raise ValueError(f"evaluate_actions expects inputs with leading dims [B, T], got {inputs.batch_shape}")
        B, T = inputs.batch_shape
        actions = torch.as_tensor(actions, device=self.device).long()
        if tuple(actions.shape) != (B, T):
            raise ValueError(f"actions must have shape [B, T] = {[B, T]}, got {list(actions.shape)}")
        start = self._start_mask(episode_start, inputs, (B, T))
        if state0 is None:
            state0 = self.initial_state(B)
        o = self.embed(inputs)
        y, state = self.backbone(o, state0, start)
        logits, values = self._heads(y)
        logp_all = F.log_softmax(logits, dim=-1)
        log_probs = logp_all.gather(-1, actions[..., None]).squeeze(-1)
        entropy = -(logp_all.exp() * logp_all).sum(-1)
        return EvalOutput(log_probs, entropy, values, logits, state)

    def _start_mask(self, episode_start, inputs: PolicyInputs, shape: tuple[int, ...]) -> Tensor:
        if episode_start is None:
            return inputs.prev_action == -1
        s = torch.as_tensor(episode_start, device=self.device)
        if s.dtype != torch.bool or tuple(s.shape) != shape:
            raise ValueError(f"episode_start must be a bool tensor of shape {list(shape)}, got {s.dtype} {list(s.shape)}")
        return s

    # ------------------------------------------------------------------ reporting
    def num_parameters(self, trainable_only: bool = True) -> int:
        return sum(p.numel() for p in self.parameters() if p.requires_grad or not trainable_only)

    def extra_repr(self) -> str:
        c = self.config
        return (f"backbone={c.backbone}, d={c.d_model}, layers={c.n_layers}, l={c.context_length}, "
                f"image={c.image_encoder}({self.image_dim}, {'trainable' if self.image_trainable else 'frozen'}), "
                f"text={c.text_encoder}({self.text_dim})")

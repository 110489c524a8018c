"""An image tower aligned to the frozen MiniLM text tower: the embedded world's counterpart of SigLIP.

Trained once (``lanav encoders build-image``, lanav.align.build) with the text tower locked (LiT)
and SigLIP's pairwise sigmoid loss, then frozen; the policy never trains it.

    tower = AlignedImageTower(width=48, hidden=96)
    cells = tower.cells(rgb)                 # rgb uint8 [B, 32, 32, 3] -> unit vectors [B, G*G, 384]
    logits = tower.logits(rgb, text)         # text [M, 384] (MiniLM, unit) -> [B, G*G, M]

Architecture (32x32 input, G = 4; chosen for acting speed: ~2.6 M multiply-adds per frame):

    x = (rgb / 255 - 0.5) * 2                              [B, 3, 32, 32]
    h = ReLU(Conv4x4/4(x))                                 [B, w, 8, 8]    patches of 4x4 pixels
    h = ReLU(Conv3x3(h)) + h                               [B, w, 8, 8]    neighbourhood (patterns, edges)
    h = ReLU(Conv2x2/2(h))                                 [B, k, 4, 4]    one cell per 8x8 pixels
    h = ReLU(Conv1x1(h)) + h                               [B, k, 4, 4]
    z_c = normalize(U (V h_c + c) + b)                     [B, 16, 384]    each cell in the text space (rank r)
    logit(c, text) = exp(s) * <z_c, t> + beta               (SigLIP: learned scale s and bias beta)

The policy reads (``AlignedImageEncoder``) the goal's logit in every cell, their maximum, and the
hidden grid, mean-pooled (``features="pooled"``, ``G*G + 1 + k`` floats per step) or cell by cell
(``"grid"``, ``G*G + 1 + G*G*k``): goal-conditioned features computed once per step at acting time,
which is what a rollout stores.

A saved tower is a safetensors file whose metadata holds its provenance (what it was trained on,
how, the fingerprint of the renderer / homes / vocabulary it saw, and the SHA-256 of its tensors);
``load_tower`` checks the tensors against that hash and the architecture against the metadata, so a
corrupt or mismatched file is a clear error, never a silent retrain.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lanav.encoders.base import ImageEncoder, rgb_to_float, rgb_unit_scale
from lanav.layers.fused_weights import cached

TEXT_DIM = 384
FORMAT = "lanav-aligned-image-tower/1"
LOGIT_CLIP, LOGIT_DIV = 8.0, 4.0       # the policy's goal-logit features: clip(logit, +-8) / 4
DEFAULT_FILE = Path(__file__).with_name("weights") / "aligned_image_32.safetensors"


class AlignedImageTower(nn.Module):
    """rgb [B, size, size, 3] -> per-cell unit embeddings in the text space [B, (size/8)^2, 384]."""

    def __init__(self, width: int = 48, hidden: int = 96, size: int = 32, text_dim: int = TEXT_DIM, rank: int = 16):
        super().__init__()
        if size % 8 or size < 8:
            raise ValueError(f"aligned tower input size must be a positive multiple of 8, got {size}")
        self.width, self.hidden, self.size, self.text_dim = int(width), int(hidden), int(size), int(text_dim)
        self.rank = int(rank)
        self.grid = size // 8
        self.patch = nn.Conv2d(3, width, 4, stride=4)
        self.mix = nn.Conv2d(width, width, 3, padding=1)
        self.down = nn.Conv2d(width, hidden, 2, stride=2)
        self.point = nn.Conv2d(hidden, hidden, 1)
        # a low-rank head: the image side spans only ``rank`` directions of the text space, which
        # must then be the directions along which appearance varies (measured: better zero-shot)
        self.head = nn.Sequential(nn.Linear(hidden, rank), nn.Linear(rank, text_dim))
        self.log_scale = nn.Parameter(torch.tensor(float(torch.log(torch.tensor(10.0)))))
        self.bias = nn.Parameter(torch.tensor(-10.0))

    def _check_rgb(self, rgb: Tensor) -> None:
        if rgb.dim() != 4 or tuple(rgb.shape[1:]) != (self.size, self.size, 3):
            raise ValueError(f"aligned image tower expects rgb [B, {self.size}, {self.size}, 3] (it was trained at "
                             f"{self.size}x{self.size}), got {tuple(rgb.shape)}")

    def hidden_grid_reference(self, rgb: Tensor) -> Tensor:
        """[B, H, W, 3] -> [B, G*G, hidden]: the architecture as written (channels-first convolutions)."""
        self._check_rgb(rgb)
        x = (rgb_to_float(rgb) - 0.5) * 2.0
        x = x.to(self.patch.weight.dtype)
        h = torch.relu(self.patch(x))
        h = torch.relu(self.mix(h)) + h
        h = torch.relu(self.down(h))
        h = torch.relu(self.point(h)) + h
        return h.flatten(2).transpose(1, 2)

    def hidden_grid(self, rgb: Tensor) -> Tensor:
        """[B, H, W, 3] -> [B, G*G, hidden]: ``hidden_grid_reference`` computed channels-last, as the frames come.

        The strided 4x4 and 2x2 convolutions see disjoint patches, so each is one matmul over the patches laid
        out as rows (the 1x1 conv is one too); the input scaling (x / 255 - 0.5) * 2 is folded into the first
        one's weights, and the 3x3 conv runs on a channels-last view (measured on the acting batch, 32 frames,
        one thread, AMD EPYC: ~10 % faster). Equal to the reference to float rounding (tested in float64)."""
        self._check_rgb(rgb)
        scale = 2.0 * rgb_unit_scale(rgb)                    # x * scale - 1 = (x / 255 - 0.5) * 2 for uint8
        B, P, G, w = rgb.shape[0], self.size // 4, self.grid, self.width
        # [B, P, 4, P, 4, 3] -> rows (b, i, j), columns (u, v, c): the 4x4 patch of each output cell
        x = rgb.reshape(B, P, 4, P, 4, 3).permute(0, 1, 3, 2, 4, 5).reshape(B * P * P, 48).to(self.patch.weight.dtype)
        sources = (self.patch.weight, self.patch.bias, self.down.weight, self.point.weight)   # what _row_weights reads
        bp, Wp, Wd, Wt = cached(self, f"_rows_{scale}", sources, lambda: self._row_weights(scale))
        h = torch.relu(torch.addmm(bp, x, Wp)).view(B, P, P, w)                    # channels-last
        h = torch.relu(F.conv2d(h.permute(0, 3, 1, 2), self.mix.weight, self.mix.bias, padding=1)
                       ).permute(0, 2, 3, 1) + h
        x = h.reshape(B, G, 2, G, 2, w).permute(0, 1, 3, 2, 4, 5).reshape(B * G * G, 4 * w)
        h = torch.relu(torch.addmm(self.down.bias, x, Wd))
        h = torch.relu(torch.addmm(self.point.bias, h, Wt)) + h
        return h.view(B, G * G, self.hidden)

    def _row_weights(self, scale: float) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """``hidden_grid``'s matmul weights: the patch conv's bias and weight [(u, v, c), w] with the input scaling
        x * scale - 1 folded in, the 2x2 conv's weight [(u, v, c), hidden], the 1x1 conv's [hidden, hidden]^T."""
        Wp = self.patch.weight.permute(2, 3, 1, 0).reshape(-1, self.width)
        bp = self.patch.bias - self.patch.weight.sum((1, 2, 3))
        Wd = self.down.weight.permute(2, 3, 1, 0).reshape(4 * self.width, self.hidden)
        return bp, Wp * scale, Wd, self.point.weight.flatten(1).T

    def embed(self, h: Tensor) -> Tensor:
        """hidden [..., hidden] -> unit embeddings [..., 384]."""
        return F.normalize(self.head(h), dim=-1)

    def cells(self, rgb: Tensor) -> Tensor:
        return self.embed(self.hidden_grid(rgb))

    def logits(self, rgb: Tensor, text: Tensor) -> Tensor:
        """[B, G*G, M] SigLIP logits of every cell against every text (text [M, 384])."""
        return self.scale_logits(self.cells(rgb) @ text.to(self.patch.weight.dtype).T)

    def scale_logits(self, cos: Tensor) -> Tensor:
        return cos * self.log_scale.exp() + self.bias

    def arch(self) -> dict:
        return dict(width=self.width, hidden=self.hidden, size=self.size, text_dim=self.text_dim, rank=self.rank)


def tensors_sha256(state: dict[str, Tensor]) -> str:
    h = hashlib.sha256()
    for k in sorted(state):
        t = state[k].detach().cpu().contiguous()
        h.update(k.encode())
        h.update(str(t.dtype).encode())
        h.update(str(tuple(t.shape)).encode())
        h.update(t.numpy().tobytes())
    return h.hexdigest()


def save_tower(tower: AlignedImageTower, path: str | Path, provenance: dict) -> None:
    from safetensors.torch import save_file

    state = {k: v.detach().cpu().contiguous() for k, v in tower.state_dict().items()}
    meta = {"format": FORMAT, "arch": json.dumps(tower.arch(), sort_keys=True),
            "sha256": tensors_sha256(state), "provenance": json.dumps(provenance, sort_keys=True)}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    save_file(state, str(tmp), metadata=meta)
    tmp.replace(path)


class TowerFileError(ValueError):
    """A tower file that is missing, corrupt or not what the caller needs."""


def read_metadata(path: str | Path) -> dict:
    from safetensors import safe_open

    path = Path(path)
    if not path.is_file():
        raise TowerFileError(f"aligned image tower file {str(path)!r} not found; build it with "
                             "`lanav encoders build-image` (see README)")
    try:
        with safe_open(str(path), "pt") as f:
            meta = dict(f.metadata() or {})
    except Exception as e:  # safetensors raises several types for a damaged header
        raise TowerFileError(f"aligned image tower file {str(path)!r} is not a readable safetensors file: {e}") from e
    if meta.get("format") != FORMAT:
        raise TowerFileError(f"{str(path)!r}: expected metadata format {FORMAT!r}, got {meta.get('format')!r}")
    for k in ("arch", "sha256", "provenance"):
        if k not in meta:
            raise TowerFileError(f"{str(path)!r}: metadata lacks {k!r} (has {sorted(meta)})")
    return meta


def load_tower(path: str | Path = DEFAULT_FILE, device="cpu") -> tuple[AlignedImageTower, dict]:
    """(tower in eval mode, provenance dict); TowerFileError for a missing, corrupt or altered file."""
    from safetensors.torch import load_file

    meta = read_metadata(path)
    arch = json.loads(meta["arch"])
    try:
        state = load_file(str(path))
    except Exception as e:
        raise TowerFileError(f"aligned image tower file {str(path)!r}: its tensors cannot be read: {e}") from e
    got = tensors_sha256(state)
    if got != meta["sha256"]:
        raise TowerFileError(f"aligned image tower file {str(path)!r} is corrupt: its tensors hash to {got[:16]}..., "
                             f"its metadata says {meta['sha256'][:16]}...")
    tower = AlignedImageTower(**arch)
    missing, unexpected = tower.load_state_dict(state, strict=False)
    if missing or unexpected:
        raise TowerFileError(f"{str(path)!r}: tensors do not fit the architecture {arch}: missing {missing}, "
                             f"unexpected {unexpected}")
    tower.eval().requires_grad_(False)
    return tower.to(device), json.loads(meta["provenance"])


FEATURES = ("pooled", "grid")


class AlignedImageEncoder(ImageEncoder):
    """The frozen aligned tower as the policy's image encoder (goal-aligned: it needs the goal embedding).

    ``forward(rgb [B, H, W, 3], goal [B, 384]) -> [B, out_dim]``: the goal's SigLIP logit in each cell,
    clip(logit, +-8) / 4 (row-major, top-left first; > 0: the tower says the goal is there), their
    maximum, then the hidden grid (G = 4, k = hidden):

        features="pooled"   its mean over the cells                 out_dim = G*G + 1 + k        (113)
        features="grid"     every cell, row-major, [cell, k] flat   out_dim = G*G + 1 + G*G*k    (1,553)

    "pooled" says what is in view but not where; "grid" keeps where (walls, floor, openings: the
    geometry a shortest-path label depends on). With "grid", ``cell_grid = (G*G, k)`` tells the
    policy that the last G*G*k features are G*G cells of k, which it may project per cell
    (``LANavPolicy``, ``model.aligned_cell_dim``); with "pooled" ``cell_grid`` is None.
    """

    trainable = False
    goal_aligned = True

    def __init__(self, tower: AlignedImageTower, features: str = "pooled"):
        super().__init__()
        if features not in FEATURES:
            raise ValueError(f"aligned image features must be one of {FEATURES}, got {features!r}")
        self.tower = tower.eval().requires_grad_(False)
        self.features = features
        g2 = tower.grid * tower.grid
        self.cell_grid: tuple[int, int] | None = (g2, int(tower.hidden)) if features == "grid" else None
        self.out_dim = int(g2 + 1 + (g2 * tower.hidden if features == "grid" else tower.hidden))

    @torch.no_grad()
    def forward(self, rgb: Tensor, goal: Tensor | None = None) -> Tensor:  # type: ignore[override]
        if goal is None or goal.dim() != 2 or goal.shape != (rgb.shape[0], self.tower.text_dim):
            got = None if goal is None else tuple(goal.shape)
            raise ValueError(f"the aligned image encoder needs the goal embedding [B, {self.tower.text_dim}] = "
                             f"[{rgb.shape[0]}, {self.tower.text_dim}], got {got}")
        h = self.tower.hidden_grid(rgb)                                   # [B, G*G, k]
        cos = goal_cosines(self.tower, h, goal).to(h.dtype)               # [B, G*G]
        # the SigLIP logit (0: the tower's decision boundary), clipped to +-8 and divided by 4 so
        # that these few inputs have about unit scale beside the hidden features
        logit = self.tower.scale_logits(cos).clamp(-LOGIT_CLIP, LOGIT_CLIP) / LOGIT_DIV
        hidden = h.flatten(1) if self.features == "grid" else h.mean(1)
        return torch.cat([logit, logit.max(-1, keepdim=True).values, hidden], dim=-1)


def goal_cosines(tower: AlignedImageTower, h: Tensor, goal: Tensor) -> Tensor:
    """<z_c, g> of every cell's unit embedding z_c = normalize(U r_c + b), r_c = V h_c + c, with one goal
    per row: h [B, C, hidden], goal [B, 384] -> float64 [B, C], without forming the [B, C, 384] embeddings.

    With the low-rank head (rank r): <U r + b, g> = r . (U^T g) + b . g and
    |U r + b|^2 = r^T (U^T U) r + 2 r . (U^T b) + b . b, all r-dimensional (measured: the encoder on 32
    frames 3.3 -> 3.0 ms, one thread, shared machine). Computed in float64, so the
    result is at least as close to the exact cosine as the float32 embedding path (tested); the division
    guards |U r + b| as ``F.normalize`` does (eps 1e-12)."""
    lin_r, lin_t = tower.head[0], tower.head[1]
    r = lin_r(h).double()                                                 # [B, C, rank]
    U, b, g = lin_t.weight.double(), lin_t.bias.double(), goal.double()  # [384, rank], [384], [B, 384]
    num = (r * (g @ U).unsqueeze(1)).sum(-1) + (g @ b).unsqueeze(1)       # [B, C]
    sq = ((r @ (U.T @ U)) * r).sum(-1) + 2.0 * (r @ (U.T @ b)) + b @ b    # [B, C]
    return num / sq.clamp_min(0.0).sqrt().clamp_min(1e-12)


__all__ = ["AlignedImageTower", "AlignedImageEncoder", "goal_cosines", "load_tower", "save_tower", "read_metadata",
           "tensors_sha256", "TowerFileError", "DEFAULT_FILE", "FORMAT", "FEATURES"]

"""The aligned encoder's goal cosines through the low-rank head's algebra equal the 384-wide embedding path:
to float64 rounding in float64, and no farther from the exact (float64) values than that path in float32."""

from __future__ import annotations

import copy

import torch

from lanav.encoders.aligned import AlignedImageEncoder, AlignedImageTower, goal_cosines


def embedding_path(tower, h, goal):
    """The former form: unit embeddings of every cell, then the dot product with the row's goal."""
    return torch.einsum("bcd,bd->bc", tower.embed(h), goal.to(h.dtype))


def test_goal_cosines_equal_the_embedding_path():
    torch.manual_seed(0)
    t = AlignedImageTower(width=8, hidden=16).eval().double()
    with torch.no_grad():
        t.head[1].bias.mul_(3.0)              # a bias comparable to U r: the norm's cross term matters
        x = torch.randint(0, 256, (5, 32, 32, 3), dtype=torch.uint8)
        g = torch.nn.functional.normalize(torch.randn(5, 384, dtype=torch.float64), dim=-1)
        h = t.hidden_grid(x)
        ref = embedding_path(t, h, g)
        got = goal_cosines(t, h, g)
    assert got.shape == (5, 16) and got.dtype == torch.float64
    assert (got - ref).abs().max() < 1e-12
    assert ref.abs().max() > 0.05              # not a trivially small comparison


def test_float32_encoder_features_as_close_to_exact_as_before():
    torch.manual_seed(1)
    t32 = AlignedImageTower(width=8, hidden=16).eval()
    t64 = copy.deepcopy(t32).double()
    x = torch.randint(0, 256, (6, 32, 32, 3), dtype=torch.uint8)
    g = torch.nn.functional.normalize(torch.randn(6, 384), dim=-1)
    with torch.no_grad():
        h32, h64 = t32.hidden_grid(x), t64.hidden_grid(x)
        exact = embedding_path(t64, h64, g.double())
        old = embedding_path(t32, h32, g)
        new = goal_cosines(t32, h32, g).float()
        feats = AlignedImageEncoder(t32)(x, g)
    assert (new.double() - exact).abs().max() <= (old.double() - exact).abs().max() + 1e-7
    assert (new - old).abs().max() < 1e-6
    # the encoder reads these cosines: its logit features are SigLIP's scaled, clipped logits of them
    logit = (t32.scale_logits(new).clamp(-8, 8) / 4)
    assert torch.allclose(feats[:, :16], logit, atol=1e-6)

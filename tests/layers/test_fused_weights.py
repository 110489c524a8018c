"""lanav.layers.fused_weights: the cached concatenation is reused while the parameters are unchanged, rebuilt
after an in-place update, and never cached for inference tensors (no version counter to check; e.g. a policy
copy built under torch.inference_mode whose weights are overwritten in place, as in habitat-baselines' VER)."""

import torch
from torch import nn

from lanav.layers.fused_weights import fused_linear


def _pair():
    torch.manual_seed(0)
    owner = nn.Module()
    return owner, [nn.Linear(3, 2), nn.Linear(3, 4, bias=False)]


def test_cached_until_a_parameter_changes_in_place():
    owner, lins = _pair()
    with torch.no_grad():
        w1, b1 = fused_linear(owner, "f", lins)
        assert fused_linear(owner, "f", lins)[0] is w1                     # a hit
        lins[0].weight.add_(1.0)
        w2, _ = fused_linear(owner, "f", lins)
    assert w2 is not w1 and torch.equal(w2[:2], lins[0].weight) and torch.equal(b1[2:], torch.zeros(4))


def test_inference_tensors_are_never_cached():
    with torch.inference_mode():
        owner, lins = _pair()
        assert lins[0].weight.is_inference()
        w1, _ = fused_linear(owner, "f", lins)
        lins[0].weight.copy_(torch.ones(2, 3))                            # overwritten in place, no version bump
        w2, _ = fused_linear(owner, "f", lins)
    assert "f" not in owner.__dict__
    assert torch.equal(w2[:2], torch.ones(2, 3)) and not torch.equal(w1[:2], w2[:2])

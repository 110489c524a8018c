"""WSLA's acting-step FLOP count (``flops_per_step``, which backbones/cost.py and the benchmarks sum)
against a count by hand, term by term as its docstring states them (matmul 2 m n k per row):
q/k/v projections 3 * 2 d^2, short conv 3 * 2 * 4 d, expansion 2 * H * 2 E dk^2, gates 2 d * 2 H E,
recurrence 7 dk dv per sub-head, weighted readout 2 H E dv, output gate and projection 2 d^2 each.
The matmul part is also checked against the mixer's own weights (2 * every weight used per row)."""

from __future__ import annotations

import pytest
import torch

from lanav.layers.wsla import WSLAMixer


@pytest.mark.parametrize("d, H, E, conv, want", [
    # d=8, H=2, E=3, dk=4: 3*2*64 + 2*8*2*6 + 4*64 + 2*2*2*3*16 + 6*7*16 + 2*6*4
    (8, 2, 3, False, 384 + 192 + 256 + 384 + 672 + 48),
    # the same with the short conv: + 3 * 2 * 4 * 8
    (8, 2, 3, True, 384 + 192 + 192 + 256 + 384 + 672 + 48),
    # d=12, H=3, E=1 (no expansion), dk=4: 3*2*144 + 2*12*2*3 + 4*144 + 3*7*16 + 2*3*4
    (12, 3, 1, False, 864 + 144 + 576 + 336 + 24),
    # d=16, H=1, E=2, dk=16: 3*2*256 + 2*16*2*2 + 4*256 + 2*1*2*2*256 + 2*7*256 + 2*2*16
    (16, 1, 2, False, 1536 + 128 + 1024 + 2048 + 3584 + 64),
])
def test_flops_per_step_by_hand(d, H, E, conv, want):
    m = WSLAMixer(d, H, expand=E, use_short_conv=conv)
    assert m.flops_per_step() == want


@pytest.mark.parametrize("E", [1, 2, 4])
def test_matmul_flops_are_twice_the_weights_used_per_step(E):
    d, H = 16, 2
    m = WSLAMixer(d, H, expand=E)
    dk = d // H
    linear = sum(p.numel() for mod in m.modules() if isinstance(mod, torch.nn.Linear) for p in [mod.weight])
    expansion = 0 if E == 1 else m.W_exp_q.numel() + m.W_exp_k.numel()
    recurrence, readout = H * E * 7 * dk * dk, 2 * H * E * dk
    assert m.flops_per_step() == 2 * (linear + expansion) + recurrence + readout

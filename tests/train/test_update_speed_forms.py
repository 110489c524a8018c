"""The update's speed forms change no result: on a fixed rollout of a real LANav policy (WSLA), DAgger and
PPO updates with the fast forms end with the parameters of the forms they replaced.

The forms (issue 11, throughput):
- the chunked kernel's chunk size chosen by head size (``auto_chunk_size``: 16 for these 16-wide heads)
  instead of the mixers' former 64 (C = 32 at T = 32): the same recurrence, summed in another order;
- WSLA's expanded q, k not checkpointed below ``CHECKPOINT_MIN_ELEMENTS`` (the same ops: bitwise equal);
- the grad-norm clip and Adam in torch's multi-tensor (foreach) form (bitwise equal to the loop).
In float64 the reordered sums agree to ~1e-12 relative; in float32 to ~1e-6.
"""

from __future__ import annotations

import copy

import pytest
import torch

from lanav.config import DaggerConfig, PPOConfig
from lanav.layers import wsla
from lanav.policy import PolicyInputs
from lanav.train import update
from lanav.train.dagger import dagger_update
from lanav.train.ppo import ppo_update
from lanav.train.rollout import RolloutBuffer
from tests.fakes.policy import tiny_policy

N, T = 4, 32


def make_policy(dtype):
    # d = 32 over 2 heads: 16-wide heads as the cpu preset's; T = 32 as its rollout
    return tiny_policy("wsla", dtype=dtype, seed=3, d_model=32, context_length=T, expand=4)


def make_buffer(policy, dtype, seed: int = 0) -> RolloutBuffer:
    g = torch.Generator().manual_seed(seed)
    buf = RolloutBuffer(N, T, dtype=torch.float64)
    buf.store_inputs(0, PolicyInputs(torch.zeros(N, 12, 12, 3, dtype=torch.uint8), torch.zeros(N, 8, dtype=dtype),
                                     torch.zeros(N, dtype=torch.long)))
    buf.inputs["image"] = torch.randint(0, 256, (N, T, 12, 12, 3), generator=g, dtype=torch.uint8)
    buf.inputs["goal"] = torch.nn.functional.normalize(torch.randn(N, T, 8, generator=g, dtype=torch.float64), dim=-1).to(dtype)
    buf.episode_start = torch.rand(N, T, generator=g) < 0.1
    buf.episode_start[:, 0] = True
    prev = torch.randint(0, 6, (N, T), generator=g)
    buf.inputs["prev_action"] = torch.where(buf.episode_start, torch.full_like(prev, -1), prev)
    buf.expert = torch.randint(0, 6, (N, T), generator=g)
    buf.actions = torch.randint(0, 6, (N, T), generator=g)
    buf.valid = torch.rand(N, T, generator=g) > 0.1
    buf.rewards = torch.randn(N, T, generator=g, dtype=torch.float64)
    buf.dones = torch.rand(N, T, generator=g) < 0.1
    buf.values = torch.randn(N, T + 1, generator=g, dtype=torch.float64)
    buf.log_probs = -1.8 + 0.3 * torch.randn(N, T, generator=g, dtype=torch.float64)
    # a non-zero entering state, as a carried one
    state = policy.initial_state(N)
    buf.state0 = state.map(lambda t: 0.3 * torch.randn(t.shape, generator=g, dtype=torch.float64).to(t.dtype))
    return buf


def run(policy, buf, stage: str, fast: bool, monkeypatch) -> dict[str, torch.Tensor]:
    with monkeypatch.context() as m:
        if not fast:   # the former forms
            m.setattr(update, "FOREACH", False)
            m.setattr(wsla, "CHECKPOINT_MIN_ELEMENTS", 0)
            for blk in policy.backbone.blocks:
                blk.mixer.chunk_size = 64
        opt = torch.optim.Adam([p for p in policy.parameters() if p.requires_grad], lr=1e-3, eps=1e-5,
                               foreach=update.FOREACH)
        gen = torch.Generator().manual_seed(7)
        for _ in range(2):
            if stage == "dagger":
                dagger_update(policy, opt, buf, DaggerConfig(epochs=2, num_mini_batch=2), 0.5, generator=gen,
                              inflection_coef=3.5, entropy_coef=0.01)
            else:
                ppo_update(policy, opt, buf, PPOConfig(ppo_epoch=2, num_mini_batch=2), 0.5, generator=gen)
    return {k: v.detach().clone() for k, v in policy.state_dict().items()}


@pytest.mark.parametrize("stage", ["dagger", "ppo"])
@pytest.mark.parametrize("dtype,tol", [(torch.float64, 1e-10), (torch.float32, 1e-5)])
def test_fast_update_forms_end_with_the_former_parameters(stage, dtype, tol, monkeypatch):
    base = make_policy(dtype)
    assert base.backbone.blocks[0].mixer.head_dim == 16
    buf = make_buffer(base, dtype)
    old = run(copy.deepcopy(base), buf, stage, fast=False, monkeypatch=monkeypatch)
    new = run(copy.deepcopy(base), buf, stage, fast=True, monkeypatch=monkeypatch)
    start = base.state_dict()
    moved = 0.0
    for k in old:
        scale = old[k].abs().max().clamp_min(1.0)
        assert (new[k] - old[k]).abs().max() / scale < tol, k
        moved = max(moved, float((old[k] - start[k]).abs().max()))
    assert moved > 1e-4   # the updates did move the parameters


def test_foreach_and_unchecked_forms_are_bitwise_equal(monkeypatch):
    """The two forms that reorder nothing give bitwise the same parameters (same chunk size)."""
    base = make_policy(torch.float32)
    buf = make_buffer(base, torch.float32, seed=1)
    for blk in base.backbone.blocks:
        blk.mixer.chunk_size = 16
    ends = []
    for foreach, ckpt in ((False, 0), (True, 1 << 40)):
        with monkeypatch.context() as m:
            m.setattr(update, "FOREACH", foreach)
            m.setattr(wsla, "CHECKPOINT_MIN_ELEMENTS", ckpt)
            p = copy.deepcopy(base)
            opt = torch.optim.Adam(p.parameters(), lr=1e-3, eps=1e-5, foreach=foreach)
            dagger_update(p, opt, buf, DaggerConfig(epochs=2, num_mini_batch=2), 0.5,
                          generator=torch.Generator().manual_seed(2), inflection_coef=3.5)
            ends.append(p.state_dict())
    for k in ends[0]:
        assert torch.equal(ends[0][k], ends[1][k]), k

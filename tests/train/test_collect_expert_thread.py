"""The collector's expert on a worker thread (overlapping the policy's encoding and acting) fills the same
rollout as querying it in turn: same expert labels, executed actions (beta mixing), log-probs, values and
stored inputs, over several rollouts of the embedded env with episode ends, for the oracle and the teacher."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lanav.sim.types import SimConfig
from lanav.sim.vector_env import OVONVectorEnv
from lanav.train.rollout import Collector, EpisodeStats, RolloutBuffer
from tests.fakes.homes import rooms_dataset
from tests.fakes.policy import tiny_policy

CFG = SimConfig(width=16, height=16, max_steps=12)


def collect(expert: str, threaded: bool, rollouts: int = 3, T: int = 8):
    policy = tiny_policy("wsla", context_length=T)
    env = OVONVectorEnv(rooms_dataset(8, seed=2), 4, CFG, seed=5, shuffle=True, expert=expert)
    col = Collector(policy, env, expert_kind=expert, expert_thread=threaded)
    col.reset(seed=11)
    torch.manual_seed(3)
    rng = np.random.default_rng(4)
    stats, out = EpisodeStats(), []
    for _ in range(rollouts):
        buf = RolloutBuffer(4, T)
        col.collect(buf, stats, need_expert=True, beta=0.5, rng=rng)
        out.append(buf)
    assert (col._pool is not None) == threaded      # the run took the path asked for
    col.close()
    return out, stats


@pytest.mark.parametrize("expert", ["oracle", "teacher"])
def test_threaded_expert_fills_the_same_rollouts(expert):
    a, sa = collect(expert, threaded=False)
    b, sb = collect(expert, threaded=True)
    ends = 0
    for x, y in zip(a, b):
        for name in ("expert", "actions", "episode_start", "log_probs", "values", "rewards", "dones"):
            assert torch.equal(getattr(x, name), getattr(y, name)), name
        for k in x.inputs:
            assert torch.equal(x.inputs[k], y.inputs[k]), k
        ends += int(x.dones.sum())
    assert ends > 0 and sa.drain() == sb.drain()
    assert any(bool((x.actions != x.expert).any()) for x in a)   # the student's own actions occur too


def test_a_failing_policy_step_leaves_no_expert_running():
    """An error while acting propagates, after the expert query in flight has finished."""
    policy = tiny_policy("wsla", context_length=4)
    env = OVONVectorEnv(rooms_dataset(6, seed=1), 2, CFG, seed=0, shuffle=True, expert="oracle")
    col = Collector(policy, env, expert_kind="oracle")
    col.reset(seed=0)

    def broken(*a, **k):
        raise RuntimeError("policy broke")

    policy.act = broken
    with pytest.raises(RuntimeError, match="policy broke"):
        col.collect(RolloutBuffer(2, 4), EpisodeStats(), need_expert=True)
    col.close()
    assert col._pool is None

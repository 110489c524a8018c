"""The compiled acting step (lanav.policy.compiled): equal to eager acting to float rounding, step after step with
episode starts, after in-place weight updates, in one graph (no graph break); the collector's rollouts with it equal
the eager ones; a compile that fails falls back to eager acting, says so once and records why."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch._dynamo.utils import counters

from lanav.policy import compiled as compiled_mod
from lanav.policy.compiled import CompiledActCore
from lanav.sim.types import SimConfig
from lanav.sim.vector_env import OVONVectorEnv
from lanav.train.rollout import Collector, EpisodeStats, RolloutBuffer
from tests.fakes.homes import rooms_dataset
from tests.fakes.policy import tiny_policy
from tests.policy.test_policy import GOALS, make_obs

B, STEPS = 5, 6


def rollout_pair(policy, core, seed: int = 0):
    """Act STEPS steps twice from the same state, eager and through ``core``, each row's episode restarting at
    random steps; yields (eager, compiled) ActOutputs per step. Both follow the eager actions."""
    rng = np.random.default_rng(seed)
    prev = np.full(B, -1)
    goals = [GOALS[i % len(GOALS)] for i in range(B)]
    state = policy.initial_state(B)
    for t in range(STEPS):
        obs = make_obs(rng, B, prev, goals)
        start = torch.as_tensor(prev == -1)
        inputs = policy.encode_obs(obs)
        a = policy.act(inputs, state, start, generator=torch.Generator().manual_seed(t))
        b = policy.act(inputs, state, start, generator=torch.Generator().manual_seed(t), core=core)
        yield a, b
        state = a.state
        prev = a.action.numpy().copy()
        prev[rng.random(B) < 0.3] = -1


def assert_close_outputs(a, b, atol):
    for name in ("logits", "log_prob", "value", "entropy"):
        torch.testing.assert_close(getattr(b, name), getattr(a, name), atol=atol, rtol=0, msg=name)
    assert sorted(a.state.tensors) == sorted(b.state.tensors)
    for k in a.state.tensors:
        torch.testing.assert_close(b.state.tensors[k], a.state.tensors[k], atol=atol, rtol=0, msg=k)


def check_backbone(backbone: str, dtype, atol: float):
    policy = tiny_policy(backbone, dtype=dtype, context_length=4)   # transformer: a window of 4 < STEPS slots
    core = CompiledActCore(policy)
    counters.clear()
    with torch.no_grad():
        for a, b in rollout_pair(policy, core):
            assert_close_outputs(a, b, atol)
            assert torch.equal(a.action, b.action)   # the same probabilities, the same generator: the same sample
        assert core.status == "compiled" and core.error is None and core.compile_seconds > 0
        for p in policy.parameters():                 # an optimiser step: in place, no recompile needed
            p.add_(0.05 * torch.randn_like(p))
        for a, b in rollout_pair(policy, core, seed=1):
            assert_close_outputs(a, b, atol)
    assert not counters["graph_break"], dict(counters["graph_break"])
    assert counters["stats"]["unique_graphs"] == 1      # one graph: the weight change did not recompile


def test_compiled_wsla_equals_eager_in_float64():
    check_backbone("wsla", torch.float64, atol=1e-12)


def test_compiled_transformer_equals_eager_in_float32():
    check_backbone("transformer", torch.float32, atol=1e-5)


@pytest.mark.slow
@pytest.mark.parametrize("backbone", ["deltanet", "gated_deltanet", "linear_transformer"])
def test_compiled_delta_and_linear_backbones_equal_eager(backbone):
    check_backbone(backbone, torch.float64, atol=1e-12)


@pytest.mark.slow
def test_compiled_gru_equals_eager():
    """nn.GRU is not traced by dynamo (a graph break around it): the result is still the eager one."""
    policy = tiny_policy("gru", dtype=torch.float64)
    core = CompiledActCore(policy)
    with torch.no_grad():
        for a, b in rollout_pair(policy, core):
            assert_close_outputs(a, b, 1e-12)
    assert core.status == "compiled"


def collect(compile_act: bool, rollouts: int = 2, T: int = 6):
    policy = tiny_policy("wsla", context_length=T)
    env = OVONVectorEnv(rooms_dataset(6, seed=2), 3, SimConfig(width=16, height=16, max_steps=8), seed=5,
                        shuffle=True, expert="oracle")
    col = Collector(policy, env, expert_kind="oracle", compile_act=compile_act)
    col.reset(seed=11)
    torch.manual_seed(3)
    stats, out = EpisodeStats(), []
    for _ in range(rollouts):
        buf = RolloutBuffer(3, T)
        col.collect(buf, stats, need_expert=True)
        out.append(buf)
    col.close()
    return out, col


def test_collector_with_compiled_acting_fills_the_eager_rollouts():
    eager, ce = collect(False)
    comp, cc = collect(True)
    assert ce.core is None and cc.core is not None and cc.core.status == "compiled"
    ends = 0
    for x, y in zip(eager, comp):
        for name in ("expert", "actions", "episode_start", "rewards", "dones"):
            assert torch.equal(getattr(x, name), getattr(y, name)), name
        for name in ("log_probs", "values"):
            torch.testing.assert_close(getattr(y, name), getattr(x, name), atol=1e-5, rtol=0, msg=name)
        ends += int(x.dones.sum())
    assert ends > 0


def failing_compile(monkeypatch, message="no C++ compiler found"):
    def fake_compile(fn, **kw):
        def run(*a, **k):
            raise RuntimeError(message)
        return run
    monkeypatch.setattr(compiled_mod.torch, "compile", fake_compile)


def test_a_failed_compile_acts_eagerly_and_says_why(monkeypatch):
    failing_compile(monkeypatch)
    policy = tiny_policy("wsla")
    core = CompiledActCore(policy)
    assert core.status == "pending"
    with torch.no_grad(), pytest.warns(RuntimeWarning, match="no C\\+\\+ compiler found.*rollout.compile_act=false"):
        pairs = list(rollout_pair(policy, core))
    for a, b in pairs:
        assert_close_outputs(a, b, atol=0.0)      # eager both times: bit for bit
    assert core.status == "eager" and core.error == "RuntimeError: no C++ compiler found"
    assert core.summary() == {"status": "eager", "compile_seconds": 0.0, "error": "RuntimeError: no C++ compiler found"}


def test_an_error_of_eager_acting_is_not_hidden_by_the_fallback(monkeypatch):
    failing_compile(monkeypatch)
    policy = tiny_policy("wsla")
    core = CompiledActCore(policy)

    def broken(*a, **k):
        raise ValueError("the step itself is broken")
    monkeypatch.setattr(policy, "act_core", broken)
    obs = make_obs(np.random.default_rng(0), 2, np.full(2, -1), GOALS[:2])
    with torch.no_grad(), pytest.raises(ValueError, match="the step itself is broken"):
        policy.act(obs, core=core)


def test_act_checks_what_the_core_does_not():
    """act validates prev_action and the state before the unchecked core runs."""
    policy = tiny_policy("wsla")
    core = CompiledActCore(policy)
    obs = make_obs(np.random.default_rng(0), 2, np.array([-1, 9]), GOALS[:2])
    with torch.no_grad(), pytest.raises(ValueError, match="prev_action must lie in -1..5, got values in -1..9"):
        policy.act(obs, core=core)
    obs = make_obs(np.random.default_rng(0), 2, np.full(2, -1), GOALS[:2])
    other = tiny_policy("gru").initial_state(2)
    with torch.no_grad(), pytest.raises(ValueError, match="state"):
        policy.act(obs, other, core=core)
    assert core.status == "pending"               # neither reached the core

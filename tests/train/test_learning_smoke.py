"""A short DAgger run improves the policy, measured on held-out episodes (default suite, seconds).

Measured on episodes the training never saw (the corridor env of ``tests.fakes.corridor`` with
other seeds), before and after ``Trainer.run`` with the DAgger stage only (the cpu preset's recipe:
the expert drives first, beta decaying): the negative log-likelihood of the expert's actions with
the expert driving (all steps, and the steps where its action changes, where copying the previous
action does not help), and the success rate with the student driving. A uniform policy scores
log 6 = 1.79 nats. Measured (3072 env steps, about 4 s each): seeds 0-5 on a Xeon with AMX
(2026-12-17) NLL 0.007-0.037 nats, SR 0.94-1.0. At 1536 steps seed 1 gave NLL 0.27 and SR 1.0 on
one machine but SR 0.53 on that Xeon, too close to the margin, hence the longer run. Planted bugs (seeds 0 / 1, 1536 steps): labels shuffled in time
within each row -> NLL 1.00 / 0.97, SR 0 / 0; the DAgger loss's sign flipped -> NLL 20.3 / 20.5, SR 0;
no update (lr 0) -> NLL 1.79. The margins (NLL < 0.6, < 0.7 at changes, SR >= 0.75) sit between.
Executing-vs-labelling mix-ups (the executed actions as labels) are invisible here while the
expert drives; test_wiring_dagger_ppo.py catches those exactly.
"""

from __future__ import annotations

import math

import pytest
import torch

from lanav.config import load_config
from lanav.policy.lanav_policy import LANavPolicy
from lanav.eval.actors import make_actor
from lanav.eval.validation import evaluate_on_env
from tests.fakes.corridor import CorridorVectorEnv
from lanav.train.rollout import RolloutBuffer
from lanav.train.trainer import Trainer

N_VAL, T_VAL = 16, 24


def make_env(cfg, n, seed):
    return CorridorVectorEnv(n, length=5, max_steps=10, size=8, seed=seed)


def make_policy(cfg, device):
    return LANavPolicy(cfg.model)


@torch.no_grad()
def heldout_expert_nll(policy) -> float:
    """-mean log pi(a_expert) over N_VAL x T_VAL steps of held-out episodes, the expert driving."""
    env = CorridorVectorEnv(N_VAL, length=5, max_steps=10, size=8, seed=12345)
    obs = env.reset(seed=12345)
    buf = RolloutBuffer(N_VAL, T_VAL)
    starts, experts = [], []
    for t in range(T_VAL):
        buf.store_inputs(t, policy.encode_obs(obs))
        starts.append(torch.as_tensor(obs["prev_action"]) == -1)
        a = env.expert_action()
        experts.append(torch.as_tensor(a))
        obs, *_ = env.step(a)
    policy.eval()
    expert, start = torch.stack(experts, 1), torch.stack(starts, 1)
    ev = policy.evaluate_actions(buf.stored_inputs(), expert, policy.initial_state(N_VAL), start)
    return float(-ev.log_probs.mean()), float(-ev.log_probs[inflections(expert, start)].mean())


def inflections(expert, start):
    """Steps where the expert's action is not its previous one (or an episode starts): there, copying
    the previous action (which the policy sees) does not predict the expert."""
    change = start.clone()
    change[:, 1:] |= expert[:, 1:] != expert[:, :-1]
    return change


def heldout_success(policy) -> float:
    env = CorridorVectorEnv(N_VAL, length=5, max_steps=10, size=8, seed=54321)
    return evaluate_on_env(make_actor("policy", policy), env, 2 * N_VAL, deterministic=True)["sr"]


@pytest.mark.parametrize("seed", [0, 1])
def test_short_dagger_run_improves_heldout_nll_and_success(tmp_path, seed):
    cfg = load_config("tiny", [
        f"seed={seed}", "stages=[dagger]", "model.backbone=gru", "model.context_length=8", "rollout.num_envs=8",
        "dagger.total_steps=3072", "dagger.num_mini_batch=2", "optim.lr=3e-3", "eval.interval_steps=0",
        "checkpoint.interval_steps=0", "logging.tensorboard=false", "logging.progress=false", "num_threads=1"])
    t = Trainer(cfg, out_dir=tmp_path, make_env=make_env, make_policy=make_policy, evaluate=lambda kind, policy: {})
    before, _ = heldout_expert_nll(t.policy)
    t.run()
    after, after_inflections = heldout_expert_nll(t.policy)
    sr = heldout_success(t.policy)
    t.close()
    assert before > 0.95 * math.log(6), f"an untrained policy should be near uniform, got {before:.3f} nats"
    assert after < 0.6 and after_inflections < 0.7, \
        f"held-out expert NLL {before:.3f} -> {after:.3f} nats ({after_inflections:.3f} where the expert's action changes)"
    assert sr >= 0.75, f"held-out success {sr:.2f} with the student driving"

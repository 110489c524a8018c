"""What DAgger's and PPO's update functions feed their losses, against plain re-implementations.

The losses themselves are tested elementwise in test_train_math.py. Here the whole update
(``dagger_update`` / ``ppo_update``: minibatches of env rows, labels, masks, GAE, advantage
normalisation, value clipping, entropy, gradient clipping, optimiser step) runs on a small fixed
buffer with a tiny stateless actor-critic, and the parameters it ends with are compared with those
of an update written out here from the formulas (habitat-baselines' PPO, OVON's DAgger loss).
The buffer is built so that every choice shows: executed actions differ from the expert's, some
steps are invalid, old log-probs and values differ from the current policy's (ratios and value
deltas cross the clip range), episodes end inside the rollout, and the optimiser is plain SGD (Adam's
first step is about lr * sign(grad) and would hide a loss scaled by a wrong factor).
"""

from __future__ import annotations

import copy
from dataclasses import replace
from types import SimpleNamespace

import pytest
import torch
from torch import nn

from lanav.config import DaggerConfig, PPOConfig
from lanav.train.dagger import dagger_update
from lanav.train.ppo import ppo_update
from lanav.train.rollout import RolloutBuffer

N, T, F, A = 6, 7, 5, 6


class TinyActorCritic(nn.Module):
    """logits = W (x_t + state0) + s [episode starts at t], value = w . x_t; float64 (or ``dtype``)."""

    def __init__(self, seed: int, dtype: torch.dtype = torch.float64):
        super().__init__()
        g = torch.Generator().manual_seed(seed)
        self.pi = nn.Linear(F, A).to(dtype)
        self.critic = nn.Linear(F, 1).to(dtype)
        self.start_logits = nn.Parameter(torch.zeros(A, dtype=dtype))
        with torch.no_grad():
            for p in self.parameters():
                p.copy_(torch.randn(p.shape, generator=g, dtype=torch.float64).to(dtype))

    @property
    def device(self) -> torch.device:
        return torch.device("cpu")

    def heads(self, x, state0, start):
        logits = self.pi(x + state0.unsqueeze(1)) + start.unsqueeze(-1).to(x.dtype) * self.start_logits
        return logits, self.critic(x).squeeze(-1)

    def evaluate_actions(self, inputs, actions, state0, episode_start):
        if episode_start is None:
            raise ValueError("the update must pass the stored episode starts")
        logits, value = self.heads(inputs["x"], state0, episode_start)
        logp = torch.log_softmax(logits, -1)
        return SimpleNamespace(log_probs=logp.gather(-1, actions[..., None])[..., 0],
                               entropy=-(logp.exp() * logp).sum(-1), values=value, logits=logits)


def make_buffer(seed: int = 0, dtype: torch.dtype = torch.float64, scale: float = 1.0) -> RolloutBuffer:
    """``scale`` multiplies rewards and old values (a small scale: advantages whose std is near 1e-5)."""
    g = torch.Generator().manual_seed(seed)
    buf = RolloutBuffer(num_envs=N, length=T, dtype=torch.float64)
    buf.inputs = {"x": torch.randn(N, T, F, generator=g, dtype=torch.float64).to(dtype)}
    buf.state0 = torch.randn(N, F, generator=g, dtype=torch.float64).to(dtype)
    buf.expert = torch.randint(0, A, (N, T), generator=g)
    buf.actions = (buf.expert + torch.randint(1, A, (N, T), generator=g)) % A      # never the expert's
    buf.actions[:, :2] = buf.expert[:, :2]                                         # ... except here
    buf.episode_start = torch.rand(N, T, generator=g) < 0.2
    buf.episode_start[:, 0] = True
    buf.valid = torch.rand(N, T, generator=g) > 0.25
    buf.rewards = scale * torch.randn(N, T, generator=g, dtype=torch.float64)
    buf.dones = torch.rand(N, T, generator=g) < 0.25
    buf.values = scale * 2.0 * torch.randn(N, T + 1, generator=g, dtype=torch.float64)
    buf.log_probs = -1.8 + 0.6 * torch.randn(N, T, generator=g, dtype=torch.float64)
    return buf


def minibatches(epochs: int, k: int, seed: int):
    """The rows of each minibatch: ``epochs`` random permutations of the N rows in ``k`` chunks."""
    gen = torch.Generator().manual_seed(seed)
    return [idx for _ in range(epochs) for idx in torch.randperm(N, generator=gen).chunk(k)]


def sgd_step(model: nn.Module, loss: torch.Tensor, lr: float, max_grad_norm: float) -> None:
    model.zero_grad(set_to_none=True)
    loss.backward()
    grads = [p.grad for p in model.parameters() if p.grad is not None]
    norm = torch.sqrt(sum((g ** 2).sum() for g in grads))
    scale = min(1.0, max_grad_norm / (float(norm) + 1e-6)) if max_grad_norm > 0 else 1.0
    with torch.no_grad():
        for p in model.parameters():
            if p.grad is not None:
                p -= lr * scale * p.grad


def assert_same_params(a: nn.Module, b: nn.Module, what: str) -> None:
    for (name, p), q in zip(a.named_parameters(), b.parameters()):
        torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-6, msg=lambda m: f"{what}: {name}: {m}")


# ----------------------------------------------------------------------------- DAgger
def reference_dagger_loss(model, buf, idx, entropy_coef: float, inflection: float):
    """OVON's DAgger loss: -mean over valid steps of log pi(a_expert), inflection-weighted
    (Habitat-Web: weight ``inflection`` where the expert's action changes or an episode starts),
    minus entropy_coef x mean entropy over valid steps. Labels are the EXPERT's actions."""
    logits, _ = model.heads(buf.inputs["x"][idx], buf.state0[idx], buf.episode_start[idx])
    logp = torch.log_softmax(logits, -1)
    expert, start, valid = buf.expert[idx], buf.episode_start[idx], buf.valid[idx]
    total, wsum, ent, n = 0.0, 0.0, 0.0, 0
    for i in range(len(idx)):
        for t in range(T):
            if not valid[i, t]:
                continue
            changed = bool(start[i, t]) or (t > 0 and bool(expert[i, t] != expert[i, t - 1]))
            w = inflection if changed else 1.0
            total = total - w * logp[i, t, expert[i, t]]
            wsum += w
            ent = ent - (logp[i, t].exp() * logp[i, t]).sum()
            n += 1
    return total / wsum - entropy_coef * ent / n


@pytest.mark.parametrize("entropy_coef,inflection,k,epochs,clip", [
    (0.0, 1.0, 1, 1, 0.0),
    (0.05, 3.48, 2, 2, 0.0),      # OVON's inflection weight; entropy bonus; two epochs of two minibatches
    (0.02, 2.0, 3, 1, 0.3),       # gradient-norm clipping active
])
def test_dagger_update_matches_reference(entropy_coef, inflection, k, epochs, clip):
    buf = make_buffer(1)
    ours, ref = TinyActorCritic(0), TinyActorCritic(0)
    cfg = replace(DaggerConfig(), epochs=epochs, num_mini_batch=k)
    opt = torch.optim.SGD(ours.parameters(), lr=0.1)
    stats = dagger_update(ours, opt, buf, cfg, clip, generator=torch.Generator().manual_seed(7),
                          entropy_coef=entropy_coef, inflection_coef=inflection)
    for idx in minibatches(epochs, k, 7):
        sgd_step(ref, reference_dagger_loss(ref, buf, idx, entropy_coef, inflection), 0.1, clip)
    assert_same_params(ours, ref, "dagger_update")
    # logged: how often the EXECUTED action was the expert's (per minibatch over valid steps, averaged)
    agree = [float(((buf.actions[i] == buf.expert[i]) & buf.valid[i]).sum() / buf.valid[i].sum())
             for i in minibatches(epochs, k, 7)]
    assert stats["expert_agreement"] == pytest.approx(sum(agree) / len(agree), rel=1e-6)


def test_dagger_update_first_loss_is_the_reference_loss():
    """The logged loss of a single full-batch update is the reference loss at the starting policy."""
    buf = make_buffer(2)
    ours = TinyActorCritic(3)
    ref_loss = float(reference_dagger_loss(copy.deepcopy(ours), buf, torch.arange(N), 0.01, 3.0))
    opt = torch.optim.SGD(ours.parameters(), lr=0.0)
    stats = dagger_update(ours, opt, buf, replace(DaggerConfig(), num_mini_batch=1), 0.0,
                          generator=torch.Generator().manual_seed(0), entropy_coef=0.01, inflection_coef=3.0)
    assert stats["loss"] == pytest.approx(ref_loss, rel=1e-6)


# ----------------------------------------------------------------------------- PPO
def reference_gae(buf, gamma: float, lam: float):
    """A_t = sum_k (gamma lam)^k delta_{t+k} within the episode, delta_t = r_t + gamma V_{t+1} [not done] - V_t."""
    adv = torch.zeros(N, T, dtype=torch.float64)
    for i in range(N):
        for t in range(T):
            a, discount = 0.0, 1.0
            for u in range(t, T):
                nd = 0.0 if buf.dones[i, u] else 1.0
                delta = buf.rewards[i, u] + gamma * buf.values[i, u + 1] * nd - buf.values[i, u]
                a += discount * delta
                if nd == 0.0:
                    break
                discount *= gamma * lam
            adv[i, t] = a
    return adv, adv + buf.values[:, :T]


def reference_ppo_loss(model, buf, idx, adv, ret, cfg: PPOConfig):
    """habitat-baselines' PPO loss (ppo.py): masked means over valid steps of
    -min(r A, clip(r) A) + value_loss_coef * 0.5 max((V - R)^2, (V_old + clip(V - V_old) - R)^2) - entropy_coef H."""
    logits, value = model.heads(buf.inputs["x"][idx], buf.state0[idx], buf.episode_start[idx])
    logp = torch.log_softmax(logits, -1)
    new_lp = logp.gather(-1, buf.actions[idx][..., None])[..., 0]
    ent = -(logp.exp() * logp).sum(-1)
    m = buf.valid[idx]
    ratio = torch.exp(new_lp - buf.log_probs[idx])
    a = adv[idx]
    surr = torch.minimum(ratio * a, torch.clamp(ratio, 1 - cfg.clip, 1 + cfg.clip) * a)
    old_v = buf.values[idx, :T]
    v_clip = old_v + torch.clamp(value - old_v, -cfg.clip, cfg.clip)
    v_loss = 0.5 * torch.maximum((value - ret[idx]) ** 2, (v_clip - ret[idx]) ** 2)
    return (-surr[m].mean() + cfg.value_loss_coef * v_loss[m].mean() - cfg.entropy_coef * ent[m].mean())


@pytest.mark.parametrize("normalize,use_gae,k,epochs,clip_grad", [
    (True, True, 1, 1, 0.0),
    (False, True, 2, 2, 0.0),     # OVON's fine-tune config: no advantage normalisation
    (True, False, 3, 1, 0.5),     # no GAE (lambda = 1); gradient clipping active
])
def test_ppo_update_matches_reference(normalize, use_gae, k, epochs, clip_grad):
    buf = make_buffer(4)
    ours, ref = TinyActorCritic(5), TinyActorCritic(5)
    cfg = replace(PPOConfig(), normalize_advantage=normalize, use_gae=use_gae, ppo_epoch=epochs, num_mini_batch=k,
                  clip=0.15, entropy_coef=0.05, value_loss_coef=0.7, gamma=0.9, tau=0.8)
    adv, ret = reference_gae(buf, cfg.gamma, cfg.tau if use_gae else 1.0)
    if normalize:   # habitat-baselines: (A - mean) / (std + 1e-5) over the (valid) rollout
        adv = (adv - adv[buf.valid].mean()) / (adv[buf.valid].std() + 1e-5)
    opt = torch.optim.SGD(ours.parameters(), lr=0.05)
    stats = ppo_update(ours, opt, buf, cfg, clip_grad, generator=torch.Generator().manual_seed(11))
    for idx in minibatches(epochs, k, 11):
        sgd_step(ref, reference_ppo_loss(ref, buf, idx, adv, ret, cfg), 0.05, clip_grad)
    assert_same_params(ours, ref, "ppo_update")
    assert 0.0 < stats["clip_frac"] < 1.0, "the buffer should put some ratios outside the clip range"


@pytest.mark.parametrize("expert_coef,inflection,k", [(0.5, 1.0, 1), (0.2, 3.5, 2)])
def test_ppo_update_with_the_expert_term_matches_reference(expert_coef, inflection, k):
    """ppo.expert_coef: PPO's loss + expert_coef x DAgger's loss (the EXPERT's labels, inflection-weighted, no
    entropy term of its own) on the same minibatch; the executed actions still drive the PPO terms."""
    buf = make_buffer(14)
    ours, ref = TinyActorCritic(15), TinyActorCritic(15)
    cfg = replace(PPOConfig(), num_mini_batch=k, normalize_advantage=False, entropy_coef=0.03)
    adv, ret = reference_gae(buf, cfg.gamma, cfg.tau)
    stats = ppo_update(ours, torch.optim.SGD(ours.parameters(), lr=0.05), buf, cfg, 0.0,
                       generator=torch.Generator().manual_seed(3), expert_coef=expert_coef, inflection_coef=inflection)
    for idx in minibatches(1, k, 3):
        loss = (reference_ppo_loss(ref, buf, idx, adv, ret, cfg)
                + expert_coef * reference_dagger_loss(ref, buf, idx, 0.0, inflection))
        sgd_step(ref, loss, 0.05, 0.0)
    assert_same_params(ours, ref, "ppo_update with the expert term")
    # the term moved the weights (so the comparison above can fail), and its NLL is logged
    plain = TinyActorCritic(15)
    ppo_update(plain, torch.optim.SGD(plain.parameters(), lr=0.05), buf, cfg, 0.0,
               generator=torch.Generator().manual_seed(3))
    assert not torch.allclose(plain.pi.weight, ours.pi.weight)
    off = TinyActorCritic(15)
    off_stats = ppo_update(off, torch.optim.SGD(off.parameters(), lr=0.0), buf, cfg, 0.0,
                           generator=torch.Generator().manual_seed(3))
    assert stats["expert_nll"] > 0 and "expert_nll" not in off_stats


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf")])
def test_ppo_update_refuses_a_bad_expert_coef(bad):
    model = TinyActorCritic(0)
    with pytest.raises(ValueError, match=r"expert_coef must be a finite number >= 0, got"):
        ppo_update(model, torch.optim.SGD(model.parameters(), lr=0.0), make_buffer(0), PPOConfig(), 0.0,
                   expert_coef=bad)


def test_ppo_update_first_loss_is_the_reference_loss():
    buf = make_buffer(6)
    ours = TinyActorCritic(8)
    cfg = replace(PPOConfig(), num_mini_batch=1, clip=0.2, normalize_advantage=True)
    adv, ret = reference_gae(buf, cfg.gamma, cfg.tau)
    adv = (adv - adv[buf.valid].mean()) / (adv[buf.valid].std() + 1e-5)
    ref_loss = float(reference_ppo_loss(copy.deepcopy(ours), buf, torch.arange(N), adv, ret, cfg))
    stats = ppo_update(ours, torch.optim.SGD(ours.parameters(), lr=0.0), buf, cfg, 0.0,
                       generator=torch.Generator().manual_seed(0))
    assert stats["loss"] == pytest.approx(ref_loss, rel=1e-5)


def test_ppo_advantage_normalisation_epsilon():
    """habitat-baselines' EPS_PPO = 1e-5 added to the std: visible when the advantages' std is ~1e-5."""
    buf = make_buffer(9, scale=2e-5)
    ours, ref = TinyActorCritic(10), TinyActorCritic(10)
    cfg = replace(PPOConfig(), num_mini_batch=1, value_loss_coef=0.0, entropy_coef=0.0, normalize_advantage=True)
    adv, ret = reference_gae(buf, cfg.gamma, cfg.tau)
    std = float(adv[buf.valid].std())
    assert 1e-6 < std < 1e-4
    adv = (adv - adv[buf.valid].mean()) / (adv[buf.valid].std() + 1e-5)
    ppo_update(ours, torch.optim.SGD(ours.parameters(), lr=0.05), buf, cfg, 0.0,
               generator=torch.Generator().manual_seed(0))
    sgd_step(ref, reference_ppo_loss(ref, buf, torch.arange(N), adv, ret, cfg), 0.05, 0.0)
    assert_same_params(ours, ref, "ppo_update, tiny advantages")


@pytest.mark.parametrize("which", ["dagger", "ppo"])
def test_updates_run_float32_without_autocast_by_default(which):
    """autocast (bf16) only when asked: a float32 model's update equals the float32 reference."""
    buf = make_buffer(12, dtype=torch.float32)
    ours, ref = TinyActorCritic(13, torch.float32), TinyActorCritic(13, torch.float32)
    gen = torch.Generator().manual_seed(1)
    if which == "dagger":
        dagger_update(ours, torch.optim.SGD(ours.parameters(), lr=0.1), buf, replace(DaggerConfig(), num_mini_batch=1),
                      0.0, generator=gen)
        loss = reference_dagger_loss(ref, buf, torch.arange(N), 0.0, 1.0)
    else:
        cfg = replace(PPOConfig(), num_mini_batch=1, normalize_advantage=True)
        ppo_update(ours, torch.optim.SGD(ours.parameters(), lr=0.1), buf, cfg, 0.0, generator=gen)
        adv, ret = reference_gae(buf, cfg.gamma, cfg.tau)
        adv = (adv - adv[buf.valid].mean()) / (adv[buf.valid].std() + 1e-5)
        loss = reference_ppo_loss(ref, buf, torch.arange(N), adv, ret, cfg)
    sgd_step(ref, loss, 0.1, 0.0)
    for p, q in zip(ours.parameters(), ref.parameters()):
        torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("which", ["dagger", "ppo"])
def test_updates_call_reduce_grads_before_the_step_and_fill_timings(which):
    """DD-PPO's gradient all-reduce runs once per minibatch between backward and the step (here a
    stand-in that halves every gradient); the time spent is added to ``timings``."""
    buf = make_buffer(14)
    ours, ref = TinyActorCritic(15), TinyActorCritic(15)
    calls = []

    def reduce():
        calls.append(1)
        for p in ours.parameters():
            if p.grad is not None:
                p.grad.mul_(0.5)

    timings: dict[str, float] = {}
    gen = torch.Generator().manual_seed(2)
    opt = torch.optim.SGD(ours.parameters(), lr=0.1)
    if which == "dagger":
        dagger_update(ours, opt, buf, replace(DaggerConfig(), num_mini_batch=2), 0.0, reduce_grads=reduce,
                      generator=gen, timings=timings)
        losses = [lambda idx=idx: reference_dagger_loss(ref, buf, idx, 0.0, 1.0) for idx in minibatches(1, 2, 2)]
    else:
        cfg = replace(PPOConfig(), num_mini_batch=2, normalize_advantage=True)
        ppo_update(ours, opt, buf, cfg, 0.0, reduce_grads=reduce, generator=gen, timings=timings)
        adv, ret = reference_gae(buf, cfg.gamma, cfg.tau)
        adv = (adv - adv[buf.valid].mean()) / (adv[buf.valid].std() + 1e-5)
        losses = [lambda idx=idx: reference_ppo_loss(ref, buf, idx, adv, ret, cfg) for idx in minibatches(1, 2, 2)]
    for loss in losses:
        sgd_step(ref, 0.5 * loss(), 0.1, 0.0)
    assert len(calls) == 2
    assert_same_params(ours, ref, f"{which} with reduce_grads")
    assert set(timings) >= {"forward", "backward", "allreduce", "optimizer"} and all(v >= 0 for v in timings.values())
    assert timings["forward"] > 0 and timings["backward"] > 0

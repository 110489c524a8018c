"""PPO (clipped surrogate, GAE) over a stored rollout, minibatches of whole env rows.

    adv, ret = compute_gae(rewards, values, dones, gamma, lam)          # [N, T] each
    stats = ppo_update(policy, optimizer, buffer, cfg, ...)

Per minibatch the policy re-runs ``evaluate_actions`` over [rows, T] from the stored ``state0``
(the backbone's chunked ``forward``, not its token loop), so the ratio at an untouched policy is
exactly 1 (tested). Truncated episodes are treated as ended (no bootstrap from the final obs, which
the auto-resetting env does not return), as habitat-baselines does.

With ``expert_coef`` > 0 (config ``ppo.expert_coef``; not OVON's) the loss adds ``expert_coef`` x DAgger's
loss (``lanav.train.dagger.dagger_loss``: the inflection-weighted -log pi(a_expert) over valid steps) on the
same minibatch, from the logits the PPO terms use: the buffer's ``expert`` column must then hold the expert's
labels of the states the policy itself reached (``Collector.collect(need_expert=True)``, beta = 0).
"""

from __future__ import annotations

import math
from typing import Callable

import torch
from torch import Tensor

from lanav.config import PPOConfig
from lanav.train.dagger import dagger_loss, inflection_weights
from lanav.train.update import minibatch_updates


def compute_gae(rewards: Tensor, values: Tensor, dones: Tensor, gamma: float, lam: float) -> tuple[Tensor, Tensor]:
    """Generalised advantage estimation.

    Args:
        rewards [N, T]; values [N, T + 1] (the last column bootstraps the obs after step T-1);
        dones [N, T] bool: action t ended the episode, so V(s_{t+1}) is not used.
    Returns:
        advantages [N, T], returns [N, T] (= advantages + values[:, :T]).
    """
    N, T = rewards.shape
    if values.shape != (N, T + 1) or dones.shape != (N, T):
        raise ValueError(f"compute_gae: rewards {tuple(rewards.shape)} needs values [N, T+1] and dones [N, T], "
                         f"got {tuple(values.shape)} and {tuple(dones.shape)}")
    notdone = (~dones).to(values.dtype)
    adv = torch.zeros_like(values[:, :T])
    last = torch.zeros_like(values[:, 0])
    for t in reversed(range(T)):
        delta = rewards[:, t] + gamma * values[:, t + 1] * notdone[:, t] - values[:, t]
        last = delta + gamma * lam * notdone[:, t] * last
        adv[:, t] = last
    return adv, adv + values[:, :T]


def ppo_loss(new_log_prob: Tensor, old_log_prob: Tensor, adv: Tensor, new_value: Tensor, old_value: Tensor,
             ret: Tensor, entropy: Tensor, mask: Tensor, cfg: PPOConfig,
             clip_value_loss: bool = True) -> tuple[Tensor, dict[str, Tensor]]:
    """Clipped PPO objective averaged over ``mask`` (all [B, T]); returns (loss, parts).

    loss = -min(r A, clip(r, 1-c, 1+c) A) + value_loss_coef * 0.5 max((V-R)^2, (V_clip-R)^2)
           - entropy_coef * H, with r = exp(log pi - log pi_old) (habitat's clipped value loss).
    """
    m = mask.to(new_log_prob.dtype)
    n = m.sum().clamp_min(1.0)
    ratio = torch.exp(new_log_prob - old_log_prob)
    surr = torch.min(ratio * adv, ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * adv)
    policy_loss = -(surr * m).sum() / n
    if clip_value_loss:
        v_clipped = old_value + (new_value - old_value).clamp(-cfg.clip, cfg.clip)
        v_err = torch.max((new_value - ret) ** 2, (v_clipped - ret) ** 2)
    else:
        v_err = (new_value - ret) ** 2
    value_loss = 0.5 * (v_err * m).sum() / n
    ent = (entropy * m).sum() / n
    loss = policy_loss + cfg.value_loss_coef * value_loss - cfg.entropy_coef * ent
    with torch.no_grad():
        clip_frac = (((ratio - 1).abs() > cfg.clip).to(m.dtype) * m).sum() / n
        approx_kl = (((ratio - 1) - torch.log(ratio)) * m).sum() / n
    return loss, dict(policy_loss=policy_loss.detach(), value_loss=value_loss.detach(), entropy=ent.detach(),
                      clip_frac=clip_frac, approx_kl=approx_kl)


def ppo_update(policy, optimizer: torch.optim.Optimizer, buffer, cfg: PPOConfig, max_grad_norm: float,
               autocast: bool = False, reduce_grads: Callable[[], None] | None = None,
               generator: torch.Generator | None = None, timings: dict[str, float] | None = None,
               expert_coef: float = 0.0, inflection_coef: float = 1.0) -> dict[str, float]:
    """``cfg.ppo_epoch`` passes over ``buffer`` in ``cfg.num_mini_batch`` minibatches of env rows.

    Without GAE (``use_gae`` False) the returns are the bootstrapped discounted returns (lambda = 1).
    ``expert_coef`` > 0: + expert_coef x DAgger's loss on the buffer's expert labels (``inflection_coef``:
    its inflection weight), logged as ``expert_nll``; the policy's ``evaluate_actions`` must return ``logits``.
    """
    if not (math.isfinite(expert_coef) and expert_coef >= 0.0):
        raise ValueError(f"ppo_update: expert_coef must be a finite number >= 0, got {expert_coef!r}")
    lam = cfg.tau if cfg.use_gae else 1.0
    adv, ret = compute_gae(buffer.rewards, buffer.values, buffer.dones, cfg.gamma, lam)
    if cfg.normalize_advantage:
        v = buffer.valid
        adv = (adv - adv[v].mean()) / (adv[v].std() + 1e-5)

    def loss_fn(b: dict, idx: Tensor):
        with torch.autocast(policy.device.type, dtype=torch.bfloat16, enabled=autocast):
            ev = policy.evaluate_actions(b["inputs"], b["actions"], b["state0"], b["episode_start"])
        log_prob, entropy, value = ev.log_probs, ev.entropy, ev.values
        dev = log_prob.device
        loss, parts = ppo_loss(log_prob.float(), b["log_probs"].to(dev).float(), adv[idx].to(dev).float(),
                               value.float(), b["values"].to(dev).float(), ret[idx].to(dev).float(), entropy.float(),
                               b["valid"].to(dev), cfg)
        if expert_coef > 0.0:
            expert = b["expert"].to(dev)
            lp_expert = torch.log_softmax(ev.logits.float(), -1).gather(-1, expert[..., None]).squeeze(-1)
            w = inflection_weights(expert, b["episode_start"].to(dev), inflection_coef)
            bc, bc_parts = dagger_loss(lp_expert, entropy.float(), b["valid"].to(dev), 0.0, w)
            loss = loss + expert_coef * bc
            parts["expert_nll"] = bc_parts["nll"]
        return loss, parts

    return minibatch_updates(buffer, loss_fn, optimizer, cfg.ppo_epoch, min(cfg.num_mini_batch, buffer.num_envs),
                             max_grad_norm, reduce_grads, generator, timings)

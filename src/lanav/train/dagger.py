"""DAgger (stage 1): the student drives, the expert labels; loss -log pi(a_expert).

Collection (``Collector.collect(need_expert=True, beta=...)``) executes the student's sampled
action, or with probability ``beta`` the expert's (OVON: beta = 0), and stores the expert's action
for every step. The update re-runs the policy over whole env rows from the stored backbone state
and minimises the expert actions' negative log-likelihood (optionally minus an entropy bonus).
"""

from __future__ import annotations

from typing import Callable

import torch
from torch import Tensor

from lanav.config import DaggerConfig
from lanav.train.update import minibatch_updates


def inflection_weights(expert: Tensor, episode_start: Tensor, coef: float) -> Tensor:
    """[B, T] weights: ``coef`` where the expert's action differs from its previous one in the episode
    (or the episode starts), 1 elsewhere (Habitat-Web's inflection weighting: turns and the rare stop
    would otherwise drown in long runs of move_forward)."""
    w = torch.ones(expert.shape, dtype=torch.float32, device=expert.device)
    if coef == 1.0:
        return w
    change = torch.zeros_like(episode_start)
    change[:, 1:] = expert[:, 1:] != expert[:, :-1]
    return torch.where(change | episode_start, torch.full_like(w, coef), w)


def dagger_loss(log_prob_expert: Tensor, entropy: Tensor, mask: Tensor, entropy_coef: float,
                weights: Tensor | None = None) -> tuple[Tensor, dict[str, Tensor]]:
    """Weighted mean of -log pi(a_expert) over ``mask`` minus ``entropy_coef`` x mean entropy (all [B, T])."""
    m = mask.to(log_prob_expert.dtype)
    w = m if weights is None else m * weights.to(m.dtype)
    nll = -(log_prob_expert * w).sum() / w.sum().clamp_min(1e-8)
    n = m.sum().clamp_min(1.0)
    ent = (entropy * m).sum() / n
    loss = nll - entropy_coef * ent
    return loss, dict(nll=nll.detach(), entropy=ent.detach())


def dagger_update(policy, optimizer: torch.optim.Optimizer, buffer, cfg: DaggerConfig, max_grad_norm: float,
                  autocast: bool = False, reduce_grads: Callable[[], None] | None = None,
                  generator: torch.Generator | None = None, timings: dict[str, float] | None = None,
                  entropy_coef: float = 0.0, inflection_coef: float = 1.0) -> dict[str, float]:
    """``cfg.epochs`` passes over ``buffer`` in ``cfg.num_mini_batch`` minibatches of env rows per rollout it
    holds (a ``RolloutBuffer``, or ``lanav.train.replay.ReplayRows`` of the current and past rollouts)."""
    def loss_fn(b: dict, idx: Tensor):
        with torch.autocast(policy.device.type, dtype=torch.bfloat16, enabled=autocast):
            ev = policy.evaluate_actions(b["inputs"], b["expert"], b["state0"], b["episode_start"])
        log_prob, entropy = ev.log_probs, ev.entropy
        dev = log_prob.device
        w = inflection_weights(b["expert"].to(dev), b["episode_start"].to(dev), inflection_coef)
        loss, parts = dagger_loss(log_prob.float(), entropy.float(), b["valid"].to(dev), entropy_coef, w)
        # how often the executed action already agreed with the expert
        with torch.no_grad():
            agree = ((b["actions"] == b["expert"]).float() * b["valid"]).sum() / b["valid"].sum().clamp_min(1)
        parts["expert_agreement"] = agree
        return loss, parts

    # ``cfg.num_mini_batch`` per rollout: a buffer holding several (lanav.train.replay) keeps the minibatch size
    n_mb = cfg.num_mini_batch * buffer.rollouts
    return minibatch_updates(buffer, loss_fn, optimizer, cfg.epochs, min(n_mb, buffer.num_envs),
                             max_grad_norm, reduce_grads, generator, timings)

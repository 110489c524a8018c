"""The learning-rate schedules' remaining edges, PPO's clip fraction, DAgger's loss and the shared minibatch
loop at their edges, against numbers worked out by hand (module docstring of
lanav.train.schedules: u = update * steps_per_update / schedule_unit_steps; critic from critic_lr (None:
the Adam lr) to lr over [critic_warmup_start, critic_update_start]; actor from 0 to lr over
[actor_warmup_start, actor_update_start]; with linear_lr_decay both times 1 - update / ceil(total_steps /
steps_per_update))."""

from __future__ import annotations

import time
from types import SimpleNamespace

import pytest
import torch

from lanav.config import DaggerConfig
from lanav.train.dagger import dagger_loss, dagger_update
from lanav.train.ppo import ppo_loss
from lanav.train.schedules import ppo_lrs, schedule_position
from lanav.train.update import minibatch_updates
from tests.train.test_wiring_dagger_ppo import N, TinyActorCritic, make_buffer


def cfg(**kw):
    base = dict(total_steps=1050, lr=1e-4, critic_lr=1e-3, linear_lr_decay=False, schedule_unit_steps=None,
                critic_warmup_start=2, critic_update_start=4, actor_warmup_start=3, actor_update_start=5)
    base.update(kw)
    return SimpleNamespace(**base)


def test_schedule_position_units():
    assert schedule_position(3, 1, cfg()) == 3.0                            # one env step per update is valid
    assert schedule_position(3, 100, cfg()) == 3.0                          # None: this run's updates
    assert schedule_position(3, 100, cfg(schedule_unit_steps=400)) == 0.75  # 300 env steps of 400-step units
    assert schedule_position(5, 1, cfg(schedule_unit_steps=2)) == 2.5
    with pytest.raises(ValueError) as err:
        schedule_position(3, 0, cfg())
    assert str(err.value) == "steps_per_update must be >= 1, got 0"


def test_ppo_lrs_critic_start_and_decay_by_hand():
    # critic_lr given: the critic starts there, not at the Adam lr (9.0)
    assert ppo_lrs(0, 100, 9.0, cfg()) == {"actor": 0.0, "critic": pytest.approx(1e-3)}
    assert ppo_lrs(0, 100, 9.0, cfg(critic_lr=None))["critic"] == pytest.approx(9.0)
    # decay over ceil(1050 / 100) = 11 updates; at update 6: u = 6, actor and critic done warming up
    d = 1 - 6 / 11
    assert ppo_lrs(6, 100, 9.0, cfg(linear_lr_decay=True)) == {"actor": pytest.approx(1e-4 * d),
                                                                "critic": pytest.approx(1e-4 * d)}
    # update 3: critic half way 1e-3 -> 1e-4, actor at the start of its ramp; decay 1 - 3/11
    lr = ppo_lrs(3, 100, 9.0, cfg(linear_lr_decay=True))
    assert lr == {"actor": 0.0, "critic": pytest.approx((1e-3 + (1e-4 - 1e-3) * 0.5) * (1 - 3 / 11))}
    # update 4: actor half way; decay 1 - 4/11
    assert ppo_lrs(4, 100, 9.0, cfg(linear_lr_decay=True))["actor"] == pytest.approx(0.5e-4 * (1 - 4 / 11))
    # one env step in the stage: one update, after which both rates are 0
    one = cfg(total_steps=1, linear_lr_decay=True, critic_warmup_start=0, critic_update_start=0,
              actor_warmup_start=0, actor_update_start=0)
    assert ppo_lrs(0, 1, 9.0, one) == {"actor": pytest.approx(1e-4), "critic": pytest.approx(1e-4)}
    assert ppo_lrs(1, 1, 9.0, one) == {"actor": 0.0, "critic": 0.0}
    # total_steps 0: no stage length, so no decay
    zero = cfg(total_steps=0, linear_lr_decay=True, critic_warmup_start=0, critic_update_start=0,
               actor_warmup_start=0, actor_update_start=0)
    assert ppo_lrs(7, 100, 9.0, zero) == {"actor": pytest.approx(1e-4), "critic": pytest.approx(1e-4)}


def test_clip_fraction_counts_ratios_strictly_outside_the_clip_range():
    """CleanRL's clipfrac: mean of |ratio - 1| > clip over valid steps; a ratio exactly on the boundary is inside."""
    old = torch.zeros(6)
    new = torch.tensor([0.0, 0.0, 0.5, -0.5, 0.0, 0.9])      # ratios 1, 1, e^0.5, e^-0.5, 1, e^0.9
    valid = torch.tensor([True, True, True, True, True, False])
    adv, val, ret, ent = torch.ones(6), torch.zeros(6), torch.zeros(6), torch.zeros(6)
    p = SimpleNamespace(clip=0.0, value_loss_coef=0.5, entropy_coef=0.0)
    _, stats = ppo_loss(new, old, adv, val, val, ret, ent, valid, p)
    assert float(stats["clip_frac"]) == pytest.approx(2 / 5)   # ratio 1 is on the boundary |r - 1| = 0 = clip


# ----------------------------------------------------------------------------- DAgger's loss and update edges
def test_dagger_loss_weights_mask_and_parts_by_hand():
    lp = torch.tensor([[-1.0, -2.0, -3.0]])
    ent = torch.tensor([[0.5, 0.7, 0.9]])
    mask = torch.tensor([[False, True, False]])
    w = torch.tensor([[4.0, 0.25, 4.0]], dtype=torch.float64)     # one valid step of weight 0.25
    loss, parts = dagger_loss(lp, ent, mask, 0.1, w)
    assert set(parts) == {"nll", "entropy"}
    assert float(parts["nll"]) == pytest.approx(2.0) and float(parts["entropy"]) == pytest.approx(0.7)
    assert float(loss) == pytest.approx(2.0 - 0.1 * 0.7) and loss.dtype == torch.float32   # the log-probs' dtype
    loss, parts = dagger_loss(lp, ent, torch.zeros(1, 3, dtype=torch.bool), 0.1)  # nothing valid: 0, not NaN
    assert float(loss) == 0.0 and float(parts["entropy"]) == 0.0


def test_dagger_update_agreement_over_a_single_valid_step():
    buf = make_buffer(2)
    buf.valid[:] = False
    buf.valid[0, 0] = True                      # the executed action equals the expert's there
    m = TinyActorCritic(0)
    stats = dagger_update(m, torch.optim.SGD(m.parameters(), lr=0.0), buf, DaggerConfig(epochs=1, num_mini_batch=1),
                          0.0)
    assert stats["expert_agreement"] == 1.0


# ----------------------------------------------------------------------------- the shared minibatch loop
def test_minibatch_updates_checks_its_counts():
    buf = make_buffer(3)
    m = TinyActorCritic(0)
    opt = torch.optim.SGD(m.parameters(), lr=0.0)
    seen = []

    def loss_fn(rows, idx):
        seen.append(sorted(idx.tolist()))
        return m.heads(rows["inputs"]["x"], rows["state0"], rows["episode_start"])[0].sum() * 0.0, {}

    for e, k in ((0, 1), (1, 0), (0, 0)):
        with pytest.raises(ValueError) as err:
            minibatch_updates(buf, loss_fn, opt, e, k, 0.0)
        assert str(err.value) == f"need epochs >= 1 and num_minibatches >= 1, got {e} and {k}"
    with pytest.raises(ValueError) as err:
        minibatch_updates(buf, loss_fn, opt, 1, N + 1, 0.0)
    assert str(err.value) == f"num_minibatches ({N + 1}) exceeds the number of env rows ({N})"
    minibatch_updates(buf, loss_fn, opt, 1, N, 0.0, generator=torch.Generator().manual_seed(0))   # one row each
    assert sorted(seen) == [[i] for i in range(N)]


def test_minibatch_updates_timings_grad_norm_and_unused_parameters():
    """Timings add up per phase (onto what the caller passes); grad_norm is logged only when clipping; a parameter
    a minibatch does not use gets no gradient there (None, not 0), so Adam leaves it alone."""
    buf = make_buffer(4)
    used, spare = torch.nn.Parameter(torch.ones(2)), torch.nn.Parameter(torch.ones(2))
    opt = torch.optim.Adam([used, spare], lr=0.1)
    calls, spare_seen = [], []

    def loss_fn(rows, idx):
        calls.append(len(idx))
        spare_seen.append(spare.detach().clone())
        time.sleep(0.01)
        loss = (used ** 2).sum() * 3.0
        return (loss + (spare ** 2).sum() if len(calls) == 1 else loss), {"x": torch.tensor(float(len(calls)))}

    timings = {"forward": 1.0}
    t0 = time.perf_counter()
    stats = minibatch_updates(buf, loss_fn, opt, 1, 3, 0.5, timings=timings, generator=torch.Generator().manual_seed(0))
    wall = time.perf_counter() - t0
    assert calls == [2, 2, 2] and set(timings) == {"forward", "backward", "allreduce", "optimizer"}
    assert 1.0 + 0.03 <= timings["forward"] <= 1.0 + wall
    assert all(0.0 <= timings[k] <= wall for k in ("backward", "allreduce", "optimizer"))
    assert torch.equal(spare.detach(), spare_seen[1]) and torch.equal(spare_seen[1], spare_seen[2])
    assert not torch.equal(spare_seen[0], spare_seen[1])        # the first minibatch did move it
    # grad norm before clipping: |d(3 |used|^2)/d used| = 6 |used|, averaged; the loss and parts averaged too
    assert set(stats) == {"x", "loss", "grad_norm"} and stats["x"] == pytest.approx(2.0)
    assert stats["grad_norm"] > 0.5
    stats = minibatch_updates(buf, lambda rows, idx: ((used ** 2).sum(), {}), opt, 2, 1, 0.0)
    assert set(stats) == {"loss"}

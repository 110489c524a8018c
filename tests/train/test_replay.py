"""DAgger's bounded replay of past rollouts (lanav.train.replay)."""

from __future__ import annotations


import pytest
import torch

from lanav.backbones.state import State
from lanav.policy.inputs import PolicyInputs
from lanav.train.replay import ReplayRows, RolloutReplay
from lanav.train.rollout import RolloutBuffer
from tests.train.test_loop import trainer, weights


def _buffer(N, T, fill):
    b = RolloutBuffer(N, T)
    for t in range(T):
        b.store_inputs(t, PolicyInputs(torch.full((N, 3), float(fill)), torch.zeros(N, 2),
                                       torch.full((N,), t, dtype=torch.long)))
    b.expert[:] = fill
    b.state0 = State("x", {"h": torch.full((N, 4), float(fill))})
    return b


def test_replay_keeps_copies_of_the_last_rollouts_rows():
    r = RolloutReplay(2)
    b = _buffer(3, 4, 0)
    assert r.view(b) is b                     # nothing kept yet: the buffer itself
    r.push(b)
    b.expert[:] = 9                           # the next rollout overwrites the buffer in place ...
    b.inputs["image"][:] = 9
    v = r.view(b)
    assert isinstance(v, ReplayRows) and v.num_envs == 6 and v.rollouts == 2
    rows = v.rows(torch.arange(6))
    assert rows["expert"][:3].eq(9).all() and rows["expert"][3:].eq(0).all()   # ... the kept copy is untouched
    assert rows["inputs"].image[3:].eq(0).all() and rows["inputs"].image.shape == (6, 4, 3)
    assert rows["state0"].get("h").shape == (6, 4)
    for k in range(3):
        r.push(_buffer(3, 4, k + 1))
    assert len(r) == 2                        # bounded: the oldest fell out
    kept = r.view(b).rows(torch.arange(9))["expert"][3:, 0]
    assert kept.tolist() == [2, 2, 2, 3, 3, 3]
    r.clear()
    assert len(r) == 0 and r.view(b) is b
    assert len(RolloutReplay(0)) == 0
    with pytest.raises(ValueError, match=">= 0"):
        RolloutReplay(-1)


@pytest.mark.parametrize("option", ["dagger.replay=2", "dagger.perturb=0.3"])
def test_dagger_option_changes_training_and_resumes_bit_for_bit(tmp_path, option):
    """On the fake corridor: the option changes the trained weights, and a run killed mid-segment and
    resumed ends with the uninterrupted run's weights (the replay is cleared at segment starts; the
    perturbation draws from the re-seeded beta generator)."""
    extra = (option, "stages=[dagger]")
    full = trainer(tmp_path / "full", *extra)
    full.run()
    full.close()
    plain = trainer(tmp_path / "plain", "stages=[dagger]")
    plain.run()
    plain.close()
    a, p = weights(full), weights(plain)
    assert any(not torch.equal(a[k], p[k]) for k in a)   # the option reached the updates
    part = trainer(tmp_path / "part", *extra, stop_after_updates=3)
    assert part.run()["stopped"]
    part.close()
    resumed = trainer(tmp_path / "part", *extra)
    resumed.run(resume=True)
    resumed.close()
    b = weights(resumed)
    for k in a:
        assert torch.equal(a[k], b[k]), f"weights differ after resume with {option}: {k}"


def test_perturbed_actions_replace_a_share_by_random_non_stop_actions():
    import numpy as np

    from lanav.train.rollout import perturbed_actions

    a = torch.zeros(20000, dtype=torch.long)          # all STOP: every replaced row shows
    out = perturbed_actions(a, 0.1, np.random.default_rng(0))
    changed = out != 0
    assert abs(changed.float().mean().item() - 0.1) < 0.01
    assert set(out[changed].tolist()) == {1, 2, 3, 4, 5}
    assert torch.equal(perturbed_actions(a, 0.0, np.random.default_rng(0)), a)
    again = perturbed_actions(a, 0.1, np.random.default_rng(0))
    assert torch.equal(out, again)                      # seeded: reproducible (resume stays exact)

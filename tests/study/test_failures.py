"""lanav.study.failures: outcomes, oracle-label confusion and in-view bookkeeping on a scripted policy."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import torch

from lanav.sim.types import MOVE_FORWARD, NUM_ACTIONS, STOP, SimConfig
from lanav.study.failures import OUTCOMES, SIGHT_BINS, diagnose, format_summary, main
from lanav.sim.types import Episode, Goal, ViewPoint
from tests.encoders.test_aligned import _box_home
from tests.fakes.homes import TinyDataset


def box_dataset(n_episodes: int, start_z: float = 3.2) -> TinyDataset:
    """The 4 m box with one chair ahead: episodes start at (2, start_z) facing it; its view point is at z 2.2."""
    vp = ViewPoint((2.0, 0.0, 2.2), (0.0, 0.0, 0.0, 1.0))
    eps = [Episode(str(k), "box", (2.0, 0.0, start_z), (0.0, 0.0, 0.0, 1.0), "chair",
                   [Goal("chair", "box_0", (2.0, 0.3, 1.3), [vp])], start_z - 2.2, start_z - 2.2) for k in range(n_episodes)]
    return TinyDataset({"box": _box_home()}, eps)


@dataclass
class _Out:
    action: torch.Tensor
    logits: torch.Tensor
    state: object


class Scripted:
    """Acts ``action`` every step (argmax: the same); no memory."""

    def __init__(self, action: int):
        self.a = action

    def initial_state(self, n):
        return None

    def act(self, obs, state, start, deterministic=False):
        n = len(obs["prev_action"])
        logits = torch.full((n, NUM_ACTIONS), -5.0)
        logits[:, self.a] = 5.0
        return _Out(torch.full((n,), self.a, dtype=torch.long), logits, None)


SIM = SimConfig(width=32, height=32, max_steps=30)


def test_walking_forward_forever_times_out_after_coming_near_with_the_goal_in_view():
    ds = box_dataset(3)
    d = diagnose(Scripted(MOVE_FORWARD), ds, SIM, num_episodes=3, deterministic=False, num_envs=2, progress=False)
    s = d.summary()
    assert s["episodes"] == 3 and s["outcomes"]["timeout"]["count"] == 3 and s["sr"] == 0.0
    assert s["timeout_split"]["came_within_1m"] == 3
    assert all(e.steps == 30 and e.seen for e in d.episodes)
    assert s["goal_ever_in_view"] == 1.0
    # the oracle says forward while the goal is ahead: the forward row holds every executed step that agrees
    m = np.asarray(s["confusion_executed"])
    assert m.sum() == 90 and m[:, MOVE_FORWARD].sum() == 90 and m[MOVE_FORWARD, MOVE_FORWARD] > 0
    assert sum(r["steps"] for r in s["labels_by_sight"].values()) == 90
    assert set(s["labels_by_sight"]) == set(SIGHT_BINS)
    assert "timeout" in format_summary(s)


def test_stopping_at_once_far_away_is_stop_far_and_stopping_at_the_goal_is_success():
    far = box_dataset(2)
    s = diagnose(Scripted(STOP), far, SIM, num_episodes=2, deterministic=True, num_envs=2, progress=False).summary()
    assert s["mode"] == "deterministic"
    assert s["outcomes"]["stop_far_seen"]["count"] == 2         # 1 m away, facing the chair
    assert s["goal_in_view_at_start"] == 1.0
    near = box_dataset(1, start_z=2.25)
    s = diagnose(Scripted(STOP), near, SIM, num_episodes=1, deterministic=True, num_envs=1, progress=False).summary()
    assert s["outcomes"]["success"]["count"] == 1 and set(OUTCOMES) == set(s["outcomes"])


def test_a_missing_checkpoint_is_one_error_line_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main([str(tmp_path / "nope"), "--episodes", "1"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == f"python -m lanav.study.failures: error: checkpoint {str(tmp_path / 'nope')!r} does not exist"

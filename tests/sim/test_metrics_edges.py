"""The metrics at their edges, against values computed by hand from habitat's definitions
(shared/reference/ovon-and-habitat.md: success = stop AND d < success_distance, strictly; SPL =
S d0 / max(d0, L); SoftSPL = max(0, 1 - d/d0) d0 / max(d0, L)): start at the goal (d0 = 0), short
episodes (d0, L below 1 m, where a constant 1 would hide a wrong guard), the success boundary, an
unreachable goal (inf), and no NumPy warnings from the batched forms on such inputs."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from lanav.sim.metrics import (EpisodeMetrics, RewardConfig, goal_targets, soft_spl, soft_spl_batch, spl, spl_batch,
                               spl_one, update_batch)
from lanav.sim.types import Episode, Goal, ViewPoint

INF = math.inf

# (success, d0, L, SPL by hand)
SPL_CASES = [
    (1.0, 0.0, 0.0, 1.0),       # started at the goal and stopped: S = 1, max(d0, L) = 0
    (1.0, 0.0, 0.6, 0.0),       # started at the goal but walked: d0 / L = 0
    (1.0, 0.5, 0.5, 1.0),
    (1.0, 0.5, 0.8, 0.625),     # short episode: 0.5 / 0.8
    (1.0, 0.8, 0.5, 1.0),       # shorter than d0 clamps at 1
    (1.0, 3.0, 4.0, 0.75),
    (0.0, 0.5, 0.8, 0.0),
    (0.0, 0.0, 0.0, 0.0),
]

# (d, d0, L, SoftSPL by hand)
SOFT_CASES = [
    (0.25, 0.5, 0.8, 0.5 * 0.5 / 0.8),   # (1 - 0.25/0.5) * 0.5 / max(0.5, 0.8)
    (0.1, 0.5, 0.2, 0.8),                # (1 - 0.2) * 0.5 / 0.5
    (0.0, 0.0, 0.0, 0.0),                # d0 = 0: nothing to measure
    (0.3, 0.0, 1.0, 0.0),
    (INF, 2.0, 1.0, 0.0),                # unreachable from where it ended
    (math.nan, 2.0, 1.0, 0.0),
    (3.0, 2.0, 1.0, 0.0),                # farther than at the start
    (1.0, 2.0, 4.0, 0.25),
]


@pytest.mark.parametrize("s, d0, L, want", SPL_CASES)
def test_spl_by_hand(s, d0, L, want):
    assert spl(s, d0, L) == pytest.approx(want, abs=1e-15)
    assert spl_batch(np.array([s]), np.array([d0]), np.array([L]))[0] == pytest.approx(want, abs=1e-15)


@pytest.mark.parametrize("d, d0, L, want", SOFT_CASES)
def test_soft_spl_by_hand(d, d0, L, want):
    assert soft_spl(d, d0, L) == pytest.approx(want, abs=1e-15)
    assert soft_spl_batch(np.array([d]), np.array([d0]), np.array([L]))[0] == pytest.approx(want, abs=1e-15)


def test_batched_forms_raise_no_numpy_warnings_on_edge_inputs():
    """Unreachable goals (inf), d0 = 0 and NaN distances: the batched forms answer without a warning."""
    d = np.array([INF, 0.0, math.nan, 0.5, INF])
    d0 = np.array([INF, 0.0, 2.0, 0.0, 2.0])
    L = np.array([INF, 0.0, 1.0, 0.0, 1.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_array_equal(soft_spl_batch(d, d0, L), [0.0, 0.0, 0.0, 0.0, 0.0])
        spl_batch(np.zeros(5), d0, L)
        r, s = update_batch(np.array([INF, INF, 1.0]), np.array([INF, 2.0, INF]), np.zeros(3), np.zeros(3, bool),
                            np.zeros(3, bool), np.ones(3, bool), np.zeros(3), np.zeros(3, np.int64),
                            np.zeros(3, np.int64), 0.25, RewardConfig())
    np.testing.assert_array_equal(r, np.float32([-1e-3] * 3))   # no shaping where either distance is inf


def test_success_is_strictly_inside_the_radius():
    m = EpisodeMetrics.start(2.0)
    m.step(0.25, False, 0.25, True, 0.25)
    assert m.success == 0.0 and m.stopped is True
    r, s = update_batch(np.array([1.0, 1.0]), np.array([0.25, 0.2499]), np.zeros(2), np.zeros(2, bool),
                        np.ones(2, bool), np.ones(2, bool), np.zeros(2), np.zeros(2, np.int64), np.zeros(2, np.int64),
                        0.25, RewardConfig())
    np.testing.assert_array_equal(s, [0.0, 1.0])


def test_step_reward_terms_by_hand():
    cfg = RewardConfig(slack_reward=-0.01, distance_reward_scale=0.5, success_reward=2.5, collision_reward=-0.2)
    m = EpisodeMetrics.start(np.float32(1.5))
    assert type(m.d0) is float and m.d0 == 1.5 and m.distance_to_goal == 1.5
    assert m.step(0.25, True, 1.25, False, 0.25, cfg) == pytest.approx(-0.01 - 0.2 + 0.5 * 0.25)
    assert m.stopped is False and m.success == 0.0
    # stop inside the radius: slack + shaping + success
    assert m.step(0.25, False, 0.1, True, 0.25, cfg) == pytest.approx(-0.01 + 0.5 * 1.15 + 2.5)
    assert m.stopped is True and m.success == 1.0
    # no shaping from or to an unreachable point
    u = EpisodeMetrics.start(INF)
    assert u.step(0.25, False, 2.0, False, 0.25, cfg) == pytest.approx(-0.01)
    assert u.step(0.25, False, INF, False, 0.25, cfg) == pytest.approx(-0.01)


def test_update_batch_reward_terms_and_dtypes():
    cfg = RewardConfig(slack_reward=-0.01, distance_reward_scale=0.5, success_reward=2.5, collision_reward=-0.2)
    d_prev, d = np.array([1.0, 1.0, 1.0, 1.0]), np.array([0.5, 0.1, 1.5, 0.1])
    collided = np.array([True, False, False, False])
    stop = np.array([False, True, True, True])
    active = np.array([True, True, True, False])
    pl, col, ns = np.zeros(4), np.zeros(4, np.int64), np.zeros(4, np.int64)
    r, s = update_batch(d_prev, d, np.full(4, 0.25), collided, stop, active, pl, col, ns, 0.25, cfg)
    assert r.dtype == np.float32 and s.dtype == np.float64
    want = [-0.01 - 0.2 + 0.5 * 0.5, -0.01 + 0.5 * 0.9 + 2.5, -0.01 - 0.5 * 0.5, 0.0]
    np.testing.assert_allclose(r, want, rtol=1e-6)
    np.testing.assert_array_equal(s, [0.0, 1.0, 0.0, 0.0])
    np.testing.assert_array_equal(pl, [0.25, 0.25, 0.25, 0.0])
    np.testing.assert_array_equal(col, [1, 0, 0, 0])
    np.testing.assert_array_equal(ns, [1, 1, 1, 0])


def test_as_dict_names_every_metric():
    m = EpisodeMetrics.start(2.0)
    m.step(0.25, True, 1.9, False, 0.25)
    m.step(0.5, False, 0.1, True, 0.25)
    assert m.as_dict() == {"success": 1.0, "spl": pytest.approx(1.0), "soft_spl": pytest.approx(0.95),
                           "distance_to_goal": 0.1, "collisions": 1.0, "num_steps": 2.0, "path_length": 0.75,
                           "geodesic_distance": 2.0}
    assert all(type(v) is float for v in m.as_dict().values())


def _episode(goals):
    return Episode(episode_id="7", scene_id="s.home.json", start_position=(0.0, 0.0, 0.0),
                   start_rotation=(0.0, 0.0, 0.0, 1.0), object_category="bed", goals=goals, geodesic_distance=1.0,
                   euclidean_distance=1.0)


def test_goal_targets_are_x_z_of_every_view_point_of_every_goal():
    q = (0.0, 0.0, 0.0, 1.0)
    goals = [Goal("bed", "a", (9.0, 9.0, 9.0), [ViewPoint((1.0, 0.5, 2.0), q), ViewPoint((3.0, 0.6, 4.0), q)]),
             Goal("bed", "b", (8.0, 8.0, 8.0), [ViewPoint((-5.0, 0.7, 6.5), q)])]
    t = goal_targets(_episode(goals))
    assert t.dtype == np.float64
    np.testing.assert_array_equal(t, [[1.0, 2.0], [3.0, 4.0], [-5.0, 6.5]])
    with pytest.raises(ValueError, match=r"episode '7' \(s.home.json\): no goal view points \(goals: \['a'\]\)"):
        goal_targets(_episode([Goal("bed", "a", (0.0, 0.0, 0.0), [])]))


def test_reward_presets_name_every_term():
    assert RewardConfig.ovon_finetune() == RewardConfig(slack_reward=-1e-3, distance_reward_scale=0.0,
                                                        success_reward=5.0, collision_reward=-0.003)
    assert RewardConfig.rl_from_scratch() == RewardConfig(-1e-3, 1.0, 2.5, 0.0)


def test_failed_unreachable_start_scores_zero_spl_in_every_form():
    """d0 = L = inf (a start that cannot reach the goal) and no success: SPL 0, never NaN, in the scalar,
    batched and numba forms alike (the batched forms once gave 0 * inf / inf = NaN)."""
    inf = math.inf
    assert spl(0.0, inf, inf) == 0.0
    got = spl_batch(np.array([0.0, 1.0]), np.array([inf, 2.0]), np.array([inf, 4.0]))
    assert got.tolist() == [0.0, 0.5]
    assert spl_one(0.0, inf, inf) == 0.0
    assert spl_one(1.0, 2.0, 4.0) == 0.5

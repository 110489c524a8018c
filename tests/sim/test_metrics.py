"""Metrics and rewards: habitat's SPL / SoftSPL / success definitions on hand-computed episodes,
the vectorised forms against the scalar reference, and agent dynamics (collisions, sliding, turns)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lanav.sim.agent import (AgentState, check_actions, heading_from_quaternion, quaternion_from_heading, step_agent,
                             step_agents_flat)
from lanav.sim.env import OVONEnv
from lanav.sim.metrics import (EpisodeMetrics, RewardConfig, soft_spl, soft_spl_batch, spl, spl_batch, update_batch)
from lanav.sim.types import LOOK_DOWN, LOOK_UP, MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT, WALL, SimConfig

from tests.fakes.homes import box_home, corridor_dataset, random_home, set_solid


# ----------------------------------------------------------------------------- formulas
def test_spl_soft_spl_formulas():
    assert spl(1.0, 2.0, 2.0) == 1.0
    assert spl(1.0, 2.0, 4.0) == 0.5
    assert spl(1.0, 2.0, 1.0) == 1.0          # shorter than d0 (grid vs continuous) clamps at 1
    assert spl(0.0, 2.0, 2.0) == 0.0
    assert soft_spl(1.0, 2.0, 1.0) == pytest.approx(0.5)            # halfway, straight: (1-1/2) * 2/2
    assert soft_spl(1.0, 2.0, 3.0) == pytest.approx(0.5 * 2 / 3)
    assert soft_spl(3.0, 2.0, 1.0) == 0.0                           # farther than at the start
    rng = np.random.default_rng(0)
    s = (rng.random(100) < 0.5).astype(float)
    d0 = rng.uniform(0.5, 10, 100)
    L = rng.uniform(0, 20, 100)
    d = rng.uniform(0, 12, 100)
    np.testing.assert_allclose(spl_batch(s, d0, L), [spl(*a) for a in zip(s, d0, L)])
    np.testing.assert_allclose(soft_spl_batch(d, d0, L), [soft_spl(*a) for a in zip(d, d0, L)])


def test_update_batch_matches_scalar_metrics():
    rng = np.random.default_rng(1)
    N, T = 7, 40
    cfg = RewardConfig(slack_reward=-0.01, distance_reward_scale=0.7, success_reward=2.5, collision_reward=-0.05)
    d0 = rng.uniform(1, 5, N)
    scal = [EpisodeMetrics.start(v) for v in d0]
    d = d0.copy()
    pl, col, ns = np.zeros(N), np.zeros(N, np.int64), np.zeros(N, np.int64)
    for _ in range(T):
        moved = rng.choice([0.0, 0.25, 0.1], N)
        collided = rng.random(N) < 0.2
        dn = np.maximum(0.0, d + rng.normal(0, 0.2, N))
        stop = rng.random(N) < 0.1
        active = rng.random(N) < 0.9
        r, s = update_batch(d.copy(), dn, moved, collided, stop, active, pl, col, ns, 0.25, cfg)
        for i in range(N):
            if active[i]:
                ri = scal[i].step(moved[i], collided[i], dn[i], bool(stop[i]), 0.25, cfg)
                assert r[i] == pytest.approx(ri, abs=1e-6)
                assert s[i] == scal[i].success
                d[i] = dn[i]
            else:
                assert r[i] == 0.0
    for i in range(N):
        assert pl[i] == pytest.approx(scal[i].path_length) and col[i] == scal[i].collisions
        assert ns[i] == scal[i].num_steps


@pytest.mark.parametrize("shaping", ["delta", "best"])
def test_update_batch_matches_scalar_metrics_with_either_shaping(shaping):
    """update_batch (with ``best``) and EpisodeMetrics.step agree step by step for both shapings, and the "best"
    shaping is max(0, closest so far - d) (module doc), never negative."""
    rng = np.random.default_rng(2)
    N, T = 6, 50
    cfg = RewardConfig(slack_reward=-0.01, distance_reward_scale=0.7, success_reward=2.5, collision_reward=-0.05,
                       shaping=shaping)
    d0 = rng.uniform(1, 5, N)
    scal = [EpisodeMetrics.start(v) for v in d0]
    d, best = d0.copy(), d0.copy()
    pl, col, ns = np.zeros(N), np.zeros(N, np.int64), np.zeros(N, np.int64)
    for _ in range(T):
        moved, collided = rng.choice([0.0, 0.25], N), np.zeros(N, bool)
        dn = np.maximum(0.3, d + rng.normal(0, 0.3, N))
        stop, active = np.zeros(N, bool), rng.random(N) < 0.8
        best_before = best.copy()
        r, _ = update_batch(d.copy(), dn, moved, collided, stop, active, pl, col, ns, 0.25, cfg, best=best)
        for i in range(N):
            if active[i]:
                assert r[i] == pytest.approx(scal[i].step(moved[i], False, dn[i], False, 0.25, cfg), abs=1e-6)
                ref = best_before[i] if shaping == "best" else d[i]
                shaped = ref - dn[i] if shaping == "delta" else max(0.0, ref - dn[i])
                assert r[i] == pytest.approx(-0.01 + 0.7 * shaped, abs=1e-6)
                assert best[i] == min(best_before[i], dn[i]) == scal[i].best_distance
                d[i] = dn[i]
            else:
                assert r[i] == 0.0 and best[i] == best_before[i]
    with pytest.raises(ValueError, match="best shaping needs best"):
        update_batch(d, d, pl, col.astype(bool), col.astype(bool), col >= 0, pl, col, ns, 0.25,
                     RewardConfig(shaping="best"))
    with pytest.raises(ValueError, match=r"shaping must be one of \('delta', 'best'\), got 'closest'"):
        RewardConfig(shaping="closest")


def test_reward_presets():
    r = RewardConfig()
    assert (r.slack_reward, r.success_reward, r.distance_reward_scale, r.collision_reward) == (-1e-3, 2.5, 1.0, 0.0)
    f = RewardConfig.ovon_finetune()
    assert (f.success_reward, f.collision_reward, f.distance_reward_scale) == (5.0, -0.003, 0.0)


# ----------------------------------------------------------------------------- hand-computed episodes
def _run(env, actions):
    obs, _ = env.reset()
    total = 0.0
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        total += r
    return obs, total, term, trunc, info


def test_corridor_stop_at_goal_is_success_with_spl_one():
    ds = corridor_dataset(goal_z=3.5, starts=((0.6, 5.5),))
    env = OVONEnv(ds, SimConfig(), seed=0)
    _, total, term, trunc, info = _run(env, [MOVE_FORWARD] * 8 + [STOP])
    assert term and not trunc and info["_final"]
    d0 = info["geodesic_distance"]        # the grid field's value (exact straight line only within 1.5 m)
    assert d0 == pytest.approx(2.0, abs=0.05)
    assert info["distance_to_goal"] == pytest.approx(0.0, abs=1e-6)
    assert info["success"] == 1.0 and info["spl"] == pytest.approx(1.0) and info["soft_spl"] == pytest.approx(1.0)
    assert info["path_length"] == pytest.approx(2.0) and info["num_steps"] == 9 and info["collisions"] == 0
    # reward: 9 slacks + the distance reduction d0 - d + success
    assert total == pytest.approx(9 * -1e-3 + d0 + 2.5, abs=1e-5)


def test_corridor_early_stop_and_detour():
    ds = corridor_dataset(goal_z=3.5, starts=((0.6, 5.5),))
    env = OVONEnv(ds, SimConfig(), seed=0)
    _, _, term, _, info = _run(env, [MOVE_FORWARD] * 4 + [STOP])          # 1 m short
    assert term and info["success"] == 0.0 and info["spl"] == 0.0
    assert info["distance_to_goal"] == pytest.approx(1.0, abs=1e-6)
    d0 = info["geodesic_distance"]
    assert info["soft_spl"] == pytest.approx((1 - 1.0 / d0) * d0 / max(d0, 1.0))
    # walk 0.5 m back and forth first (turn around twice), then to the goal: L = 3 m
    back = [TURN_LEFT] * 6 + [MOVE_FORWARD] * 2 + [TURN_LEFT] * 6 + [MOVE_FORWARD] * 10 + [STOP]
    _, _, _, _, info = _run(OVONEnv(corridor_dataset(goal_z=3.0, starts=((0.6, 5.0),)), SimConfig()), back)
    assert info["collisions"] == 0
    assert info["success"] == 1.0
    assert info["path_length"] == pytest.approx(3.0, abs=1e-6)
    assert info["spl"] == pytest.approx(info["geodesic_distance"] / 3.0, abs=1e-6)
    # stopping within the success distance (0.2 m short) still succeeds; 0.3 m short does not
    ds2 = corridor_dataset(goal_z=3.3, starts=((0.6, 5.5),))     # d0 = 2.2: 8 moves leave 0.2 m
    _, _, _, _, info = _run(OVONEnv(ds2, SimConfig()), [MOVE_FORWARD] * 8 + [STOP])
    assert info["distance_to_goal"] == pytest.approx(0.2, abs=1e-6) and info["success"] == 1.0
    _, _, _, _, info = _run(OVONEnv(ds2, SimConfig(success_distance=0.1)), [MOVE_FORWARD] * 8 + [STOP])
    assert info["success"] == 0.0


def test_collisions_counted_and_truncation():
    ds = corridor_dataset(goal_z=3.5, starts=((0.6, 1.0),))    # near the corridor's end wall (z < 0.1)
    env = OVONEnv(ds, SimConfig(max_steps=6), seed=0)
    obs, _, term, trunc, info = _run(env, [MOVE_FORWARD] * 6)
    assert trunc and not term and info["success"] == 0.0 and info["num_steps"] == 6
    # the object at z in [0.1, 0.3) and the radius stop the agent at the navigable edge: collisions
    assert info["collisions"] >= 3
    with pytest.raises(RuntimeError):
        env.step(MOVE_FORWARD)


# ----------------------------------------------------------------------------- agent dynamics
def test_moves_turns_tilt_and_invalid_actions():
    home = box_home(60, 80)
    cfg = SimConfig()
    s = AgentState(4.0, 3.0, 0.0, 0.0)
    n, col, moved = step_agent(home, s, MOVE_FORWARD, cfg)
    assert not col and moved == pytest.approx(0.25) and n.z == pytest.approx(2.75) and n.x == pytest.approx(4.0)
    n, _, _ = step_agent(home, AgentState(4.0, 3.0, math.radians(90), 0.0), MOVE_FORWARD, cfg)
    assert n.x == pytest.approx(3.75) and n.z == pytest.approx(3.0)        # heading 90 deg looks along -x
    n, _, moved = step_agent(home, s, TURN_LEFT, cfg)
    assert n.heading == pytest.approx(math.radians(30)) and moved == 0.0
    n, _, _ = step_agent(home, s, TURN_RIGHT, cfg)
    assert n.heading == pytest.approx(math.radians(-30))
    u, _, _ = step_agent(home, s, LOOK_UP, cfg)
    u2, _, _ = step_agent(home, u, LOOK_UP, cfg)
    assert u.tilt == pytest.approx(math.radians(30)) and u2.tilt == pytest.approx(math.radians(30))   # clamped
    d, _, _ = step_agent(home, u, LOOK_DOWN, cfg)
    assert d.tilt == pytest.approx(0.0)
    st, col, moved = step_agent(home, s, STOP, cfg)
    assert (st.x, st.z, st.heading, st.tilt) == (s.x, s.z, s.heading, s.tilt) and not col and moved == 0
    # 12 left turns come back to the start heading, wrapped into (-pi, pi]
    h = s
    for _ in range(12):
        h, _, _ = step_agent(home, h, TURN_LEFT, cfg)
        assert -math.pi < h.heading <= math.pi
    assert math.cos(h.heading) == pytest.approx(1.0)
    for bad in (6, -1, 1.5, "move", True, None):
        with pytest.raises(ValueError):
            step_agent(home, s, bad, cfg)
    with pytest.raises(ValueError):
        check_actions(np.array([0, 7]), 2)
    with pytest.raises(ValueError):
        check_actions(np.array([0, 1, 2]), 2)


def test_thin_wall_cannot_be_tunnelled_and_sliding():
    home = box_home(60, 80)
    set_solid(home, 30, 31, 1, 79, WALL, 2.5)            # a one-cell wall across the room at z in [3.0, 3.1)
    cfg = SimConfig()
    s = AgentState(4.0, 3.4, 0.0, 0.0)                    # 0.3 m in front of it, facing it
    for _ in range(5):
        s2, col, moved = step_agent(home, s, MOVE_FORWARD, cfg)
        assert s2.z > 3.1 + home.agent_radius - home.cell_size - 1e-9   # never through the wall
        s = s2
    assert col and moved == 0.0
    assert home.navigable[home.to_cell(s.x, s.z)]
    # sliding: a move at 30 degrees into the wall keeps its x component; without sliding it stops
    s = AgentState(4.0, s.z, math.radians(30), 0.0)
    ns, col, _ = step_agent(home, s, MOVE_FORWARD, SimConfig(allow_sliding=True))
    assert col and ns.x < s.x - 0.1 and abs(ns.z - s.z) < 0.05
    ns2, col2, moved2 = step_agent(home, s, MOVE_FORWARD, SimConfig(allow_sliding=False))
    assert col2 and moved2 < 0.1


def test_batched_step_matches_scalar():
    homes = [random_home(3), random_home(4)]
    from lanav.sim.render import HomeAtlas
    atlas = HomeAtlas()
    idx = atlas.indices(homes)
    rng = np.random.default_rng(0)
    N = 16
    env_home = idx[rng.integers(0, 2, N)]
    states = []
    for k in range(N):
        h = homes[int(env_home[k])]
        nav = np.argwhere(h.navigable)
        i, j = nav[rng.integers(len(nav))]
        x, z = h.to_world(int(i), int(j))
        states.append(AgentState(x, z, float(rng.uniform(-3, 3)), 0.0))
    for sliding in (False, True):
        cfg = SimConfig(allow_sliding=sliding)
        x = np.array([s.x for s in states]); z = np.array([s.z for s in states])
        hd = np.array([s.heading for s in states]); tl = np.zeros(N)
        cur = [s.copy() for s in states]
        for _ in range(30):
            a = rng.integers(0, 6, N)
            col, mv = np.zeros(N, bool), np.zeros(N)
            step_agents_flat(atlas.nav, atlas.off, atlas.nz, atlas.nx, atlas.cell, env_home, x, z, hd, tl, a,
                             cfg.forward_step, math.radians(cfg.turn_angle), math.radians(cfg.tilt_angle),
                             math.radians(cfg.max_tilt), sliding, np.ones(N, bool), col, mv)
            for k in range(N):
                cur[k], c, m = step_agent(homes[int(env_home[k])], cur[k], int(a[k]), cfg)
                assert (x[k], z[k], hd[k], tl[k]) == (cur[k].x, cur[k].z, cur[k].heading, cur[k].tilt)
                assert col[k] == c and mv[k] == pytest.approx(m)
                assert homes[int(env_home[k])].navigable[homes[int(env_home[k])].to_cell(x[k], z[k])]


def test_quaternion_heading_round_trip():
    for th in np.linspace(-3.1, 3.1, 13):
        assert heading_from_quaternion(quaternion_from_heading(th)) == pytest.approx(th)

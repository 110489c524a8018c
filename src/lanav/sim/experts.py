"""Expert policies for the embedded OVON benchmark: a shortest-path oracle and OVON's frontier teacher.

Both map an :class:`~lanav.sim.agent.AgentState` to one of habitat's discrete actions and are
cheap enough to query at every step of every env.

``OracleExpert`` follows the geodesic distance field to the nearest view point of any goal
instance: turn towards the next waypoint (``lanav.sim.geodesic.next_waypoint``) while the heading
error exceeds 15 degrees (half a turn, so one turn always brings it within tolerance), else move
forward; once the distance to the nearest view point is under ``stop_distance`` (a margin below the
success distance), turn to that view point's heading (which faces the object) and stop. Turning
costs no path length, so SPL is unchanged, and a student imitating it learns to stop where the
object is in view rather than at an arbitrary heading. After a forward move that did not advance (a collision), it picks its
next moves by simulating one forward step at each of the 12 reachable headings
(``lanav.sim.agent.step_agent``) and taking the lowest field value reached (plus a small cost per
turn), until a forward move succeeds again.

``FrontierTeacher`` is HM3D-OVON's teacher: a privileged top-down occupancy map with fog of war,
revealed at every call by a 3 m visibility cone as wide as the agent's camera (``SimConfig.hfov``:
OVON's 42 degrees in the paper preset; ``ExpertConfig.fov`` overrides it), rays stopping at the first
solid cell; the 0.5 m around the agent is revealed too. One camera for agent and teacher: the teacher
reveals what the student's frames can show. Frontiers are known navigable cells next to unknown cells.
While the goal is farther than 3.5 m (geodesic, privileged), it walks to the cheapest frontier,
costed in steps: forward steps along the geodesic over the *known* navigable cells plus the turns
needed to face it, among frontiers at least 2.5 m away when there are any (nearer ones get revealed
on the way; chasing them makes the agent dither). It replans only when it reached that frontier or
stopped getting closer to it (then the frontier's 0.5 m neighbourhood is given up). Once the goal's
nearest view point is within 3.5 m it beelines along the true shortest path; within
``stop_distance`` it turns to that view point's heading and stops. It never looks up or down. If
the home is fully explored before the goal is near, it beelines as well. Path following and
collision handling are the oracle's. Within 500 steps it succeeds on roughly 60-80 % of episodes
(long episodes in big homes run out of steps while exploring); see ``lanav sim check``.

Both level a tilted camera first (look_up / look_down back to 0): neither ever tilts it, but a
DAgger student does, and the expert's label in such a state must lead back to views it knows.

Both are stateful per episode (build a new one at each reset) and expect one ``act`` per step:
they detect collisions from a forward move that left the agent in place.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass
from typing import Optional

import numba as nb
import numpy as np

from lanav.sim.agent import AgentState, _step_one, step_agent
from lanav.sim.episodes import goal_targets, quaternion_yaw
from lanav.sim.geodesic import (EXACT_RADIUS, _check_field, _field_arrays, _home_arrays, _sample, distance_field,
                                line_of_sight, next_waypoint, sample_field)
from lanav.sim.goal_fields import GOAL_FIELDS
from lanav.sim.types import (FLOOR, LOOK_DOWN, LOOK_UP, MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT, Episode, Home,
                             SimConfig)


@dataclass(frozen=True)
class ExpertConfig:
    heading_tolerance: float = 15.0      # degrees: turn while the error to the waypoint exceeds this
    stop_margin: float = 0.05            # stop when the distance is under success_distance - margin
    lookahead: float = 1.0               # metres, for next_waypoint
    # teacher (OVON's values)
    fov: Optional[float] = None          # degrees of the fog-of-war reveal cone; None: the camera's hfov
                                         # (SimConfig.hfov; OVON: both 42)
    visibility: float = 3.0              # metres
    beeline_distance: float = 3.5        # geodesic metres to a goal view point that ends exploring
    near_reveal: float = 0.5             # metres revealed all around the agent (its own footprint)
    min_frontier_distance: float = 2.5   # prefer frontiers at least this far (geodesic): nearer ones get
                                         # revealed by walking, and chasing them makes the agent dither


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


_NO_ESCAPE = -(1 << 30)   # _escape_kernel: no heading can move


@nb.njit(cache=True, nogil=True)   # (the collector queries experts on a worker thread)
def _escape_kernel(nav_u8, nav, cells, obj, field, targets, cell, x, z, heading, tilt, turn, n, forward_step,
                   tilt_step, max_tilt, sliding, exact_radius):
    """``_Follower._escape``'s search in one call: for k in -n+1..n, the agent turned by k * turn (wrapped as
    ``_wrap``) steps forward (``agent._step_one``); a move shorter than half a step is discarded, the others
    score ``geodesic._sample`` at the new position + 0.05 |k|. Returns the first k with the lowest score, or
    ``_NO_ESCAPE``. The arithmetic of step_agent / sample_field, operation for operation."""
    nz, nx = nav.shape
    best = np.inf
    best_k = _NO_ESCAPE
    for k in range(-n + 1, n + 1):
        a = heading + k * turn
        h = math.atan2(math.sin(a), math.cos(a))
        # (np.int64: constant arguments would compile a second, literal-typed copy of _step_one)
        x2, z2, _, _, _ = _step_one(nav_u8, np.int64(0), nz, nx, cell, x, z, h, tilt, np.int64(MOVE_FORWARD),
                                    forward_step, turn, tilt_step, max_tilt, sliding)
        if math.hypot(x2 - x, z2 - z) < 0.5 * forward_step:
            continue
        score = _sample(nav, cells, obj, field, targets, cell, x2, z2, exact_radius) + 0.05 * abs(k)
        if score < best:
            best = score
            best_k = k
    return best_k


# ----------------------------------------------------------------------------- goal fields
def goal_field(home: Home, episode: Episode):
    """Distance field to the nearest view point of any goal of ``episode`` (from the process-wide
    :data:`lanav.sim.goal_fields.GOAL_FIELDS`, which the vector env's resets fill with the same fields)."""
    targets = goal_targets(episode.goals)
    if len(targets) == 0:
        raise ValueError(f"episode {episode.episode_id!r} has no goal view points")
    return GOAL_FIELDS.get(home, episode, targets)


# ----------------------------------------------------------------------------- field follower
class _Follower:
    """Shared mechanics: follow a distance field with turns/forward, detect and escape collisions."""

    def __init__(self, home: Home, config: SimConfig, expert: ExpertConfig):
        self.home, self.config, self.expert = home, config, expert
        self.stop_distance = config.success_distance - expert.stop_margin
        self._last_state: tuple | None = None
        self._last_action: int | None = None
        self._stuck = False

    def _memo(self, state: AgentState):
        # A forward move that left the agent (nearly) in place was a collision. (A repeated query
        # without a step looks the same; escaping then is harmless.)
        key = (state.x, state.z, state.heading, state.tilt)
        if self._last_state is not None and self._last_action == MOVE_FORWARD:
            moved = math.hypot(state.x - self._last_state[0], state.z - self._last_state[1])
            self._stuck = moved < 0.5 * self.config.forward_step
        return key, None

    def _remember(self, key, action: int) -> int:
        self._last_state, self._last_action = key, action
        return action

    def _turn_towards(self, heading: float, desired: float, tol_deg: float) -> int | None:
        err = _wrap(desired - heading)
        if abs(err) <= math.radians(tol_deg) + 1e-9:
            return None
        return TURN_LEFT if err > 0 else TURN_RIGHT  # turn_left adds +turn_angle

    def _follow(self, home: Home, field, state: AgentState) -> int:
        """One action down ``field`` (never STOP)."""
        if self._stuck:
            a = self._escape(home, field, state)
            if a is not None:
                return a
        wx, wz = next_waypoint(home, field, (state.x, state.z), self.expert.lookahead)
        if math.hypot(wx - state.x, wz - state.z) < self.config.forward_step:
            # nothing farther is in straight reach (a tight passage): a full step towards the
            # waypoint would overshoot it, so choose by simulating the moves instead
            a = self._escape(home, field, state)
            if a is not None:
                return a
            if abs(wx - state.x) < 1e-9 and abs(wz - state.z) < 1e-9:
                return TURN_LEFT
        desired = math.atan2(-(wx - state.x), -(wz - state.z))
        a = self._turn_towards(state.heading, desired, self.expert.heading_tolerance)
        return MOVE_FORWARD if a is None else a

    def _escape(self, home: Home, field, state: AgentState) -> int | None:
        """After a collision: the best of 'k turns then forward' over the 12 headings, scored by the
        simulated field value after the move plus a small cost per turn. (Compared with each other,
        not with the field here: sample_field may hop around the corner that blocked us.) None if no
        heading can move at all. One numba call (:func:`_escape_kernel`); ``_escape_reference`` is the
        same search through the public step_agent / sample_field, one candidate at a time (tested equal)."""
        c = self.config
        turn = math.radians(c.turn_angle)
        n = max(1, int(round(math.pi / turn)))
        _check_field(home, field)
        f, targets = _field_arrays(field)
        nav, cells, obj, _, _ = _home_arrays(home)
        k = _escape_kernel(nav.view(np.uint8).reshape(-1), nav, cells, obj, f, targets, float(home.cell_size),
                           float(state.x), float(state.z), float(state.heading), float(state.tilt), turn, n,
                           float(c.forward_step), math.radians(c.tilt_angle), math.radians(c.max_tilt),
                           bool(c.allow_sliding), EXACT_RADIUS)
        if k == _NO_ESCAPE:
            return None
        if k == 0:
            return MOVE_FORWARD
        return TURN_LEFT if k > 0 else TURN_RIGHT

    def _escape_reference(self, home: Home, field, state: AgentState) -> int | None:
        """``_escape`` one candidate at a time through step_agent and sample_field (the slow reference)."""
        turn = math.radians(self.config.turn_angle)
        n = max(1, int(round(math.pi / turn)))
        best, best_k = math.inf, None
        for k in range(-n + 1, n + 1):
            s = AgentState(state.x, state.z, _wrap(state.heading + k * turn), state.tilt)
            s2, _, moved = step_agent(home, s, MOVE_FORWARD, self.config)
            if moved < 0.5 * self.config.forward_step:
                continue
            score = sample_field(home, field, (s2.x, s2.z)) + 0.05 * abs(k)
            if score < best:
                best, best_k = score, k
        if best_k is None:
            return None
        if best_k == 0:
            return MOVE_FORWARD
        return TURN_LEFT if best_k > 0 else TURN_RIGHT

    @staticmethod
    def _level(state: AgentState) -> int | None:
        """The look action that brings a tilted camera back towards level (None when level)."""
        if abs(state.tilt) < 1e-6:
            return None
        return LOOK_DOWN if state.tilt > 0 else LOOK_UP

    def _finish(self, targets: np.ndarray, goals_headings: np.ndarray, state: AgentState) -> int:
        """At the goal: turn to the nearest view point's heading, then stop."""
        k = int(np.argmin(np.hypot(targets[:, 0] - state.x, targets[:, 1] - state.z)))
        a = self._turn_towards(state.heading, float(goals_headings[k]), self.expert.heading_tolerance)
        return STOP if a is None else a


def _vp_headings(episode: Episode) -> np.ndarray:
    return np.asarray([quaternion_yaw(vp.rotation) for g in episode.goals for vp in g.view_points], np.float64)


class OracleExpert(_Follower):
    """Shortest-path follower to the nearest goal view point, then stop (see the module docstring)."""

    def __init__(self, home: Home, episode: Episode, config: SimConfig = SimConfig(), expert: ExpertConfig = ExpertConfig()):
        super().__init__(home, config, expert)
        self.episode = episode
        self.field = goal_field(home, episode)
        self.targets = goal_targets(episode.goals)
        self.headings = _vp_headings(episode)

    def distance(self, state: AgentState) -> float:
        return sample_field(self.home, self.field, (state.x, state.z))

    def act(self, state: AgentState) -> int:
        key, cached = self._memo(state)
        if cached is not None:
            return cached
        level = self._level(state)
        if level is not None:
            return self._remember(key, level)
        if self.distance(state) < self.stop_distance:
            return self._remember(key, self._finish(self.targets, self.headings, state))
        return self._remember(key, self._follow(self.home, self.field, state))


# ----------------------------------------------------------------------------- fog of war
@nb.njit(cache=True, nogil=True)   # (the collector queries experts on a worker thread)
def _reveal(seen, cells, x, z, heading, fov, rng, near, cell):
    """Mark as seen the cells in the cone (half-angle fov/2, range rng) visible from (x, z); rays
    stop at (and include) the first solid cell. Cells within ``near`` are revealed all around.
    Returns the number of newly seen cells."""
    nz, nx = seen.shape
    new = 0
    r = int(math.ceil(near / cell))
    i0 = int(math.floor(z / cell))
    j0 = int(math.floor(x / cell))
    for i in range(max(0, i0 - r), min(nz, i0 + r + 1)):
        for j in range(max(0, j0 - r), min(nx, j0 + r + 1)):
            if ((j + 0.5) * cell - x) ** 2 + ((i + 0.5) * cell - z) ** 2 <= near * near and not seen[i, j]:
                seen[i, j] = True
                new += 1
    nrays = int(math.ceil(fov * rng / (0.5 * cell))) + 1
    step = 0.5 * cell
    nsteps = int(math.ceil(rng / step))
    for k in range(nrays):
        a = heading - fov / 2 + fov * k / (nrays - 1)
        dx = -math.sin(a)
        dz = -math.cos(a)
        for s in range(1, nsteps + 1):
            px = x + dx * s * step
            pz = z + dz * s * step
            if px < 0.0 or pz < 0.0:
                break
            i = int(pz / cell)
            j = int(px / cell)
            if i >= nz or j >= nx:
                break
            if not seen[i, j]:
                seen[i, j] = True
                new += 1
            if cells[i, j] != FLOOR:
                break
    return new


@nb.njit(cache=True, nogil=True)   # (the collector queries experts on a worker thread)
def _frontiers(seen, known_nav):
    """bool [nz, nx]: known navigable cells with an unseen 4-neighbour."""
    nz, nx = seen.shape
    out = np.zeros((nz, nx), np.bool_)
    for i in range(nz):
        for j in range(nx):
            if not known_nav[i, j]:
                continue
            if (i > 0 and not seen[i - 1, j]) or (i < nz - 1 and not seen[i + 1, j]) or \
               (j > 0 and not seen[i, j - 1]) or (j < nx - 1 and not seen[i, j + 1]):
                out[i, j] = True
    return out


class FrontierTeacher(_Follower):
    """OVON's teacher: frontier exploration with fog of war, then beeline, turn and stop."""

    def __init__(self, home: Home, episode: Episode, config: SimConfig = SimConfig(), expert: ExpertConfig = ExpertConfig()):
        super().__init__(home, config, expert)
        self.episode = episode
        self.goal = goal_field(home, episode)
        self.targets = goal_targets(episode.goals)
        self.headings = _vp_headings(episode)
        self.seen = np.zeros(home.shape, np.bool_)
        self.fov = float(config.hfov if expert.fov is None else expert.fov)
        if not 0.0 < self.fov < 360.0:
            raise ValueError(f"teacher reveal cone must be in (0, 360) degrees, got {self.fov} "
                             f"(ExpertConfig.fov {expert.fov}, SimConfig.hfov {config.hfov})")
        self.beeline = False
        self.target: tuple[int, int] | None = None    # frontier cell being walked to
        self.target_field = None
        self.blocked = np.zeros(home.shape, np.bool_)  # frontier cells given up on
        self.replans = 0
        self._since_progress = 0
        self._best_to_target = math.inf
        self._known: Home | None = None              # the seen part of the map (_known_home)
        self._known_stale = False                    # seen has grown since _known's mask was computed

    @property
    def mode(self) -> str:
        return "beeline" if self.beeline else "explore"

    def _known_home(self) -> Home:
        """The home with only the seen navigable cells navigable: built once, its mask updated in place after
        an act's reveal saw new cells (``seen`` grows only there), so acts that reveal nothing reuse it as is."""
        if self._known is None:
            known = copy.copy(self.home)   # shallow: shares every array but the mask
            known.navigable = self.home.navigable & self.seen
            self._known, self._known_stale = known, False
        elif self._known_stale:
            np.logical_and(self.home.navigable, self.seen, out=self._known.navigable)
            self._known_stale = False
        return self._known

    def _plan(self, state: AgentState) -> bool:
        """Pick the nearest reachable frontier (geodesic over the known map). False if none."""
        known = self._known_home()
        front = _frontiers(self.seen, known.navigable) & ~self.blocked
        if not front.any():
            return False
        d = distance_field(known, np.array([[state.x, state.z]]))
        cand = np.where(front, d, np.inf)
        far = np.where(cand >= self.expert.min_frontier_distance, cand, np.inf)
        if np.isfinite(far).any():
            cand = far
        # cost in steps: forward steps along the path plus the turns to face the frontier (a turn
        # costs a step like a forward move, so prefer frontiers ahead of the agent)
        ii, jj = np.nonzero(np.isfinite(cand))
        if len(ii) == 0:
            return False
        cx, cz = (jj + 0.5) * self.home.cell_size, (ii + 0.5) * self.home.cell_size
        bearing = np.arctan2(-(cx - state.x), -(cz - state.z))
        dtheta = np.abs(np.arctan2(np.sin(bearing - state.heading), np.cos(bearing - state.heading)))
        cost = cand[ii, jj] / self.config.forward_step + dtheta / math.radians(self.config.turn_angle)
        k = int(np.argmin(cost))
        flat = int(ii[k] * self.home.shape[1] + jj[k])
        if not np.isfinite(cand.flat[flat]):
            return False
        i, j = divmod(flat, self.home.shape[1])
        self.target = (i, j)
        self.target_field = distance_field(known, np.array([self.home.to_world(i, j)]))
        self.replans += 1
        self._since_progress = 0
        self._best_to_target = math.inf
        return True

    def _target_valid(self, state: AgentState) -> bool:
        """Keep walking to the chosen frontier until reached or no longer approached. (Not until it is
        merely revealed: with a narrow (e.g. 42-degree) cone, turning towards a frontier reveals it, and replanning
        then sends the agent to the other edge of its cone, so it would only turn back and forth.)"""
        if self.target is None:
            return False
        i, j = self.target
        tx, tz = self.home.to_world(i, j)
        if math.hypot(tx - state.x, tz - state.z) < 0.5:
            self.blocked[i, j] = True
            return False
        d = sample_field(self._known_home(), self.target_field, (state.x, state.z))
        if d < self._best_to_target - 0.05:
            self._best_to_target, self._since_progress = d, 0
        else:
            self._since_progress += 1
        if not np.isfinite(d) or self._since_progress > 12:
            # give up on the whole neighbourhood, not just the cell (its neighbours are as hard to reach)
            r = int(round(0.5 / self.home.cell_size))
            self.blocked[max(0, i - r):i + r + 1, max(0, j - r):j + r + 1] = True
            return False
        return True

    def act(self, state: AgentState) -> int:
        key, cached = self._memo(state)
        if cached is not None:
            return cached
        e = self.expert
        level = self._level(state)
        if level is not None:   # (the map is revealed on the next call, from the levelled view)
            return self._remember(key, level)
        new = _reveal(self.seen, self.home.cells, state.x, state.z, state.heading, math.radians(self.fov), e.visibility,
                      e.near_reveal, self.home.cell_size)
        self._known_stale = self._known_stale or new > 0
        d_goal = sample_field(self.home, self.goal, (state.x, state.z))
        if d_goal < e.beeline_distance:
            self.beeline = True
        if not self.beeline:
            if not self._target_valid(state) and not self._plan(state):
                self.beeline = True  # explored everything reachable: go straight to the goal
        if self.beeline:
            if d_goal < self.stop_distance:
                return self._remember(key, self._finish(self.targets, self.headings, state))
            return self._remember(key, self._follow(self.home, self.goal, state))
        return self._remember(key, self._follow(self._known_home(), self.target_field, state))


class SeekingOracle(OracleExpert):
    """The oracle, made imitable from the agent's own view: while no goal instance is in sight it turns
    left in place (a search a student can copy: its labels then follow from what it sees), at most
    ``SEEK_TURNS`` turns in a row (a full turn: then it follows the oracle, which also handles goals
    out of sight from here); once a goal instance is in sight it is the oracle. "In sight": the
    instance's centre lies within ``SEEK_HALF_FOV`` degrees of the heading, at most ``SEEK_RANGE``
    metres away, with a line of sight at camera height (lanav.sim.geodesic.line_of_sight)."""

    SEEK_TURNS = 12
    SEEK_HALF_FOV = 35.0
    SEEK_RANGE = 6.0

    def __init__(self, home: Home, episode: Episode, config: SimConfig = SimConfig(), expert: ExpertConfig = ExpertConfig()):
        super().__init__(home, episode, config, expert)
        index = {o.object_id: k for k, o in enumerate(home.objects)}
        self._goals = [(index[g.object_id], home.objects[index[g.object_id]].center) for g in episode.goals
                       if g.object_id in index]
        self._cam_h = float(config.camera_height)
        self._turns = 0
        self._found = False

    def goal_in_sight(self, state: AgentState) -> bool:
        fx, fz = -math.sin(state.heading), -math.cos(state.heading)
        for k, (cx, cz) in self._goals:
            dx, dz = cx - state.x, cz - state.z
            d = math.hypot(dx, dz)
            if d > self.SEEK_RANGE:
                continue
            if d > 1e-6 and (dx * fx + dz * fz) / d < math.cos(math.radians(self.SEEK_HALF_FOV)):
                continue
            if line_of_sight(self.home, (state.x, state.z), (cx, cz), ignore_object=k, at_height=self._cam_h):
                return True
        return False

    def act(self, state: AgentState) -> int:
        if not self._found and self._level(state) is None:
            if self.goal_in_sight(state) or self._turns >= self.SEEK_TURNS:
                self._found = True
            else:
                self._turns += 1
                return TURN_LEFT
        return super().act(state)


class CommittedOracle(SeekingOracle):
    """The oracle with turns a student can predict from what it sees and did (DAgger labels it can learn).

    The oracle turns towards its next waypoint by the shorter way; on a student's trajectory that
    direction is a coin flip to the student whenever no goal is in view (measured on the cpu preset:
    left 45 % / right 47 % of such labels, and the goal is out of view on ~90 % of a student's steps),
    so it learns to turn at random and spins. This expert is the oracle except for the direction of a
    turn (it turns when and only when the oracle does, outside collision escapes):

    * a turn in progress keeps its direction: when the previous action executed in this episode (the
      student's or the expert's: read from the heading change, so no extra input is needed) was a
      turn, the label is that turn again;
    * a new turn goes the oracle's way when a goal instance is in sight (``SeekingOracle.goal_in_sight``),
      else left (a fixed search direction).

    Turning costs no path length, so SPL is the oracle's up to the extra turns; a turn kept in one
    direction reaches the oracle's heading within a full circle, so it always gets there.
    """

    def __init__(self, home: Home, episode: Episode, config: SimConfig = SimConfig(), expert: ExpertConfig = ExpertConfig()):
        super().__init__(home, episode, config, expert)
        self._prev: AgentState | None = None

    def executed_turn(self, state: AgentState) -> int | None:
        """TURN_LEFT / TURN_RIGHT if the step from the previous call's state to ``state`` was a turn in place."""
        p = self._prev
        if p is None or math.hypot(state.x - p.x, state.z - p.z) > 1e-9 or abs(state.tilt - p.tilt) > 1e-9:
            return None
        d = _wrap(state.heading - p.heading)
        if abs(abs(d) - math.radians(self.config.turn_angle)) > 1e-6:
            return None
        return TURN_LEFT if d > 0 else TURN_RIGHT   # turn_left adds +turn_angle

    def act(self, state: AgentState) -> int:
        turning = self.executed_turn(state)
        a = OracleExpert.act(self, state)
        if a in (TURN_LEFT, TURN_RIGHT) and not self._stuck:
            if turning is not None:
                a = turning
            elif not self.goal_in_sight(state):
                a = TURN_LEFT
            self._last_action = a
        self._prev = state
        return a


class ApproachingOracle(OracleExpert):
    """The oracle aiming at the view points closest to each goal object instead of all of them.

    The oracle stops as soon as it is within ``stop_distance`` of the nearest view point, i.e. at the
    outer edge of the success region (view points lie up to ``EpisodeRules.view_radius`` = 1 m from
    the object), so a student that stops a little early fails: on the cpu preset a quarter of its
    episodes end that way (came within 1 m of a view point, stopped outside 0.25 m). This expert walks on
    to the view points at most ``APPROACH`` metres farther from the object's centre than its closest
    view point (per goal instance), then turns to face the object and stops there, leaving the student
    a margin. The task is unchanged (success still counts every view point); the expert's path is up to
    ``APPROACH`` metres longer, so its SPL is a little lower than the oracle's.
    """

    APPROACH = 0.5

    def __init__(self, home: Home, episode: Episode, config: SimConfig = SimConfig(), expert: ExpertConfig = ExpertConfig()):
        close = dataclasses.replace(episode, goals=[_closest_view_points(g, self.APPROACH) for g in episode.goals])
        super().__init__(home, close, config, expert)


def _closest_view_points(goal, slack: float):
    """``goal`` with only its view points within ``slack`` metres of its closest one (to the object centre)."""
    if not goal.view_points:
        return goal
    d = np.array([math.hypot(vp.position[0] - goal.position[0], vp.position[2] - goal.position[2])
                  for vp in goal.view_points])
    keep = [vp for vp, di in zip(goal.view_points, d) if di <= d.min() + slack]
    return dataclasses.replace(goal, view_points=keep)


EXPERTS = {"oracle": OracleExpert, "teacher": FrontierTeacher, "seeker": SeekingOracle, "committed": CommittedOracle,
           "approach": ApproachingOracle}


def make_expert(kind: str, home: Home, episode: Episode, config: SimConfig = SimConfig()):
    """``"oracle"``, ``"teacher"``, ``"seeker"``, ``"committed"`` or ``"approach"`` expert for one episode."""
    if kind not in EXPERTS:
        raise ValueError(f"unknown expert {kind!r}; expected one of {tuple(EXPERTS)}")
    return EXPERTS[kind](home, episode, config)

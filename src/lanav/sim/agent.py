"""Agent dynamics of the embedded OVON benchmark: a disc on the floor plan with a tilting camera.

Pose: continuous ``(x, z)`` metres, ``heading`` (yaw, radians, 0 looks along -z, turn_left adds
``SimConfig.turn_angle``, wrapped to (-pi, pi]) and ``tilt`` (camera pitch, radians, positive looks
*up*; look_up adds ``SimConfig.tilt_angle``, clamped to +-``SimConfig.max_tilt``). See
:mod:`lanav.sim.types` for the frame.

Collision model: the agent is a disc of radius ``Home.agent_radius``; ``Home.navigable`` already
marks the cells its *centre* may occupy, so a position is free iff its cell is navigable. A forward
move of ``SimConfig.forward_step`` is split into sub-steps of at most a quarter cell, so a wall one
cell thick can never be jumped over; the first blocked sub-step is a collision:

* ``allow_sliding=False`` (OVON eval): the move stops at the last free sub-step (habitat-sim's
  ``tryStep`` without sliding stops at the contact point as well);
* ``allow_sliding=True`` (OVON DAgger configs): the blocked sub-step keeps only its x or only its z
  component, whichever is free (the one along the wall), and the move continues.

``moved`` is the Euclidean length of the actual displacement (what SPL's path length sums).

The scalar API (:func:`step_agent`) and the batched one used by the vector env
(:func:`step_agents_flat`) share the same numba kernel, so a single env and a vector env move
identically.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from lanav.sim.types import (LOOK_DOWN, LOOK_UP, MOVE_FORWARD, NUM_ACTIONS, STOP, TURN_LEFT, TURN_RIGHT, Home,
                             SimConfig)

# sub-step of a forward move, as a fraction of the cell size (<= 1/2 keeps thin walls solid)
SUBSTEP_CELLS = 0.25


@dataclass
class AgentState:
    """Agent pose: position (x, z) metres, heading and camera tilt in radians (tilt > 0: up)."""

    x: float
    z: float
    heading: float
    tilt: float = 0.0

    def copy(self) -> "AgentState":
        return AgentState(self.x, self.z, self.heading, self.tilt)


def heading_from_quaternion(q) -> float:
    """Yaw (radians) of a rotation quaternion [x, y, z, w] about +y (HM3D-OVON ``start_rotation``)."""
    qx, qy, qz, qw = (float(v) for v in q)
    # yaw of the rotated -z axis; exact for pure y rotations, the closest yaw otherwise
    fx = -2.0 * (qx * qz + qw * qy)
    fz = -(1.0 - 2.0 * (qx * qx + qy * qy))
    return math.atan2(-fx, -fz)


def quaternion_from_heading(heading: float) -> tuple[float, float, float, float]:
    """[x, y, z, w] of a rotation by ``heading`` about +y."""
    return (0.0, math.sin(heading / 2.0), 0.0, math.cos(heading / 2.0))


def check_action(action) -> int:
    """The action as an int in 0..5; ValueError for anything else (floats, bools, out of range)."""
    if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
        raise ValueError(f"action must be an int in 0..{NUM_ACTIONS - 1}, got {action!r} ({type(action).__name__})")
    a = int(action)
    if not 0 <= a < NUM_ACTIONS:
        raise ValueError(f"action must be in 0..{NUM_ACTIONS - 1}, got {a}")
    return a


def check_actions(actions, num_envs: int) -> np.ndarray:
    """int64 [num_envs] actions, validated (ValueError naming the bad entries)."""
    a = np.asarray(actions)
    if a.dtype == np.int64 and a.shape == (num_envs,) and num_envs and 0 <= a.min() and a.max() < NUM_ACTIONS:
        return a.copy()   # the common case, checked with two reductions (a copy: callers may reuse theirs)
    if a.shape != (num_envs,):
        raise ValueError(f"actions must have shape ({num_envs},), got {a.shape}")
    if a.dtype.kind not in "iu":
        if a.dtype.kind == "f" and np.all(np.isfinite(a)) and np.all(a == np.round(a)):
            pass  # integral floats (e.g. from a policy's float tensor) are accepted
        else:
            raise ValueError(f"actions must be integers in 0..{NUM_ACTIONS - 1}, got dtype {a.dtype}: {a.tolist()}")
    a = a.astype(np.int64)
    bad = (a < 0) | (a >= NUM_ACTIONS)
    if np.any(bad):
        raise ValueError(f"actions must be in 0..{NUM_ACTIONS - 1}; envs {np.flatnonzero(bad).tolist()} "
                         f"got {a[bad].tolist()}")
    return a


@nb.njit(cache=True, inline="always")
def _free(nav, off, nz, nx, cell, x, z):
    if x < 0.0 or z < 0.0:
        return False
    i = int(z / cell)
    j = int(x / cell)
    if i >= nz or j >= nx:
        return False
    return nav[off + i * nx + j] != 0


@nb.njit(cache=True)
def _step_one(nav, off, nz, nx, cell, x, z, heading, tilt, action, forward_step, turn, tilt_step, max_tilt,
              sliding):
    """One action for one agent on a flat navigable grid. Returns x, z, heading, tilt, collided."""
    collided = False
    if action == MOVE_FORWARD:
        dx = -math.sin(heading)
        dz = -math.cos(heading)
        n = int(math.ceil(forward_step / (SUBSTEP_CELLS * cell) - 1e-9))
        if n < 1:
            n = 1
        h = forward_step / n
        for _ in range(n):
            nxp = x + dx * h
            nzp = z + dz * h
            if _free(nav, off, nz, nx, cell, nxp, nzp):
                x = nxp
                z = nzp
                continue
            collided = True
            if not sliding:
                break
            # slide: keep the component along the wall
            if abs(dx) >= abs(dz):
                first_x = True
            else:
                first_x = False
            moved = False
            for k in range(2):
                use_x = first_x if k == 0 else not first_x
                if use_x:
                    if abs(dx) > 1e-12 and _free(nav, off, nz, nx, cell, nxp, z):
                        x = nxp
                        moved = True
                        break
                else:
                    if abs(dz) > 1e-12 and _free(nav, off, nz, nx, cell, x, nzp):
                        z = nzp
                        moved = True
                        break
            if not moved:
                break
    elif action == TURN_LEFT or action == TURN_RIGHT:
        heading = heading + (turn if action == TURN_LEFT else -turn)
        # wrap to (-pi, pi]
        heading = math.atan2(math.sin(heading), math.cos(heading))
        if heading <= -math.pi:
            heading += 2.0 * math.pi
    elif action == LOOK_UP or action == LOOK_DOWN:
        tilt = tilt + (tilt_step if action == LOOK_UP else -tilt_step)
        if tilt > max_tilt + 1e-9:
            tilt = max_tilt
        if tilt < -max_tilt - 1e-9:
            tilt = -max_tilt
    return x, z, heading, tilt, collided


@nb.njit(cache=True)
def step_agents_flat(nav, home_off, home_nz, home_nx, home_cell, env_home, x, z, heading, tilt, actions,
                     forward_step, turn, tilt_step, max_tilt, sliding, active, collided, moved):
    """Batched :func:`step_agent` over N envs whose navigable grids are packed in one flat array.

    nav uint8 [total cells]; home_off/nz/nx int64 [H], home_cell float64 [H]; env_home int64 [N];
    x, z, heading, tilt float64 [N] (updated in place); actions int64 [N]; active bool [N] (inactive
    envs are skipped); collided bool [N] and moved float64 [N] are written.
    """
    for k in range(x.shape[0]):
        if not active[k]:
            collided[k] = False
            moved[k] = 0.0
            continue
        h = env_home[k]
        x0 = x[k]
        z0 = z[k]
        nx_, nz_, hd, tl, col = _step_one(nav, home_off[h], home_nz[h], home_nx[h], home_cell[h], x0, z0,
                                          heading[k], tilt[k], actions[k], forward_step, turn, tilt_step,
                                          max_tilt, sliding)
        x[k] = nx_
        z[k] = nz_
        heading[k] = hd
        tilt[k] = tl
        collided[k] = col
        moved[k] = math.sqrt((nx_ - x0) ** 2 + (nz_ - z0) ** 2)


def step_agent(home: Home, state: AgentState, action, config: SimConfig = SimConfig()) -> tuple[AgentState, bool, float]:
    """Apply one action. Returns (new_state, collided, moved metres); ``state`` is not modified.

    ``stop`` leaves the pose unchanged (ending the episode is the env's job). ValueError for an
    action outside 0..5.
    """
    a = check_action(action)
    nav = np.ascontiguousarray(home.navigable, dtype=np.uint8).reshape(-1)
    nz, nx = home.shape
    x, z, hd, tl, col = _step_one(nav, 0, nz, nx, float(home.cell_size), float(state.x), float(state.z),
                                  float(state.heading), float(state.tilt), a, float(config.forward_step),
                                  math.radians(config.turn_angle), math.radians(config.tilt_angle),
                                  math.radians(config.max_tilt), bool(config.allow_sliding))
    moved = math.hypot(x - state.x, z - state.z)
    return AgentState(float(x), float(z), float(hd), float(tl)), bool(col), float(moved)


def is_free(home: Home, x: float, z: float) -> bool:
    """True if the agent's centre may be at (x, z) (its cell is navigable)."""
    nz, nx = home.shape
    if x < 0 or z < 0:
        return False
    i, j = int(z / home.cell_size), int(x / home.cell_size)
    return bool(0 <= i < nz and 0 <= j < nx and home.navigable[i, j])


__all__ = ["AgentState", "step_agent", "step_agents_flat", "check_action", "check_actions", "heading_from_quaternion",
           "quaternion_from_heading", "is_free", "STOP"]

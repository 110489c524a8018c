"""Grid primitives shared by the home generators (numba): navigable erosion, connected components,
and building a :class:`~lanav.sim.types.Home` from raw cell arrays (also handy in tests).

Navigable rule: a FLOOR cell is navigable iff its centre is farther than the agent radius from
every solid cell (any non-FLOOR cell), the distance to a solid cell being the exact distance from
the centre point to that cell's square. Computed by stamping, around every solid cell, the fixed
set of offsets whose point-to-square distance is <= radius (an exact disc dilation).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from lanav.sim.types import FLOOR, OUTSIDE, Home


def erosion_offsets(agent_radius: float, cell_size: float) -> np.ndarray:
    """int64 [K, 2] offsets (di, dj) of cells whose centre is within ``agent_radius`` of the
    square of cell (0, 0): point-to-square distance c * hypot(max(|di|-.5, 0), max(|dj|-.5, 0))."""
    if agent_radius < 0 or cell_size <= 0:
        raise ValueError(f"need agent_radius >= 0 and cell_size > 0, got {agent_radius}, {cell_size}")
    r = int(math.ceil(agent_radius / cell_size + 0.5)) + 1
    out = []
    for di in range(-r, r + 1):
        for dj in range(-r, r + 1):
            d = cell_size * math.hypot(max(abs(di) - 0.5, 0.0), max(abs(dj) - 0.5, 0.0))
            if d <= agent_radius:
                out.append((di, dj))
    return np.array(out, np.int64).reshape(-1, 2)


@nb.njit(cache=True)
def _erode(solid, offsets):
    nz, nx = solid.shape
    nav = ~solid
    for i in range(nz):
        for j in range(nx):
            if solid[i, j]:
                for k in range(offsets.shape[0]):
                    a = i + offsets[k, 0]
                    b = j + offsets[k, 1]
                    if 0 <= a < nz and 0 <= b < nx:
                        nav[a, b] = False
    # the grid border counts as solid too (nothing exists beyond it)
    return nav


def navigable_mask(cells: np.ndarray, agent_radius: float, cell_size: float) -> np.ndarray:
    """bool [nz, nx]: FLOOR cells whose centre is farther than agent_radius from any solid cell."""
    solid = np.ascontiguousarray(cells != FLOOR)
    nav = _erode(solid, erosion_offsets(agent_radius, cell_size))
    # cells within the radius of the grid border could see "nothing" beyond: treat as solid
    b = int(math.floor(agent_radius / cell_size + 0.5))
    if b > 0:
        nav[:b], nav[-b:], nav[:, :b], nav[:, -b:] = False, False, False, False
    return nav


@nb.njit(cache=True)
def label_components(mask):
    """int32 [nz, nx] 4-connected component labels of True cells (0..n-1), -1 elsewhere; and n."""
    nz, nx = mask.shape
    lab = np.full((nz, nx), -1, np.int32)
    stack = np.empty(nz * nx, np.int64)
    n = 0
    for si in range(nz):
        for sj in range(nx):
            if not mask[si, sj] or lab[si, sj] >= 0:
                continue
            top = 0
            stack[top] = si * nx + sj
            top += 1
            lab[si, sj] = n
            while top > 0:
                top -= 1
                v = stack[top]
                i = v // nx
                j = v - i * nx
                for d in range(4):
                    a = i + (1 if d == 0 else (-1 if d == 1 else 0))
                    b = j + (1 if d == 2 else (-1 if d == 3 else 0))
                    if 0 <= a < nz and 0 <= b < nx and mask[a, b] and lab[a, b] < 0:
                        lab[a, b] = n
                        stack[top] = a * nx + b
                        top += 1
            n += 1
    return lab, n


def home_from_cells(cells: np.ndarray, cell_size: float = 0.1, agent_radius: float = 0.18,
                    heights: np.ndarray | None = None, home_id: str = "grid", style: str = "test",
                    seed: int = 0, wall_height: float = 2.5) -> Home:
    """A Home from a uint8 [nz, nx] cell-kind array (solids get ``wall_height``; one grey material
    for solids, one for floor). For tests and hand-made maps."""
    cells = np.ascontiguousarray(cells, dtype=np.uint8)
    if cells.ndim != 2:
        raise ValueError(f"cells must be [nz, nx], got shape {cells.shape}")
    solid = cells != FLOOR
    if heights is None:
        heights = np.where(solid & (cells != OUTSIDE), wall_height, 0.0).astype(np.float32)
    return Home(
        home_id=home_id, style=style, seed=seed, cell_size=float(cell_size), cells=cells,
        heights=np.asarray(heights, np.float32), bottoms=np.zeros(cells.shape, np.float32),
        material=np.where(solid, 1, 0).astype(np.int16),
        palette=np.array([[0.6, 0.55, 0.5], [0.85, 0.85, 0.8]], np.float32),
        pattern=np.zeros(2, np.uint8), object_index=np.full(cells.shape, -1, np.int32),
        navigable=navigable_mask(cells, agent_radius, cell_size), agent_radius=float(agent_radius),
        wall_height=wall_height,
    )

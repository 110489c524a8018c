"""Procedurally generated homes for the embedded OVON benchmark.

    generate_home(style, seed, objects, agent_radius=0.18, cell_size=0.1) -> Home

Two styles (``STYLES``): "default" (HM3D-like corridor apartments, :mod:`.default`) and "hssd"
(open-plan synthetic houses, :mod:`.hssd`). Both are rasterised by :mod:`.builder` (walls, doors,
floors, room map), furnished by :mod:`.furnish` (goal objects per :class:`ObjectSpec`, then
furniture), with the navigable mask from :mod:`.raster` (exact disc erosion by the agent radius).
A home is a deterministic function of (style, seed, objects, agent_radius, cell_size): every
random draw comes from a generator seeded with (seed, style, attempt). If a draw yields a layout
that cannot be built (rare: e.g. a furnished room cut off), the next attempt is used; the attempt
number is recorded in ``home.generation_info["attempt"]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from lanav.sim.homes import default as _default
from lanav.sim.homes import hssd as _hssd
from lanav.sim.homes.builder import Canvas, min_door_cells
from lanav.sim.homes.furnish import place_furniture, place_objects
from lanav.sim.types import Appearance, Home

STYLES: tuple[str, ...] = ("default", "hssd")
ROOM_KINDS: tuple[str, ...] = (
    "living_room", "kitchen", "dining_room", "bedroom", "bathroom", "office", "hallway", "laundry", "entryway",
    "garage",
)
_STYLE_CODE = {"default": 1, "hssd": 2}
_MAX_ATTEMPTS = 8


@dataclass(frozen=True)
class ObjectSpec:
    """``count`` instances of ``category`` looking like ``appearance``, placed in rooms of kinds
    ``rooms`` (ROOM_KINDS; any non-hallway room if the home has none of them)."""

    category: str
    appearance: Appearance
    rooms: tuple[str, ...]
    count: int

    def __post_init__(self) -> None:
        if not isinstance(self.count, (int, np.integer)) or self.count < 0:
            raise ValueError(f"ObjectSpec {self.category!r}: count must be an int >= 0, got {self.count!r}")
        bad = [r for r in self.rooms if r not in ROOM_KINDS]
        if bad:
            raise ValueError(f"ObjectSpec {self.category!r}: unknown room kinds {bad}; expected some of {ROOM_KINDS}")
        sx, sz = self.appearance.footprint
        if not (sx > 0 and sz > 0 and self.appearance.height > 0 and self.appearance.elevation >= 0):
            raise ValueError(f"ObjectSpec {self.category!r}: footprint and height must be > 0, elevation >= 0, "
                             f"got footprint {self.appearance.footprint}, height {self.appearance.height}, "
                             f"elevation {self.appearance.elevation}")


def _build(style: str, seed: int, objects: Sequence[ObjectSpec], agent_radius: float, cell_size: float,
           attempt: int) -> Home:
    rng = np.random.default_rng([int(seed), _STYLE_CODE[style], attempt])
    if style == "default":
        params = _default.PARAMS
        lay = _default.layout(rng)
    else:
        params = _hssd.PARAMS
        t = max(1, round(params.wall_thickness / cell_size)) * cell_size
        # a door needs its width plus the wall stubs (t + 2 cells in all) and slack for rounding
        door = min_door_cells(agent_radius, cell_size) * cell_size
        lay = _hssd.layout(rng, min_shared=door + t + 4 * cell_size)
    cv = Canvas(lay, params, cell_size, agent_radius, rng)
    cv.compute_navigable()
    home_id = f"{style}_{int(seed)}"
    place_objects(cv, objects, home_id)
    place_furniture(cv)
    home = cv.finish(home_id, style, seed)
    home.generation_info["attempt"] = attempt
    return home


def generate_home(style: str, seed: int, objects: Sequence[ObjectSpec] = (), agent_radius: float = 0.18,
                  cell_size: float = 0.1) -> Home:
    """A home of ``style`` (one of STYLES) for ``seed``, with the goal objects of ``objects``.

    Returns a :class:`~lanav.sim.types.Home` whose arrays are [nz, nx] on ``cell_size`` cells;
    ``home.generation_info`` counts rooms, doors, placed / unplaced objects and furniture.
    """
    if style not in STYLES:
        raise ValueError(f"unknown home style {style!r}; expected one of {STYLES}")
    if not (0.02 <= cell_size <= 0.25):
        raise ValueError(f"cell_size must be in [0.02, 0.25] m, got {cell_size}")
    if not (0.05 <= agent_radius <= 0.4):
        raise ValueError(f"agent_radius must be in [0.05, 0.4] m, got {agent_radius}")
    for o in objects:
        if not isinstance(o, ObjectSpec):
            raise ValueError(f"objects must be ObjectSpec, got {type(o).__name__}")
    errors = []
    for attempt in range(_MAX_ATTEMPTS):
        try:
            return _build(style, seed, objects, agent_radius, cell_size, attempt)
        except (RuntimeError, ValueError) as e:   # an unbuildable random draw: take the next one
            errors.append(f"attempt {attempt}: {e}")
    raise RuntimeError(f"could not generate a {style} home for seed {seed}: " + "; ".join(errors))


__all__ = ["STYLES", "ROOM_KINDS", "ObjectSpec", "generate_home"]

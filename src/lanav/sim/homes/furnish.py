"""Placing goal-category objects and furniture in a :class:`~lanav.sim.homes.builder.Canvas`.

Goal objects (OBJECT cells, ``object_index`` into ``Home.objects``) go first, ``count`` instances
per ObjectSpec, each in a randomly chosen room of the spec's affinity kinds; when the home has no
room of those kinds, or they are all too full, in another non-hallway room (both counted in
``generation_info``: objects_in_fallback_rooms, objects_outside_affinity_rooms). An object with
``elevation > 0`` is either wall-mounted (thin footprint: against a wall, nothing below it) or
stands on a support (a FURNITURE table/counter of height ``elevation`` slightly larger than the
object). Around every object a 0.6 m clear ring is kept free of later furniture so it stays
viewable. Furniture (FURNITURE cells, neutral materials) then fills rooms at the style's density.
Nothing is silently dropped: unplaced instances are counted per category in generation_info.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from lanav.sim.homes.builder import Canvas, FurnitureKind
from lanav.sim.types import FURNITURE, OBJECT, ObjectInstance

_ATTEMPTS_PER_ROOM = 30
_NO_OBJECT_ROOMS = ("hallway",)


def _cells(v: float, c: float) -> int:
    return max(1, int(round(v / c)))


def place_objects(cv: Canvas, specs: Sequence, home_id: str) -> None:
    """Place every instance of every spec (``lanav.sim.homes.ObjectSpec``)."""
    c = cv.c
    requested: dict[str, int] = {}
    placed: dict[str, int] = {}
    fallback = 0
    overflow = 0
    for spec in specs:
        app = spec.appearance
        mat = cv.material_id(app.primary_rgb, app.secondary_rgb, app.pattern)
        rooms = [k for k, kind in enumerate(cv.kinds) if kind in spec.rooms]
        if not rooms:
            rooms = [k for k, kind in enumerate(cv.kinds) if kind not in _NO_OBJECT_ROOMS]
            fallback += spec.count
        requested[spec.category] = requested.get(spec.category, 0) + spec.count
        placed.setdefault(spec.category, 0)
        sx, sz = app.footprint
        wall_mounted = app.elevation > 0 and min(sx, sz) < 0.25
        for _ in range(spec.count):
            # rooms of the spec's kinds first (random order), then, if all are full, any room
            others = [k for k, kind in enumerate(cv.kinds) if kind not in _NO_OBJECT_ROOMS and k not in rooms]
            order = [int(k) for k in cv.rng.permutation(rooms)] + [int(k) for k in cv.rng.permutation(others)]
            for n_try, room in enumerate(order):
                if _place_one(cv, spec, room, mat, wall_mounted, home_id):
                    placed[spec.category] += 1
                    if n_try >= len(rooms):
                        overflow += 1
                    break
    unplaced = {k: requested[k] - placed[k] for k in requested if requested[k] > placed[k]}
    cv.info.update({"objects_requested": int(sum(requested.values())), "objects_placed": int(sum(placed.values())),
                    "objects_unplaced": unplaced, "objects_in_fallback_rooms": int(fallback),
                    "objects_outside_affinity_rooms": int(overflow)})


def _place_one(cv: Canvas, spec, room: int, mat: int, wall_mounted: bool, home_id: str) -> bool:
    """Try to place one instance of ``spec`` in ``room``; True when placed."""
    c = cv.c
    app = spec.appearance
    sx, sz = app.footprint
    long_m, short_m = max(sx, sz), min(sx, sz)
    lc, scl = _cells(long_m, c), _cells(short_m, c)
    support = app.elevation > 0 and not wall_mounted
    pad = 1 if support else 0            # support border around a raised object
    for _attempt in range(_ATTEMPTS_PER_ROOM):
        placement = "wall" if (wall_mounted or cv.rng.random() < 0.6) else "free"
        rect = cv.sample_rect(room, lc + 2 * pad, scl + 2 * pad, placement)
        if rect is None:
            continue
        i0, j0, i1, j1 = rect
        if not cv.try_place(room, i0, j0, i1, j1, goal=True):
            continue
        oi0, oj0, oi1, oj1 = i0 + pad, j0 + pad, i1 - pad, j1 - pad
        idx = len(cv.objects)
        if support:
            cv.paint_box(i0, j0, i1, j1, FURNITURE, app.elevation, 0.0, cv.support_material())
        cv.paint_box(oi0, oj0, oi1, oj1, OBJECT, app.elevation + app.height, app.elevation, mat, idx)
        cv.objects.append(ObjectInstance(
            object_id=f"{home_id}_{idx}", category=spec.category,
            center=((oj0 + oj1) * 0.5 * c, (oi0 + oi1) * 0.5 * c),
            footprint=((oj1 - oj0) * c, (oi1 - oi0) * c),
            height=float(app.height), elevation=float(app.elevation), room=int(room)))
        cv.add_view_rect(room, rect)
        return True
    return False


def place_furniture(cv: Canvas) -> None:
    """Fill each room with non-goal obstacles from the style's catalogue."""
    c = cv.c
    for room, kind in enumerate(cv.kinds):
        cat: tuple[FurnitureKind, ...] = cv.p.furniture.get(kind, ())
        if not cat:
            continue
        ii0, jj0, ii1, jj1 = cv.interior(room)
        area = (ii1 - ii0) * (jj1 - jj0) * c * c
        n = int(cv.rng.poisson(cv.p.furniture_density * area))
        weights = np.array([f.weight for f in cat], np.float64)
        weights /= weights.sum()
        for _ in range(n):
            f = cat[int(cv.rng.choice(len(cat), p=weights))]
            done = False
            for _attempt in range(8):
                lc = _cells(cv.rng.uniform(*f.long), c)
                scl = _cells(cv.rng.uniform(*f.short), c)
                rect = cv.sample_rect(room, lc, scl, f.placement)
                if rect is None:
                    continue
                if cv.try_place(room, *rect):
                    h = float(cv.rng.uniform(*f.height))
                    cv.paint_box(*rect, FURNITURE, h, 0.0, cv.furniture_material())
                    done = True
                    break
            cv.info["furniture_placed" if done else "furniture_failed"] += 1

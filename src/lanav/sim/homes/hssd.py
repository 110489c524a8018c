"""The "hssd" style: open-plan synthetic houses (standing in for HSSD).

A rectangular house recursively split (binary space partition) into few large rooms, optionally
with one hallway strip along the first split. The largest room is an open-plan living room joined
to its kitchen / dining neighbours by wide openings (most of the shared wall removed); other rooms
get wide doors (1.0-1.4 m) along the partition tree, plus a few extra doors that make loops. Thin
walls (0.1 m), higher ceilings (2.8 m), bright saturated colours, sparse large furniture
(kitchen islands, long counters). About 17-28 m across, 5-16 rooms (mean 9), rooms about 2.5x
the default style's floor area.
"""

from __future__ import annotations

import numpy as np

from lanav.sim.homes.builder import FurnitureKind as F
from lanav.sim.homes.builder import Layout, StyleParams

FURNITURE: dict[str, tuple[F, ...]] = {
    "living_room": (F("media unit", (1.6, 2.4), (0.4, 0.5), (0.5, 0.6), "wall"),
                    F("planter", (0.5, 0.7), (0.5, 0.7), (0.9, 1.2), "corner"),
                    F("ottoman", (0.7, 1.0), (0.7, 1.0), (0.4, 0.45), "free")),
    "kitchen": (F("counter", (2.4, 4.0), (0.65, 0.7), (0.92, 0.95), "wall", 2.0),
                F("island", (1.6, 2.4), (0.9, 1.1), (0.92, 0.95), "free", 1.5)),
    "dining_room": (F("buffet", (1.6, 2.2), (0.5, 0.55), (0.8, 0.85), "wall"),),
    "bedroom": (F("built-in closet", (1.6, 2.6), (0.6, 0.65), (2.2, 2.4), "wall"),),
    "bathroom": (F("double vanity", (1.2, 1.8), (0.5, 0.55), (0.85, 0.9), "wall"),),
    "office": (F("bookcase wall", (1.8, 2.8), (0.35, 0.4), (2.0, 2.3), "wall"),),
    "hallway": (),
    "laundry": (F("appliance column", (1.2, 1.4), (0.65, 0.7), (1.8, 1.9), "wall"),),
    "entryway": (F("bench", (1.0, 1.4), (0.4, 0.45), (0.45, 0.5), "wall"),),
    "garage": (F("car", (4.2, 4.6), (1.8, 1.9), (1.4, 1.5), "free"),
               F("cabinet run", (2.0, 3.0), (0.5, 0.6), (1.9, 2.0), "wall")),
}

PARAMS = StyleParams(
    name="hssd",
    wall_thickness=0.1,
    wall_height=2.8,
    door_width=(1.0, 1.4),
    open_fraction=(0.7, 1.0),
    furniture=FURNITURE,
    furniture_density=0.03,
    wall_colours={
        "default": ((0.95, 0.95, 0.93), (0.60, 0.80, 0.78), (0.92, 0.62, 0.52), (0.55, 0.70, 0.90),
                    (0.95, 0.85, 0.45)),
        "bathroom": ((0.50, 0.78, 0.85), (0.96, 0.96, 0.96)),
        "kitchen": ((0.98, 0.96, 0.90), (0.70, 0.85, 0.60)),
    },
    floor_colours={
        "default": ((0.85, 0.78, 0.64), (0.92, 0.92, 0.90), (0.70, 0.70, 0.72)),    # light oak, white, concrete
        "bathroom": ((0.95, 0.95, 0.95), (0.35, 0.38, 0.45)),
        "kitchen": ((0.90, 0.90, 0.88), (0.30, 0.30, 0.32)),
        "garage": ((0.55, 0.55, 0.55),),
    },
    floor_patterns={"bathroom": 3, "kitchen": 2},
    facade=(0.90, 0.90, 0.90),
    furniture_colours=((0.97, 0.97, 0.97), (0.80, 0.66, 0.48), (0.15, 0.15, 0.18), (0.85, 0.35, 0.30),
                       (0.25, 0.45, 0.70), (0.55, 0.75, 0.45)),
    colour_jitter=0.02,
)

_MIN_SIDE = 3.5


def _split(rng, rect, target_area, out, tree):
    """Recursive BSP; returns the subtree as a nested tuple of leaf indices."""
    x0, z0, x1, z1 = rect
    w, h = x1 - x0, z1 - z0
    can_x, can_z = w >= 2 * _MIN_SIDE, h >= 2 * _MIN_SIDE
    if w * h <= target_area * rng.uniform(0.8, 1.4) or not (can_x or can_z):
        out.append(rect)
        return len(out) - 1
    along_x = can_x and (not can_z or w >= h * rng.uniform(0.8, 1.25))
    if along_x:
        s = float(np.clip(x0 + w * rng.uniform(0.35, 0.65), x0 + _MIN_SIDE, x1 - _MIN_SIDE))
        a, b = (x0, z0, s, z1), (s, z0, x1, z1)
    else:
        s = float(np.clip(z0 + h * rng.uniform(0.35, 0.65), z0 + _MIN_SIDE, z1 - _MIN_SIDE))
        a, b = (x0, z0, x1, s), (x0, s, x1, z1)
    return (_split(rng, a, target_area, out, tree), _split(rng, b, target_area, out, tree))


def _leaves(t) -> list[int]:
    return [t] if isinstance(t, int) else _leaves(t[0]) + _leaves(t[1])


def _shared(r1, r2) -> float:
    """Length (m) of the wall shared by two axis-aligned rectangles (0 if none)."""
    for p, q in ((r1, r2), (r2, r1)):
        if abs(p[3] - q[1]) < 1e-9:
            return max(0.0, min(p[2], q[2]) - max(p[0], q[0]))
        if abs(p[2] - q[0]) < 1e-9:
            return max(0.0, min(p[3], q[3]) - max(p[1], q[1]))
    return 0.0


def layout(rng: np.random.Generator, min_shared: float = 1.6) -> Layout:
    """BSP open-plan house; see the module docstring. ``min_shared``: metres of shared wall a door
    needs (door plus wall stubs; the caller derives it from the wall thickness and agent radius)."""
    W = float(rng.uniform(17.0, 27.0))
    D = float(rng.uniform(12.0, 19.0))
    target = float(rng.uniform(40.0, 64.0))
    rects: list[tuple[float, float, float, float]] = []
    hallway = rng.random() < 0.5
    hall_idx = -1
    if hallway:       # one hallway strip across the house, splitting it in two halves
        hw = float(rng.uniform(1.5, 1.9))
        zs = float(D * rng.uniform(0.4, 0.6))
        left = _split(rng, (0.0, 0.0, W, zs), target, rects, None)
        rects.append((0.0, zs, W, zs + hw))
        hall_idx = len(rects) - 1
        right = _split(rng, (0.0, zs + hw, W, D + hw), target, rects, None)
        tree = ((left, hall_idx), right)
    else:
        tree = _split(rng, (0.0, 0.0, W, D), target, rects, None)
    n = len(rects)
    area = [(r[2] - r[0]) * (r[3] - r[1]) for r in rects]

    def adjacent(a: int, b: int) -> bool:
        return _shared(rects[a], rects[b]) >= min_shared

    # kinds: the largest non-hallway room is the open-plan living room
    order = sorted([k for k in range(n) if k != hall_idx], key=lambda k: -area[k])
    kinds = {hall_idx: "hallway"} if hallway else {}
    living = order[0]
    kinds[living] = "living_room"
    neigh = [k for k in order[1:] if adjacent(living, k)]
    rng.shuffle(neigh)
    for k, kd in zip(neigh, ("kitchen", "dining_room")):
        kinds[k] = kd
    rest = [k for k in order if k not in kinds]
    small = sorted(rest, key=lambda k: area[k])
    if small:
        kinds[small[0]] = "bathroom"
    pool = ["bedroom", "office", "bedroom", "kitchen", "dining_room", "bathroom", "office", "bedroom", "laundry",
            "entryway", "bedroom", "office"]
    left_rooms = [k for k in rest if k not in kinds]
    rng.shuffle(left_rooms)
    have = set(kinds.values())
    for k in left_rooms:
        while pool and pool[0] in have and pool[0] in ("kitchen", "dining_room"):
            pool.pop(0)
        kinds[k] = pool.pop(0) if pool else "bedroom"
        have.add(kinds[k])
    rooms = [(kinds[k], rects[k]) for k in range(n)]

    # connections along the partition tree: one adjacent pair across every split
    conns: list[tuple[int, int, str]] = []
    linked: set[frozenset] = set()

    def kind_of(a: int, b: int) -> str:
        pair = {kinds[a], kinds[b]}
        return "open" if "living_room" in pair and pair & {"kitchen", "dining_room", "hallway", "entryway"} else "door"

    def link(t) -> None:
        if isinstance(t, int):
            return
        link(t[0])
        link(t[1])
        pairs = [(a, b) for a in _leaves(t[0]) for b in _leaves(t[1]) if adjacent(a, b)]
        if not pairs:
            raise ValueError("hssd layout: a partition has no door-wide shared wall")
        # prefer joining the living room (open plan) or the hallway
        pref = [p for p in pairs if {kinds[p[0]], kinds[p[1]]} & {"living_room", "hallway"}]
        a, b = (pref or pairs)[int(rng.integers(len(pref or pairs)))]
        conns.append((a, b, kind_of(a, b)))
        linked.add(frozenset((a, b)))

    link(tree)
    # open plan: the living room opens onto every adjacent kitchen / dining room; extra loop doors
    for a in range(n):
        for b in range(a + 1, n):
            if frozenset((a, b)) in linked or not adjacent(a, b):
                continue
            k = kind_of(a, b)
            if (k == "open" and rng.random() < 0.8) or (hallway and hall_idx in (a, b) and rng.random() < 0.5) \
                    or rng.random() < 0.12:
                conns.append((a, b, k))
                linked.add(frozenset((a, b)))
    return Layout(rooms=rooms, connections=conns)

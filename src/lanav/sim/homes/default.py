"""The "default" style: HM3D-like apartments.

A long corridor (hallway) with rooms of varied width and depth on both sides (so the outline is
ragged), optional rooms closing the corridor's ends (a foyer, a big living room or a garage), deep
rooms sometimes split into a front room and a back room reached only through it (an en-suite
bathroom behind a bedroom). Thick walls (0.2 m), narrow doors (0.85-1.0 m), muted colours,
cluttered rooms (many small furniture pieces). About 15-30 m across, 7-15 rooms (mean 12).
"""

from __future__ import annotations

import numpy as np

from lanav.sim.homes.builder import FurnitureKind as F
from lanav.sim.homes.builder import Layout, StyleParams

_BOX = F("box", (0.3, 0.6), (0.3, 0.5), (0.3, 0.8), "free", 0.6)
_SHELF = F("shelf", (0.8, 1.6), (0.3, 0.4), (1.5, 2.0), "wall")
_CAB = F("low cabinet", (0.8, 1.8), (0.4, 0.5), (0.5, 0.9), "wall")
FURNITURE: dict[str, tuple[F, ...]] = {
    "living_room": (_CAB, _SHELF, F("side table", (0.4, 0.6), (0.4, 0.6), (0.45, 0.6), "free"), _BOX),
    "kitchen": (F("counter", (1.6, 3.2), (0.6, 0.65), (0.9, 0.92), "wall", 2.0),
                F("tall cupboard", (0.6, 1.2), (0.6, 0.6), (1.9, 2.1), "corner"), _BOX),
    "dining_room": (F("sideboard", (1.2, 1.8), (0.45, 0.5), (0.8, 0.9), "wall"), _SHELF, _BOX),
    "bedroom": (F("chest", (0.8, 1.2), (0.45, 0.5), (0.8, 1.0), "wall"), _SHELF, _BOX),
    "bathroom": (F("vanity", (0.6, 1.0), (0.45, 0.5), (0.8, 0.9), "wall"),
                 F("linen cabinet", (0.4, 0.6), (0.35, 0.4), (1.6, 1.9), "corner")),
    "office": (F("filing cabinet", (0.45, 0.6), (0.5, 0.6), (0.7, 1.3), "wall"), _SHELF, _BOX),
    "hallway": (F("console", (0.8, 1.2), (0.3, 0.35), (0.75, 0.85), "wall"),),
    "laundry": (F("washer", (0.6, 0.6), (0.6, 0.6), (0.85, 0.9), "wall", 2.0), _SHELF),
    "entryway": (F("shoe rack", (0.8, 1.2), (0.3, 0.35), (0.4, 0.6), "wall"),
                 F("coat stand", (0.4, 0.45), (0.4, 0.45), (1.7, 1.8), "corner")),
    "garage": (F("workbench", (1.6, 2.4), (0.6, 0.8), (0.9, 0.95), "wall"),
               F("storage rack", (1.2, 2.0), (0.45, 0.55), (1.8, 2.1), "wall"),
               F("car", (4.2, 4.6), (1.8, 1.9), (1.4, 1.5), "free", 0.5), _BOX),
}

PARAMS = StyleParams(
    name="default",
    wall_thickness=0.2,
    wall_height=2.5,
    door_width=(0.85, 1.0),
    open_fraction=(0.4, 0.6),
    furniture=FURNITURE,
    furniture_density=0.13,
    wall_colours={
        "default": ((0.82, 0.78, 0.70), (0.75, 0.74, 0.72), (0.86, 0.84, 0.80), (0.70, 0.66, 0.58)),
        "bathroom": ((0.80, 0.84, 0.86), (0.88, 0.88, 0.86)),
        "kitchen": ((0.85, 0.82, 0.72), (0.78, 0.78, 0.74)),
        "garage": ((0.60, 0.60, 0.58),),
    },
    floor_colours={
        "default": ((0.55, 0.40, 0.28), (0.48, 0.36, 0.26), (0.62, 0.50, 0.38)),     # wood
        "bathroom": ((0.70, 0.70, 0.68), (0.62, 0.64, 0.66)),                      # tiles
        "kitchen": ((0.66, 0.62, 0.56), (0.58, 0.56, 0.52)),
        "hallway": ((0.50, 0.42, 0.34), (0.45, 0.45, 0.44)),
        "laundry": ((0.60, 0.60, 0.58),),
        "garage": ((0.42, 0.42, 0.42),),
        "entryway": ((0.46, 0.40, 0.36),),
    },
    floor_patterns={"bathroom": 3, "kitchen": 3, "laundry": 3, "living_room": 1, "bedroom": 1, "hallway": 1},
    facade=(0.64, 0.60, 0.55),
    furniture_colours=((0.45, 0.32, 0.22), (0.30, 0.24, 0.20), (0.72, 0.68, 0.62), (0.20, 0.20, 0.22),
                       (0.58, 0.46, 0.34), (0.80, 0.78, 0.74), (0.40, 0.38, 0.36)),
)


def layout(rng: np.random.Generator) -> Layout:
    """Corridor-spine apartment; see the module docstring. Metres, origin at the top-left."""
    cw = float(rng.uniform(1.4, 1.8))               # corridor width
    length = float(rng.uniform(12.0, 19.0))         # corridor length

    def strip() -> list[tuple[float, float, float]]:
        out, x = [], 0.0
        while x < length - 1e-6:
            w = float(rng.uniform(2.8, 5.2))
            if length - (x + w) < 2.8:
                w = length - x
            out.append((x, x + w, float(rng.uniform(3.0, 5.6))))
            x += w
        return out

    top, bottom = strip(), strip()
    west = float(rng.uniform(2.8, 4.0)) if rng.random() < 0.6 else 0.0     # room closing the west end
    east = float(rng.uniform(4.0, 6.5)) if rng.random() < 0.7 else 0.0     # big room closing the east end
    dt = max(d for _, _, d in top)
    db = max(d for _, _, d in bottom)
    z0 = dt                                          # corridor z range [z0, z0 + cw]
    rooms: list[tuple[str, tuple[float, float, float, float]]] = []
    conns: list[tuple[int, int, str]] = []
    x_off = west
    rooms.append(("hallway", (x_off, z0, x_off + length, z0 + cw)))
    hall = 0
    slots: list[int] = []                            # rooms facing the corridor
    backs: list[tuple[int, int]] = []                # (front, back) pairs
    for side, strip_rooms in (("top", top), ("bottom", bottom)):
        for xa, xb, d in strip_rooms:
            xa, xb = xa + x_off, xb + x_off
            split = d >= 4.6 and (xb - xa) >= 3.0 and rng.random() < 0.45
            if side == "top":
                if split:
                    front_d = float(rng.uniform(2.6, d - 1.8))
                    rooms.append(("?", (xa, z0 - front_d, xb, z0)))
                    rooms.append(("back", (xa, z0 - d, xb, z0 - front_d)))
                else:
                    rooms.append(("?", (xa, z0 - d, xb, z0)))
            else:
                zb = z0 + cw
                if split:
                    front_d = float(rng.uniform(2.6, d - 1.8))
                    rooms.append(("?", (xa, zb, xb, zb + front_d)))
                    rooms.append(("back", (xa, zb + front_d, xb, zb + d)))
                else:
                    rooms.append(("?", (xa, zb, xb, zb + d)))
            if split:
                slots.append(len(rooms) - 2)
                backs.append((len(rooms) - 2, len(rooms) - 1))
            else:
                slots.append(len(rooms) - 1)
    end_rooms = []
    if west > 0:
        rooms.append(("entryway", (0.0, z0 - float(rng.uniform(1.0, 2.0)), west, z0 + cw + float(rng.uniform(1.0, 2.0)))))
        end_rooms.append(len(rooms) - 1)
    if east > 0:
        xe = x_off + length
        rooms.append(("?", (xe, z0 - float(rng.uniform(2.0, dt)), xe + east, z0 + cw + float(rng.uniform(2.0, db)))))
        end_rooms.append(len(rooms) - 1)
    # room kinds: the biggest front room is the living room; small ones become bathrooms/laundry
    area = {k: (r[1][2] - r[1][0]) * (r[1][3] - r[1][1]) for k, r in enumerate(rooms)}
    free = [k for k in slots + end_rooms if rooms[k][0] == "?"]
    free.sort(key=lambda k: -area[k])
    kinds: dict[int, str] = {}
    if free:
        kinds[free[0]] = "living_room"
        if len(free) > 3 and east > 0 and free[0] != end_rooms[-1] and rng.random() < 0.3:
            kinds[end_rooms[-1]] = "garage"
    rest = [k for k in free if k not in kinds]
    small = sorted(rest, key=lambda k: area[k])
    n_bath = 1 + int(len(rest) > 6)
    for k in small[:n_bath]:
        kinds[k] = "bathroom"
    if len(small) > n_bath + 3 and rng.random() < 0.6:
        kinds[small[n_bath]] = "laundry"
    pool = ["kitchen", "bedroom", "dining_room", "bedroom", "office", "bedroom", "office", "dining_room", "bedroom"]
    left = [k for k in rest if k not in kinds]
    rng.shuffle(left)
    for n, k in enumerate(left):
        kinds[k] = pool[n] if n < len(pool) else str(rng.choice(["bedroom", "office"]))
    for front, back in backs:
        kf = kinds.get(front, "bedroom")
        kinds[back] = "bathroom" if kf == "bedroom" else ("laundry" if kf == "kitchen" else "office")
    rooms = [(kinds.get(k, kd), r) for k, (kd, r) in enumerate(rooms)]
    # connections: every front room and end room to the corridor; back rooms to their front room
    for k in slots + end_rooms:
        conns.append((hall, k, "open" if rooms[k][0] in ("living_room", "entryway") and rng.random() < 0.5 else "door"))
    for front, back in backs:
        conns.append((front, back, "door"))
    return Layout(rooms=rooms, connections=conns)

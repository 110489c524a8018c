"""Rasterising a room layout into a :class:`~lanav.sim.types.Home` (shared by both styles).

A style supplies a :class:`Layout` (typed rooms as rectangles whose edges are wall centre lines,
plus the room pairs to connect by a door or a wide opening) and a :class:`StyleParams` (wall
thickness, door widths, palettes, furniture catalogue). :class:`Canvas` then

1. paints walls (every room's rectangle outline, ``wall_thickness`` thick, centred on the edges; the
   part of a wall inside a room takes that room's wall colour, the outer face the facade colour),
   floors (per-room-kind floor material) and the room map;
2. carves doors / openings through shared walls and keeps a clear zone in front of each;
3. places goal objects (per ObjectSpec, in rooms of their affinity) and then furniture, each
   placement accepted only if the room's navigable area stays one piece that still reaches all
   its doors (so no room is ever cut off, nor a pocket of floor left unreachable), and, for goal
   objects, if enough navigable floor stays within 1 m of the object to view it from;
4. computes the navigable mask (exact disc erosion, ``raster.navigable_mask``) and checks that it
   is a single connected component touching every room.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from lanav.sim.homes.raster import label_components, navigable_mask
from lanav.sim.types import FLOOR, OUTSIDE, WALL, Home, ObjectInstance, Room


MIN_VIEW_CELLS = 6   # navigable cells within 1 m a goal object must keep (somewhere to view it from)


def min_door_cells(agent_radius: float, cell_size: float) -> int:
    """Narrowest door (cells) the generator carves: at least two navigable cells across (the
    erosion takes floor(r/c + 1/2) cells at each jamb) and at least 2 r + 0.3 m wide."""
    return max(2 * int(math.floor(agent_radius / cell_size + 0.5)) + 2,
               int(math.ceil((2 * agent_radius + 0.3) / cell_size - 1e-9)))


# ----------------------------------------------------------------------------- descriptions
@dataclass(frozen=True)
class FurnitureKind:
    """A non-goal obstacle type: a box of size (long, short) metres, ranges (lo, hi)."""

    name: str
    long: tuple[float, float]
    short: tuple[float, float]
    height: tuple[float, float]
    placement: str = "wall"              # "wall": flush against a wall, "free": anywhere, "corner"
    weight: float = 1.0                  # relative frequency


@dataclass
class Layout:
    """Rooms in metres: (kind, (x0, z0, x1, z1)) with edges on wall centre lines (x0, z0 >= 0;
    the canvas adds a margin of OUTSIDE); connections (a, b, "door" | "open") between rooms that
    share an edge."""

    rooms: list[tuple[str, tuple[float, float, float, float]]]
    connections: list[tuple[int, int, str]]


@dataclass(frozen=True)
class StyleParams:
    name: str
    wall_thickness: float                # metres
    wall_height: float
    door_width: tuple[float, float]      # metres (lo, hi)
    open_fraction: tuple[float, float]   # share of a shared wall removed by an "open" connection
    furniture: dict[str, tuple[FurnitureKind, ...]]
    furniture_density: float             # pieces per m^2 of room floor (Poisson mean)
    wall_colours: dict[str, tuple[tuple[float, float, float], ...]]   # per room kind: choices
    floor_colours: dict[str, tuple[tuple[float, float, float], ...]]
    floor_patterns: dict[str, int]       # pattern of each room kind's floor
    facade: tuple[float, float, float]
    furniture_colours: tuple[tuple[float, float, float], ...]
    colour_jitter: float = 0.04
    margin: float = 0.4                  # metres of OUTSIDE around the home


@dataclass
class _Door:
    a: int
    b: int
    kind: str
    anchor_a: tuple[int, int]
    anchor_b: tuple[int, int]
    width: int                           # cells


# ----------------------------------------------------------------------------- numba helpers
@nb.njit(cache=True)
def _room_ok(nav, region, seeds):
    """Whether the True cells of ``nav & region`` form one 4-connected piece containing every seed.
    nav, region: bool [h, w]; seeds int64 [S, 2] local cells."""
    h, w = nav.shape
    total = 0
    for i in range(h):
        for j in range(w):
            if nav[i, j] and region[i, j]:
                total += 1
    if seeds.shape[0] == 0:
        return total > 0
    for s in range(seeds.shape[0]):
        si, sj = seeds[s, 0], seeds[s, 1]
        if si < 0 or sj < 0 or si >= h or sj >= w or not (nav[si, sj] and region[si, sj]):
            return False
    seen = np.zeros((h, w), np.bool_)
    stack = np.empty(h * w, np.int64)
    top = 0
    stack[0] = seeds[0, 0] * w + seeds[0, 1]
    top = 1
    seen[seeds[0, 0], seeds[0, 1]] = True
    count = 0
    while top > 0:
        top -= 1
        v = stack[top]
        i = v // w
        j = v - i * w
        count += 1
        for d in range(4):
            a = i + (1 if d == 0 else (-1 if d == 1 else 0))
            b = j + (1 if d == 2 else (-1 if d == 3 else 0))
            if 0 <= a < h and 0 <= b < w and not seen[a, b] and nav[a, b] and region[a, b]:
                seen[a, b] = True
                stack[top] = a * w + b
                top += 1
    if count != total:
        return False
    for s in range(seeds.shape[0]):
        if not seen[seeds[s, 0], seeds[s, 1]]:
            return False
    return True


def _rect_block(i0: int, j0: int, i1: int, j1: int, lo_i: int, lo_j: int, h: int, w: int,
                radius: float, cell: float) -> np.ndarray:
    """bool [h, w] window at (lo_i, lo_j): cells whose centre is within ``radius`` of the cell
    rectangle [i0, i1) x [j0, j1) (point-to-rectangle distance), i.e. no longer navigable."""
    ci = np.arange(lo_i, lo_i + h) + 0.5
    cj = np.arange(lo_j, lo_j + w) + 0.5
    di = np.maximum(np.maximum(i0 - ci, ci - i1), 0.0)
    dj = np.maximum(np.maximum(j0 - cj, cj - j1), 0.0)
    return (di[:, None] ** 2 + dj[None, :] ** 2) * cell * cell <= radius * radius


# ----------------------------------------------------------------------------- canvas
class Canvas:
    """Mutable rasterisation state; see the module docstring for the order of operations."""

    def __init__(self, layout: Layout, params: StyleParams, cell_size: float, agent_radius: float,
                 rng: np.random.Generator):
        self.p = params
        self.c = float(cell_size)
        self.r = float(agent_radius)
        self.rng = rng
        self.t = max(1, int(round(params.wall_thickness / self.c)))
        self.ta = self.t // 2
        self.tb = self.t - self.ta
        m = int(math.ceil(params.margin / self.c)) + self.t
        x1 = max(r[1][2] for r in layout.rooms)
        z1 = max(r[1][3] for r in layout.rooms)
        if min(min(r[1][0], r[1][1]) for r in layout.rooms) < 0:
            raise ValueError("layout rooms must have x0, z0 >= 0")
        self.nx = int(round(x1 / self.c)) + 2 * m
        self.nz = int(round(z1 / self.c)) + 2 * m
        shape = (self.nz, self.nx)
        self.cells = np.full(shape, OUTSIDE, np.uint8)
        self.heights = np.zeros(shape, np.float32)
        self.bottoms = np.zeros(shape, np.float32)
        self.material = np.zeros(shape, np.int16)
        self.object_index = np.full(shape, -1, np.int32)
        self.room_map = np.full(shape, -1, np.int16)
        self.keepout = np.zeros(shape, bool)          # door zones: nothing is placed here
        self.view_keepout = np.zeros(shape, bool)     # rings around goal objects: no furniture
        self._mats: list[tuple[tuple[float, float, float], tuple[float, float, float], int]] = []
        self._mat_ids: dict[tuple, int] = {}
        self.rects: list[tuple[int, int, int, int]] = []      # (i0, j0, i1, j1) wall centre lines
        self.kinds: list[str] = []
        for kind, (ax0, az0, ax1, az1) in layout.rooms:
            rect = (int(round(az0 / self.c)) + m, int(round(ax0 / self.c)) + m,
                    int(round(az1 / self.c)) + m, int(round(ax1 / self.c)) + m)
            if rect[2] - rect[0] <= 2 * self.t + 2 or rect[3] - rect[1] <= 2 * self.t + 2:
                raise ValueError(f"room {kind} {rect} too small for walls of {self.t} cells")
            self.rects.append(rect)
            self.kinds.append(kind)
        self.doors: list[_Door] = []
        self.anchors: list[list[tuple[int, int]]] = [[] for _ in self.rects]
        self.objects: list[ObjectInstance] = []
        self.view_rects: list[list[tuple[int, int, int, int]]] = [[] for _ in self.rects]
        self.nav: np.ndarray | None = None
        self.info: dict = {"furniture_placed": 0, "furniture_failed": 0}
        self._paint_rooms()
        for a, b, kind in layout.connections:
            self.connect(a, b, kind)

    # -- materials
    def material_id(self, rgb, rgb2=None, pattern: int = 0) -> int:
        rgb = tuple(float(np.clip(v, 0, 1)) for v in rgb)
        rgb2 = rgb if rgb2 is None else tuple(float(np.clip(v, 0, 1)) for v in rgb2)
        key = (rgb, rgb2, int(pattern))
        if key not in self._mat_ids:
            self._mat_ids[key] = len(self._mats)
            self._mats.append(key)
        return self._mat_ids[key]

    def jitter(self, rgb) -> tuple[float, float, float]:
        j = self.p.colour_jitter
        return tuple(float(np.clip(v + self.rng.uniform(-j, j), 0, 1)) for v in rgb)

    def furniture_material(self) -> int:
        """One of this home's few furniture materials (drawn once from the style's colours)."""
        if not hasattr(self, "_furn"):
            cols = self.p.furniture_colours
            idx = self.rng.choice(len(cols), size=min(5, len(cols)), replace=False)
            self._furn = [self.material_id(self.jitter(cols[int(i)])) for i in idx]
        return self._furn[int(self.rng.integers(len(self._furn)))]

    def support_material(self) -> int:
        """Material of the tables / counters that raised goal objects stand on."""
        self.furniture_material()
        return self._furn[0]

    # -- rooms and walls
    def interior(self, k: int) -> tuple[int, int, int, int]:
        i0, j0, i1, j1 = self.rects[k]
        return i0 + self.tb, j0 + self.tb, i1 - self.ta, j1 - self.ta

    def _paint_rooms(self) -> None:
        facade = self.material_id(self.p.facade)
        self.room_wall_mat, self.room_floor_mat = [], []
        by_kind_wall: dict[str, int] = {}
        by_kind_floor: dict[str, int] = {}
        for kind in self.kinds:   # one colour per room kind and home (rooms of a kind look alike)
            if kind not in by_kind_wall:
                wc = self.p.wall_colours.get(kind) or self.p.wall_colours["default"]
                fc = self.p.floor_colours.get(kind) or self.p.floor_colours["default"]
                w = self.jitter(wc[self.rng.integers(len(wc))])
                f = self.jitter(fc[self.rng.integers(len(fc))])
                pat = self.p.floor_patterns.get(kind, 0)
                f2 = tuple(v * 0.8 for v in f) if pat else f
                by_kind_wall[kind] = self.material_id(w)
                by_kind_floor[kind] = self.material_id(f, f2, pat)
        a, b = self.ta, self.tb
        for i0, j0, i1, j1 in self.rects:
            self.cells[i0 - a:i1 + b, j0 - a:j1 + b] = WALL
            self.material[i0 - a:i1 + b, j0 - a:j1 + b] = facade
        for k, (i0, j0, i1, j1) in enumerate(self.rects):
            wm, fm = by_kind_wall[self.kinds[k]], by_kind_floor[self.kinds[k]]
            self.room_wall_mat.append(wm)
            self.room_floor_mat.append(fm)
            self.material[i0:i1, j0:j1] = wm     # this room's inner wall faces
        for k in range(len(self.rects)):
            ii0, jj0, ii1, jj1 = self.interior(k)
            if np.any(self.room_map[ii0:ii1, jj0:jj1] >= 0):
                raise ValueError(f"layout rooms overlap (room {k}, {self.kinds[k]})")
            self.cells[ii0:ii1, jj0:jj1] = FLOOR
            self.material[ii0:ii1, jj0:jj1] = self.room_floor_mat[k]
            self.room_map[ii0:ii1, jj0:jj1] = k
        self.heights[self.cells == WALL] = self.p.wall_height

    def shared_edge(self, a: int, b: int) -> tuple[str, int, int, int, int] | None:
        """("h" | "v", line, lo, hi, side) of the wall shared by rooms a and b; side +1 if a is
        above/left of the line. None if they do not share an edge."""
        A, B = self.rects[a], self.rects[b]
        for (P, Q, s) in ((A, B, 1), (B, A, -1)):
            if P[2] == Q[0]:
                lo, hi = max(P[1], Q[1]), min(P[3], Q[3])
                if hi > lo:
                    return "h", P[2], lo, hi, s
            if P[3] == Q[1]:
                lo, hi = max(P[0], Q[0]), min(P[2], Q[2])
                if hi > lo:
                    return "v", P[3], lo, hi, s
        return None

    def min_door_cells(self) -> int:
        return min_door_cells(self.r, self.c)

    def can_connect(self, a: int, b: int) -> bool:
        e = self.shared_edge(a, b)
        return e is not None and (e[3] - e[2]) - self.t - 2 >= self.min_door_cells()

    def connect(self, a: int, b: int, kind: str = "door") -> None:
        """Carve a door ("door") or a wide opening ("open") through the wall between a and b."""
        e = self.shared_edge(a, b)
        if e is None:
            raise ValueError(f"rooms {a} ({self.kinds[a]}) and {b} ({self.kinds[b]}) share no wall")
        orient, line, lo, hi, side = e
        # keep a one-cell stub beside the perpendicular walls (whose bands cover [lo - ta, lo + tb))
        lo_ok, hi_ok = lo + self.tb + 1, hi - self.ta - 1
        avail = hi_ok - lo_ok
        need = self.min_door_cells()
        if avail < need:
            raise ValueError(f"wall between rooms {a} and {b} is too short for a door ({avail} < {need} cells)")
        if kind == "open":
            w = int(round(avail * self.rng.uniform(*self.p.open_fraction)))
        else:
            w = int(round(self.rng.uniform(*self.p.door_width) / self.c))
        w = int(np.clip(w, need, avail))
        s0 = lo_ok + int(self.rng.integers(0, avail - w + 1))
        a_, b_ = self.ta, self.tb
        first, second = (a, b) if side == 1 else (b, a)   # first: above / left of the line
        depth = int(round(0.9 / self.c))
        mid = s0 + w // 2
        if orient == "h":
            self.cells[line - a_:line, s0:s0 + w] = FLOOR
            self.cells[line:line + b_, s0:s0 + w] = FLOOR
            self.room_map[line - a_:line, s0:s0 + w] = first
            self.room_map[line:line + b_, s0:s0 + w] = second
            self.material[line - a_:line, s0:s0 + w] = self.room_floor_mat[first]
            self.material[line:line + b_, s0:s0 + w] = self.room_floor_mat[second]
            self.heights[line - a_:line + b_, s0:s0 + w] = 0
            self.keepout[line - a_ - depth:line + b_ + depth, s0 - 1:s0 + w + 1] = True
            anc_first, anc_second = (line - a_ - 1, mid), (line + b_, mid)
        else:
            self.cells[s0:s0 + w, line - a_:line] = FLOOR
            self.cells[s0:s0 + w, line:line + b_] = FLOOR
            self.room_map[s0:s0 + w, line - a_:line] = first
            self.room_map[s0:s0 + w, line:line + b_] = second
            self.material[s0:s0 + w, line - a_:line] = self.room_floor_mat[first]
            self.material[s0:s0 + w, line:line + b_] = self.room_floor_mat[second]
            self.heights[s0:s0 + w, line - a_:line + b_] = 0
            self.keepout[s0 - 1:s0 + w + 1, line - a_ - depth:line + b_ + depth] = True
            anc_first, anc_second = (mid, line - a_ - 1), (mid, line + b_)
        self.anchors[first].append(anc_first)
        self.anchors[second].append(anc_second)
        self.doors.append(_Door(first, second, kind, anc_first, anc_second, w))

    # -- navigable area and placement
    def compute_navigable(self) -> np.ndarray:
        self.nav = navigable_mask(self.cells, self.r, self.c)
        return self.nav

    def try_place(self, room: int, i0: int, j0: int, i1: int, j1: int, *, goal: bool = False) -> bool:
        """Whether a solid box on cells [i0, i1) x [j0, j1) of ``room`` may go there: on free floor
        of the room, off the door zones (and, for furniture, off the clear rings around goal
        objects), keeping the room's navigable area one piece that reaches all its doors, and
        leaving every goal object of the room (and the box itself if ``goal``) at least
        ``MIN_VIEW_CELLS`` navigable cells within 1 m to be viewed from. Commits the navigable-area
        change when accepted (the caller then paints the cells and, for a goal, calls
        ``add_view_rect``)."""
        assert self.nav is not None
        if i0 < 0 or j0 < 0 or i1 > self.nz or j1 > self.nx or i1 <= i0 or j1 <= j0:
            return False
        if not (np.all(self.room_map[i0:i1, j0:j1] == room) and np.all(self.cells[i0:i1, j0:j1] == FLOOR)
                and not np.any(self.keepout[i0:i1, j0:j1])):
            return False
        if not goal and np.any(self.view_keepout[i0:i1, j0:j1]):
            return False
        ri0, rj0, ri1, rj1 = self.rects[room]
        g = self.t + 2 + int(math.ceil(max(self.r, 1.0) / self.c))   # the block and view reach
        lo_i, lo_j = max(0, ri0 - g), max(0, rj0 - g)
        hi_i, hi_j = min(self.nz, ri1 + g), min(self.nx, rj1 + g)
        h, w = hi_i - lo_i, hi_j - lo_j
        block = _rect_block(i0, j0, i1, j1, lo_i, lo_j, h, w, self.r, self.c)
        nav_win = self.nav[lo_i:hi_i, lo_j:hi_j] & ~block
        region = self.room_map[lo_i:hi_i, lo_j:hi_j] == room
        seeds = np.array([(a - lo_i, b - lo_j) for a, b in self.anchors[room]], np.int64).reshape(-1, 2)
        if not _room_ok(nav_win, region, seeds):
            return False
        usable = nav_win & region
        for rect in self.view_rects[room] + ([(i0, j0, i1, j1)] if goal else []):
            view = _rect_block(*rect, lo_i, lo_j, h, w, 1.0, self.c) & usable
            if int(view.sum()) < MIN_VIEW_CELLS:
                return False
        self.nav[lo_i:hi_i, lo_j:hi_j] = nav_win
        return True

    def add_view_rect(self, room: int, rect: tuple[int, int, int, int], ring: float = 0.6) -> None:
        """Register a placed goal object: its view is protected and furniture keeps ``ring`` m off."""
        self.view_rects[room].append(rect)
        g = int(round(ring / self.c))
        i0, j0, i1, j1 = rect
        self.view_keepout[max(0, i0 - g):i1 + g, max(0, j0 - g):j1 + g] = True

    def paint_box(self, i0, j0, i1, j1, kind, height, bottom, mat, obj=-1) -> None:
        self.cells[i0:i1, j0:j1] = kind
        self.heights[i0:i1, j0:j1] = height
        self.bottoms[i0:i1, j0:j1] = bottom
        self.material[i0:i1, j0:j1] = mat
        self.object_index[i0:i1, j0:j1] = obj

    def sample_rect(self, room: int, long_c: int, short_c: int, placement: str) -> tuple[int, int, int, int] | None:
        """A random cell rectangle of size long x short (cells) in the room's interior, flush
        against a random wall ("wall"), in a corner ("corner") or anywhere ("free")."""
        ii0, jj0, ii1, jj1 = self.interior(room)
        H, W = ii1 - ii0, jj1 - jj0
        rng = self.rng
        if placement == "free":
            sz, sx = (long_c, short_c) if rng.random() < 0.5 else (short_c, long_c)
            if sz > H - 2 or sx > W - 2:
                return None
            i0 = ii0 + 1 + int(rng.integers(0, H - 2 - sz + 1))
            j0 = jj0 + 1 + int(rng.integers(0, W - 2 - sx + 1))
            return i0, j0, i0 + sz, j0 + sx
        side = int(rng.integers(4))      # 0 top, 1 bottom, 2 left, 3 right
        along = W if side < 2 else H
        across = H if side < 2 else W
        if long_c > along or short_c > across - 2:
            return None
        if placement == "corner":
            pos = 0 if rng.random() < 0.5 else along - long_c
        else:
            pos = int(rng.integers(0, along - long_c + 1))
        if side == 0:
            return ii0, jj0 + pos, ii0 + short_c, jj0 + pos + long_c
        if side == 1:
            return ii1 - short_c, jj0 + pos, ii1, jj0 + pos + long_c
        if side == 2:
            return ii0 + pos, jj0, ii0 + pos + long_c, jj0 + short_c
        return ii0 + pos, jj1 - short_c, ii0 + pos + long_c, jj1

    # -- finishing
    def finish(self, home_id: str, style: str, seed: int) -> Home:
        nav = navigable_mask(self.cells, self.r, self.c)
        if self.nav is not None and not np.array_equal(nav, self.nav):
            # the incremental update must agree with the from-scratch erosion
            raise AssertionError("incremental navigable mask disagrees with the exact erosion")
        lab, n = label_components(nav)
        if n == 0:
            raise RuntimeError(f"home {home_id}: no navigable cell")
        sizes = np.bincount(lab[lab >= 0], minlength=n)
        main = int(np.argmax(sizes))
        if n > 1:
            raise RuntimeError(f"home {home_id}: navigable area in {n} pieces (sizes {sorted(sizes.tolist())[::-1][:5]})")
        for k in range(len(self.rects)):
            if not np.any((self.room_map == k) & (lab == main)):
                raise RuntimeError(f"home {home_id}: room {k} ({self.kinds[k]}) has no navigable floor")
        rooms = []
        for k, (i0, j0, i1, j1) in enumerate(self.rects):
            rooms.append(Room(kind=self.kinds[k], bbox=(j0 * self.c, i0 * self.c, j1 * self.c, i1 * self.c)))
        mats = self._mats
        floor_area = float((self.cells != WALL).sum() - (self.cells == OUTSIDE).sum()) * self.c ** 2
        hall = sum(float((self.room_map == k).sum()) for k, kd in enumerate(self.kinds) if kd == "hallway") * self.c ** 2
        info = dict(self.info)
        info.update({
            "style": style, "seed": int(seed), "num_rooms": len(self.rects), "room_kinds": list(self.kinds),
            "wall_thickness_m": self.t * self.c, "wall_height_m": self.p.wall_height,
            "num_doors": sum(d.kind == "door" for d in self.doors),
            "num_openings": sum(d.kind == "open" for d in self.doors),
            "floor_area_m2": floor_area, "corridor_share": hall / max(floor_area, 1e-9),
            "navigable_area_m2": float(nav.sum()) * self.c ** 2,
            "size_m": [self.nx * self.c, self.nz * self.c],
        })
        return Home(
            home_id=home_id, style=style, seed=int(seed), cell_size=self.c, cells=self.cells,
            heights=self.heights, bottoms=self.bottoms, material=self.material,
            palette=np.array([m[0] for m in mats], np.float32),
            pattern=np.array([m[2] for m in mats], np.uint8), object_index=self.object_index,
            navigable=nav, agent_radius=self.r, rooms=rooms, objects=self.objects,
            wall_height=self.p.wall_height, palette_secondary=np.array([m[1] for m in mats], np.float32),
            room_map=self.room_map, generation_info=info,
        )

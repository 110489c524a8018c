"""Geodesic distances on a home's navigable area (numba).

The navigable mask (``Home.navigable``, [nz, nx]) already accounts for the agent's radius, so a
geodesic here is the length of the shortest path of the agent's *centre* through navigable cells.

Distance fields come from Dijkstra (with an exact bucket queue, see ``_dijkstra``) on the cell centres with a "radius-3" neighbourhood: every
primitive step (di, dj) with max(|di|, |dj|) <= 3 (32 moves: the 8 king moves, 8 knight moves and
16 (3,1)/(3,2) moves), each of exact Euclidean length and allowed only if every cell its segment
touches is navigable (no corner cutting, no jumping over thin walls). The largest angle between two
consecutive move directions is 18.4 degrees, so in open space the path length is at most
1/cos(9.2 deg) = 1.3% over the straight line (8-neighbour Dijkstra: 8.2%; 16-neighbour: 2.7%).

Near the targets the grid is bypassed: targets seed every cell within ``SEED_RADIUS`` that sees
them with the exact Euclidean distance, and :func:`sample_field` returns the exact straight-line
distance to any target in navigable line of sight within ``EXACT_RADIUS``. The field returned by
:func:`distance_field` is a :class:`DistanceField` (an ``np.ndarray`` subclass) that remembers its
targets for this purpose; a plain array works too, with grid accuracy only.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from lanav.sim.grid_walk import segment_walk
from lanav.sim.types import FLOOR, OUTSIDE, WALL, Home

SEED_RADIUS = 0.35        # metres: cells this close to a target (in line of sight) start exact
EXACT_RADIUS = 1.5        # metres: sample_field is exact for targets in line of sight this close
NEIGHBOURHOOD = 3         # Dijkstra moves (di, dj) with max(|di|, |dj|) <= this (3 -> 32 moves)


class DistanceField(np.ndarray):
    """float32 [nz, nx] metres to the nearest target; ``.targets`` float64 [K, 2] (x, z)."""

    targets: np.ndarray

    def __new__(cls, values: np.ndarray, targets: np.ndarray) -> "DistanceField":
        plain = np.ascontiguousarray(values, dtype=np.float32)
        obj = plain.view(cls)
        obj.targets = np.ascontiguousarray(np.asarray(targets, dtype=np.float64).reshape(-1, 2))
        obj._plain = plain           # the same memory as a plain ndarray, for fast kernel calls
        return obj

    def __array_finalize__(self, obj) -> None:  # keeps .targets through views and copies
        self.targets = getattr(obj, "targets", np.zeros((0, 2), np.float64))
        self._plain = None           # a derived array (view, copy, result) has its own memory

    def __reduce__(self):                        # keeps .targets through pickling (worker processes)
        fn, args, state = super().__reduce__()
        return fn, args, (state, self.targets)

    def __setstate__(self, state) -> None:
        base, targets = state
        super().__setstate__(base)
        self.targets = targets
        self._plain = None


# ----------------------------------------------------------------------------- neighbourhood
def _segment_cells(di: int, dj: int) -> list[tuple[int, int]]:
    """Cells (other than the two ends) that the segment between the centres of cell (0, 0) and
    cell (di, dj) touches, corners included (a segment through a corner touches both cells)."""
    cells: set[tuple[int, int]] = set()
    n = 4000
    for k in range(1, n):
        t = k / n
        pi, pj = di * t, dj * t
        for ei in (-1e-7, 1e-7):          # a touch on a cell boundary counts for both sides
            for ej in (-1e-7, 1e-7):
                cells.add((int(math.floor(pi + 0.5 + ei)), int(math.floor(pj + 0.5 + ej))))
    cells.discard((0, 0))
    cells.discard((di, dj))
    return sorted(cells)


def _neighbourhood(radius: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Moves with max(|di|,|dj|) <= radius and gcd 1.
    Returns (moves int64 [M, 2], lengths float64 [M] in cells, check_ptr int64 [M+1],
    check int64 [C, 2]: the intermediate cells of move m are check[check_ptr[m]:check_ptr[m+1]])."""
    moves, lengths, ptr, check = [], [], [0], []
    for di in range(-radius, radius + 1):
        for dj in range(-radius, radius + 1):
            if (di, dj) == (0, 0) or math.gcd(abs(di), abs(dj)) != 1:
                continue
            moves.append((di, dj))
            lengths.append(math.hypot(di, dj))
            check.extend(_segment_cells(di, dj))
            ptr.append(len(check))
    return (np.array(moves, np.int64), np.array(lengths, np.float64), np.array(ptr, np.int64),
            np.array(check, np.int64).reshape(-1, 2))


_NB_CACHE: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}


def neighbourhood(radius: int = NEIGHBOURHOOD) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    if radius not in _NB_CACHE:
        if radius < 1:
            raise ValueError(f"neighbourhood radius must be >= 1, got {radius}")
        _NB_CACHE[radius] = _neighbourhood(radius)
    return _NB_CACHE[radius]


# ----------------------------------------------------------------------------- numba kernels
@nb.njit(cache=True)
def _not_navigable(mask, i, j):
    return not mask[i, j]


@nb.njit(cache=True)
def _segment_clear(mask, x0, z0, x1, z1, cell, skip_ends):
    """True if every cell the segment (x0,z0)->(x1,z1) touches has mask True (outside the grid:
    False). Amanatides-Woo traversal (:func:`~lanav.sim.grid_walk.segment_walk`); a pass exactly
    through a corner checks both side cells. skip_ends: do not test the first and the last cell."""
    nz, nx = mask.shape
    return segment_walk(x0, z0, x1, z1, cell, nz, nx, skip_ends, _not_navigable, mask)


@nb.njit(cache=True)
def _blocks(cells, object_index, heights, bottoms, ignore_object, at_height, i, j):
    """Whether cell (i, j) blocks a sight line: walls and outside always; furniture and objects
    (except object ``ignore_object``) when ``at_height`` < 0 (2D) or their span holds it."""
    k = cells[i, j]
    if k == FLOOR:
        return False
    if ignore_object >= 0 and object_index[i, j] == ignore_object:
        return False
    if k == WALL or k == OUTSIDE or at_height < 0.0:
        return True
    return bottoms[i, j] <= at_height <= heights[i, j]


@nb.njit(cache=True)
def _blocks_ctx(ctx, i, j):
    cells, object_index, heights, bottoms, ignore_object, at_height = ctx
    return _blocks(cells, object_index, heights, bottoms, ignore_object, at_height, i, j)


@nb.njit(cache=True)
def _free_mask_segment(cells, object_index, heights, bottoms, ignore_object, at_height, x0, z0, x1, z1, cell):
    """Line of sight between two points: no blocking cell (see ``_blocks``) touched, ends included
    (:func:`~lanav.sim.grid_walk.segment_walk`)."""
    nz, nx = cells.shape
    return segment_walk(x0, z0, x1, z1, cell, nz, nx, False, _blocks_ctx,
                        (cells, object_index, heights, bottoms, ignore_object, at_height))


@nb.njit(cache=True)
def _grow(buckets):
    """The bucket array with twice the columns, the old ones copied (element by element: a slice assignment
    would compile numba's shape-mismatch error path, ~4 s of a cold compile, for shapes that always agree)."""
    nb_ = np.empty((buckets.shape[0], buckets.shape[1] * 2), buckets.dtype)
    for i in range(buckets.shape[0]):
        for j in range(buckets.shape[1]):
            nb_[i, j] = buckets[i, j]
    return nb_


@nb.njit(cache=True, nogil=True)   # (the collector queries experts on a worker thread)
def _dijkstra(nav, targets, cell, seed_radius, moves, lengths, ptr, check):
    """float64 [nz, nx] distance (metres) from the nearest target over navigable cells.

    Runs on a copy of the mask padded with P non-navigable cells and flat indices, so the inner
    loop needs no bounds checks (every move and its touched cells stay within P of the cell)."""
    nz, nx = nav.shape
    P = 0
    for m in range(moves.shape[0]):
        P = max(P, abs(moves[m, 0]), abs(moves[m, 1]))
    W = nx + 2 * P
    H = nz + 2 * P
    navp = np.zeros(H * W, np.bool_)
    for i in range(nz):
        for j in range(nx):
            navp[(i + P) * W + j + P] = nav[i, j]
    M = moves.shape[0]
    mflat = np.empty(M, np.int64)
    mlen = np.empty(M, np.float64)
    for m in range(M):
        mflat[m] = moves[m, 0] * W + moves[m, 1]
        mlen[m] = lengths[m] * cell
    cflat = np.empty(check.shape[0], np.int64)
    for c in range(check.shape[0]):
        cflat[c] = check[c, 0] * W + check[c, 1]
    # open[v]: every cell within Chebyshev distance P of v is navigable, so every move from v is
    # valid without testing the cells it crosses (most of a room's interior). Separable box test.
    rows = np.zeros(H * W, np.bool_)
    for i in range(H):
        run = 0
        for j in range(W):
            run = run + 1 if navp[i * W + j] else 0
            if run >= 2 * P + 1:
                rows[i * W + j - P] = True
    open_ = np.zeros(H * W, np.bool_)
    for j in range(W):
        run = 0
        for i in range(H):
            run = run + 1 if rows[i * W + j] else 0
            if run >= 2 * P + 1:
                open_[(i - P) * W + j] = True
    # Dial's bucket queue: bucket width w = the shortest move (one cell). A node in the current
    # bucket [k w, (k+1) w) cannot be improved by another node of that bucket (every move adds
    # >= w), and all earlier buckets are done, so each popped node is final: exact Dijkstra with
    # O(1) queue operations. Moves are < B - 1 cells long, so B circular buckets suffice.
    w = cell
    maxlen = 0.0
    for m in range(M):
        maxlen = max(maxlen, lengths[m])
    B = int(math.ceil(max(maxlen, seed_radius / cell))) + 2
    cap = max(256, (H * W) // 4)
    buckets = np.empty((B, cap), np.int64)
    counts = np.zeros(B, np.int64)
    dist = np.full(H * W, np.inf)
    done = np.zeros(H * W, np.bool_)
    pending = 0
    r = int(math.ceil(seed_radius / cell)) + 1
    for k in range(targets.shape[0]):
        tx = targets[k, 0]
        tz = targets[k, 1]
        ti = int(math.floor(tz / cell))
        tj = int(math.floor(tx / cell))
        for i in range(max(0, ti - r), min(nz, ti + r + 1)):
            for j in range(max(0, tj - r), min(nx, tj + r + 1)):
                if not nav[i, j]:
                    continue
                cx = (j + 0.5) * cell
                cz = (i + 0.5) * cell
                d = math.sqrt((cx - tx) ** 2 + (cz - tz) ** 2)
                if d > seed_radius and not (i == ti and j == tj):
                    continue
                v = (i + P) * W + j + P
                if d < dist[v] and _segment_clear(nav, tx, tz, cx, cz, cell, True):
                    dist[v] = d
                    b = int(d / w) % B
                    if counts[b] >= buckets.shape[1]:
                        buckets = _grow(buckets)
                    buckets[b, counts[b]] = v
                    counts[b] += 1
                    pending += 1
    k = 0
    while pending > 0:
        cb = k % B
        e = 0
        while e < counts[cb]:
            v = buckets[cb, e]
            e += 1
            if done[v]:
                continue
            done[v] = True
            d = dist[v]
            free = open_[v]
            for m in range(M):
                u = v + mflat[m]
                nd = d + mlen[m]
                # (a done neighbour has dist <= d < nd, so this test also skips done cells)
                if not navp[u] or nd >= dist[u]:
                    continue
                ok = True
                if not free:
                    for c in range(ptr[m], ptr[m + 1]):
                        if not navp[v + cflat[c]]:
                            ok = False
                            break
                if ok:
                    dist[u] = nd
                    bk = int(nd / w)
                    if bk <= k:
                        bk = k + 1   # rounding guard; nd >= d + w >= (k + 1) w in exact arithmetic
                    b = bk % B
                    if counts[b] >= buckets.shape[1]:
                        buckets = _grow(buckets)
                    buckets[b, counts[b]] = u
                    counts[b] += 1
                    pending += 1
        pending -= counts[cb]
        counts[cb] = 0
        k += 1
    out = np.empty((nz, nx), np.float64)
    for i in range(nz):
        for j in range(nx):
            out[i, j] = dist[(i + P) * W + j + P]
    return out


@nb.njit(cache=True, nogil=True)   # (the collector queries experts on a worker thread)
def _sample(nav, cells, object_index, field, targets, cell, x, z, exact_radius):
    nz, nx = nav.shape
    best = np.inf
    for k in range(targets.shape[0]):
        d = math.sqrt((targets[k, 0] - x) ** 2 + (targets[k, 1] - z) ** 2)
        if d < best and d <= exact_radius:
            if d < 0.5 * cell or _segment_clear(nav, x, z, targets[k, 0], targets[k, 1], cell, True):
                best = d
    i0 = int(math.floor(z / cell))
    j0 = int(math.floor(x / cell))
    # short hops to the 5x5 block: straight over navigable cells when any such hop exists; else
    # (a start in a non-navigable cell that the agent's disc still fits in) hops avoiding solids
    for strict in (True, False):
        found = False
        for i in range(max(0, i0 - 2), min(nz, i0 + 3)):
            for j in range(max(0, j0 - 2), min(nx, j0 + 3)):
                f = field[i, j]
                if not nav[i, j] or not f < np.inf:
                    continue
                cx = (j + 0.5) * cell
                cz = (i + 0.5) * cell
                if strict:
                    ok = _segment_clear(nav, x, z, cx, cz, cell, True)
                else:
                    ok = _free_mask_segment(cells, object_index, field, field, -1, -1.0, x, z, cx, cz, cell)
                if ok:
                    found = True
                    d = f + math.sqrt((cx - x) ** 2 + (cz - z) ** 2)
                    if d < best:
                        best = d
        if found:
            break
    return best


@nb.njit(cache=True)
def _waypoint(nav, cells, object_index, field, targets, cell, x, z, lookahead, moves, lengths, ptr, check):
    """(x, z, ok): see next_waypoint. Walks the shortest-path chain of the move graph down the
    field from the cell nearest p, and returns the farthest chain cell within ``lookahead`` that p
    sees over navigable cells (string pulling), so followers cut the grid's zigzags."""
    nz, nx = nav.shape
    bt = -1
    bd = np.inf
    for k in range(targets.shape[0]):
        d = math.sqrt((targets[k, 0] - x) ** 2 + (targets[k, 1] - z) ** 2)
        if d <= lookahead and d < bd and _segment_clear(nav, x, z, targets[k, 0], targets[k, 1], cell, True):
            bd = d
            bt = k
    if bt >= 0:
        return targets[bt, 0], targets[bt, 1], True
    # entry cell: the best navigable cell in the 5x5 block reachable by a short hop
    i0 = int(math.floor(z / cell))
    j0 = int(math.floor(x / cell))
    ci = -1
    cj = -1
    # (a straight navigable hop if there is one; else, from a non-navigable cell that the
    # agent's disc still fits in, a hop that only avoids solids)
    for strict in (True, False):
        best = np.inf
        for i in range(max(0, i0 - 2), min(nz, i0 + 3)):
            for j in range(max(0, j0 - 2), min(nx, j0 + 3)):
                f = field[i, j]
                if not nav[i, j] or not f < np.inf:
                    continue
                cx = (j + 0.5) * cell
                cz = (i + 0.5) * cell
                d = f + math.sqrt((cx - x) ** 2 + (cz - z) ** 2)
                if d < best:
                    if strict:
                        ok = _segment_clear(nav, x, z, cx, cz, cell, True)
                    else:
                        ok = _free_mask_segment(cells, object_index, field, field, -1, -1.0, x, z, cx, cz, cell)
                    if ok:
                        best = d
                        ci = i
                        cj = j
        if ci >= 0:
            break
    if ci < 0:
        return x, z, False
    rx = (cj + 0.5) * cell
    rz = (ci + 0.5) * cell
    M = moves.shape[0]
    for _ in range(int(4 * lookahead / cell) + 4):
        # next chain cell: the valid move minimising field[v] + step length (the Dijkstra parent)
        bi = -1
        bj = -1
        bv = np.inf
        for m in range(M):
            ni = ci + moves[m, 0]
            nj = cj + moves[m, 1]
            if ni < 0 or nj < 0 or ni >= nz or nj >= nx or not nav[ni, nj]:
                continue
            v = field[ni, nj] + lengths[m] * cell
            if v >= bv:
                continue
            ok = True
            for c in range(ptr[m], ptr[m + 1]):
                a = ci + check[c, 0]
                b = cj + check[c, 1]
                if a < 0 or b < 0 or a >= nz or b >= nx or not nav[a, b]:
                    ok = False
                    break
            if ok and field[ni, nj] < field[ci, cj]:
                bv = v
                bi = ni
                bj = nj
        if bi < 0:
            break                       # a seed cell: the target is next
        cx = (bj + 0.5) * cell
        cz = (bi + 0.5) * cell
        if (cx - x) ** 2 + (cz - z) ** 2 > lookahead * lookahead:
            break
        if not _segment_clear(nav, x, z, cx, cz, cell, True):
            break
        ci = bi
        cj = bj
        rx = cx
        rz = cz
    return rx, rz, True


# ----------------------------------------------------------------------------- array preparation
_NO_TARGETS = np.zeros((0, 2), np.float64)
_HOME_ARRAYS = (("navigable", np.bool_), ("cells", np.uint8), ("object_index", np.int32),
                ("heights", np.float32), ("bottoms", np.float32))


def _c(a, dtype) -> np.ndarray:
    """``a`` as a C-contiguous plain ndarray of ``dtype`` (no copy when it already is one)."""
    if type(a) is not np.ndarray:
        a = a.view(np.ndarray) if isinstance(a, np.ndarray) else np.asarray(a)
    if a.dtype != dtype or not a.flags.c_contiguous:
        a = np.ascontiguousarray(a, dtype=dtype)
    return a


def _home_arrays(home: Home) -> tuple[np.ndarray, ...]:
    """Kernel-ready (navigable, cells, object_index, heights, bottoms) of a home. When the home's
    own arrays already have the kernels' dtypes and layout (generated homes do) they are used as
    they are, and that finding is cached on the home (keyed by the arrays' identity, so replacing
    an attribute is noticed); otherwise converted copies are made on every call. Either way
    in-place edits of a home's arrays are seen."""
    cache = home.__dict__.get("_geodesic_arrays")
    # (called a few times per env step and expert query: spelled out, a generator over the names cost
    # more than the lookup it guards)
    if cache is not None and cache[0] is home.navigable and cache[1] is home.cells and \
            cache[2] is home.object_index and cache[3] is home.heights and cache[4] is home.bottoms:
        return cache
    arrays = tuple(_c(getattr(home, name), dt) for name, dt in _HOME_ARRAYS)
    if all(x is getattr(home, name) for x, (name, _) in zip(arrays, _HOME_ARRAYS)):
        home.__dict__["_geodesic_arrays"] = arrays
    return arrays


def _field_arrays(field) -> tuple[np.ndarray, np.ndarray]:
    """Kernel-ready (field float32 [nz, nx], targets float64 [K, 2]) of a DistanceField or array."""
    plain = getattr(field, "_plain", None)
    if plain is not None:
        return plain, field.targets
    return _c(field, np.float32), _c(getattr(field, "targets", _NO_TARGETS), np.float64)


def _point(xz) -> tuple[float, float]:
    """(x, z) Python floats from a pair or an array of 2; ValueError otherwise."""
    try:
        x, z = xz
        return float(x), float(z)
    except (TypeError, ValueError):
        raise ValueError(f"expected a point (x, z), got {xz!r}") from None


def _targets_array(targets_xz) -> np.ndarray:
    t = np.asarray(targets_xz, dtype=np.float64)
    if t.ndim == 1 and t.shape[0] == 2:
        t = t[None]
    if t.ndim != 2 or t.shape[1] != 2:
        raise ValueError(f"targets_xz must be [K, 2] (x, z), got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("targets_xz contains non-finite values")
    return t


def _check_inside(home: Home, xz: np.ndarray, what: str) -> None:
    sx, sz = home.size_m
    bad = (xz[:, 0] < 0) | (xz[:, 1] < 0) | (xz[:, 0] >= sx) | (xz[:, 1] >= sz)
    if np.any(bad):
        raise ValueError(f"{what} outside the home {home.home_id!r} (x in [0, {sx:.2f}), z in [0, {sz:.2f})): "
                         f"{xz[bad][:3].tolist()}")


def _check_field(home: Home, field) -> None:
    if field.shape != home.cells.shape:
        raise ValueError(f"field shape {field.shape} does not match home {home.home_id!r} grid {home.shape}")


# ----------------------------------------------------------------------------- public API
def distance_field(home: Home, targets_xz: np.ndarray, neighbourhood_radius: int = NEIGHBOURHOOD) -> DistanceField:
    """Metres from every cell centre to the nearest target, over ``home.navigable``.

    targets_xz: float [K, 2] (x, z) metres, normally navigable points (view points). A target off
    the navigable area still seeds the navigable cells within ``SEED_RADIUS`` that see it.
    Returns a :class:`DistanceField` float32 [nz, nx]; np.inf where unreachable (and on every
    non-navigable cell). K = 0 gives an all-inf field.
    """
    t = _targets_array(targets_xz) if len(np.asarray(targets_xz).reshape(-1)) else np.zeros((0, 2))
    _check_inside(home, t, "targets_xz")
    moves, lengths, ptr, check = neighbourhood(neighbourhood_radius)
    d = _dijkstra(_home_arrays(home)[0], t, float(home.cell_size), SEED_RADIUS, moves, lengths, ptr, check)
    return DistanceField(d.astype(np.float32), t)


def sample_field(home: Home, field: np.ndarray, xz) -> float:
    """The field's distance at a continuous point (x, z): the minimum of field[q] + |p - centre(q)|
    over navigable cells q in the 5x5 block around p reachable in a straight navigable hop (hops
    that only avoid solids if p's cell is not navigable and no such hop exists), and, for a
    :class:`DistanceField`, the exact distance to any target within ``EXACT_RADIUS`` in navigable
    line of sight. np.inf if nothing is reachable. (Called every env step: a few microseconds.)"""
    x, z = _point(xz)
    _check_field(home, field)
    f, targets = _field_arrays(field)
    nav, cells, obj, _, _ = _home_arrays(home)
    return float(_sample(nav, cells, obj, f, targets, float(home.cell_size), x, z, EXACT_RADIUS))


def geodesic_distance(home: Home, a_xz, b_xz) -> float:
    """Shortest navigable path length (metres) from a to b; np.inf if b is unreachable from a."""
    b = _targets_array(b_xz)
    _check_inside(home, b, "b_xz")
    return sample_field(home, distance_field(home, b), a_xz)


def line_of_sight(home: Home, a_xz, b_xz, ignore_object: int = -1, at_height: float | None = None) -> bool:
    """True if no blocking cell lies on the segment a-b (cells the segment touches, ends
    included). Walls and outside always block; furniture and objects block everywhere in 2D
    (``at_height`` None) or, given a height in metres, only where their [bottom, top] span holds
    it (a sight line at camera height passes over a low table). ``ignore_object``: an index into
    ``home.objects`` whose cells never block (to test whether that object is visible from a)."""
    ax, az = _point(a_xz)
    bx, bz = _point(b_xz)
    h = -1.0 if at_height is None else float(at_height)
    if at_height is not None and not h >= 0:
        raise ValueError(f"at_height must be >= 0 metres or None, got {at_height}")
    _, cells, obj, heights, bottoms = _home_arrays(home)
    return bool(_free_mask_segment(cells, obj, heights, bottoms, int(ignore_object), h, ax, az, bx, bz,
                                   float(home.cell_size)))


def navigable_segment(home: Home, a_xz, b_xz) -> bool:
    """True if every cell the segment a-b touches is navigable, except the two end cells."""
    ax, az = _point(a_xz)
    bx, bz = _point(b_xz)
    return bool(_segment_clear(_home_arrays(home)[0], ax, az, bx, bz, float(home.cell_size), True))


def next_waypoint(home: Home, field: np.ndarray, xz, lookahead: float = 1.0) -> tuple[float, float]:
    """A point down the field from (x, z) for a path follower: the nearest target if one is in
    navigable line of sight within ``lookahead`` metres, else the farthest cell centre within
    ``lookahead`` along the field's shortest-path chain that is reachable in a straight navigable
    line (string pulling). Returns (x, z) unchanged when nothing around is reachable (e.g. the
    field is inf here)."""
    px, pz = _point(xz)
    _check_field(home, field)
    moves, lengths, ptr, check = neighbourhood(NEIGHBOURHOOD)
    nav, cells, obj, _, _ = _home_arrays(home)
    f, targets = _field_arrays(field)
    x, z, _ = _waypoint(nav, cells, obj, f, targets, float(home.cell_size), px, pz, float(lookahead),
                        moves, lengths, ptr, check)
    return float(x), float(z)

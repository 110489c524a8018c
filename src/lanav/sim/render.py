"""Batched egocentric rendering of homes: a numba "fan" raycaster over the 2.5-D cell grid.

World model (see :class:`~lanav.sim.types.Home`): every cell is a vertical prism — FLOOR cells are
empty between the floor (y = 0) and the ceiling (y = ``wall_height``); solid cells (WALL, FURNITURE,
OBJECT) fill ``[bottoms, heights]`` and are empty below and above; OUTSIDE is the void.

Camera: a pinhole with ``SimConfig.hfov`` (horizontal, degrees), square pixels, at
``SimConfig.camera_height`` above the agent's centre, yawed by ``heading`` and pitched by ``tilt``
(positive: up). Pixel (v, u) (row, column) has the camera-frame ray
``(x_c, y_c, -1)``, ``x_c = (u + .5 - W/2)/f``, ``y_c = (H/2 - v - .5)/f``, ``f = (W/2)/tan(hfov/2)``,
rotated by the pitch: horizontal-forward ``cos(t) - y_c sin(t)``, lateral ``x_c``, vertical
``sin(t) + y_c cos(t)``.

Why "fans" and not plain columns: in a 2.5-D world every ray with the same *azimuth* (horizontal
direction) lies in one vertical half-plane, so one 2-D march of the grid along that azimuth serves
all of them. Without pitch the pixels of an image column share an azimuth (the classic column
raycaster). With pitch they do not (verticals converge), so for a tilted camera each pixel is
assigned to the nearest of a set of azimuths ("fans") spaced ``FAN_PITCH`` (1/2) of the centre
pixel's angular pitch apart (azimuth error <= 1/4 pixel); a pixel's elevation
``tan(e) = vertical / |horizontal|`` stays exact. At zero tilt the fans are exactly the columns and
the image is exact. The pixel -> (fan, tan e) tables are computed once per tilt value.

Per fan, the grid is walked with a DDA from the camera cell outward (near to far). A cell crossed
on [t_in, t_out] (horizontal distances) can show, in tan-elevation, its floor
``[-h_c/t_in, -h_c/t_out]``, its ceiling, and for a solid its front face at ``t_in``, its top (if
below the eye) or its underside (if above). The fan's pixels, sorted by tan-elevation, are filled
by a bottom front (everything below it is drawn) and a top front (ceiling), plus a per-pixel mask
for floating spans (raised objects, drawn where they are met). Floor and ceiling pixels are drawn
lazily: when a floor-standing solid is met, the bottom front first advances over the floor up to
the solid's foot (each floor pixel finds the cell where its ray meets the floor, hence its room's
floor material), then over its face and top; a full-height solid or the void also brings the top
front (ceiling) down to it and ends the march. Empty floor cells therefore cost one grid lookup.
Spans of one colour (plain faces, and the ceiling from its per-pixel table) met while no floating
span is drawn are only recorded during the march and filled after it, in short loops of their own
(most of a frame's pixels are such spans; inside the march its many live values crowd the pixel
loop out of the registers).

Shading: base colour (``palette`` / ``palette_secondary`` by the material's pattern, in world
units: ``PATTERN_PERIOD`` metre bands along the face, up the height, or both for checker; floors
by their cell's material, i.e. by room), times a face-orientation factor, times a distance term
``1 / (1 + SHADE_PER_M * t)`` (floors: precomputed per pixel, integer; the ceiling: precomputed
per pixel for a ``REFERENCE_WALL_HEIGHT`` ceiling). Depth (optional) is the z-depth along the
camera's optical axis, exact for every home.

Speed: ``benchmarks/bench_sim.py`` (env and render-only steps/s, 32 envs, 64x64 and 128x128, 1 and 2
threads).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

# The kernels run on numba's OpenMP pool. GNU OpenMP busy-waits between parallel regions by default,
# which on a small shared machine (and in training, where torch runs between env steps) burns the
# cores the other work needs; wait passively unless the user chose otherwise. Must be set before the
# pool starts (the first parallel call).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numba as nb  # noqa: E402
import numpy as np

from lanav.sim.grid_walk import step_x, step_z, walk_start
from lanav.sim.types import FLOOR, OBJECT, OUTSIDE, WALL, Home, SimConfig

PATTERN_PERIOD = 0.15          # metres per stripe / checker square
SHADE_PER_M = 0.06             # distance darkening
FACE_X_SHADE = 1.0             # faces whose normal is along x
FACE_Z_SHADE = 0.82            # faces whose normal is along z
TOP_SHADE = 1.08               # horizontal tops of solids
UNDER_SHADE = 0.6              # undersides of raised solids
CEILING_RGB = (0.92, 0.92, 0.90)
VOID_RGB = (0.0, 0.0, 0.0)
MAX_DEPTH = 50.0               # depth written for void pixels
REFERENCE_WALL_HEIGHT = 2.5    # the ceiling height its distance shading is precomputed for
FAN_PITCH = 0.5                # tilted cameras: fan spacing / centre pixel pitch (azimuth error <= 1/4 px)


# ============================================================================ camera tables
@dataclass(frozen=True)
class CameraTable:
    """Pixel -> fan assignment of one (width, height, hfov, tilt).

    fan_tan: float64 [F], tan of each fan's azimuth relative to the heading (right positive)
    fan_cos/fan_sin: float64 [F], cos / sin of the azimuth
    fan_ptr: int64 [F + 1], the pixels of fan f are entries fan_ptr[f]:fan_ptr[f+1] of the arrays below
    pix: int32 [H*W], flat pixel index v*W + u, sorted by fan then by tan-elevation (ascending)
    pix_te: float64 [H*W], tan of the ray's elevation above the horizontal
    pix_inv_hn: float64 [H*W], z-depth per metre of horizontal distance along the ray
    """

    width: int
    height: int
    hfov: float
    tilt: float
    fan_sin: np.ndarray
    fan_cos: np.ndarray
    fan_ptr: np.ndarray
    pix: np.ndarray
    pix_te: np.ndarray
    pix_inv_hn: np.ndarray

    @property
    def num_fans(self) -> int:
        return int(self.fan_sin.shape[0])


def camera_table(width: int, height: int, hfov_deg: float, tilt: float) -> CameraTable:
    """Build the fan table of a pinhole camera pitched by ``tilt`` radians (see module doc)."""
    if width < 1 or height < 1:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    if not 0.0 < hfov_deg < 179.0:
        raise ValueError(f"hfov must be in (0, 179) degrees, got {hfov_deg}")
    f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
    xc = (np.arange(width, dtype=np.float64) + 0.5 - width / 2.0) / f
    yc = (height / 2.0 - np.arange(height, dtype=np.float64) - 0.5) / f
    XC, YC = np.meshgrid(xc, yc)                      # [H, W]
    c, s = math.cos(tilt), math.sin(tilt)
    lat = XC
    vert = s + YC * c
    fwd = c - YC * s
    hn = np.hypot(lat, fwd)
    if np.any(hn < 1e-6):
        raise ValueError(f"tilt {math.degrees(tilt):.1f} deg points a pixel straight up or down; lower it")
    alpha = np.arctan2(lat, fwd)                      # azimuth, right positive
    te = vert / hn
    if abs(tilt) < 1e-12:
        fan_alpha = np.arctan(xc)
        fan_of = np.broadcast_to(np.arange(width), (height, width))
    else:
        step = FAN_PITCH * math.atan(1.0 / f)         # a fraction of the centre pixel's angular pitch
        a0, a1 = float(alpha.min()), float(alpha.max())
        nf = max(1, int(math.ceil((a1 - a0) / step)) + 1)
        fan_alpha = np.linspace(a0, a1, nf) if nf > 1 else np.array([0.5 * (a0 + a1)])
        fan_of = np.rint((alpha - a0) / max(a1 - a0, 1e-12) * (nf - 1)).astype(np.int64)
    flat_fan = np.ascontiguousarray(fan_of).reshape(-1)
    flat_te = te.reshape(-1)
    order = np.lexsort((flat_te, flat_fan))
    counts = np.bincount(flat_fan, minlength=len(fan_alpha))
    ptr = np.zeros(len(fan_alpha) + 1, np.int64)
    np.cumsum(counts, out=ptr[1:])
    return CameraTable(width, height, float(hfov_deg), float(tilt), np.sin(fan_alpha), np.cos(fan_alpha), ptr,
                       order.astype(np.int32), flat_te[order].astype(np.float64),
                       (1.0 / hn).reshape(-1)[order].astype(np.float64))


class _TableSet:
    """The camera tables of every tilt seen so far, concatenated for the kernel (rebuilt on a new tilt)."""

    def __init__(self, width: int, height: int, hfov: float, camera_height: float, shade_k: float = SHADE_PER_M):
        self.width, self.height, self.hfov = width, height, hfov
        self.camera_height, self.shade_k = camera_height, shade_k
        self._keys: dict[int, int] = {}
        self._tables: list[CameraTable] = []
        self.arrays: tuple = ()
        self._sorted_keys = np.zeros(0, np.int64)    # known keys, sorted, and their table indices
        self._sorted_idx = np.zeros(0, np.int64)

    def indices(self, tilts: np.ndarray) -> np.ndarray:
        """int64 [N] table index of each tilt (radians), building tables for new tilts."""
        # keyed in micro-radians: tilts come from a few discrete look_up/look_down steps
        keys = np.rint(np.asarray(tilts, np.float64) * 1e6).astype(np.int64)
        if len(self._sorted_keys):
            # every key known (the usual case): a sorted lookup, no np.unique
            pos = np.minimum(np.searchsorted(self._sorted_keys, keys), len(self._sorted_keys) - 1)
            if np.array_equal(self._sorted_keys[pos], keys):
                return self._sorted_idx[pos]
        uniq, inv = np.unique(keys, return_inverse=True)
        rebuild = False
        idx = np.empty(len(uniq), np.int64)
        for u, key in enumerate(uniq.tolist()):
            t = self._keys.get(key)
            if t is None:
                t = len(self._tables)
                self._tables.append(camera_table(self.width, self.height, self.hfov, key * 1e-6))
                self._keys[key] = t
                rebuild = True
            idx[u] = t
        if rebuild or not self.arrays:
            self._concat()
            order = sorted(self._keys)
            self._sorted_keys = np.array(order, np.int64)
            self._sorted_idx = np.array([self._keys[k] for k in order], np.int64)
        return idx[inv.reshape(-1)]

    def _concat(self) -> None:
        fan_off, pix_off = [0], [0]
        for t in self._tables:
            fan_off.append(fan_off[-1] + t.num_fans)
            pix_off.append(pix_off[-1] + len(t.pix))
        ptr = np.concatenate([t.fan_ptr[:-1] + po for t, po in zip(self._tables, pix_off)] + [np.array([pix_off[-1]])])
        te = np.concatenate([t.pix_te for t in self._tables])
        with np.errstate(divide="ignore"):
            inv_te = np.where(np.abs(te) > 1e-12, 1.0 / np.where(te == 0, 1.0, te), 1e12)
        # floor distance and its shade depend on the pixel only (fixed camera height): precomputed
        tfloor = np.where(te < 0, -self.camera_height * inv_te, 0.0)
        floor_s16 = np.where(te < 0, np.rint(256.0 / (1.0 + self.shade_k * tfloor)), 0).astype(np.int32)
        # the ceiling's shade, for a ceiling REFERENCE_WALL_HEIGHT high (walls of other heights keep
        # exact geometry and depth; only this distance shading uses the reference)
        tceil = np.where(te > 0, (REFERENCE_WALL_HEIGHT - self.camera_height) * inv_te, 0.0)
        cs = 0.95 / (1.0 + self.shade_k * np.maximum(tceil, 0.0))
        ceil_rgb = np.clip(np.rint(np.asarray(CEILING_RGB)[None, :] * 255.0 * cs[:, None]), 0, 255).astype(np.uint8)
        self.arrays = (
            np.array(fan_off, np.int64), np.concatenate([t.fan_sin for t in self._tables]),
            np.concatenate([t.fan_cos for t in self._tables]), ptr.astype(np.int64),
            np.concatenate([t.pix for t in self._tables]), te, inv_te,
            np.concatenate([t.pix_inv_hn for t in self._tables]), tfloor, floor_s16, ceil_rgb.reshape(-1),
        )
        self.max_fans = max(t.num_fans for t in self._tables)


# ============================================================================ packed homes
def floor_materials(home: Home) -> np.ndarray:
    """int32 [nz, nx]: the floor material under every cell (FLOOR cells: their own material; others:
    the material of the nearest FLOOR cell along rows/columns, so the floor under a raised object is
    the room's floor)."""
    mat = home.material.astype(np.int32)
    floor = home.cells == FLOOR
    out = np.where(floor, mat, -1).astype(np.int32)
    if not floor.any():
        return np.zeros_like(mat)
    # a few rounds of 4-neighbour propagation reach every cell under furniture (a few metres at most);
    # the rest (inside thick walls, outside) is never seen as floor
    for _ in range(64):
        missing = out < 0
        if not missing.any():
            break
        cand = out.copy()
        for sh, ax in ((1, 0), (-1, 0), (1, 1), (-1, 1)):
            rolled = np.roll(out, sh, axis=ax)
            # no wrap-around
            if ax == 0:
                rolled[0 if sh == 1 else -1, :] = -1
            else:
                rolled[:, 0 if sh == 1 else -1] = -1
            take = (cand < 0) & (rolled >= 0)
            cand[take] = rolled[take]
        out = cand
    out[out < 0] = int(mat[floor][0])
    return out


class HomeAtlas:
    """Homes packed into flat arrays for the batched numba kernels (render, physics).

    ``index(home)`` registers a home (once; keyed by object identity, the home is kept alive) and
    returns its index. Flat arrays grow by doubling, so registering many homes costs amortised O(size).

    Per home h: ``off[h]`` start in the cell arrays, ``nz[h]``, ``nx[h]``, ``cell[h]`` size (m),
    ``wall_h[h]``, ``pal_off[h]`` start in the palette arrays. Cell arrays (flat, row-major per home):
    ``kind`` uint8, ``top``/``bottom`` float32, ``mat``/``floor_mat`` int32 (global palette indices),
    ``nav`` uint8 (``nav_bool``: the same memory as bool), ``obj`` int32 (``Home.object_index``, for the
    vector env's distance-to-goal kernel). Palette: ``rgb1``/``rgb2`` float32 [P, 3] in 0..255, ``pattern`` uint8 [P].
    """

    def __init__(self) -> None:
        self._ids: dict[int, int] = {}
        self.homes: list[Home] = []
        self.off = np.zeros(0, np.int64)
        self.nz = np.zeros(0, np.int64)
        self.nx = np.zeros(0, np.int64)
        self.cell = np.zeros(0, np.float64)
        self.wall_h = np.zeros(0, np.float64)
        self.pal_off = np.zeros(0, np.int64)
        self._n = 0
        self._p = 0
        self.kind = np.zeros(0, np.uint8)
        self.top = np.zeros(0, np.float32)
        self.bottom = np.zeros(0, np.float32)
        self.mat = np.zeros(0, np.int32)
        self.floor_mat = np.zeros(0, np.int32)
        self.nav = np.zeros(0, np.uint8)
        self.obj = np.zeros(0, np.int32)
        self.rgb1 = np.zeros((0, 3), np.float32)
        self.rgb2 = np.zeros((0, 3), np.float32)
        self.rgb1u = np.zeros((0, 3), np.uint8)
        self.rgb2u = np.zeros((0, 3), np.uint8)
        self.pattern = np.zeros(0, np.uint8)

    def __len__(self) -> int:
        return len(self.homes)

    @property
    def nav_bool(self) -> np.ndarray:
        return self.nav.view(np.bool_)

    def index(self, home: Home) -> int:
        h = self._ids.get(id(home))
        if h is not None:
            return h
        return self._add(home)

    def indices(self, homes) -> np.ndarray:
        return np.array([self.index(h) for h in homes], np.int64)

    @staticmethod
    def _grow(a: np.ndarray, need: int) -> np.ndarray:
        if need <= a.shape[0]:
            return a
        cap = max(need, 2 * a.shape[0], 1024)
        b = np.zeros((cap,) + a.shape[1:], a.dtype)
        b[: a.shape[0]] = a
        return b

    def _add(self, home: Home) -> int:
        nz, nx = home.shape
        for name in ("heights", "bottoms", "material", "navigable"):
            if getattr(home, name).shape != (nz, nx):
                raise ValueError(f"home {home.home_id!r}: {name} has shape {getattr(home, name).shape}, "
                                 f"expected the cells' {(nz, nx)}")
        pal = np.asarray(home.palette, np.float32).reshape(-1, 3)
        m = pal.shape[0]
        if home.material.size and (home.material.min() < 0 or home.material.max() >= m):
            raise ValueError(f"home {home.home_id!r}: material indices must be in 0..{m - 1}, got "
                             f"{int(home.material.min())}..{int(home.material.max())}")
        sec = home.palette_secondary
        sec = pal if sec is None else np.asarray(sec, np.float32).reshape(-1, 3)
        pat = np.asarray(home.pattern, np.uint8).reshape(-1)
        if sec.shape[0] != m or pat.shape[0] != m:
            raise ValueError(f"home {home.home_id!r}: palette {pal.shape}, palette_secondary {sec.shape} and "
                             f"pattern {pat.shape} must all have {m} materials")
        n, p = self._n, self._p
        c = nz * nx
        for name in ("kind", "top", "bottom", "mat", "floor_mat", "nav", "obj"):
            setattr(self, name, self._grow(getattr(self, name), n + c))
        for name in ("rgb1", "rgb2", "rgb1u", "rgb2u", "pattern"):
            setattr(self, name, self._grow(getattr(self, name), p + m))
        self.kind[n:n + c] = np.asarray(home.cells, np.uint8).reshape(-1)
        self.top[n:n + c] = np.asarray(home.heights, np.float32).reshape(-1)
        self.bottom[n:n + c] = np.asarray(home.bottoms, np.float32).reshape(-1)
        self.mat[n:n + c] = np.asarray(home.material, np.int32).reshape(-1) + p
        self.floor_mat[n:n + c] = floor_materials(home).reshape(-1) + p
        self.nav[n:n + c] = np.asarray(home.navigable, np.uint8).reshape(-1)
        self.obj[n:n + c] = np.asarray(home.object_index, np.int32).reshape(-1)
        self.rgb1[p:p + m] = np.clip(pal, 0.0, 1.0) * 255.0
        self.rgb2[p:p + m] = np.clip(sec, 0.0, 1.0) * 255.0
        self.rgb1u[p:p + m] = np.rint(self.rgb1[p:p + m]).astype(np.uint8)
        self.rgb2u[p:p + m] = np.rint(self.rgb2[p:p + m]).astype(np.uint8)
        self.pattern[p:p + m] = pat
        self.off = np.append(self.off, n)
        self.nz = np.append(self.nz, nz)
        self.nx = np.append(self.nx, nx)
        self.cell = np.append(self.cell, float(home.cell_size))
        self.wall_h = np.append(self.wall_h, float(home.wall_height))
        self.pal_off = np.append(self.pal_off, p)
        self._n, self._p = n + c, p + m
        self.homes.append(home)
        h = len(self.homes) - 1
        self._ids[id(home)] = h
        return h


# ============================================================================ kernel
@nb.njit(cache=True)
def _band(v, period):
    return int(math.floor(v / period)) & 1


@nb.njit(cache=True)
def _pick(pattern, a, b, period):
    """1 where the secondary colour shows: pattern 1 horizontal stripes (bands of the height a),
    2 vertical stripes (bands of the along-face coordinate b), 3 checker."""
    if pattern == 1:
        return _band(a, period)
    if pattern == 2:
        return _band(b, period)
    if pattern == 3:
        return _band(a, period) ^ _band(b, period)
    return 0


@nb.njit(cache=True)
def _u8(v):
    v = v + 0.5
    if v >= 255.0:
        return np.uint8(255)
    if v <= 0.0:
        return np.uint8(0)
    return np.uint8(v)


@nb.njit(cache=True, fastmath={"nsz", "arcp", "contract", "afn"})
def _render_env(n, P, kind, top, bottom, mat, floor_mat, rgb1, rgb2, rgb1u, rgb2u, pattern, home_off, home_nz, home_nx, home_cell,
                home_wall, env_home, env_x, env_z, env_sin, env_cos, env_table, cam_h, tab_fan_off, fan_sin, fan_cos,
                fan_ptr, pix, pix_te, pix_inv_te, pix_inv_hn, pix_tfloor, pix_floor_s16, pix_ceil_rgb, max_fans, rgb, depth,
                want_depth, mask, active, ceil_rgb, void_rgb, shade_k, period):
    """All fans of env n (see :func:`render_flat`)."""
    # Constant-colour spans (plain faces, the ceiling) drawn without floating pixels in the way are
    # recorded during a fan's march and filled after it: the fill loops then run with few live
    # values (the march keeps dozens, which spills the pixel loop's registers to the stack) and
    # most of a frame's pixels are such spans. span_k0/k1: the fan's pixel range; span_rgb: the
    # colour packed r | g << 8 | b << 16, or -1 for the precomputed ceiling colours; span_t: the
    # face's horizontal distance (depth).
    cap = 4 * (home_nz[env_home[n]] + home_nx[env_home[n]]) + 16
    span_k0 = np.empty(cap, np.int64)
    span_k1 = np.empty(cap, np.int64)
    span_rgb = np.empty(cap, np.int64)
    span_t = np.empty(cap, np.float64)
    for f in range(max_fans):
        tb = env_table[n]
        f0 = tab_fan_off[tb]
        nf = tab_fan_off[tb + 1] - f0
        if not active[n]:
            if f == 0:
                for p in range(3 * P):
                    rgb[n * 3 * P + p] = 0
                if want_depth:
                    for p in range(P):
                        depth[n * P + p] = 0.0
            continue
        if f >= nf:
            continue
        gf = f0 + f
        k0 = fan_ptr[gf]
        k1 = fan_ptr[gf + 1]
        if k1 <= k0:
            continue
        base = fan_ptr[f0]           # the table's first pixel: mask index = k - base
        nP = n * P
        h = env_home[n]
        off = home_off[h]
        nz = home_nz[h]
        nx = home_nx[h]
        c = home_cell[h]
        wh = home_wall[h]
        x0 = env_x[n]
        z0 = env_z[n]
        sth = env_sin[n]
        cth = env_cos[n]
        # world direction of the fan: the forward (-sin th, -cos th) rotated right by the azimuth
        sa = fan_sin[gf]
        ca = fan_cos[gf]
        dx = -sth * ca + cth * sa
        dz = -cth * ca - sth * sa
        lo = k0          # pixels [k0, lo) are drawn (bottom front)
        hi = k1          # pixels [hi, k1) are drawn (top front)
        floating = False  # any pixel drawn out of the fronts (then ``mask`` is consulted)
        ch = cam_h
        ceil_h = wh - ch
        # the grid walk (distances t are horizontal metres along the fan)
        i, j, si, sj, tmz, tmx, tdz, tdx = walk_start(x0, z0, dx, dz, c, 1e-12)
        t_in = 0.0
        side = 0         # 0: entered through an x boundary (face normal along x), 1: through a z boundary
        ns = 0           # spans recorded for the fill after the march
        for _ in range(4 * (nz + nx) + 8):
            # what is in this cell: 0 nothing (floor), 1 a solid, 2 the void
            event = 2
            ci = 0
            bt = 0.0
            tp = 0.0
            if i >= 0 and j >= 0 and i < nz and j < nx:
                ci = off + i * nx + j
                kd = kind[ci]
                if kd == FLOOR:
                    event = 0
                elif kd != OUTSIDE:
                    bt = bottom[ci]
                    tp = top[ci]
                    event = 1 if tp > bt else 0
            if tmx < tmz:
                t_out = tmx
                nside = 0
            else:
                t_out = tmz
                nside = 1
            if event != 0:
                tin = t_in if t_in > 1e-4 else 1e-4
                if t_out < tin:
                    t_out = tin
                if event == 2 or bt <= 1e-6:
                    # the floor up to here (a floor-standing solid's foot, or the void): each pixel
                    # looks up the floor material of the cell where its ray meets the floor
                    te_end = -ch / tin
                    while lo < hi and pix_te[lo] <= te_end:
                        if not (floating and mask[n, lo - base] != 0):
                            t = pix_tfloor[lo]
                            px = x0 + dx * t
                            pz = z0 + dz * t
                            fj = int(px / c)
                            fi = int(pz / c)
                            fj = 0 if fj < 0 else (nx - 1 if fj >= nx else fj)
                            fi = 0 if fi < 0 else (nz - 1 if fi >= nz else fi)
                            fm = floor_mat[off + fi * nx + fj]
                            s16 = pix_floor_s16[lo]       # shade * 256 (<= 256: no clamping)
                            fp = pattern[fm]
                            p = pix[lo]
                            q3 = (nP + p) * 3
                            if fp != 0 and _pick(fp, pz, px, period):
                                rgb[q3] = np.uint8((np.int32(rgb2u[fm, 0]) * s16 + 128) >> 8)
                                rgb[q3 + 1] = np.uint8((np.int32(rgb2u[fm, 1]) * s16 + 128) >> 8)
                                rgb[q3 + 2] = np.uint8((np.int32(rgb2u[fm, 2]) * s16 + 128) >> 8)
                            else:
                                rgb[q3] = np.uint8((np.int32(rgb1u[fm, 0]) * s16 + 128) >> 8)
                                rgb[q3 + 1] = np.uint8((np.int32(rgb1u[fm, 1]) * s16 + 128) >> 8)
                                rgb[q3 + 2] = np.uint8((np.int32(rgb1u[fm, 2]) * s16 + 128) >> 8)
                            if want_depth:
                                depth[nP + p] = t * pix_inv_hn[lo]
                        lo += 1
                full = event == 2
                if event == 1:
                    m = mat[ci]
                    pat = pattern[m]
                    te_face_lo = (bt - ch) / tin
                    te_face_hi = (tp - ch) / tin
                    # most solid cells met are hidden behind a nearer face of the same solid (the
                    # bottom front is already above this face's top): no colours needed for those
                    a_r = a_g = a_b = b_r = b_g = b_b = np.uint8(0)
                    vband = 0
                    u_face = 0.0
                    if bt > 1e-6 or (lo < hi and pix_te[lo] <= te_face_hi):
                        fshade = (FACE_X_SHADE if side == 0 else FACE_Z_SHADE) / (1.0 + shade_k * tin)
                        # the front face has one shade: its two colours as bytes
                        a_r = _u8(rgb1[m, 0] * fshade)
                        a_g = _u8(rgb1[m, 1] * fshade)
                        a_b = _u8(rgb1[m, 2] * fshade)
                        b_r = _u8(rgb2[m, 0] * fshade)
                        b_g = _u8(rgb2[m, 1] * fshade)
                        b_b = _u8(rgb2[m, 2] * fshade)
                        u_face = (z0 + dz * tin) if side == 0 else (x0 + dx * tin)
                        vband = _band(u_face, period)
                    if bt <= 1e-6:
                        # floor-standing: the face extends the bottom front
                        if pat == 0 or pat == 2:
                            # one colour for the whole face span
                            sel = 0 if pat == 0 else vband
                            c_r = b_r if sel else a_r
                            c_g = b_g if sel else a_g
                            c_b = b_b if sel else a_b
                            if not floating and lo < hi and pix_te[lo] <= te_face_hi:
                                # recorded, filled after the march
                                L = lo                        # first pixel with te > te_face_hi
                                R = hi
                                while L < R:
                                    mid = (L + R) >> 1
                                    if pix_te[mid] <= te_face_hi:
                                        L = mid + 1
                                    else:
                                        R = mid
                                if L > lo:
                                    span_k0[ns] = lo
                                    span_k1[ns] = L
                                    span_rgb[ns] = np.int64(c_r) | (np.int64(c_g) << 8) | (np.int64(c_b) << 16)
                                    span_t[ns] = tin
                                    ns += 1
                                    lo = L
                            dfac = tin
                            while lo < hi and pix_te[lo] <= te_face_hi:
                                if not (floating and mask[n, lo - base] != 0):
                                    p = pix[lo]
                                    q3 = (nP + p) * 3
                                    rgb[q3] = c_r
                                    rgb[q3 + 1] = c_g
                                    rgb[q3 + 2] = c_b
                                    if want_depth:
                                        depth[nP + p] = dfac * pix_inv_hn[lo]
                                lo += 1
                        else:
                            while lo < hi and pix_te[lo] <= te_face_hi:
                                if not (floating and mask[n, lo - base] != 0):
                                    p = pix[lo]
                                    q3 = (nP + p) * 3
                                    sel = _band(ch + pix_te[lo] * tin, period)
                                    if pat == 3:
                                        sel ^= vband
                                    if sel:
                                        rgb[q3] = b_r
                                        rgb[q3 + 1] = b_g
                                        rgb[q3 + 2] = b_b
                                    else:
                                        rgb[q3] = a_r
                                        rgb[q3 + 1] = a_g
                                        rgb[q3 + 2] = a_b
                                    if want_depth:
                                        depth[nP + p] = tin * pix_inv_hn[lo]
                                lo += 1
                        if tp < ch:
                            # its top, seen from above, up to the far edge
                            te_top = (tp - ch) / t_out
                            while lo < hi and pix_te[lo] <= te_top:
                                if not (floating and mask[n, lo - base] != 0):
                                    p = pix[lo]
                                    q3 = (nP + p) * 3
                                    t = (tp - ch) * pix_inv_te[lo]
                                    s = TOP_SHADE / (1.0 + shade_k * t)
                                    px = x0 + dx * t
                                    pz = z0 + dz * t
                                    if pat != 0 and _pick(pat, pz, px, period):
                                        rgb[q3] = _u8(rgb2[m, 0] * s)
                                        rgb[q3 + 1] = _u8(rgb2[m, 1] * s)
                                        rgb[q3 + 2] = _u8(rgb2[m, 2] * s)
                                    else:
                                        rgb[q3] = _u8(rgb1[m, 0] * s)
                                        rgb[q3 + 1] = _u8(rgb1[m, 1] * s)
                                        rgb[q3 + 2] = _u8(rgb1[m, 2] * s)
                                    if want_depth:
                                        depth[nP + p] = t * pix_inv_hn[lo]
                                lo += 1
                        elif tp >= wh - 1e-6:
                            full = True     # reaches the ceiling: nothing behind it is visible
                    else:
                        # raised solid: a floating span [underside or face bottom, top or face top]
                        a = te_face_lo
                        b = te_face_hi
                        if tp < ch:
                            b = (tp - ch) / t_out
                        if bt > ch:
                            a = (bt - ch) / t_out
                        L = lo
                        R = hi
                        while L < R:                      # first pixel with te >= a
                            mid = (L + R) >> 1
                            if pix_te[mid] < a:
                                L = mid + 1
                            else:
                                R = mid
                        k = L
                        while k < hi and pix_te[k] <= b:
                            if not (floating and mask[n, k - base] != 0):
                                p = pix[k]
                                q3 = (nP + p) * 3
                                te = pix_te[k]
                                if te < te_face_lo or te > te_face_hi:
                                    # underside (bottom above the eye) or top (below the eye)
                                    t = ((bt if te < te_face_lo else tp) - ch) * pix_inv_te[k]
                                    s = (UNDER_SHADE if te < te_face_lo else TOP_SHADE) / (1.0 + shade_k * t)
                                    px = x0 + dx * t
                                    pz = z0 + dz * t
                                    if pat != 0 and _pick(pat, pz, px, period):
                                        rgb[q3] = _u8(rgb2[m, 0] * s)
                                        rgb[q3 + 1] = _u8(rgb2[m, 1] * s)
                                        rgb[q3 + 2] = _u8(rgb2[m, 2] * s)
                                    else:
                                        rgb[q3] = _u8(rgb1[m, 0] * s)
                                        rgb[q3 + 1] = _u8(rgb1[m, 1] * s)
                                        rgb[q3 + 2] = _u8(rgb1[m, 2] * s)
                                else:
                                    t = tin
                                    if _pick(pat, ch + te * tin, u_face, period):
                                        rgb[q3] = b_r
                                        rgb[q3 + 1] = b_g
                                        rgb[q3 + 2] = b_b
                                    else:
                                        rgb[q3] = a_r
                                        rgb[q3 + 1] = a_g
                                        rgb[q3 + 2] = a_b
                                if want_depth:
                                    depth[nP + p] = t * pix_inv_hn[k]
                                mask[n, k - base] = 1
                            k += 1
                        floating = True
                if full:
                    # a full-height solid or the void: the ceiling down to here, the void between
                    te_end = ceil_h / tin
                    if not floating and hi > lo and pix_te[hi - 1] > te_end:
                        L = lo                                # first pixel with te > te_end
                        R = hi
                        while L < R:
                            mid = (L + R) >> 1
                            if pix_te[mid] <= te_end:
                                L = mid + 1
                            else:
                                R = mid
                        if L < hi:
                            span_k0[ns] = L
                            span_k1[ns] = hi
                            span_rgb[ns] = -1
                            span_t[ns] = ceil_h
                            ns += 1
                            hi = L
                    while hi > lo and pix_te[hi - 1] > te_end:
                        k = hi - 1
                        if not (floating and mask[n, k - base] != 0):
                            p = pix[k]
                            q3 = (nP + p) * 3
                            k3 = 3 * k
                            rgb[q3] = pix_ceil_rgb[k3]      # precomputed (reference ceiling height)
                            rgb[q3 + 1] = pix_ceil_rgb[k3 + 1]
                            rgb[q3 + 2] = pix_ceil_rgb[k3 + 2]
                            if want_depth:
                                depth[nP + p] = ceil_h * pix_inv_te[k] * pix_inv_hn[k]
                        hi -= 1
                    break
                if lo >= hi:
                    break
            # next cell
            t_in = t_out
            side = nside
            if nside == 0:
                j, tmx = step_x(j, sj, tmx, tdx)
            else:
                i, tmz = step_z(i, si, tmz, tdz)
        # the recorded spans
        for q in range(ns):
            a = span_k0[q]
            b = span_k1[q]
            cc = span_rgb[q]
            if cc >= 0:
                c_r = np.uint8(cc & 255)
                c_g = np.uint8((cc >> 8) & 255)
                c_b = np.uint8(cc >> 16)
                for k in range(a, b):
                    q3 = (nP + pix[k]) * 3
                    rgb[q3] = c_r
                    rgb[q3 + 1] = c_g
                    rgb[q3 + 2] = c_b
                if want_depth:
                    tq = span_t[q]
                    for k in range(a, b):
                        depth[nP + pix[k]] = tq * pix_inv_hn[k]
            else:
                for k in range(a, b):
                    q3 = (nP + pix[k]) * 3
                    k3 = 3 * k
                    rgb[q3] = pix_ceil_rgb[k3]
                    rgb[q3 + 1] = pix_ceil_rgb[k3 + 1]
                    rgb[q3 + 2] = pix_ceil_rgb[k3 + 2]
                if want_depth:
                    tq = span_t[q]
                    for k in range(a, b):
                        depth[nP + pix[k]] = tq * pix_inv_te[k] * pix_inv_hn[k]
        # pixels left between the fronts (the void; normally none)
        for k in range(lo, hi):
            if not (floating and mask[n, k - base] != 0):
                p = pix[k]
                q3 = (nP + p) * 3
                rgb[q3] = _u8(void_rgb[0])
                rgb[q3 + 1] = _u8(void_rgb[1])
                rgb[q3 + 2] = _u8(void_rgb[2])
                if want_depth:
                    depth[nP + p] = MAX_DEPTH
        if floating:
            for k in range(k0, k1):
                mask[n, k - base] = 0




@nb.njit(cache=True, parallel=True)
def render_flat(kind, top, bottom, mat, floor_mat, rgb1, rgb2, rgb1u, rgb2u, pattern, home_off, home_nz, home_nx, home_cell,
                home_wall, env_home, env_x, env_z, env_sin, env_cos, env_table, cam_h, tab_fan_off, fan_sin, fan_cos,
                fan_ptr, pix, pix_te, pix_inv_te, pix_inv_hn, pix_tfloor, pix_floor_s16, pix_ceil_rgb, max_fans, rgb, depth,
                want_depth, mask, active, ceil_rgb, void_rgb, shade_k, period):
    """Render N envs in one call (see the module doc for the method).

    Homes: the :class:`HomeAtlas` arrays; envs: env_home/env_table int64 [N], env_x/env_z and the
    sine/cosine of the heading env_sin/env_cos float64 [N], active bool [N] (inactive envs get black
    frames); tables: the concatenated :class:`CameraTable` arrays (+ per-pixel 1/tan(elevation),
    floor distance and floor shade). Writes rgb uint8 [N*H*W*3] (flat) and depth float32 [N*H*W]
    (if want_depth). ``mask`` uint8 [N, H*W] marks pixels drawn by floating spans; it must be all
    zero on entry and is left all zero.

    Floor and ceiling pixels are drawn lazily, when a floor-standing solid's face (or the void)
    bounds them, so the march through empty floor cells does no pixel work. Parallel over envs
    (:func:`_render_env` draws all fans of one env; within it nothing takes an array argument,
    as numba reference-counts arrays on every call).
    """
    N = env_x.shape[0]
    P = rgb.shape[0] // (3 * N) if N > 0 else 0
    # one task per env: the per-env function receives its arrays once (numba reference-counts
    # array arguments on every call, so calling per fan would cost more than it saves).
    # (Renderer.render_arrays calls this with a parallel chunk size of 1: dynamic scheduling.)
    for n in nb.prange(N):
        # np.int64(n): numba types the parallel loop's index uint64 in the gufunc it builds and int64 before;
        # without the cast the large per-env function is compiled for both (~7 s more of a cold compile)
        _render_env(np.int64(n), P, kind, top, bottom, mat, floor_mat, rgb1, rgb2, rgb1u, rgb2u, pattern, home_off,
                    home_nz, home_nx, home_cell, home_wall, env_home, env_x, env_z, env_sin, env_cos, env_table, cam_h,
                    tab_fan_off, fan_sin, fan_cos, fan_ptr, pix, pix_te, pix_inv_te, pix_inv_hn, pix_tfloor,
                    pix_floor_s16, pix_ceil_rgb, max_fans, rgb, depth, want_depth, mask, active, ceil_rgb, void_rgb,
                    shade_k, period)


# ============================================================================ which object each pixel shows
LABEL_NUDGE = 2e-3             # metres past the depth surface along the ray: into the solid that was hit


@nb.njit(cache=True, parallel=True)
def pixel_objects_flat(kind, top, bottom, obj, home_off, home_nz, home_nx, home_cell, env_home, env_x, env_z, env_sin,
                       env_cos, env_table, cam_h, tab_fan_off, fan_sin, fan_cos, fan_ptr, pix, pix_te, pix_inv_hn, depth,
                       out):
    """The object each pixel shows, from its depth, with the renderer's own rays: pixel ``pix[k]`` of
    fan f lies along the fan's azimuth at horizontal distance ``depth / pix_inv_hn[k]`` and height
    ``cam_h + distance * pix_te[k]``; that point is moved ``LABEL_NUDGE`` further along the ray (into
    the solid the ray hit), and the cell there gives ``obj`` (``Home.object_index``) if it is an
    OBJECT cell whose solid spans the point's height (within 1 cm), else -1 (floor, ceiling, walls,
    furniture, void). Writes int32 ``out`` [N*P]."""
    N = env_x.shape[0]
    P = out.shape[0] // N if N > 0 else 0
    for n in nb.prange(N):
        h = env_home[n]
        off = home_off[h]
        nz = home_nz[h]
        nx = home_nx[h]
        c = home_cell[h]
        sth = env_sin[n]
        cth = env_cos[n]
        tb = env_table[n]
        for f in range(tab_fan_off[tb], tab_fan_off[tb + 1]):
            sa = fan_sin[f]
            ca = fan_cos[f]
            dx = -sth * ca + cth * sa
            dz = -cth * ca - sth * sa
            for k in range(fan_ptr[f], fan_ptr[f + 1]):
                p = pix[k]
                d = depth[n * P + p]
                out[n * P + p] = -1
                if d >= 0.999 * MAX_DEPTH or d <= 0.0:
                    continue
                te = pix_te[k]
                t = d / pix_inv_hn[k] + LABEL_NUDGE / math.sqrt(1.0 + te * te)
                px = env_x[n] + t * dx
                pz = env_z[n] + t * dz
                py = cam_h + t * te
                j = int(math.floor(px / c))
                i = int(math.floor(pz / c))
                if i < 0 or j < 0 or i >= nz or j >= nx:
                    continue
                ci = off + i * nx + j
                if kind[ci] == OBJECT and bottom[ci] - 0.01 <= py and py <= top[ci] + 0.01:
                    out[n * P + p] = obj[ci]


# ============================================================================ public API
class Renderer:
    """Batched egocentric renderer for a :class:`SimConfig` (image size, hfov, camera height, depth).

    ``render(homes, states)`` -> uint8 [N, H, W, 3] (and float32 [N, H, W] depth when
    ``config.depth``), one numba call for all N views; homes are packed once into a
    :class:`HomeAtlas` (kept alive by the renderer) and camera tables built once per tilt value.
    Deterministic: the same homes and states give identical frames.
    """

    def __init__(self, config: SimConfig = SimConfig()):
        self.config = config
        self.atlas = HomeAtlas()
        self.tables = _TableSet(int(config.width), int(config.height), float(config.hfov), float(config.camera_height))
        self._bufs: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._ceil = np.array(CEILING_RGB, np.float64) * 255.0
        self._void = np.array(VOID_RGB, np.float64) * 255.0

    def _buffers(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        b = self._bufs.get(n)
        if b is None:
            hw = self.config.height * self.config.width
            b = (np.zeros(n * hw * 3, np.uint8), np.zeros(n * hw if self.config.depth else 1, np.float32),
                 np.zeros((n, hw), np.uint8))
            self._bufs = {n: b}
        return b

    def render_arrays(self, env_home: np.ndarray, x: np.ndarray, z: np.ndarray, heading: np.ndarray,
                      tilt: np.ndarray, active: np.ndarray | None = None, copy: bool = True):
        """Render from packed state arrays: env_home int64 [N] (indices into ``self.atlas``),
        x/z/heading/tilt float64 [N]; active bool [N] (inactive: black). Returns rgb uint8 [N,H,W,3]
        (and depth float32 [N,H,W] if config.depth): new arrays, rendered into directly; copy=False
        renders into reused buffers and returns views of them (overwritten by the next call)."""
        cfg = self.config
        n = int(len(x))
        tab = self.tables.indices(np.asarray(tilt, np.float64))
        rgb, depth, filled = self._buffers(n)
        if copy:
            # render straight into fresh arrays (every pixel is written) instead of copying reused ones
            rgb = np.empty_like(rgb)
            if cfg.depth:
                depth = np.empty_like(depth)
        if active is None:
            active = np.ones(n, np.bool_)
        a = self.atlas
        (fan_off, fan_sin, fan_cos, fan_ptr, pix, pix_te, pix_inv_te, pix_inv_hn, tfloor, floor_s16,
         ceil_px) = self.tables.arrays
        # envs are handed to the threads one at a time (dynamic scheduling): frames differ in cost (a
        # wall close ahead is cheap, a long view is not), and static halves of the batch left one
        # thread idle for a few % of the call. (Set here, not in the kernel: a kernel that sets it
        # cannot be cached.)
        old_chunk = nb.set_parallel_chunksize(1)
        try:
            render_flat(a.kind, a.top, a.bottom, a.mat, a.floor_mat, a.rgb1, a.rgb2, a.rgb1u, a.rgb2u, a.pattern,
                        a.off, a.nz, a.nx, a.cell, a.wall_h, np.asarray(env_home, np.int64), np.asarray(x, np.float64),
                        np.asarray(z, np.float64), np.sin(np.asarray(heading, np.float64)),
                        np.cos(np.asarray(heading, np.float64)), tab, float(cfg.camera_height),
                        fan_off, fan_sin, fan_cos, fan_ptr, pix, pix_te, pix_inv_te, pix_inv_hn, tfloor, floor_s16,
                        ceil_px, int(self.tables.max_fans), rgb, depth, bool(cfg.depth), filled,
                        np.asarray(active, np.bool_), self._ceil, self._void, SHADE_PER_M, PATTERN_PERIOD)
        finally:
            nb.set_parallel_chunksize(old_chunk)
        out = rgb.reshape(n, cfg.height, cfg.width, 3)
        if cfg.depth:
            return out, depth.reshape(n, cfg.height, cfg.width)
        return out

    def render_labels(self, env_home: np.ndarray, x: np.ndarray, z: np.ndarray, heading: np.ndarray,
                      tilt: np.ndarray):
        """Frames and which object each pixel shows: (rgb uint8 [N, H, W, 3], depth float32 [N, H, W],
        object int32 [N, H, W]); ``object`` is the index into the env's ``Home.objects`` of the goal
        object seen at that pixel, -1 where none is (see :func:`pixel_objects_flat`). Needs a renderer
        built with ``SimConfig(depth=True)``."""
        cfg = self.config
        if not cfg.depth:
            raise ValueError("render_labels needs the depth image: build the Renderer with SimConfig(depth=True), "
                             f"got depth={cfg.depth}")
        rgb, depth = self.render_arrays(env_home, x, z, heading, tilt)
        n = int(len(x))
        tab = self.tables.indices(np.asarray(tilt, np.float64))
        fan_off, fan_sin, fan_cos, fan_ptr, pix, pix_te, _, pix_inv_hn = self.tables.arrays[:8]
        out = np.empty(n * cfg.height * cfg.width, np.int32)
        a = self.atlas
        hd = np.asarray(heading, np.float64)
        pixel_objects_flat(a.kind, a.top, a.bottom, a.obj, a.off, a.nz, a.nx, a.cell, np.asarray(env_home, np.int64),
                           np.asarray(x, np.float64), np.asarray(z, np.float64), np.sin(hd), np.cos(hd), tab,
                           float(cfg.camera_height), fan_off, fan_sin, fan_cos, fan_ptr, pix, pix_te, pix_inv_hn,
                           np.ascontiguousarray(depth.reshape(-1)), out)
        return rgb, depth, out.reshape(n, cfg.height, cfg.width)

    def render(self, homes, states):
        """homes: list[Home] [N]; states: list[AgentState] [N] -> uint8 [N, H, W, 3]
        (+ float32 [N, H, W] depth when ``config.depth``)."""
        if len(homes) != len(states):
            raise ValueError(f"need one state per home, got {len(homes)} homes and {len(states)} states")
        idx = self.atlas.indices(homes)
        x = np.array([s.x for s in states], np.float64)
        z = np.array([s.z for s in states], np.float64)
        hd = np.array([s.heading for s in states], np.float64)
        tl = np.array([s.tilt for s in states], np.float64)
        return self.render_arrays(idx, x, z, hd, tl)


__all__ = ["Renderer", "HomeAtlas", "CameraTable", "camera_table", "render_flat", "pixel_objects_flat", "floor_materials",
           "WALL"]

"""Top-down map of a home for trajectory figures.

    render_topdown(home, paths=(), start=None, goals=(), view_points=(), ends=(), scale=4) -> uint8 [H, W, 3]

H = nz * scale, W = nx * scale (one cell = ``scale`` pixels; z grows downwards, x to the right, as
in the grid). Floors take their room's floor colour (lightened), walls are dark, furniture grey,
goal objects their own colour; the navigable area is tinted slightly brighter. Overlays: paths
(polylines of [P, 2] (x, z) points, each with an RGB colour), the start (circle + heading tick when
``start`` is (x, z, heading)), goal objects (``goals``: ObjectInstance or indices into
``home.objects``, outlined in red), view points (ViewPoint, (x, y, z) or (x, z); small blue
dots) and episode ends (crosses).
Save with ``PIL.Image.fromarray(img).save(path)``.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from PIL import Image, ImageDraw

from lanav.sim.types import FLOOR, FURNITURE, OBJECT, OUTSIDE, WALL, Home, ObjectInstance

_WALL = np.array([60, 60, 66], np.float32)
_OUTSIDE = np.array([245, 245, 245], np.float32)
_FURN = np.array([150, 150, 150], np.float32)


def base_map(home: Home, scale: int = 4) -> np.ndarray:
    """uint8 [nz*scale, nx*scale, 3]: the home's cells coloured by kind / material."""
    pal = np.clip(np.asarray(home.palette, np.float32), 0, 1) * 255
    img = np.empty(home.cells.shape + (3,), np.float32)
    kinds = home.cells
    mat = np.clip(home.material.astype(np.int64), 0, len(pal) - 1)
    floor = kinds == FLOOR
    img[floor] = 0.55 * pal[mat[floor]] + 0.45 * 255          # lightened floor colour
    img[floor & home.navigable] = np.minimum(img[floor & home.navigable] * 1.06 + 6, 255)
    img[floor & ~home.navigable] *= 0.9
    img[kinds == WALL] = _WALL
    img[kinds == OUTSIDE] = _OUTSIDE
    furn = kinds == FURNITURE
    img[furn] = 0.5 * _FURN + 0.5 * pal[mat[furn]]
    obj = kinds == OBJECT
    img[obj] = pal[mat[obj]]
    img = np.clip(img, 0, 255).astype(np.uint8)
    return np.repeat(np.repeat(img, scale, axis=0), scale, axis=1)


def _xz(p) -> tuple[float, float]:
    """(x, z) of a ViewPoint, an (x, y, z) position or an (x, z) pair."""
    if hasattr(p, "position"):
        p = p.position
    p = [float(v) for v in p]
    if len(p) == 3:
        return p[0], p[2]
    if len(p) == 2:
        return p[0], p[1]
    raise ValueError(f"expected an (x, z) or (x, y, z) point, got {p}")


def render_topdown(home: Home, paths: Sequence[tuple[np.ndarray, tuple[int, int, int]]] = (),
                   start=None, goals: Sequence = (), view_points: Sequence = (), ends: Sequence = (),
                   scale: int = 4) -> np.ndarray:
    """See the module docstring. Points are (x, z) metres (a third value in ``start`` is the
    heading in radians; habitat convention: forward = (-sin h, -cos h)). Returns uint8 [H, W, 3]."""
    if scale < 1:
        raise ValueError(f"scale must be >= 1, got {scale}")
    im = Image.fromarray(base_map(home, scale))
    dr = ImageDraw.Draw(im)
    px = scale / home.cell_size                    # pixels per metre

    def P(x: float, z: float) -> tuple[float, float]:
        return float(x) * px, float(z) * px

    for g in goals:
        o: ObjectInstance = home.objects[int(g)] if not isinstance(g, ObjectInstance) else g
        (cx, cz), (sx, sz) = o.center, o.footprint
        dr.rectangle([P(cx - sx / 2 - 0.05, cz - sz / 2 - 0.05), P(cx + sx / 2 + 0.05, cz + sz / 2 + 0.05)],
                     outline=(220, 30, 30), width=max(1, scale // 2))
    rv = max(1.0, 0.05 * px)
    for v in view_points:
        x, z = _xz(v)
        dr.ellipse([P(x, z)[0] - rv, P(x, z)[1] - rv, P(x, z)[0] + rv, P(x, z)[1] + rv], fill=(40, 90, 230))
    for pts, rgb in paths:
        pts = np.asarray(pts, np.float64).reshape(-1, 2)
        if len(pts) >= 2:
            dr.line([P(x, z) for x, z in pts], fill=tuple(int(c) for c in rgb), width=max(1, scale // 2))
    if start is not None:
        sx, sz = P(start[0], start[1])
        r = max(2.0, 0.2 * px)
        dr.ellipse([sx - r, sz - r, sx + r, sz + r], outline=(20, 160, 40), width=max(1, scale // 2))
        if len(start) >= 3:
            h = float(start[2])
            dr.line([(sx, sz), (sx - 2 * r * math.sin(h), sz - 2 * r * math.cos(h))], fill=(20, 160, 40),
                    width=max(1, scale // 2))
    for e in ends:
        ex, ez = P(e[0], e[1])
        r = max(2.0, 0.15 * px)
        dr.line([(ex - r, ez - r), (ex + r, ez + r)], fill=(200, 0, 160), width=max(1, scale // 2))
        dr.line([(ex - r, ez + r), (ex + r, ez - r)], fill=(200, 0, 160), width=max(1, scale // 2))
    return np.asarray(im, np.uint8)

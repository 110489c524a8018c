"""Speed and accuracy benchmark of the world module (homes, geodesics).

    python -m lanav.sim.homes.benchmark [--homes 20] [--out world_bench.json]

Prints a table and writes JSON: home generation time per style (with a typical object list from
``lanav.sim.episodes.object_specs`` when available), distance-field time on an open 300 x 300 grid
and on generated homes (targets: 40 points near one object), per-call times of sample_field,
next_waypoint and line_of_sight, and the open-space geodesic / straight-line ratio.
Single-threaded by nature (numba kernels are serial); numba compilation is excluded (warm-up).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from lanav.sim import geodesic as G
from lanav.sim.homes import STYLES, generate_home
from lanav.sim.homes.raster import home_from_cells
from lanav.sim.types import WALL


def _specs(seed: int):
    try:
        from lanav.sim.episodes import object_specs
    except ImportError:      # the data module is optional here
        return []
    return object_specs("train", seed)


def _timeit(fn, n: int) -> float:
    """Median seconds per call over n calls."""
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def run(num_homes: int = 20) -> dict:
    out: dict = {"homes": {}, "geodesic": {}}
    generate_home("default", 0)              # warm-up: numba compilation / cache load
    for style in STYLES:
        ts, rooms, objs, sizes, geo, cells_n = [], [], [], [], [], []
        for seed in range(num_homes):
            specs = _specs(seed)
            t = time.perf_counter()
            h = generate_home(style, seed, specs)
            ts.append(time.perf_counter() - t)
            rooms.append(len(h.rooms))
            objs.append(len(h.objects))
            sizes.append(max(h.size_m))
            if h.objects:
                o = h.objects[0]
                ii, jj = np.nonzero(h.navigable)
                c = np.stack([(jj + 0.5) * h.cell_size, (ii + 0.5) * h.cell_size], 1)
                near = np.argsort(np.linalg.norm(c - np.array(o.center), axis=1))[:40]
                targets = c[near]
                geo.append(_timeit(lambda: G.distance_field(h, targets), 3))
            cells_n.append(h.shape[0] * h.shape[1])
        out["homes"][style] = {
            "generate_s_median": float(np.median(ts)), "generate_s_max": float(np.max(ts)),
            "rooms_mean": float(np.mean(rooms)), "objects_mean": float(np.mean(objs)),
            "size_m_mean": float(np.mean(sizes)),
            "distance_field_ms_median": 1000 * float(np.median(geo)) if geo else None,
            "grid_cells_mean": float(np.mean(cells_n)),
        }
    # open 300 x 300 grid
    cells = np.zeros((300, 300), np.uint8)
    cells[0], cells[-1], cells[:, 0], cells[:, -1] = WALL, WALL, WALL, WALL
    home = home_from_cells(cells)
    t = np.array([[15.03, 15.07]])
    G.distance_field(home, t)
    for r in (1, 2, 3):
        f = G.distance_field(home, t, neighbourhood_radius=r)
        ii, jj = np.nonzero(home.navigable)
        e = np.hypot((jj + 0.5) * 0.1 - t[0, 0], (ii + 0.5) * 0.1 - t[0, 1])
        m = e > 1.0
        ratio = np.asarray(f)[ii, jj][m] / e[m]
        out["geodesic"][f"moves_{len(G.neighbourhood(r)[0])}"] = {
            "field_300x300_ms": 1000 * _timeit(lambda: G.distance_field(home, t, neighbourhood_radius=r), 5),
            "ratio_max": float(ratio.max()), "ratio_mean": float(ratio.mean()),
        }
    f = G.distance_field(home, t)
    rng = np.random.default_rng(0)
    pts = rng.uniform(1, 29, (200, 2))
    out["geodesic"]["sample_field_us"] = 1e6 * _timeit(lambda: [G.sample_field(home, f, p) for p in pts], 3) / len(pts)
    out["geodesic"]["next_waypoint_us"] = 1e6 * _timeit(lambda: [G.next_waypoint(home, f, p) for p in pts], 3) / len(pts)
    out["geodesic"]["line_of_sight_us"] = 1e6 * _timeit(
        lambda: [G.line_of_sight(home, p, p * 0.5 + 3.0) for p in pts], 3) / len(pts)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--homes", type=int, default=20, help="homes per style")
    ap.add_argument("--out", default=None, help="write the results as JSON here")
    args = ap.parse_args(argv)
    res = run(args.homes)
    print(f"{'style':8s} {'gen median s':>12s} {'gen max s':>10s} {'rooms':>6s} {'objects':>8s} {'size m':>7s} {'field ms':>9s}")
    for style, r in res["homes"].items():
        fm = r["distance_field_ms_median"]
        print(f"{style:8s} {r['generate_s_median']:12.3f} {r['generate_s_max']:10.3f} {r['rooms_mean']:6.1f} "
              f"{r['objects_mean']:8.1f} {r['size_m_mean']:7.1f} {fm if fm is not None else float('nan'):9.2f}")
    print(f"{'moves':>6s} {'300x300 field ms':>17s} {'max ratio':>10s} {'mean ratio':>11s}")
    for k, r in res["geodesic"].items():
        if k.startswith("moves_"):
            print(f"{k[6:]:>6s} {r['field_300x300_ms']:17.2f} {r['ratio_max']:10.4f} {r['ratio_mean']:11.4f}")
    g = res["geodesic"]
    print(f"sample_field {g['sample_field_us']:.1f} us, next_waypoint {g['next_waypoint_us']:.1f} us, "
          f"line_of_sight {g['line_of_sight_us']:.1f} us per call")
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(res, fh, indent=2)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Cold start: what a fresh clone pays for compiling its numba kernels, cold cache vs warm, side by side.

    python benchmarks/bench_cold_start.py                                   # this checkout, 2 rounds
    python benchmarks/bench_cold_start.py --src OLD/src NEW/src --rounds 2  # two source trees, alternated

Each round runs, per source tree, a short ``lanav train --preset cpu`` (3 DAgger + 6 PPO updates, no final
evaluation) in a fresh interpreter with an empty ``NUMBA_CACHE_DIR`` (every kernel compiled at first use), then
the same again with the cache it just wrote (every kernel loaded). The dataset and the inductor cache are the
caller's (``$LANAV_CACHE``, ``$TORCHINDUCTOR_CACHE_DIR``): warm them once first, or their first use lands in the
first cold run. Reported: the training wall and CPU time each run prints, and cold - warm (the compile
overhead). Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
from pathlib import Path

TRAIN = ["-m", "lanav.cli", "train", "--preset", "cpu", "dagger.total_steps=3072", "ppo.total_steps=6144"]
_TIMES = re.compile(r"training wall time (\d+(?:\.\d+)?)s \(process CPU time (\d+(?:\.\d+)?)s\)")


def parse_train_times(output: str) -> tuple[float, float]:
    """(wall, cpu) seconds from ``lanav train``'s "training wall time ..s (process CPU time ..s)" line."""
    m = _TIMES.search(output)
    if m is None:
        tail = output.strip().splitlines()[-5:]
        raise RuntimeError("lanav train printed no 'training wall time ...s (process CPU time ...s)' line; "
                           f"its last lines: {tail}")
    return float(m.group(1)), float(m.group(2))


def run_train(src: str | None, numba_dir: Path, out_dir: Path, runner=subprocess.run) -> tuple[float, float]:
    """One short training run in a fresh interpreter, numba's cache in ``numba_dir``; ``src`` on PYTHONPATH
    (None: the installed lanav)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(numba_dir))
    if src is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(Path(src).resolve()), env.get("PYTHONPATH", "")])
    cmd = [sys.executable, *TRAIN, f"out_dir={out_dir}", "--no-final-eval"]
    res = runner(cmd, env=env, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed (exit {res.returncode}): {res.stderr.strip()[-2000:]}")
    return parse_train_times(res.stdout + res.stderr)


def measure(srcs: list[str | None], rounds: int, runner=subprocess.run) -> list[dict]:
    rows = []
    for r in range(rounds):
        for src in srcs:
            with tempfile.TemporaryDirectory() as d:
                d = Path(d)
                cold = run_train(src, d / "numba", d / "cold", runner)
                warm = run_train(src, d / "numba", d / "warm", runner)
            load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
            rows.append({"round": r + 1, "src": src or "installed", "cold_wall_s": cold[0], "cold_cpu_s": cold[1],
                         "warm_wall_s": warm[0], "warm_cpu_s": warm[1], "overhead_wall_s": cold[0] - warm[0],
                         "overhead_cpu_s": cold[1] - warm[1], "load_1min": load})
            print_table(rows[-1:], header=len(rows) == 1)
    return rows


def print_table(rows: list[dict], header: bool = True) -> None:
    cols = ["round", "cold wall", "warm wall", "overhead", "cold cpu", "warm cpu", "load", "src"]
    if header:
        print(" ".join(f"{c:>10}" for c in cols))
    for r in rows:
        vals = [r["round"], f"{r['cold_wall_s']:.0f}s", f"{r['warm_wall_s']:.0f}s", f"{r['overhead_wall_s']:.0f}s",
                f"{r['cold_cpu_s']:.0f}s", f"{r['warm_cpu_s']:.0f}s", f"{r['load_1min']:.1f}", r["src"]]
        print(" ".join(f"{v:>10}" for v in vals), flush=True)


def main(argv=None, runner=subprocess.run) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--src", nargs="+", default=[None], help="source trees (folders holding lanav/) to alternate; "
                                                             "default: the installed lanav")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--json", default="benchmarks/bench_cold_start.json")
    args = ap.parse_args(argv)
    if args.rounds < 1:
        ap.error(f"--rounds must be >= 1, got {args.rounds}")
    rows = measure(args.src, args.rounds, runner)
    meta = {"processor": platform.processor(), "machine": platform.machine(), "command": " ".join(TRAIN)}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps({"meta": meta, "rows": rows}, indent=2))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

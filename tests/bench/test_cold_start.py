"""benchmarks/bench_cold_start.py: each round runs the training cold then warm in one fresh numba cache folder per
source tree, alternating the trees, and reports cold - warm; a run that fails or prints no timing line is an error
(the real runs, ~1.5 min each, are the benchmark's, not the suite's)."""

import json
import subprocess

import pytest

from tests.bench.loader import load_benchmark



def _bench():
    return load_benchmark("bench_cold_start")


class _FakeTrain:
    """Stands in for subprocess.run: a cold cache folder (not seen before) costs 30 s more than a warm one."""

    def __init__(self, rc=0, line=True):
        self.calls, self.seen, self.rc, self.line = [], set(), rc, line

    def __call__(self, cmd, env, capture_output, text):
        cache = env["NUMBA_CACHE_DIR"]
        wall = 40.0 if cache in self.seen else 70.0
        self.seen.add(cache)
        self.calls.append((cmd, env.get("PYTHONPATH", ""), cache))
        out = (f"training done\ntraining wall time {wall:.0f}s (process CPU time {wall - 1:.0f}s)\n" if self.line
               else "x\n")
        return subprocess.CompletedProcess(cmd, self.rc, stdout=out, stderr="")


def test_rounds_alternate_the_trees_cold_then_warm(tmp_path):
    fake, path = _FakeTrain(), tmp_path / "c.json"
    assert _bench().main(["--src", "a/src", "b/src", "--rounds", "2", "--json", str(path)], runner=fake) == 0
    rows = json.loads(path.read_text())["rows"]
    assert [(r["round"], r["src"]) for r in rows] == [(1, "a/src"), (1, "b/src"), (2, "a/src"), (2, "b/src")]
    assert all(r["cold_wall_s"] == 70 and r["warm_wall_s"] == 40 and r["overhead_wall_s"] == 30 for r in rows)
    assert all(r["overhead_cpu_s"] == 30 for r in rows)
    # two runs per (round, tree) in one cache folder of their own; the tree first on PYTHONPATH
    caches = [c for _, _, c in fake.calls]
    assert len(caches) == 8 and len(set(caches)) == 4 and all(caches[i] == caches[i + 1] for i in range(0, 8, 2))
    assert all([p.split(":")[0].endswith(("a/src", "b/src")[i // 2 % 2]) for i, (_, p, _) in enumerate(fake.calls)])
    assert all("--no-final-eval" in cmd and "--preset" in cmd for cmd, _, _ in fake.calls)


def test_a_failed_or_silent_run_is_an_error(tmp_path):
    with pytest.raises(RuntimeError, match="failed"):
        _bench().main(["--json", str(tmp_path / "x.json")], runner=_FakeTrain(rc=1))
    with pytest.raises(RuntimeError, match="no 'training wall time"):
        _bench().main(["--json", str(tmp_path / "x.json")], runner=_FakeTrain(line=False))
    with pytest.raises(SystemExit):
        _bench().main(["--rounds", "0"], runner=_FakeTrain())

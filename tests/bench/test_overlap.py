"""benchmarks/bench_overlap.py: the fake-env smoke path runs both ways for both stages and writes its rows."""

import json

from tests.bench.loader import load_benchmark



def test_fake_env_smoke_writes_rows(tmp_path):
    mod = load_benchmark("bench_overlap")
    path = tmp_path / "o.json"
    assert mod.main(["--fake-env", "--envs", "4", "--updates", "1", "--json", str(path)]) == 0
    rows = json.loads(path.read_text())["rows"]
    assert [r["stage"] for r in rows] == ["dagger", "ppo"]
    for r in rows:
        assert r["env_steps"] == 4 * 32
        assert r["sequential_steps_per_s"] > 0 and r["overlapped_steps_per_s"] > 0 and r["speedup_wall"] > 0

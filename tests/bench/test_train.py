"""benchmarks/bench_train.py: the fake-env smoke path writes its rows, and the goal-field warm-up
covers every field a training env then needs (so the timed updates see no first-use misses)."""

import json

import numpy as np

from tests.bench.loader import load_benchmark



def _bench():
    return load_benchmark("bench_train")


def test_fake_env_smoke_writes_rows(tmp_path):
    path = tmp_path / "t.json"
    assert _bench().main(["--fake-env", "--cases", "cpu", "--stages", "ppo", "--updates", "1", "--warmup", "0",
                          "--envs", "4", "--compile-act", "off", "--json", str(path)]) == 0
    rows = json.loads(path.read_text())["rows"]
    assert [(r["case"], r["stage"]) for r in rows] == [("cpu", "ppo")]
    assert rows[0]["compile_act"] is False and rows[0]["compiled_act"] is None
    r = rows[0]
    assert r["env_steps"] == r["num_envs"] * r["rollout_length"] and r["steps_per_s"] > 0
    assert abs(sum(r[k] for k in r if k.startswith("share_")) - 1.0) < 1e-9


def test_goal_field_warmup_leaves_no_misses_for_the_run(tmp_path):
    from lanav.sim.dataset import EpisodeDataset, generate_dataset
    from lanav.sim.types import SimConfig
    from lanav.sim.vector_env import GOAL_FIELDS, OVONVectorEnv

    generate_dataset(tmp_path, splits=("train",), sizes={"train": (2, 6)}, seed=3)
    ds = EpisodeDataset(tmp_path, "train")
    w = _bench().warm_goal_fields(ds)
    assert w["fields"] >= 1 and w["seconds"] >= 0
    assert _bench().warm_goal_fields(ds)["fields"] == 0          # all cached now
    before = GOAL_FIELDS.computed
    env = OVONVectorEnv(ds, num_envs=4, config=SimConfig(width=16, height=16, max_steps=5), seed=0)
    env.reset()
    for _ in range(30):                                          # 5-step episodes: several resets per env
        env.step(np.full(4, 1))
    assert GOAL_FIELDS.computed == before


def test_every_case_loads_and_cpu_long_is_the_preset_as_it_is():
    from lanav.config import load_config

    cases = _bench().CASES
    for name, (preset, overrides) in cases.items():
        load_config(preset, overrides)
    preset, overrides = cases["cpu_long"]
    got, want = load_config(preset, overrides), load_config("cpu-long")
    assert got.dagger.init_from is None                      # fresh weights: no curriculum start needed
    for section in ("model", "rollout", "ppo", "sim", "data"):
        assert getattr(got, section) == getattr(want, section), section
    assert (got.dagger.expert, got.dagger.beta_decay, got.dagger.total_steps) == (
        want.dagger.expert, want.dagger.beta_decay, want.dagger.total_steps)

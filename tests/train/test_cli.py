"""``lanav train``: argument handling (fast), and the real end-to-end runs (slow)."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import pytest

from lanav.config import ConfigError, load_config
from lanav.train import cli


def parse(argv):
    p = argparse.ArgumentParser()
    cli.add_arguments(p)
    return p.parse_args(argv)


def test_build_config_applies_backbone_stage_out_and_overrides(tmp_path):
    args = parse(["--preset", "tiny", "--backbone", "transformer", "--stage", "ppo", "--out", str(tmp_path),
                  "model.d_model=24", "dagger.inflection_weight=2.5"])
    cfg = cli.build_config(args)
    assert cfg.model.backbone == "transformer" and cfg.model.d_model == 24
    assert cfg.stages == ["ppo"] and cfg.out_dir == str(tmp_path)
    assert cfg.dagger.inflection_weight == 2.5


@pytest.mark.parametrize("bad, match", [(["model.bogus=1"], "model.bogus"), (["dagger.bogus=1"], "dagger.bogus"),
                                        (["model.d_model=big"], "model.d_model")])
def test_bad_overrides_name_the_key(bad, match):
    with pytest.raises(ConfigError, match=match):
        cli.build_config(parse(["--preset", "tiny", *bad]))


def test_format_table():
    res = {"policy": {"sr": 0.25, "spl": 0.1, "soft_spl": 0.3, "episodes": 4.0},
           "random": {"sr": 0.0, "spl": 0.0, "soft_spl": 0.0, "episodes": 4.0}}
    text = cli.format_table(res, "val_seen")
    assert "trained" in text and "25.0%" in text and "4 episodes" in text


def _run(argv, timeout):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "lanav", "train", *argv], capture_output=True, text=True,
                          timeout=timeout, env=env)


@pytest.mark.slow
def test_tiny_end_to_end_on_the_embedded_benchmark(tmp_path):
    r = _run(["--preset", "tiny", "--out", str(tmp_path), "num_threads=1"], timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads((tmp_path / "final_eval.json").read_text())
    assert set(res["results"]) == {"policy", "random", "expert"}
    assert (tmp_path / "checkpoints" / "latest.json").is_file()


@pytest.mark.slow
def test_main_job_cpu_preset_beats_random(tmp_path):
    """The README's main job: the cpu preset trains WSLA and clearly beats a random policy on val_seen."""
    r = _run(["--preset", "cpu", "--out", str(tmp_path)], timeout=3600)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads((tmp_path / "final_eval.json").read_text())["results"]
    assert res["policy"]["sr"] > res["random"]["sr"] + 0.05, res


@pytest.mark.parametrize("preset", ["cpu", "cpu-long"])
def test_cpu_presets_run_both_stages_end_to_end_in_small(tmp_path, preset):
    """Fast smoke version of the main job and of cpu-long: the preset's own recipe (encoders, expert,
    DAgger then PPO with its schedule) on a few homes and a few updates; the slow test above runs the real one.
    PPO runs past the schedule's actor warm-up (done at 5 x 1,024 env steps), as validate_config requires."""
    small = [f"data.sizes.{s}=[2,4]" for s in ("train", "val_seen", "val_seen_synonyms", "val_unseen")]
    small += ["rollout.num_envs=4", "dagger.total_steps=512", "ppo.total_steps=6144", "eval.episodes=4", "eval.num_envs=4",
              "logging.tensorboard=false", "logging.progress=false", "checkpoint.interval_steps=0"]
    run = tmp_path
    if preset == "cpu-long":
        # the curriculum as the README runs it: the cpu preset's run first, then cpu-long starts from it
        assert load_config("cpu-long").dagger.init_from == "runs/cpu" == load_config("cpu").out_dir
        first = _run(["--preset", "cpu", "--out", str(tmp_path / "cpu"), *small, "rollout.compile_act=false",
                      "--no-final-eval"], timeout=600)   # (the cpu case compiles; not again here)
        assert first.returncode == 0, first.stderr[-3000:]
        missing = _run(["--preset", preset, "--out", str(tmp_path / "x"), *small,
                        f"dagger.init_from={tmp_path / 'nothing'}"], timeout=600)
        assert missing.returncode != 0 and "dagger.init_from" in missing.stderr, missing.stderr[-3000:]
        small.append(f"dagger.init_from={tmp_path / 'cpu'}")
        run = tmp_path / "long"
    r = _run(["--preset", preset, "--out", str(run), *small], timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    if preset == "cpu-long":
        assert "dagger: initialised from" in r.stdout + r.stderr
    assert "acting step: compiled in" in r.stdout + r.stderr     # the presets act through torch.compile
    res = json.loads((run / "final_eval.json").read_text())["results"]
    assert set(res) == {"policy", "random", "expert"} and res["policy"]["episodes"] == 4
    tags = [json.loads(line).get("tag") for line in (run / "log.jsonl").read_text().splitlines()]
    assert "train_dagger" in tags and "train_ppo" in tags

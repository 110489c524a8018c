"""Transfer fine-tuning (``lanav.study.transfer``): it goes on from the checkpoint's weights, in the
checkpoint's last stage by default (PPO after the two-stage recipe), on the other home style."""

from __future__ import annotations

import json

import pytest
import torch

from lanav.config import ConfigError, load_config
from lanav.eval.checkpoint import load_checkpoint, resolve_checkpoint
from lanav.eval.loading import load_config as checkpoint_config
from lanav.study.transfer import finetune, finetune_config
from lanav.train.trainer import Trainer
from tests.fakes.corridor import CorridorVectorEnv

QUIET = ["eval.interval_steps=0", "logging.tensorboard=false", "logging.progress=false", "num_threads=1",
         "model.backbone=gru", "model.context_length=8", "rollout.num_envs=4"]


def make_env(cfg, n, seed):
    return CorridorVectorEnv(n, length=5, max_steps=10, size=8, seed=seed)


@pytest.fixture(scope="module")
def two_stage_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("base")
    cfg = load_config("tiny", QUIET + ["stages=[dagger,ppo]", "dagger.total_steps=96", "ppo.total_steps=128",
                                       "optim.lr=3e-3"])
    t = Trainer(cfg, out_dir=out, make_env=make_env)
    try:
        t.run()
    finally:
        t.close()
    return out / "checkpoints"


def tags(run_dir):
    return {json.loads(line)["tag"] for line in (run_dir / "log.jsonl").read_text().splitlines()}


def test_config_continues_the_last_stage_from_the_checkpoint(two_stage_run):
    src = resolve_checkpoint(two_stage_run)
    base = checkpoint_config(src)
    cfg = finetune_config(base, src, "out", 1000, dataset_root="/data/hssd")
    assert cfg.stages == ["ppo"] and cfg.ppo.init_from == str(src) and cfg.ppo.total_steps == 1000
    assert cfg.data.style == "hssd" and cfg.data.root == "/data/hssd" and cfg.eval.interval_steps == 0
    assert (cfg.ppo.lr, cfg.ppo.reward, cfg.model) == (base.ppo.lr, base.ppo.reward, base.model)   # the recipe's own
    assert base.stages == ["dagger", "ppo"] and base.data.style == "default"     # the base config is not changed
    d = finetune_config(base, src, "out", 500, stages=("dagger",), seed=7)
    assert d.stages == ["dagger"] and d.dagger.init_from == str(src) and d.dagger.total_steps == 500 and d.seed == 7
    with pytest.raises(ValueError, match="fine-tuning steps must be >= 1, got 0"):
        finetune_config(base, src, "out", 0)
    with pytest.raises(ConfigError, match="'ppo.total_steps' .32. is too short for the PPO schedule"):
        finetune_config(base, src, "out", 32)     # the actor would never reach its lr


def test_finetune_starts_from_the_checkpoint_weights_and_resumes(two_stage_run, tmp_path):
    src = resolve_checkpoint(two_stage_run)
    trained = load_checkpoint(src).weights
    root = finetune(two_stage_run, tmp_path / "ft", 128, style="default", make_env=make_env)
    assert tags(tmp_path / "ft") == {"train_ppo"}                  # no DAgger stage ran
    tuned = load_checkpoint(root).weights
    # the PPO stage freezes the previous-action embedding (as OVON): it must be the checkpoint's, trained by
    # its DAgger stage, not a fresh initialisation
    frozen = [k for k in trained if k.startswith("prev_action_embed")]
    assert frozen and all(torch.equal(tuned[k], trained[k]) for k in frozen)
    moved = [k for k in trained if not torch.equal(tuned[k], trained[k])]
    assert moved, "fine-tuning changed no weight"
    done = json.loads((tmp_path / "ft" / "finetune_done.json").read_text())
    assert done["from"] == str(src) and done["stages"] == ["ppo"] and done["steps"] == 128
    mtime = (root / "latest.json").stat().st_mtime_ns
    assert finetune(two_stage_run, tmp_path / "ft", 128, style="default", make_env=make_env) == root
    assert (root / "latest.json").stat().st_mtime_ns == mtime      # finished: not trained again

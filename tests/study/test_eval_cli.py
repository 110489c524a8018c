"""evaluate_checkpoint and ``lanav eval``: real (tiny) LANav checkpoints on the fake env; bad input errors."""

import argparse
import json

import pytest

from lanav.config import Config
from lanav.study import eval_cli
from lanav.eval.evaluate import EvalOptions, evaluate_checkpoint, validate_splits
from tests.fakes.eval_env import FakeDataset, FakeVectorEnv
from lanav.eval.loading import load_policy
from lanav.eval.checkpoint import save_checkpoint


def tiny_checkpoint(root, backbone="gru", seed=0, config=True, context_length=8):
    import torch

    from lanav.policy import LANavPolicy

    torch.manual_seed(seed)
    cfg = Config()
    m = cfg.model
    m.backbone, m.d_model, m.n_layers, m.text_encoder, m.text_dim = backbone, 32, 1, "hash", 16
    m.context_length = context_length
    m.cnn.channels, m.cnn.kernel_sizes, m.cnn.strides, m.cnn.out_dim = [8], [3], [2], 16
    cfg.sim = type(cfg.sim)(max_steps=25)
    pol = LANavPolicy(m)
    return save_checkpoint(root, model=pol, config=cfg if config else None, counters={"env_steps": 1})


def factory(ds, n, cfg, seed):
    return FakeVectorEnv(ds, n, cfg, seed)


DATA = {sp: FakeDataset.make(sp, 6, seed=i, max_target=10) for i, sp in enumerate(("val_seen", "val_seen_synonyms", "val_unseen"))}


def test_evaluate_checkpoint_writes_and_resumes(tmp_path):
    ck = tiny_checkpoint(tmp_path / "run" / "checkpoints")
    opts = EvalOptions(num_envs=4, progress=False, deterministic=True)
    res = evaluate_checkpoint(tmp_path / "run" / "checkpoints", opts, tmp_path / "out", env_factory=factory, datasets=DATA)
    assert res.backbone == "gru" and res.label == "run"
    assert all(res.summaries[sp].n == 6 for sp in DATA)
    assert res.avg is not None and res.avg[0] == pytest.approx(sum(s.sr for s in res.summaries.values()) / 3)
    d = tmp_path / "out" / "run" / opts.tag()
    assert json.loads((d / "summary.json").read_text())["backbone"] == "gru"
    FakeVectorEnv.started.clear()
    again = evaluate_checkpoint(ck, opts, tmp_path / "out", label="run", env_factory=factory, datasets=DATA)
    assert FakeVectorEnv.started == []      # every episode came from the JSONL files
    assert again.summaries["val_unseen"].sr == res.summaries["val_unseen"].sr
    # other settings into the same folder are refused
    with pytest.raises(ValueError, match="other settings"):
        bad = EvalOptions(num_envs=4, progress=False, deterministic=True, seed=5)   # argmax: seed not in the tag
        evaluate_checkpoint(ck, bad, tmp_path / "out", label="run", env_factory=factory, datasets=DATA)


def test_context_length_for_transformer_rebuilds_the_window(tmp_path):
    tiny_checkpoint(tmp_path / "t", backbone="transformer", context_length=8)
    lp = load_policy(tmp_path / "t", context_length=3)
    assert lp.trained_context_length == 8 and lp.policy.backbone.context_length == 3
    res = evaluate_checkpoint(tmp_path / "t", EvalOptions(num_envs=3, progress=False, context_length=3, splits=("val_seen",)),
                              None, env_factory=factory, datasets=DATA)
    assert res.summaries["val_seen"].n == 6 and res.avg is None


def test_window_mode_runs_on_a_real_recurrent_policy(tmp_path):
    tiny_checkpoint(tmp_path / "w", backbone="gru")
    res = evaluate_checkpoint(tmp_path / "w", EvalOptions(num_envs=3, progress=False, context_length=2, splits=("val_seen",)),
                              None, env_factory=factory, datasets=DATA)
    assert res.summaries["val_seen"].n == 6


def test_bad_input(tmp_path):
    with pytest.raises(ValueError, match="unknown split"):
        validate_splits(["val_seen", "val_bogus"])
    with pytest.raises(ValueError, match="no split"):
        validate_splits([""])
    tiny_checkpoint(tmp_path / "nocfg", config=False)
    with pytest.raises(ValueError, match="no config"):
        load_policy(tmp_path / "nocfg")
    with pytest.raises(FileNotFoundError):
        load_policy(tmp_path / "missing")


def _args(**kw):
    p = argparse.ArgumentParser()
    eval_cli.add_arguments(p)
    argv = kw.pop("argv")
    return p.parse_args(argv)


def test_cli_errors(tmp_path, capsys):
    a = tiny_checkpoint(tmp_path / "a", backbone="gru")
    b = tiny_checkpoint(tmp_path / "b", backbone="transformer")
    assert eval_cli.main(_args(argv=[str(a), "--splits", "val_seen,nope"])) == 2
    assert "unknown split" in capsys.readouterr().err
    assert eval_cli.main(_args(argv=[str(a), str(b), "--seeds"])) == 2
    assert "share a backbone" in capsys.readouterr().err
    assert eval_cli.main(_args(argv=[str(a), "--episodes", "0"])) == 2
    assert "--episodes" in capsys.readouterr().err
    assert eval_cli.main(_args(argv=[str(a), "--finetune-steps", "-5", "--out", str(tmp_path / "ev")])) == 2
    assert "--finetune-steps must be >= 0 (0: no fine-tuning), got -5" in capsys.readouterr().err
    assert not (tmp_path / "ev").exists()           # refused before any episode ran
    tiny_checkpoint(tmp_path / "nocfg", config=False)
    assert eval_cli.main(_args(argv=[str(tmp_path / "nocfg"), "--seeds"])) == 2
    assert "no config" in capsys.readouterr().err


@pytest.mark.slow
def test_lanav_eval_analyses_on_the_real_benchmark(tmp_path):
    """`lanav eval` with every analysis flag on tiny random checkpoints and the embedded benchmark."""
    import subprocess
    import sys

    from lanav.config import load_config
    from lanav.policy import LANavPolicy

    cks = []
    for bb in ("transformer", "wsla"):
        cfg = load_config("tiny", [f"model.backbone={bb}"])
        cks.append(str(save_checkpoint(tmp_path / bb / "checkpoints", model=LANavPolicy(cfg.model), config=cfg,
                                       counters={"env_steps": 1})))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "lanav", "eval", *cks, "--episodes", "2", "--num-envs", "2", "--max-steps", "15",
           "--compare", "--l-test", "2,6", "--trajectories", "1", "--video", "--efficiency", "--out", str(out), "--quiet"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=1500)
    assert r.returncode == 0, r.stderr[-3000:]
    md = (out / "results.md").read_text()
    for title in ("Table 1 layout", "Distance-stratified", "Context scaling", "Paired trajectories"):
        assert title in md
    assert list((out / "trajectories").glob("*.png")) and list((out / "trajectories").glob("*.gif"))
    assert (out / "efficiency.png").exists() and (out / "context_scaling.png").exists()
    rec = json.loads((out / "results.json").read_text())
    assert set(rec["context_scaling"]) == {"transformer", "wsla"}


def test_eval_defaults_to_the_dataset_the_checkpoints_were_trained_on(tmp_path):
    """No --dataset: the episodes come from the checkpoints' data config (e.g. the cpu preset's 1-3 m
    set), the same for every checkpoint of a table; checkpoints trained on different data are refused."""
    from lanav.sim.dataset import generate_dataset

    roots = {}
    for name in ("da", "db"):
        roots[name] = tmp_path / name
        generate_dataset(roots[name], splits=("val_seen",), sizes={"val_seen": (1, 2)}, seed=len(name))
    cks = {}
    for name, data in (("a1", "da"), ("a2", "da"), ("b", "db")):
        ck = tiny_checkpoint(tmp_path / name)
        cfg = load_policy(ck).config
        cfg.data.root = str(roots[data])
        cks[name] = save_checkpoint(tmp_path / name, model=load_policy(ck).policy, config=cfg, counters={"env_steps": 1})
    assert eval_cli._trained_dataset([cks["a1"], cks["a2"]], "default") == str(roots["da"])
    with pytest.raises(ValueError, match="different datasets.*--dataset"):
        eval_cli._trained_dataset([cks["a1"], cks["b"]], "default")

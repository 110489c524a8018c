"""Checkpoints: round trip, pointers and pruning, mismatch errors, interrupted writes."""

from __future__ import annotations

import json
import random

import numpy as np
import pytest
import torch

from lanav.config import CNNConfig, ModelConfig, config_from_dict, load_config
from lanav.policy import LANavPolicy
from lanav.eval import checkpoint as ckmod
from lanav.eval.checkpoint import (CheckpointError, load_checkpoint, resolve_checkpoint, rng_state, save_checkpoint)


def policy_for(backbone="gru", d=16, seed=0):
    torch.manual_seed(seed)
    cfg = ModelConfig(backbone=backbone, d_model=d, n_layers=1, context_length=4, text_encoder="hash", text_dim=8,
                      prev_action_dim=4, cnn=CNNConfig(channels=[4], kernel_sizes=[3], strides=[2], out_dim=8))
    return LANavPolicy(cfg)


def trained_state(policy):
    opt = torch.optim.Adam(policy.parameters(), lr=1e-3)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda u: 1.0 - 0.1 * u)
    for _ in range(2):
        loss = sum(p.square().sum() for p in policy.parameters())
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    return opt, sched


def test_round_trip_restores_everything(tmp_path):
    pol = policy_for()
    opt, sched = trained_state(pol)
    cfg = load_config("tiny")
    random.seed(5)
    np.random.seed(5)
    torch.manual_seed(5)
    rng_before = rng_state()
    path = save_checkpoint(tmp_path, model=pol, optimizers={"main": opt}, schedulers={"main": sched},
                           counters={"env_steps": 1234, "updates": 2, "stage": "dagger"}, config=cfg,
                           extra={"env_rng": np.random.default_rng(1).bit_generator.state})
    assert path.name == "ckpt-000000001234" and (path / "model.safetensors").is_file()
    expected_next = (random.random(), float(np.random.rand()), float(torch.rand(())))

    pol2 = policy_for(seed=1)
    opt2 = torch.optim.Adam(pol2.parameters(), lr=1e-3)
    sched2 = torch.optim.lr_scheduler.LambdaLR(opt2, lambda u: 1.0 - 0.1 * u)
    random.seed(0)
    ck = load_checkpoint(tmp_path, pol2, {"main": opt2}, {"main": sched2}, restore_rng=True)
    assert ck.path == path
    for (k, a), (_, b) in zip(pol.state_dict().items(), pol2.state_dict().items()):
        assert torch.equal(a, b), k
    assert opt2.state_dict()["state"][0]["exp_avg"].equal(opt.state_dict()["state"][0]["exp_avg"])
    assert sched2.last_epoch == sched.last_epoch == 2
    assert ck.counters == {"env_steps": 1234, "updates": 2, "stage": "dagger"}
    assert config_from_dict(ck.config) == cfg
    assert ck.extra["env_rng"] == np.random.default_rng(1).bit_generator.state
    assert (random.random(), float(np.random.rand()), float(torch.rand(()))) == expected_next
    assert ck.rng["torch"].equal(rng_before["torch"])


def test_pointers_and_pruning(tmp_path):
    pol = policy_for()
    paths = [save_checkpoint(tmp_path, model=pol, counters={"env_steps": s}, keep_last=2) for s in (10, 20)]
    save_checkpoint(tmp_path, model=pol, counters={"env_steps": 20}, pointers=("latest", "best"), keep_last=2)
    for s in (30, 40):
        last = save_checkpoint(tmp_path, model=pol, counters={"env_steps": s}, keep_last=2)
    names = sorted(d.name for d in tmp_path.iterdir() if d.is_dir())
    # the newest two, plus the one "best" names (a re-save of step 20 got a suffix, never overwrote)
    assert names == ["ckpt-000000000020-1", "ckpt-000000000030", "ckpt-000000000040"], names
    assert not paths[0].exists()
    assert resolve_checkpoint(tmp_path) == last
    assert resolve_checkpoint(tmp_path, pointer="best").name == "ckpt-000000000020-1"
    assert resolve_checkpoint(tmp_path / "best.json").name == "ckpt-000000000020-1"
    assert json.loads((tmp_path / "latest.json").read_text())["counters"]["env_steps"] == 40


def test_a_run_directory_resolves_to_its_latest_checkpoint_and_others_are_named(tmp_path):
    run = tmp_path / "run"
    last = save_checkpoint(run / "checkpoints", model=policy_for(), counters={"env_steps": 7})
    assert resolve_checkpoint(run) == last                     # what `lanav train --out run` wrote
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match=r"'.*empty'.*no model\.safetensors.*no latest\.json.*no checkpoints/latest\.json"):
        resolve_checkpoint(tmp_path / "empty")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        resolve_checkpoint(tmp_path / "missing")


def test_another_backbone_is_rejected_naming_file_and_backbone(tmp_path):
    save_checkpoint(tmp_path, model=policy_for("gru"), counters={"env_steps": 1})
    with pytest.raises(CheckpointError, match=r"model\.safetensors.*backbone 'gru'.*'wsla'"):
        load_checkpoint(tmp_path, policy_for("wsla"))


def test_incompatible_dims_are_rejected_naming_the_keys(tmp_path):
    save_checkpoint(tmp_path, model=policy_for("gru", d=16), counters={"env_steps": 1})
    target = policy_for("gru", d=24)
    before = {k: v.clone() for k, v in target.state_dict().items()}
    with pytest.raises(CheckpointError, match=r"model\.safetensors.*shape mismatch in .*fuse\.weight: checkpoint \[16, 20\] vs model \[24, 20\]"):
        load_checkpoint(tmp_path, target)
    assert all(torch.equal(before[k], v) for k, v in target.state_dict().items())  # nothing half-loaded
    # a missing key (weights of a policy without the CNN, e.g. a frozen encoder)
    sd = policy_for("gru").state_dict()
    sd = {k: v for k, v in sd.items() if not k.startswith("image_encoder")}
    save_checkpoint(tmp_path / "b", model=sd, counters={"env_steps": 1})
    with pytest.raises(CheckpointError, match=r"missing keys image_encoder\.blocks\.0\.0\.bias"):
        load_checkpoint(tmp_path / "b", policy_for("gru"))


def test_missing_paths_and_optimisers_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_checkpoint(tmp_path / "nope")
    with pytest.raises(FileNotFoundError, match="no latest.json"):
        load_checkpoint(tmp_path)
    pol = policy_for()
    save_checkpoint(tmp_path, model=pol, counters={"env_steps": 1})
    opt = torch.optim.Adam(pol.parameters())
    with pytest.raises(CheckpointError, match=r"trainer\.pt.*no optimizer 'main'"):
        load_checkpoint(tmp_path, pol, {"main": opt})


def test_interrupted_write_keeps_the_good_checkpoint(tmp_path, monkeypatch):
    pol = policy_for()
    good = save_checkpoint(tmp_path, model=pol, counters={"env_steps": 100})
    pol2 = policy_for(seed=3)

    def killed(*a, **k):
        raise KeyboardInterrupt("killed mid-write")

    monkeypatch.setattr(ckmod.torch, "save", killed)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(tmp_path, model=pol2, counters={"env_steps": 200})
    monkeypatch.undo()
    assert resolve_checkpoint(tmp_path) == good
    assert not (tmp_path / "ckpt-000000000200").exists()
    fresh = policy_for(seed=9)
    load_checkpoint(tmp_path, fresh)
    assert all(torch.equal(a, b) for a, b in zip(pol.state_dict().values(), fresh.state_dict().values()))

    # a hard kill (no cleanup) leaves a temp dir: ignored by loads, removed by a later save of another process
    stale = tmp_path / ".tmp-ckpt-000000000300-999999-abcd"
    stale.mkdir()
    (stale / "model.safetensors").write_bytes(b"garbage")
    assert resolve_checkpoint(tmp_path) == good
    save_checkpoint(tmp_path, model=pol, counters={"env_steps": 400})
    assert not stale.exists()


def test_files_from_different_saves_are_detected(tmp_path):
    a = save_checkpoint(tmp_path, model=policy_for(), counters={"env_steps": 1})
    b = save_checkpoint(tmp_path, model=policy_for(), counters={"env_steps": 2})
    (a / "trainer.pt").write_bytes((b / "trainer.pt").read_bytes())
    with pytest.raises(CheckpointError, match="different saves"):
        load_checkpoint(a)
    (b / "model.safetensors").write_bytes(b"truncated")
    with pytest.raises(CheckpointError, match=r"cannot read weights .*model\.safetensors"):
        load_checkpoint(b)


def test_same_shapes_other_structure_is_rejected(tmp_path):
    """A Transformer with another window has the same tensors but is another policy: the state kind says so."""
    a = policy_for("transformer")
    save_checkpoint(tmp_path, model=a, counters={"env_steps": 1})
    torch.manual_seed(0)
    cfg = ModelConfig(**{**a.config.__dict__, "context_length": 8})
    b = LANavPolicy(cfg)
    assert set(a.state_dict()) == set(b.state_dict())
    with pytest.raises(CheckpointError, match=r"kind 'transformer\(.*l=4.*but the model's is 'transformer\(.*l=8"):
        load_checkpoint(tmp_path, b)


# ---------------------------------------------------------------- loading never unpickles objects


class _RunsCode:
    """A pickle payload: unpickling it would call ``open(marker, "w")`` (any callable would do)."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_a_pickle_that_would_run_code_is_refused_and_does_not_run(tmp_path):
    d = save_checkpoint(tmp_path, model=policy_for(), counters={"env_steps": 1})
    side = torch.load(d / "trainer.pt", weights_only=True)
    marker = tmp_path / "pwned"
    side["extra"]["payload"] = _RunsCode(marker)
    torch.save(side, d / "trainer.pt")  # same checkpoint id: only the payload differs
    with pytest.raises(CheckpointError, match=r"refusing to load trainer state .*trainer\.pt.*could run code \(it needs the global io\.open\)"):
        load_checkpoint(tmp_path)
    assert not marker.exists()
    torch.load(d / "trainer.pt", weights_only=False)  # control: the payload is real
    assert marker.exists()


def test_format_1_files_with_a_numpy_rng_array_still_load_and_restore(tmp_path):
    """Format 1 pickled NumPy's RNG state as an ndarray: read through the allow-list, restored exactly."""
    pol = policy_for()
    d = save_checkpoint(tmp_path, model=pol, counters={"env_steps": 1})
    side = torch.load(d / "trainer.pt", weights_only=True)
    np.random.seed(11)
    side["format"] = 1
    side["rng"]["numpy"] = np.random.get_state()  # what format 1 stored
    expected = float(np.random.rand())
    torch.save(side, d / "trainer.pt")
    np.random.seed(0)
    ck = load_checkpoint(tmp_path, policy_for(seed=4), restore_rng=True)
    assert isinstance(ck.rng["numpy"][1], np.ndarray)
    assert float(np.random.rand()) == expected


def test_numpy_rng_state_round_trips_as_a_tensor(tmp_path):
    np.random.seed(3)
    np.random.rand(7)
    np.random.randn()  # leaves a cached gaussian in the state
    d = save_checkpoint(tmp_path, model=policy_for(), counters={"env_steps": 1})
    expected = (float(np.random.rand()), float(np.random.randn()))
    assert isinstance(torch.load(d / "trainer.pt", weights_only=True)["rng"]["numpy"][1], torch.Tensor)
    np.random.seed(0)
    load_checkpoint(tmp_path, restore_rng=True)
    assert (float(np.random.rand()), float(np.random.randn())) == expected


def test_objects_in_extra_are_refused_at_save_naming_the_entry(tmp_path):
    with pytest.raises(TypeError, match=r"trainer state\['extra'\]\['x'\] is a numpy\.float64"):
        save_checkpoint(tmp_path, model=policy_for(), counters={"env_steps": 1}, extra={"x": np.float64(1.0)})
    assert not (tmp_path / "latest.json").exists()


def test_a_file_of_an_unknown_format_is_refused_naming_it(tmp_path):
    d = save_checkpoint(tmp_path, model=policy_for(), counters={"env_steps": 1})
    side = torch.load(d / "trainer.pt", weights_only=True)
    side["format"] = 99
    torch.save(side, d / "trainer.pt")
    with pytest.raises(CheckpointError, match=r"format 99; this version reads formats 1 and 2"):
        load_checkpoint(tmp_path)

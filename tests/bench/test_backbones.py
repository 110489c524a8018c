"""`lanav bench backbones` at toy sizes: every section runs, the CLI and the script reach the same code,
the JSON holds what the tables print. (Speeds are benchmarks' business, not asserted here.)"""

from __future__ import annotations

import io
import json
import runpy
import sys
from pathlib import Path

import pytest
import torch

from lanav.backbones import BACKBONES
from lanav.bench import backbones as bench
from lanav.cli import main as lanav_main

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def tiny(monkeypatch):
    """Make --quick mean the toy configuration, so the real CLI path runs in seconds."""
    monkeypatch.setattr(bench.BackboneBenchConfig, "quick", classmethod(lambda cls: cls.tiny()))


def test_run_all_sections(tmp_path):
    out = io.StringIO()
    path = tmp_path / "b.json"
    res = bench.run(bench.BackboneBenchConfig.tiny(), path, out=out)
    data = json.loads(path.read_text())
    assert set(data) >= {"config", "env", "train", "kernels", "acting", "cost", "weights", "targets"}
    assert [r["backbone"] for r in data["train"]] == list(BACKBONES)
    assert all(r["ms"] > 0 for r in data["train"])
    labels = {r["backbone"] for r in data["acting"]}
    assert labels == (set(BACKBONES) - {"transformer"}) | {"transformer[kv_cache]", "transformer[recompute]"}
    # every (variant, B, l) measured: 6 variants x 2 batches x 2 ls, recompute at batch 1 only
    assert len(data["acting"]) == 6 * 2 * 2 + 1 * 2
    assert len(data["cost"]) == (len(BACKBONES) + 1) * 2
    assert data["kernels"] and "form" in data["kernels"][0]
    w = data["weights"]
    assert w["copy_bandwidth_gbs"] > 0 and w["weight_read_ms"] > 0 and w["step_over_read"] > 0
    assert any(k.startswith("wsla B=1 l=8/l=4") for k in data["targets"])
    text = out.getvalue()
    for section in ("(1) training form", "(2) acting form", "(3) cost", "(4) WSLA", "targets"):
        assert section in text
    assert res["acting"] == data["acting"]


def test_full_state_is_full():
    cfg = bench.BackboneBenchConfig.tiny()
    for opts in ({"acting": "kv_cache"}, {"acting": "recompute"}):
        bb = bench._model("transformer", cfg, context_length=8, **opts)
        s = bench.full_state(bb, 2, 8)
        lens = [t for k, t in s.tensors.items() if k.endswith("len")]
        assert lens and all(int(t.min()) == 7 for t in lens)
        y, _ = bb.step(torch.randn(2, cfg.d_model), s)  # a valid state for step()
        assert torch.isfinite(y).all()


def test_cli_quick_path(tiny, tmp_path, capsys):
    path = tmp_path / "cli.json"
    rc = lanav_main(["bench", "backbones", "--quick", "--json", str(path), "--backbones", "gru,wsla"])
    assert rc == 0
    data = json.loads(path.read_text())
    assert [r["backbone"] for r in data["train"]] == ["gru", "wsla"]
    assert "(3) cost" in capsys.readouterr().out


def test_script_calls_the_same_code(tiny, tmp_path, monkeypatch):
    path = tmp_path / "script.json"
    monkeypatch.setattr(sys, "argv", ["bench_backbones.py", "--quick", "--json", str(path), "--backbones", "deltanet"])
    with pytest.raises(SystemExit) as e:
        runpy.run_path(str(ROOT / "benchmarks" / "bench_backbones.py"), run_name="__main__")
    assert e.value.code == 0
    assert json.loads(path.read_text())["train"][0]["backbone"] == "deltanet"


def test_cli_errors(capsys):
    # a user error: one line on stderr, exit status 2 (lanav.cli)
    assert lanav_main(["bench", "backbones", "--backbones", "gru,lstm"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("lanav bench: error:") and "unknown" in err[0], err
    assert lanav_main(["bench"]) == 2  # no sub-benchmark: help, exit code 2


def test_kernels_subcommand_passes_its_options(capsys):
    from lanav.cli import build_parser

    args = build_parser().parse_args(["bench", "kernels", "--T", "16", "--help"])
    assert args.argv == ["--T", "16", "--help"]
    rc = lanav_main(["bench", "kernels", "--B", "1", "--T", "16", "--H", "1", "--K", "8", "--V", "8", "--repeats", "1"])
    out = capsys.readouterr().out
    assert rc == 0 and "lanav chunk" in out and "lanav cpu-fused" in out   # the CPU rows include the fused kernel


def test_kernels_subcommand_rejects_bad_sizes(capsys):
    with pytest.raises(SystemExit) as exc:
        lanav_main(["bench", "kernels", "--K", "-1"])
    assert exc.value.code == 2
    assert "--K must be a positive integer, got -1" in capsys.readouterr().err

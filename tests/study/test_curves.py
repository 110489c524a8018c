"""lanav.study.curves: the running mean against a plain loop, the figure from a fabricated log, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lanav.study.curves import main, read_logs, running_mean


def test_running_mean_is_the_weighted_mean_of_the_last_k_finite_values():
    rng = np.random.default_rng(0)
    y = rng.normal(size=40)
    y[[3, 17, 18]] = np.nan
    w = rng.integers(0, 4, size=40).astype(float)
    got = running_mean(y, 5, w)
    for i in range(40):
        ys, ws = y[max(0, i - 4): i + 1], w[max(0, i - 4): i + 1]
        ok = np.isfinite(ys) & (ws > 0)
        want = (ys[ok] * ws[ok]).sum() / ws[ok].sum() if ok.any() else np.nan
        assert (np.isnan(got[i]) and np.isnan(want)) or got[i] == pytest.approx(want, abs=1e-12), i
    assert running_mean(np.array([1.0, 3.0]), 1).tolist() == [1.0, 3.0]
    with pytest.raises(ValueError, match="expected >= 1 update, got 0"):
        running_mean(y, 0)


def write_log(run, stages=("train_dagger", "train_ppo")):
    run.mkdir()
    rows, step = [], 0
    for tag in stages:
        for u in range(6):
            step += 1024
            rows.append({"tag": tag, "step": step, "nll": 1.0 - 0.1 * u, "expert_agreement": 0.3, "sr": u / 6,
                         "episode_episodes": u % 3, "entropy": 0.9, "value_loss": 0.1})
    rows.insert(2, {"tag": "eval", "step": 2048, "sr": 0.5})
    (run / "log.jsonl").write_text("\n".join(json.dumps(r) for r in rows) + "\n")


def test_figure_has_a_row_per_stage_and_skips_other_tags(tmp_path, capsys):
    write_log(tmp_path / "a")
    write_log(tmp_path / "b", stages=("train_dagger",))
    c = read_logs(tmp_path / "a")["train_dagger"]
    assert c.step.tolist() == [1024.0 * i for i in range(1, 7)] and c.episodes.tolist() == [0, 1, 2, 0, 1, 2]
    assert read_logs(tmp_path / "b").get("train_ppo") is None
    out = tmp_path / "fig" / "curves.png"
    assert main([str(out), str(tmp_path / "a") + "=A", str(tmp_path / "b"), "--smooth", "3"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "DAgger, PPO; 2 run(s)" in capsys.readouterr().out


def test_bad_input_is_a_one_line_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main([str(tmp_path / "o.png"), str(tmp_path)])
    assert e.value.code == 2 and "not a run directory: expected" in capsys.readouterr().err
    (tmp_path / "log.jsonl").write_text('{"tag": "eval"}\nnot json\n')
    with pytest.raises(SystemExit):
        main([str(tmp_path / "o.png"), str(tmp_path)])
    assert "line 2: expected one JSON object per line" in capsys.readouterr().err
    (tmp_path / "log.jsonl").write_text('{"tag": "eval"}\n')
    with pytest.raises(SystemExit):
        main([str(tmp_path / "o.png"), str(tmp_path)])
    assert "no train_dagger or train_ppo rows" in capsys.readouterr().err

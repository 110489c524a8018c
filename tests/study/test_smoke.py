"""The study end to end at tiny budgets: every step runs, writes its state, resumes, and the report has every section.

The fast version trains on the trainer's fake corridor env and evaluates on the eval fake env (seconds);
the slow one runs ``lanav study --smoke`` on the embedded benchmark.
"""

import json
import subprocess
import sys

import pytest

from tests.fakes.eval_env import FakeDataset, FakeVectorEnv
from lanav.study.config import StudyConfig, smoke_config
from lanav.study.study import STEPS, Study


def train_env(cfg, num_envs, seed):
    from tests.fakes.corridor import CorridorVectorEnv

    return CorridorVectorEnv(num_envs, length=5, max_steps=8, size=16, seed=seed)


def eval_env(ds, n, cfg, seed):
    return FakeVectorEnv(ds, n, cfg, seed)


def fake_data(seed):
    return {sp: FakeDataset.make(sp, 3, seed=seed + i, max_target=6) for i, sp in enumerate(("val_seen", "val_seen_synonyms", "val_unseen"))}


def test_study_smoke_on_fakes(tmp_path):
    from dataclasses import replace

    cfg = replace(smoke_config(str(tmp_path / "s")), backbones=("transformer", "wsla"), trajectories=0,
                  eval_max_steps=8, seeds=(0, 1), memory_seeds=(0, 1), context_seeds=(0, 1))     # transfer_seeds: every seed
    logs = []
    st = Study(cfg, make_train_env=train_env, env_factory=eval_env, datasets=fake_data(0), hssd_datasets=fake_data(10),
               log=logs.append)
    report = st.run()
    state = json.loads((tmp_path / "s" / "study.json").read_text())
    assert set(state["done"]) == set(STEPS)
    res = state["results"]
    assert [r["backbone"] for r in res["eval_main"]["table1"]] == ["transformer", "wsla"]
    assert set(res["distance"]["delta"]) == {"0-8m", "8-15m", "15m+"}
    assert set(res["memory"]["results"]) >= {"1", "4", "wsla_l_test"}
    mem = res["memory"]
    assert set(mem["paired_per_seed"]) == {"0", "1"} and set(mem["results"]["4"]["seeds"]) == {"0", "1"}
    # pooled over seeds: each seed's episodes are their own pairs
    assert mem["paired"]["success"]["n"] == sum(p["success"]["n"] for p in mem["paired_per_seed"].values())
    assert set(res["context"]["curves"]) == {"transformer", "wsla"}
    assert set(res["context"]["curves"]["wsla"]) == {"4", "8"}            # l_train: extra 4 and the preset's 8
    assert set(res["ablation"]["avg_sr"]) == {"none", "uniform", "learned"}
    # the paired tests of the paper's claims: WSLA minus the other backbones (Table 1's episodes), by
    # distance bin (the 1-30 m episodes), each ablation step; every (seed, episode) is one pair
    for paired in (res["eval_main"]["paired"]["transformer"], res["distance"]["paired"],
                   *res["ablation"]["paired"].values()):
        assert set(paired["seeds"]) == {"0", "1"}
        assert paired["all"]["success"]["n"] == sum(p["success"]["n"] for p in paired["seeds"].values()) > 0
        assert paired["all"]["success"]["n"] == sum(p["success"]["n"] for p in paired["splits"].values())
        assert paired["all"]["success"]["n"] == sum(p["success"]["n"] for p in paired["bins"].values())
    assert set(res["eval_main"]["paired"]) == {"transformer"}
    assert set(res["ablation"]["paired"]) == {"uniform-none", "learned-uniform", "learned-none"}
    for bb in ("transformer", "wsla"):     # l_train 8 - 4 at each l_test, over every split's episodes
        assert set(res["context"]["paired"][bb]) == {"2", "8"}
        assert res["context"]["paired"][bb]["8"]["l_train"] == [4, 8]
        # every (seed, episode) of every split is one pair: 2 seeds x 3 splits x context_episodes
        assert res["context"]["paired"][bb]["8"]["success"]["n"] == 2 * 3 * cfg.context_episodes
    assert res["context"]["seeds"] == [0, 1] and set(res["context"]["runs"]) == {
        f"{bb}_l{l}_ctxrollout_s{s}" for bb in ("transformer", "wsla") for l in (4, 8) for s in (0, 1)}
    se = res["context"]["se"]
    assert {bb: {k: set(v) for k, v in c.items()} for bb, c in se.items()} == \
        {bb: {k: set(v) for k, v in c.items()} for bb, c in res["context"]["curves"].items()}
    tr = res["transfer"]
    assert set(tr) == {"zero_shot", "finetune", "per_seed", "paired", "paired_seeds", "setting"}
    assert tr["setting"]["seeds"] == [0, 1] and set(tr["per_seed"]) == {"0", "1"}
    n_tr = tr["per_seed"]["0"]["zero_shot"]["wsla"]["n"]
    assert n_tr > 0 and all(tr["per_seed"][seed][s][bb]["n"] == n_tr for seed in ("0", "1")
                            for s in ("zero_shot", "finetune") for bb in ("transformer", "wsla"))
    for s in ("zero_shot", "finetune"):              # the table's rates pool the seeds: the mean over seeds
        for bb in ("transformer", "wsla"):
            assert tr[s][bb]["n"] == 2 * n_tr
            assert tr[s][bb]["sr"] == pytest.approx(sum(tr["per_seed"][x][s][bb]["sr"] for x in ("0", "1")) / 2)
    every = [*tr["paired"]["wsla-transformer"].items(), *tr["paired"]["finetune-zero_shot"].items()]
    for kind in ("wsla-transformer", "finetune-zero_shot"):
        for key, d in tr["paired"][kind].items():   # every (seed, episode) on the same hssd episodes is one pair
            assert d["success"]["n"] == 2 * n_tr
            per = tr["paired_seeds"][kind][key]
            assert set(per) == {"0", "1"} and all(p["success"]["n"] == n_tr for p in per.values())
            assert d["success"]["diff"] == pytest.approx(sum(p["success"]["diff"] for p in per.values()) / 2)
    assert len(every) == 4
    ps = tr["per_seed"]["1"]
    assert tr["paired_seeds"]["wsla-transformer"]["zero_shot"]["1"]["success"]["diff"] == \
        pytest.approx(ps["zero_shot"]["wsla"]["sr"] - ps["zero_shot"]["transformer"]["sr"])
    assert tr["paired_seeds"]["finetune-zero_shot"]["wsla"]["1"]["success"]["diff"] == \
        pytest.approx(ps["finetune"]["wsla"]["sr"] - ps["zero_shot"]["wsla"]["sr"])
    assert tr["setting"]["steps"] == cfg.transfer_finetune_steps
    assert {seed: set(v) for seed, v in tr["setting"]["stages"].items()} == {"0": {"transformer", "wsla"},
                                                                             "1": {"transformer", "wsla"}}
    text = report.read_text()
    assert "Each seed alone" in report.read_text()
    assert "Paired differences, WSLA minus each backbone" in text and "WSLA - the Transformer SR over" in text
    assert "Each step of the ablation, paired" in text and "Paired by episode and seed" in text
    assert "Longer training context, paired by episode" in text
    assert "fine-tuned - zero-shot, WSLA" in text and "the mean over seeds 0, 1" in text and "WSLA - Transformer, zero-shot" in text
    assert "Seeds 0, 1: each seed's Transformer and WSLA" in text and "SR, seeds 0 / 1" in text
    for title in ("Table 1", "Distance-stratified", "Memory matters", "Context length", "WSLA ablation", "Efficiency",
                  "Transfer", "paper", "Expert (OVON teacher"):
        assert title in text, title
    rep = tmp_path / "s" / "report"
    for png in ("context_scaling.png", "efficiency.png", "efficiency_ours.png"):
        assert (rep / png).stat().st_size > 1000
    assert (rep / "report.html").exists()
    # a second run skips every finished step and trains nothing again
    logs.clear()
    FakeVectorEnv.started.clear()
    Study(cfg, make_train_env=train_env, env_factory=eval_env, datasets=fake_data(0), hssd_datasets=fake_data(10),
          log=logs.append).run()
    assert sum(m.endswith("done before, skipped") for m in logs) == len(STEPS) - 1
    assert FakeVectorEnv.started == []
    # continuing the folder with other settings is refused; rewriting the report alone is not
    with pytest.raises(ValueError, match="other settings"):
        Study(replace(cfg, seeds=(0, 1, 2)), make_train_env=train_env, env_factory=eval_env, datasets=fake_data(0),
              hssd_datasets=fake_data(10), log=logs.append).run()
    Study(replace(StudyConfig(out=cfg.out), steps=("report",)), log=logs.append).run()


def test_study_config_errors():
    with pytest.raises(ValueError, match="unknown study step"):
        StudyConfig(steps=("train_main", "bogus"))
    with pytest.raises(ValueError, match="unknown backbone"):
        StudyConfig(backbones=("gru", "lstm"))
    with pytest.raises(ValueError, match="seed"):
        StudyConfig(seeds=())


@pytest.mark.slow
def test_lanav_study_smoke_real_benchmark(tmp_path):
    out = tmp_path / "study"
    r = subprocess.run([sys.executable, "-m", "lanav", "study", "--smoke", "--out", str(out)], capture_output=True,
                       text=True, timeout=1800)
    assert r.returncode == 0, r.stderr[-3000:]
    text = (out / "report" / "report.md").read_text()
    assert "Table 1" in text and "Paired trajectories" in text
    assert "out of sight from the start" in text   # the memory step's start-sight split on real homes
    assert list((out / "report" / "trajectories").glob("*.png"))
    assert list((out / "report" / "trajectories").glob("*.gif"))


def test_parallel_training_and_evaluation_match_serial(tmp_path):
    """jobs=2 trains and evaluates in worker processes; the checkpoints and the numbers are the ones
    the serial path gives (same seeds, one thread each)."""
    from dataclasses import replace

    import torch

    from lanav.eval.checkpoint import load_checkpoint

    base = StudyConfig(preset="tiny", backbones=("gru", "wsla"), seeds=(0,), train_steps=16, ppo_steps=0,
                       eval_episodes=2, eval_num_envs=2, eval_max_steps=10, steps=("train_main", "eval_main"), progress=False,
                       html=False)
    res = {}
    for jobs in (1, 2):
        out = tmp_path / f"j{jobs}"
        logs = []
        Study(replace(base, out=str(out), jobs=jobs), log=logs.append).run()
        if jobs == 2:
            assert any("2 at a time" in m for m in logs) and any("evaluation:" in m for m in logs)
        res[jobs] = json.loads((out / "study.json").read_text())["results"]
        for bb in ("gru", "wsla"):
            w = load_checkpoint(out / "runs" / f"{bb}_l8_s0" / "checkpoints").weights
            res[jobs][bb] = w
    for bb in ("gru", "wsla"):
        a, b = res[1][bb], res[2][bb]
        # same training; the GRU's CPU kernel may round differently in a fresh process (measured: 6e-8)
        assert a.keys() == b.keys() and all(torch.allclose(a[k], b[k], rtol=0, atol=1e-6) for k in a)
    assert res[1]["eval_main"]["table1"] == res[2]["eval_main"]["table1"]

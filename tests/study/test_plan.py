"""The study's training plan is data: a pure function of the StudyConfig, each run's training Config
is the preset with the study's budget and the run's own overrides, and ``lanav study --plan`` prints it."""

from __future__ import annotations

from dataclasses import replace

import pytest

from lanav.config import load_config, to_dict
from lanav.study import cli
from lanav.study.config import StudyConfig, smoke_config
from lanav.study.plan import base_config, budget, format_plan, memory_steps, run_config, runs_of, training_plan


def old_recipe(cfg: StudyConfig, backbone, seed, l=None, options=None, rollout=None, dagger=None, carry=True):
    """How the study built a run's config before the plan was data: mutate the preset's config."""
    c = load_config(cfg.preset, cfg.overrides)
    c.model.backbone = backbone
    if l is not None:
        c.model.context_length = l
    if options:
        setattr(c.model, backbone, replace(c.model.options, **options))
    if rollout is not None:
        c.rollout.length = rollout
    c.seed = seed
    c.rollout.carry_state = carry
    c.data.root = None
    c.dagger.total_steps = cfg.train_steps if dagger is None else dagger
    c.ppo.total_steps = cfg.ppo_steps
    c.stages = ["dagger"] + (["ppo"] if cfg.ppo_steps > 0 else [])
    c.eval.interval_steps = 0
    c.logging.tensorboard = False
    c.logging.progress = cfg.progress
    return c


def test_plan_names_order_and_configs():
    cfg = replace(smoke_config("/tmp/unused"), backbones=("gru", "wsla"), seeds=(0, 1), memory_seeds=(1,), ppo_steps=48,
                  overrides=["model.d_model=32"], context_backbones=("wsla",), memory_l=(1, 4))
    plan = training_plan(cfg)
    assert plan == training_plan(cfg)                          # pure: the same options, the same plan
    main_l, rl = base_config(cfg).model.context_length, base_config(cfg).rollout_length
    assert list(plan) == ["gru_l8_s0", "gru_l8_s1", "wsla_l8_s0", "wsla_l8_s1",
                          f"transformer_l1_T{rl}_48_s1", f"transformer_l4_T{rl}_48_s1", "wsla_l4_ctxrollout_s0",
                          "wsla_l8_ctxrollout_s0",
                          "wsla-none_l8_s0", "wsla-none_l8_s1", "wsla-uniform_l8_s0", "wsla-uniform_l8_s1"]
    assert main_l == 8
    assert [r.step for r in plan.values()] == ["train_main"] * 4 + ["memory"] * 2 + ["context"] * 2 + ["ablation"] * 4
    expected = {
        "gru_l8_s1": old_recipe(cfg, "gru", 1),
        f"transformer_l4_T{rl}_48_s1": old_recipe(cfg, "transformer", 1, l=4, rollout=rl, dagger=48),
        "wsla_l4_ctxrollout_s0": old_recipe(cfg, "wsla", 0, l=4, carry=False),
        "wsla_l8_ctxrollout_s0": old_recipe(cfg, "wsla", 0, l=8, carry=False),
        "wsla-uniform_l8_s1": old_recipe(cfg, "wsla", 1, options={"expand": 2, "weighting": "uniform"}),
    }
    for name, want in expected.items():
        assert to_dict(run_config(cfg, plan[name])) == to_dict(want), name
    assert plan["wsla-uniform_l8_s1"].meta == {"backbone": "wsla", "seed": 1, "options": {"expand": 2, "weighting": "uniform"}}
    assert plan["wsla-none_l8_s0"].variant == "none"
    assert set(runs_of(plan, "context")) == {"wsla_l4_ctxrollout_s0", "wsla_l8_ctxrollout_s0"}
    assert run_config(cfg, plan["gru_l8_s0"], "/data/x").data.root == "/data/x"
    b = budget(cfg, plan)
    assert b["training_runs"] == len(plan) + 2 * len(cfg.seeds)        # + each seed's two transfer fine-tunes
    three = training_plan(replace(cfg, context_seeds=(0, 2, 5)))       # the sweep on other seeds: its runs only change
    assert [n for n in three if three[n].step == "context"] == [f"wsla_l{l}_ctxrollout_s{s}" for l in (4, 8) for s in (0, 2, 5)]
    assert {n: r for n, r in three.items() if r.step != "context"} == {n: r for n, r in plan.items() if r.step != "context"}
    assert run_config(cfg, three["wsla_l4_ctxrollout_s5"]).seed == 5
    b3 = budget(replace(cfg, context_seeds=(0, 2, 5)), three)
    per_seed = 3 * cfg.context_episodes * len(cfg.context_l_test) * (len(cfg.context_l_train) + 1)
    assert b3["eval_episodes"] - b["eval_episodes"] == 2 * per_seed and b3["training_runs"] == b["training_runs"] + 4
    trained = sum((memory_steps(cfg) if r.step == "memory" else cfg.train_steps) + cfg.ppo_steps for r in plan.values())
    assert b["training_env_steps"] == trained + 4 * cfg.transfer_finetune_steps     # fine-tunes: their own budget
    # the transfer fine-tunes every seed's pair unless told which (the same plan: only the transfer counts)
    two, first = (budget(replace(cfg, seeds=(0, 1), transfer_seeds=t), plan) for t in (None, (1,)))
    assert two["training_runs"] == first["training_runs"] + 2 == b["training_runs"]
    assert two["training_env_steps"] == first["training_env_steps"] + 2 * cfg.transfer_finetune_steps
    assert two["eval_episodes"] - first["eval_episodes"] == 4 * cfg.transfer_episodes


def test_plan_options_merge_into_the_presets_backbone_options():
    cfg = replace(smoke_config("/tmp/unused"), backbones=("wsla",), steps=("train_main", "ablation"),
                  overrides=["model.wsla.expand=2", "model.wsla.weighting=learned"])
    plan = training_plan(cfg)
    got = run_config(cfg, plan["wsla-none_l8_s0"]).model.wsla
    assert got == old_recipe(cfg, "wsla", 0, options={"expand": 1}).model.wsla
    assert got.expand == 1 and got.weighting == "learned"


def test_plan_follows_the_selected_steps():
    cfg = replace(smoke_config("/tmp/unused"), steps=("train_main", "eval_main"))
    assert {r.step for r in training_plan(cfg).values()} == {"train_main"}
    assert training_plan(replace(cfg, steps=("report",))) == {}
    # the main l is the preset's (after the study's overrides): run names follow it
    assert "gru_l6_s0" in training_plan(replace(cfg, overrides=["model.context_length=6"]))


def test_lanav_study_plan_prints_and_trains_nothing(tmp_path, capsys):
    out = tmp_path / "s"
    args = cli_args(["--smoke", "--out", str(out), "--plan", "train_steps=40", "model.d_model=32"])
    assert cli.main(args) == 0
    text = capsys.readouterr().out
    assert "wsla-uniform_l8_s0" in text and "dagger.total_steps=40" in text and "['model.d_model=32']" in text
    assert text == format_plan(replace(smoke_config(str(out)), train_steps=40, overrides=["model.d_model=32"]),
                               training_plan(replace(smoke_config(str(out)), train_steps=40, overrides=["model.d_model=32"]))) + "\n"
    assert not out.exists()


@pytest.mark.parametrize("words, message", [
    (["train_step=4"], "unknown key 'train_step'"),
    (["jobs=zero"], "config key 'jobs' expects int, got 'zero'"),
    (["jobs=0"], "config key 'jobs' must be >= 1"),
    (["model.d_mode=3"], "unknown config key 'model.d_mode'"),
    (["steps=[train_main, bogus]"], "unknown study step"),
    (["--context-seeds", "0,x"], "--context-seeds expects comma-separated integers (e.g. 0,1,2), got '0,x'"),
    (["--transfer-seeds", "0 1"], "--transfer-seeds expects comma-separated integers (e.g. 0,1,2), got '0 1'"),
    (["--seeds", "0,1", "--transfer-seeds", "2"], "config key 'transfer_seeds': the transfer fine-tunes the main runs"),
    (["--memory-seeds", "1;2"], "--memory-seeds expects comma-separated integers (e.g. 0,1,2), got '1;2'"),
    (["--seeds", "0,,1"], "--seeds expects comma-separated integers"),
])
def test_lanav_study_bad_words_are_one_line_errors(tmp_path, capsys, words, message):
    assert cli.main(cli_args(["--plan", "--out", str(tmp_path / "s"), *words])) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def cli_args(argv):
    import argparse

    p = argparse.ArgumentParser()
    cli.add_arguments(p)
    return p.parse_args(argv)

"""The study's and the evaluator's options are typed configs: lanav.config.from_dict builds them from a
mapping (what study.json and settings.json hold), and an unknown key or a wrongly typed value is an error;
the study's are loaded from YAML and key=value words like the training config, and a study.json's config
is rebuilt through the same loader when the study continues."""

from __future__ import annotations

import json
from dataclasses import asdict, replace
from pathlib import Path

import pytest

from lanav.config import ConfigError, dump_yaml, from_dict, to_dict
from lanav.eval.evaluate import EvalOptions
from lanav.eval.runner import RunSettings
from lanav.study.config import StudyConfig, load_study_config, smoke_config, split_overrides, study_config_from_dict
from lanav.study.state import StudyState

DOCS_STUDY = Path(__file__).resolve().parents[2] / "docs" / "study" / "study.json"


@pytest.mark.parametrize("options", [StudyConfig(), smoke_config("/tmp/x"), EvalOptions(num_episodes=3, splits=("val_seen",)),
                                     RunSettings(num_envs=2, frames_for=("7",))])
def test_options_round_trip_through_the_typed_config(options):
    assert from_dict(type(options), asdict(options)) == options


@pytest.mark.parametrize("cls, bad, message", [
    (StudyConfig, {"train_step": 5}, "unknown config key 'train_step'"),
    (StudyConfig, {"steps": ["nope"]}, "unknown study step"),
    (StudyConfig, {"seeds": "0,1"}, r"config key 'seeds' expects tuple\[int, \.\.\.\], got '0,1' \(str\)"),
    (StudyConfig, {"memory_l": [1, 2, 3]}, "config key 'memory_l' expects"),
    (StudyConfig, {"context_backbones": ["gru", "lstm"]}, "config key 'context_backbones': unknown backbone"),
    (StudyConfig, {"eval_max_steps": 0}, "config key 'eval_max_steps' must be >= 1 or null"),
    (StudyConfig, {"memory_seeds": []}, "config key 'memory_seeds': at least one seed, or null for the first"),
    (StudyConfig, {"context_seeds": []}, "config key 'context_seeds': at least one seed, or null"),
    (StudyConfig, {"transfer_seeds": []}, "config key 'transfer_seeds': at least one seed, or null for all"),
    (StudyConfig, {"seeds": [0, 1], "transfer_seeds": [1, 3]},
     r"config key 'transfer_seeds': .* each seed must be one of 'seeds' \[0, 1\]; got \[3\] outside them"),
    (StudyConfig, {"transfer_finetune_steps": 0}, "config key 'transfer_finetune_steps' must be >= 1, got 0"),
    (EvalOptions, {"episodes": 5}, "unknown config key 'episodes'"),
    (EvalOptions, {"num_envs": "many"}, "num_envs"),
    (RunSettings, {"num_envs": 0}, "num_envs must be >= 1"),
])
def test_unknown_keys_and_bad_values_are_errors(cls, bad, message):
    with pytest.raises(ConfigError, match=message):
        from_dict(cls, bad)


def test_words_set_study_options_or_training_overrides():
    cfg = load_study_config(None, ["train_steps=1e3", "seeds=[0, 2]", "memory_episodes=null", "model.d_model=64",
                                   "deterministic=true", "steps=[train_main, report]"])
    assert cfg == replace(StudyConfig(), train_steps=1000, seeds=(0, 2), memory_episodes=None, deterministic=True,
                          steps=("train_main", "report"), overrides=["model.d_model=64"])
    assert split_overrides(["jobs=1", "dagger.lr=1e-4", "seed=3"]) == (["jobs=1"], ["dagger.lr=1e-4", "seed=3"])
    with pytest.raises(ConfigError, match="unknown key 'train_step' in 'train_step=4': expected a study option"):
        load_study_config(None, ["train_step=4"])
    with pytest.raises(ConfigError, match="must look like key=value"):
        load_study_config(None, ["train_steps"])
    # words apply on top of a base (the smoke budgets) and of a YAML file
    assert load_study_config(None, ["jobs=2"], base=smoke_config("x")) == replace(smoke_config("x"), jobs=2)


def test_yaml_round_trip_and_errors_name_the_file(tmp_path):
    cfg = replace(smoke_config(str(tmp_path / "s")), seeds=(3, 4), memory_seeds=(3,), overrides=["model.d_model=32"])
    path = tmp_path / "study.yaml"
    path.write_text(dump_yaml(cfg))
    assert load_study_config(path) == cfg
    assert load_study_config(path, ["jobs=2", "sim.max_steps=30"]) == replace(cfg, jobs=2,
                                                                              overrides=["model.d_model=32", "sim.max_steps=30"])
    path.write_text("train_steps: many\n")
    with pytest.raises(ConfigError, match=f"config key 'train_steps' expects int, got 'many'.*{path.name}"):
        load_study_config(path)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_study_config(tmp_path / "nope.yaml")


def test_the_committed_study_json_loads_through_the_typed_config():
    data = json.loads(DOCS_STUDY.read_text())["config"]
    cfg = study_config_from_dict(data)
    assert to_dict(cfg) == {**to_dict(StudyConfig()), **data}


def test_continuing_a_study_rebuilds_its_config(tmp_path):
    cfg = smoke_config(str(tmp_path))
    state = StudyState.load(tmp_path / "study.json")
    state.check_config(cfg)
    state.save()
    again = StudyState.load(tmp_path / "study.json")
    again.check_config(replace(cfg, jobs=2, steps=("report",), html=False))     # free keys may differ
    with pytest.raises(ValueError, match=r"other settings \(seeds: \[0\] there, \[0, 1\] now; train_steps"):
        again.check_config(replace(cfg, seeds=(0, 1), train_steps=64))
    old = json.loads((tmp_path / "study.json").read_text())
    old["config"]["eval_epsiodes"] = 3                 # an old / hand-edited study.json
    (tmp_path / "study.json").write_text(json.dumps(old))
    with pytest.raises(ValueError, match="holds a study config this version cannot read .*unknown config key 'eval_epsiodes'"):
        StudyState.load(tmp_path / "study.json").check_config(cfg)

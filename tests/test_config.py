"""Typed config: presets, key=value overrides, type checks, unknown keys, extends, resolved dumps."""

from __future__ import annotations

import dataclasses
import typing

import pytest
import yaml

from lanav.backbones import BACKBONES
from lanav.config import (CONFIG_DIR, Config, ConfigError, DaggerConfig, ModelConfig, apply_overrides, config_from_dict,
                          dump_yaml, load_config, to_dict, validate_config)
from lanav.sim.experts import EXPERTS
from lanav.sim.types import SimConfig


def test_presets_have_the_paper_and_cpu_values():
    paper = load_config("paper")
    assert (paper.model.d_model, paper.model.n_layers, paper.model.context_length) == (512, 4, 500)
    assert paper.model.image_encoder == paper.model.text_encoder == "siglip"
    assert paper.rollout.num_envs == 32 and paper.rollout_length == 500
    assert paper.dagger.total_steps == 150_000_000 and paper.ppo.total_steps == 100_000_000
    assert paper.optim.lr == 2.5e-4 and paper.optim.eps == 1e-5 and paper.optim.max_grad_norm == 0.2
    assert paper.ppo.num_mini_batch == 16 and paper.ppo.lr == 1.5e-5
    assert isinstance(paper.sim, SimConfig)
    cpu = load_config("cpu")
    assert cpu.model.image_encoder == "aligned" and cpu.model.text_encoder == "minilm"
    assert cpu.model.d_model < 512 and cpu.sim.width <= 64
    # the cpu preset's PPO adds the progress shaping to OVON's fine-tune terms (README "Main job results"); the
    # paper preset keeps OVON's sparse fine-tune reward
    assert cpu.ppo.reward.kind == "progress" and paper.ppo.reward.kind == "ovon_finetune"
    assert (cpu.ppo.reward.success, cpu.ppo.reward.slack, cpu.ppo.reward.collision) == (5.0, -1e-3, -0.003)
    # every preset in configs/ loads
    for p in CONFIG_DIR.glob("*.yaml"):
        assert isinstance(load_config(p.stem), Config)


def test_defaults_are_ovon_values():
    c = Config()
    assert (c.ppo.ppo_epoch, c.ppo.num_mini_batch, c.ppo.clip, c.ppo.gamma, c.ppo.tau) == (1, 2, 0.2, 0.99, 0.95)
    assert (c.ppo.entropy_coef, c.ppo.value_loss_coef) == (0.01, 0.5)
    assert (c.ppo.critic_warmup_start, c.ppo.critic_update_start, c.ppo.actor_warmup_start, c.ppo.actor_update_start) == (
        500, 1000, 750, 1000)
    assert c.model.prev_action_dim == 32 and c.dagger.beta == 0.0 and c.dagger.expert == "teacher"
    assert c.ppo.expert_coef == 0.0          # PPO alone, no DAgger term (OVON)


def test_overrides_are_typed():
    c = load_config("cpu", ["model.d_model=48", "ppo.lr=3e-5", "bf16=true", "model.siglip_path=null",
                            "model.wsla.num_heads=2", "stages=[dagger]", "dagger.total_steps=1e5",
                            "out_dir=123", "model.cnn.channels=[8, 16]", "rollout.length=10"])
    assert c.model.d_model == 48 and isinstance(c.model.d_model, int)
    assert c.ppo.lr == 3e-5 and isinstance(c.ppo.lr, float)
    assert c.bf16 is True and c.model.siglip_path is None
    assert c.model.wsla.num_heads == 2 and c.model.options is c.model.wsla
    assert c.stages == ["dagger"] and c.dagger.total_steps == 100_000
    assert c.out_dir == "123"          # a str field keeps command-line text verbatim
    assert c.model.cnn.channels == [8, 16] and c.rollout_length == 10
    for name in BACKBONES:
        assert load_config("cpu", [f"model.backbone={name}"]).model.backbone == name


@pytest.mark.parametrize("override, words", [
    ("model.dmodel=3", ["'model.dmodel'", "d_model", "ModelConfig"]),
    ("nope=1", ["'nope'", "model", "seed"]),
    ("sim.fov=3", ["'sim.fov'", "hfov"]),
    ("model.d_model=abc", ["'model.d_model'", "int", "abc"]),
    ("sim.width=3.5", ["'sim.width'", "int"]),
    ("ppo.lr=fast", ["'ppo.lr'", "float"]),
    ("bf16=maybe", ["'bf16'", "bool"]),
    ("model.image_encoder=vit", ["'model.image_encoder'", "'cnn'", "'siglip'"]),
    ("model=3", ["'model'", "mapping"]),
    ("model.cnn.channels=[8, x]", ["'model.cnn.channels[1]'", "int"]),
    ("stages=[dagger, sft]", ["'stages[1]'", "'ppo'"]),
    ("novalue", ["key=value"]),
])
def test_bad_overrides_name_the_key(override, words):
    with pytest.raises(ConfigError) as e:
        load_config("cpu", [override])
    for w in words:
        assert w in str(e.value), (w, str(e.value))


def test_yaml_with_unknown_key_or_wrong_type_is_an_error(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("model:\n  d_model: 64\n  widht: 3\n")
    with pytest.raises(ConfigError, match=r"'model\.widht'.*known keys"):
        load_config(str(p))
    p.write_text("rollout:\n  num_envs: eight\n")
    with pytest.raises(ConfigError, match=r"'rollout\.num_envs' expects int, got 'eight'"):
        load_config(str(p))
    p.write_text("optim:\n  lr: true\n")  # a bool is not a float
    with pytest.raises(ConfigError, match=r"'optim\.lr' expects float"):
        load_config(str(p))
    p.write_text("- a\n- b\n")
    with pytest.raises(ConfigError, match="mapping at the top"):
        load_config(str(p))


def test_missing_preset_names_the_path():
    with pytest.raises(FileNotFoundError, match=r"no preset 'nosuch'.*nosuch\.yaml.*cpu"):
        load_config("nosuch")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_config("/tmp/definitely/not/here.yaml")


def test_extends_merges_recursively(tmp_path):
    p = tmp_path / "mine.yaml"
    p.write_text("extends: cpu\nmodel:\n  d_model: 32\nseed: 7\n")
    c, base = load_config(str(p)), load_config("cpu")
    assert c.model.d_model == 32 and c.seed == 7
    assert c.model.n_layers == base.model.n_layers and c.model.cnn == base.model.cnn  # untouched keys kept
    q = tmp_path / "loop.yaml"
    q.write_text(f"extends: {q}\n")
    with pytest.raises(ConfigError, match="extends itself"):
        load_config(str(q))


def test_dump_round_trips():
    c = load_config("paper", ["model.backbone=transformer", "model.transformer.num_heads=4"])
    text = dump_yaml(c)
    back = config_from_dict(yaml.safe_load(text))
    assert back == c
    assert to_dict(back) == to_dict(c)
    # overrides on an existing object, returning a new one
    d = apply_overrides(c, ["seed=3"])
    assert d.seed == 3 and c.seed == 0 and dataclasses.replace(d, seed=0) == c


@pytest.mark.parametrize("override, words", [
    ("model.backbone=lstm", ["model.backbone", "unknown backbone 'lstm'", "wsla"]),
    ("model.wsla.heads=2", ["'model.wsla.heads'", "WSLAOptions", "num_heads"]),
    ("model.wsla.expand=0", ["'model.wsla'", "expand", "expects a positive int", "got 0"]),
    ("model.transformer.acting=cached", ["'model.transformer.acting'", "'kv_cache'", "'cached'"]),
    ("model.d_model=30", ["divisible by num_heads"]),
    ("rollout.num_envs=0", ["'rollout.num_envs' must be >= 1"]),
    ("dagger.beta=1.5", ["'dagger.beta'", "[0, 1]"]),
    ("ppo.expert_coef=-0.5", ["'ppo.expert_coef'", ">= 0", "got -0.5"]),
    ("ppo.expert_coef=nan", ["'ppo.expert_coef'", "finite", "got nan"]),
    ("stages=[]", ["'stages'"]),
    ("model.image_encoder=siglip", ["'model.siglip_path'"]),
])
def test_cross_field_checks_name_the_key(override, words):
    with pytest.raises(ConfigError) as e:
        load_config("cpu", [override])
    for w in words:
        assert w in str(e.value), (w, str(e.value))


# ---------------------------------------------------------------- per-backbone options, and the old spelling


def test_each_backbone_has_its_options_section():
    from lanav.backbones import OPTIONS_TYPES, WSLAOptions

    c = load_config("cpu", ["model.backbone=wsla", "model.wsla.expand=1", "model.wsla.weighting=uniform",
                            "model.transformer.num_heads=2"])
    assert c.model.options == WSLAOptions(expand=1, weighting="uniform")
    assert c.model.transformer.num_heads == 2  # kept, unused until model.backbone=transformer
    assert set(OPTIONS_TYPES) <= set(to_dict(c.model))
    assert "backbone_options" not in to_dict(c.model)


def test_old_backbone_options_spelling_still_works_with_a_notice():
    with pytest.warns(FutureWarning, match=r"'model.backbone_options' is deprecated: write model\.wsla\.<option>"):
        c = load_config("cpu", ["model.backbone_options.expand=1", "model.backbone_options.weighting=uniform"])
    assert (c.model.wsla.expand, c.model.wsla.weighting) == (1, "uniform")
    with pytest.warns(FutureWarning):
        with pytest.raises(ConfigError, match=r"unknown config key 'model.wsla.heads'"):
            load_config("cpu", ["model.backbone_options.heads=1"])
    # a window in the old dict is the model's window; another value is refused, naming both
    with pytest.warns(FutureWarning):
        c = load_config("cpu", ["model.context_length=7", "model.backbone_options.context_length=7"])
    assert c.model.context_length == 7
    with pytest.warns(FutureWarning), pytest.raises(ConfigError, match=r"backbone_options.context_length.*differs"):
        load_config("cpu", ["model.backbone_options.context_length=5"])


def test_old_dumps_and_the_old_attribute_still_work():
    """Checkpoints store the resolved config: the ones written before the sections hold backbone_options."""
    new = load_config("tiny", ["model.backbone=deltanet", "model.deltanet.num_heads=2"])
    old = to_dict(new)
    old["model"] = {k: v for k, v in old["model"].items()
                    if k not in ("gru", "transformer", "linear_transformer", "deltanet", "gated_deltanet", "wsla")}
    old["model"]["backbone_options"] = {"num_heads": 2}
    with pytest.warns(FutureWarning):
        assert config_from_dict(old) == new
    old["model"]["backbone_options"] = {}
    assert config_from_dict(old).model.deltanet.num_heads == 4
    # the attribute (read: the selected section as a dict; write: into it) and the constructor keyword
    m = new.model
    assert m.backbone_options == {"num_heads": 2, "mlp_hidden": None, "use_short_conv": False}
    m.backbone_options = {**m.backbone_options, "use_short_conv": True}
    assert m.deltanet.use_short_conv and m.deltanet.num_heads == 2
    assert ModelConfig(backbone="wsla", backbone_options={"expand": 2}).wsla.expand == 2
    with pytest.raises(ConfigError, match=r"unknown config key 'model.wsla.heads'"):
        ModelConfig(backbone="wsla", backbone_options={"heads": 2})


def test_values_set_after_construction_are_checked_by_validation():
    c = load_config("cpu")
    c.model.wsla.expand = 0
    with pytest.raises(ConfigError, match=r"'model.wsla'.*wsla.expand expects a positive int, got 0"):
        validate_config(c)


def test_the_dagger_expert_choices_are_the_experts_lanav_sim_defines():
    # the config's Literal is written out for type checking; it must not drift from lanav.sim.experts.EXPERTS
    assert set(typing.get_args(typing.get_type_hints(DaggerConfig)["expert"])) == set(EXPERTS)

"""Typed configuration: nested dataclasses, YAML presets, ``key=value`` overrides, resolved dumps.

    cfg = load_config("cpu", ["model.backbone=gdn", "ppo.lr=3e-5"])   # preset name or YAML path
    cfg.model.d_model, cfg.rollout.num_envs, ...
    text = dump_yaml(cfg)                                             # the resolved config

Every value is checked against its field's annotation (int, float, bool, str, Literal choices,
Optional, list/tuple, dict, nested dataclass). An unknown key anywhere raises ``ConfigError`` naming
the dotted key and the known keys of that section; a wrong type names the key, the expected type and
the value given. Nothing is silently dropped or coerced beyond int -> float and command-line text ->
the field's type.

A preset may start from another with ``extends: <preset name or path>``; its keys then override the
base's, recursively (mappings merge, everything else replaces).

Defaults: the task, the training recipe's hyper-parameters (Adam, PPO, the PIRLNav schedule, rewards)
and the policy's d = 512 / 4 layers follow OVON and the paper (``shared/reference/ovon-and-habitat.md``),
but the encoders, camera (64 x 64, hfov 79), context length (100) and budgets are small offline
defaults, not the paper's: ``configs/paper.yaml`` is the paper's setting, ``configs/cpu.yaml`` the one
sized for this machine. The presets, not the defaults, are what the README's numbers use.
"""

from __future__ import annotations

import dataclasses
import math
import os
import types
import typing
import warnings
from dataclasses import InitVar, dataclass, field
from pathlib import Path
from typing import Any, Literal, Optional, Union

import yaml

from lanav.backbones.options import (OPTIONS_TYPES, BackboneOptions, DeltaNetOptions, GatedDeltaNetOptions, GRUOptions,
                                     LinearAttentionOptions, TransformerOptions, WSLAOptions)
from lanav.sim.types import SimConfig

# configs/ next to src/ in a checkout; LANAV_CONFIG_DIR points elsewhere (e.g. an installed wheel).
CONFIG_DIR = Path(os.environ.get("LANAV_CONFIG_DIR", Path(__file__).resolve().parents[2] / "configs"))


class ConfigError(ValueError):
    """A config key is unknown or its value has the wrong type; the message names the key."""


# ====================================================================== the config sections


@dataclass
class CNNConfig:
    """The small trainable image encoder of the offline default (lanav.encoders.cnn)."""

    channels: list[int] = field(default_factory=lambda: [32, 64, 64])
    kernel_sizes: list[int] = field(default_factory=lambda: [5, 3, 3])
    strides: list[int] = field(default_factory=lambda: [2, 2, 2])
    out_dim: int = 256                       # v_t's size
    norm: Literal["group", "none"] = "group"
    pool: int = 2                            # adaptive average pool to a pool x pool grid before the Linear
    goal_film: bool = False                  # condition every conv block on the goal embedding (FiLM); see encoders/cnn.py


@dataclass
class ModelConfig:
    """The policy (paper eq. 3-6): encoders, fusion, backbone, heads.

    Each backbone has its own options section (``lanav.backbones.options``); only the section named by
    ``backbone`` is used, so ``model.backbone=wsla model.wsla.expand=1`` selects and configures WSLA.
    ``options`` is the selected section. The old spelling ``backbone_options`` (a dict for the selected
    backbone: YAML ``model.backbone_options:``, ``model.backbone_options.X=`` overrides, the constructor
    keyword, the attribute) still works and writes into that section; config text using it gets a
    one-line deprecation notice.
    """

    backbone: str = "wsla"                   # any name lanav.backbones.build knows
    d_model: int = 512                       # d
    n_layers: int = 4
    context_length: int = 100                # l: the backbone's window; also the rollout length by default
    prev_action_dim: int = 32                # Embedding(7, 32); index 0 = start token; 0: the policy does not read
                                             # its previous action (episode starts still reset its memory)
    image_encoder: Literal["cnn", "aligned", "siglip"] = "cnn"
    aligned_path: Optional[str] = None       # image_encoder "aligned": tower file (None: the one shipped in the package)
    # image_encoder "aligned": what the policy reads of the tower's hidden grid (lanav.encoders.aligned):
    # "pooled" its mean over the 4x4 cells (113 floats per step), "grid" every cell (1,553 floats)
    aligned_features: Literal["pooled", "grid"] = "pooled"
    # with aligned_features "grid": a trainable per-cell projection hidden -> this many features (+ ReLU)
    # in the policy, shared by the cells, before the fusion (0: the raw grid goes into the fusion)
    aligned_cell_dim: int = 0
    text_encoder: Literal["minilm", "siglip", "hash"] = "minilm"   # "hash": offline bag-of-words, tests only
    text_dim: int = 384                      # only for text_encoder "hash" (others report their own size)
    text_prefetch: Literal["vocabulary", "none"] = "vocabulary"  # batch-encode the benchmark's goal names on first use
    siglip_path: Optional[str] = None        # local dir, or a hub id resolved in the local HF cache only
    siglip_allow_download: bool = False      # never download unless the user asks
    siglip_batch_size: int = 64              # images per SigLIP forward (memory bound)
    cnn: CNNConfig = field(default_factory=CNNConfig)
    # one options section per backbone (field name = backbone name)
    gru: GRUOptions = field(default_factory=GRUOptions)
    transformer: TransformerOptions = field(default_factory=TransformerOptions)
    linear_transformer: LinearAttentionOptions = field(default_factory=LinearAttentionOptions)
    deltanet: DeltaNetOptions = field(default_factory=DeltaNetOptions)
    gated_deltanet: GatedDeltaNetOptions = field(default_factory=GatedDeltaNetOptions)
    wsla: WSLAOptions = field(default_factory=WSLAOptions)
    backbone_options: InitVar[Optional[dict]] = None   # deprecated: options of the selected backbone, as a dict

    def __post_init__(self, backbone_options: Optional[dict]) -> None:
        if isinstance(backbone_options, dict):
            self._set_legacy_options(backbone_options)

    @property
    def options(self) -> BackboneOptions:
        """The options section of the selected backbone (``getattr(self, self.backbone)``)."""
        if self.backbone not in OPTIONS_TYPES:
            raise ConfigError(f"config key 'model.backbone' expects one of {', '.join(OPTIONS_TYPES)}, "
                              f"got {self.backbone!r}")
        return getattr(self, self.backbone)

    def _get_legacy_options(self) -> dict[str, Any]:
        return self.options.as_dict() if self.backbone in OPTIONS_TYPES else {}

    def _set_legacy_options(self, values: dict) -> None:
        """Deprecated ``backbone_options = {...}``: those values (the rest default) into the selected section."""
        values = dict(values)
        _legacy_context_length(values, self.context_length, "model.backbone_options")
        name = self.options.backbone  # (checks the backbone name)
        setattr(self, name, from_dict(OPTIONS_TYPES[name], values, f"model.{name}"))  # ConfigError naming the key

    @classmethod
    def upgrade_legacy(cls, data: dict, prefix: str) -> dict:
        """``from_dict`` hook: a mapping's ``backbone_options`` moves into the selected backbone's section."""
        if "backbone_options" not in data:
            return data
        data = dict(data)
        legacy = data.pop("backbone_options")
        where = f"{prefix}.backbone_options" if prefix else "backbone_options"
        if legacy is None:
            return data
        if not isinstance(legacy, dict):
            raise ConfigError(f"config key {where!r} expects a mapping, got {legacy!r}")
        name = data.get("backbone", cls.backbone)
        section = f"{prefix}.{name}" if prefix else str(name)
        example = next((k for k in legacy if k != "context_length"), None)
        if legacy:
            warnings.warn(f"config key {where!r} is deprecated: write {section}.<option>"
                          + (f" (e.g. {section}.{example}=...)" if example else ""), FutureWarning, stacklevel=4)
        legacy = dict(legacy)
        _legacy_context_length(legacy, data.get("context_length", cls.context_length), where)
        if name in OPTIONS_TYPES:
            data[name] = {**(data.get(name) or {}), **legacy}
        elif legacy:
            raise ConfigError(f"config key {where!r}: unknown backbone {name!r}; known backbones: "
                              f"{', '.join(OPTIONS_TYPES)}")
        return data


ModelConfig.backbone_options = property(  # the deprecated attribute beside the InitVar of the same name
    ModelConfig._get_legacy_options, ModelConfig._set_legacy_options,
    doc="Deprecated: the selected backbone's options as a dict (reads a copy; assigning sets that section).")


def _legacy_context_length(values: dict, context_length: Any, where: str) -> None:
    """The old dict could carry ``context_length`` (now only ``model.context_length``): equal values are dropped."""
    if "context_length" in values:
        v = values.pop("context_length")
        if v is not None and str(v) != str(context_length):
            raise ConfigError(f"config key {where + '.context_length'!r} = {v!r} differs from 'model.context_length' "
                              f"= {context_length!r}; the window is model.context_length only now: set that")


@dataclass
class DataConfig:
    """Where the episodes come from (lanav.sim.dataset)."""

    root: Optional[str] = None               # None: the embedded benchmark's default location
    style: str = "default"                   # generator style of the default dataset ("default" | "hssd")
    train_split: str = "train"
    val_split: str = "val_seen"
    # Episodes start at most this far (geodesic metres) from the goal, in training and in the trainer's
    # validation alike; None: OVON's 1-30 m. With ``root`` None the default dataset is generated with
    # this limit (its own cache entry); a given ``root`` is filtered (dropped episodes are counted).
    max_start_distance: Optional[float] = None
    # Generate the default dataset with no start that sees an instance of its goal (not OVON's rule:
    # lanav.sim.episodes.EpisodeRules.goal_out_of_sight); ignored when ``root`` is given
    goal_out_of_sight: bool = False
    # (homes, episodes per home) per split of the generated default dataset, overriding
    # lanav.sim.dataset.DEFAULT_SIZES; ignored when ``root`` is given
    sizes: dict[str, list[int]] = field(default_factory=dict)


@dataclass
class RolloutConfig:
    num_envs: int = 32                       # per process (GPU / rank)
    length: Optional[int] = None             # steps per env per rollout; None -> model.context_length
    shuffle: bool = True
    # Training context (lanav.train.rollout). True: the backbone state (recurrent matrices, the
    # Transformer's KV window) carries across rollouts, so a recurrent backbone's training context is
    # the whole episode and the rollout length only truncates back-propagation. False: every rollout
    # starts from a fresh state, mid-episode too, so no backbone sees more than the rollout length
    # (= l) tokens in training, as eq. 4's Z_t and OVON's Transformer update (which re-runs every
    # rollout chunk from scratch). Acting and the update both start there, so the update stays exact.
    carry_state: bool = True
    # the training collector acts through torch.compile (lanav.policy.compiled: the embedding, backbone step
    # and heads fused; equal to eager acting to float rounding, not bit for bit); the compile (~20-35 s on a
    # 2-core CPU, once per run) pays for itself in small models whose acting is per-op bound (the cpu preset)
    compile_act: bool = False


@dataclass
class OptimConfig:
    lr: float = 2.5e-4
    eps: float = 1e-5
    max_grad_norm: float = 0.2
    weight_decay: float = 0.0


@dataclass
class DaggerConfig:
    """Stage 1: the student acts, the loss is -log pi(a_expert)."""

    total_steps: int = 150_000_000           # env steps over all ranks
    expert: Literal["teacher", "oracle", "seeker", "committed", "approach"] = "teacher"
    beta: float = 0.0                        # probability of executing the expert's action (OVON: 0)
    beta_decay: float = 1.0                  # beta <- beta * beta_decay after every update
    epochs: int = 1
    num_mini_batch: int = 2
    lr: Optional[float] = None               # None -> optim.lr
    inflection_weight: float = 1.0           # loss weight of steps where the expert's action changes (Habitat-Web: 3.48)
    entropy_coef: float = 0.0                # entropy bonus in the DAgger loss
    # past rollouts whose rows each update also trains on (DAgger's aggregated dataset, bounded;
    # lanav.train.replay); 0: the current rollout only. epochs passes over replay + 1 rollouts.
    replay: int = 0
    # a checkpoint (dir, run dir or latest.json) whose weights the stage starts from: a curriculum, e.g. the
    # cpu preset's short-episode policy continued on long episodes; None -> the model's initialisation
    init_from: Optional[str] = None
    # probability per step of executing a random non-STOP action instead (DART-style noise injection,
    # lanav.train.rollout.perturbed_actions): more recovery states for the expert to label; 0: off
    perturb: float = 0.0


@dataclass
class RewardConfig:
    """Reward options (reference: habitat-lab / OVON)."""

    # "distance": + coef * (d_{t-1} - d_t) each step; "progress": + coef * max(0, closest so far - d_t) (pays
    # only for a new closest distance, never charges moving away: PoliFormer / SPOC); "ovon_finetune": no shaping
    kind: Literal["ovon_finetune", "distance", "progress"] = "ovon_finetune"
    slack: float = -1e-3                     # per step
    success: float = 5.0                     # OVON fine-tune: 5.0; RL from scratch: 2.5
    collision: float = -0.003                # OVON fine-tune: -0.003 per collision
    distance_coef: float = 1.0               # the shaping's coefficient ("distance", "progress")
    # an exploration reward: + coverage for each step into a cell of coverage_cell metres the episode has not
    # visited (lanav.sim.coverage; the embedded benchmark only); 0: off
    coverage: float = 0.0
    coverage_cell: float = 1.0


@dataclass
class PPOConfig:
    """Stage 2: PPO fine-tuning from the DAgger checkpoint, as OVON / PIRLNav (``lanav.train.schedules``).

    Defaults are OVON's fine-tune recipe (``config/experiments/transformer_rl_finetune.yaml`` and
    ``ovon/utils/lr_scheduler.py``): critic at the Adam lr (2.5e-4) until update 500, linearly down to
    1.5e-5 at 1000; actor frozen until 750, linearly up to 1.5e-5 at 1000; both constant after;
    advantages not normalised; no sliding; the previous-action embedding frozen; the boundaries in
    the run's own updates, as OVON counts them (the paper preset counts them in a reference batch).
    """

    total_steps: int = 100_000_000
    init_from: Optional[str] = None          # DAgger checkpoint (dir); None -> the run's own DAgger stage
    ppo_epoch: int = 1
    num_mini_batch: int = 2                  # OVON: 2; the paper: 16
    clip: float = 0.2
    value_loss_coef: float = 0.5
    entropy_coef: float = 0.01
    gamma: float = 0.99
    tau: float = 0.95                        # GAE lambda
    use_gae: bool = True
    normalize_advantage: bool = False        # OVON's fine-tune: use_normalized_advantage False
    lr: float = 1.5e-5                       # fine-tune lr: the actor's after its warm-up, the critic's after its decay
    critic_lr: Optional[float] = None        # the critic's lr before its decay; None -> optim.lr (OVON: 2.5e-4)
    linear_lr_decay: bool = False            # not OVON's: also scale both lrs by 1 -> 0 over the stage
    # PIRLNav boundaries (OVON's names: start_critic_warmup_at, ...), in updates of ``schedule_unit_steps``
    # env steps. critic: critic_lr until critic_warmup_start, -> lr at critic_update_start; actor: 0
    # (frozen) until actor_warmup_start, -> lr at actor_update_start
    critic_warmup_start: int = 500
    critic_update_start: int = 1000
    actor_warmup_start: int = 750
    actor_update_start: int = 1000
    # env steps per schedule update (a documented reference batch), so the boundaries keep their env
    # steps when GPUs or the rollout length change; None: the run's own update (num_envs x rollout
    # length x ranks), OVON's literal unit (and the meaning of configs written before this key). The
    # paper preset: 25,600 = 8 GPUs x 32 envs x OVON's rollout of 100.
    schedule_unit_steps: Optional[int] = None
    allow_sliding: Optional[bool] = False    # in the PPO stage's envs; None -> sim.allow_sliding (OVON RL: off)
    # modules (attributes of the policy) kept frozen during the whole PPO stage (OVON: the previous-action
    # embedding; its SigLIP encoders are frozen throughout). cpu also freezes its trainable CNN.
    frozen_modules: list[str] = field(default_factory=lambda: ["prev_action_embed"])
    reward: RewardConfig = field(default_factory=RewardConfig)
    # not OVON's (0: off): + expert_coef x DAgger's loss on PPO's own rollouts, the expert (dagger.expert) labelling
    # every state the policy reaches (beta = 0; DAgger's inflection weights). Keeps the fine-tuned policy near the
    # teacher's search while PPO learns from the reward (lanav.train.ppo.ppo_update)
    expert_coef: float = 0.0


@dataclass
class LoggingConfig:
    tensorboard: bool = True
    jsonl: bool = True
    progress: bool = True
    log_interval: int = 1                    # updates between log lines


@dataclass
class EvalConfig:
    interval_steps: int = 5_000_000          # env steps between validation runs; 0 = off
    episodes: int = 100
    num_envs: int = 8
    deterministic: bool = False
    metric: str = "success"                  # which metric picks the best checkpoint
    allow_sliding: bool = False              # OVON evaluates without sliding (its DAgger configs slide)


@dataclass
class CheckpointConfig:
    interval_steps: int = 1_000_000          # env steps between checkpoints; 0 = only at the end
    keep_last: int = 2
    keep_best: bool = True


@dataclass
class HabitatConfig:
    """The habitat-lab backend (``backend: habitat``; lanav.habitat, the ``[habitat]`` extra, docs/habitat.md)."""

    simulator: str = "LANavEmbeddedSim-v0"   # the embedded homes in habitat; with habitat-sim: Sim-v0 / OVONSim-v0
    data_path: Optional[str] = None          # <root>/{split}/{split}.json.gz; None: the embedded dataset ``data`` names
    scenes_dir: Optional[str] = None         # None: <root>/scenes (embedded datasets keep their homes there)
    train_split: Optional[str] = None        # split names in data_path (e.g. val_unseen_easy); None: data.*_split
    val_split: Optional[str] = None
    agent_height: Optional[float] = None     # OVON: 1.41 m; None: sim.camera_height
    navmesh: dict[str, Any] = field(default_factory=dict)   # agent keys, e.g. {max_climb: 0.1}
    goal_cache: Optional[str] = None         # {category: vector} file for the OVON-form goal sensor
    overrides: list[str] = field(default_factory=list)      # habitat-lab (hydra) overrides, applied last
    threaded: bool = False                   # envs in threads of this process instead of worker processes


@dataclass
class Config:
    """The whole run."""

    model: ModelConfig = field(default_factory=ModelConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    data: DataConfig = field(default_factory=DataConfig)
    rollout: RolloutConfig = field(default_factory=RolloutConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    dagger: DaggerConfig = field(default_factory=DaggerConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    logging: LoggingConfig = field(default_factory=LoggingConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    backend: Literal["embedded", "habitat"] = "embedded"   # which simulator trains and evaluates (lanav.train.backends)
    habitat: HabitatConfig = field(default_factory=HabitatConfig)
    stages: list[Literal["dagger", "ppo"]] = field(default_factory=lambda: ["dagger", "ppo"])
    seed: int = 0
    out_dir: str = "runs/default"
    device: str = "auto"                     # "auto" | "cpu" | "cuda" | "cuda:1" ...
    bf16: bool = False                       # autocast the policy's forward/backward in bfloat16
    deterministic_torch: bool = False        # torch.use_deterministic_algorithms for exact reruns
    num_threads: int = 0                     # torch intra-op threads; 0 = leave torch's default

    @property
    def rollout_length(self) -> int:
        """Steps per env per rollout: ``rollout.length`` or the context length ``l``."""
        return self.rollout.length if self.rollout.length is not None else self.model.context_length


# ====================================================================== generic mechanism


class _CliText(str):
    """A value typed on the command line: parsed for the field's type, kept verbatim for str fields."""


def _type_name(tp: Any) -> str:
    if dataclasses.is_dataclass(tp):
        return f"a mapping ({tp.__name__})"
    origin = typing.get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin in (Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(tp))
    if tp is type(None):
        return "null"
    if origin is not None:
        return repr(tp).replace("typing.", "")
    return getattr(tp, "__name__", repr(tp))


def _fail(key: str, tp: Any, value: Any) -> None:
    kind = "command-line text" if isinstance(value, _CliText) else type(value).__name__
    raise ConfigError(f"config key {key!r} expects {_type_name(tp)}, got {str(value) if isinstance(value, _CliText) else value!r} ({kind})")


def _coerce(value: Any, tp: Any, key: str) -> Any:
    """``value`` checked (and, from command-line text, converted) to annotation ``tp``."""
    if tp is Any:
        return yaml.safe_load(value) if isinstance(value, _CliText) else value
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, dict):
            _fail(key, tp, value)
        return from_dict(tp, value, key)
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (Union, types.UnionType):
        if isinstance(value, _CliText) and type(None) in args and value.strip().lower() in ("null", "none", "~"):
            return None
        if value is None:
            if type(None) in args:
                return None
            _fail(key, tp, value)
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(value, a, key)
            except ConfigError as e:
                errors.append(e)
        _fail(key, tp, value)
    if origin is Literal:
        v = str(value) if isinstance(value, _CliText) else value
        if v not in args:
            _fail(key, tp, value)
        return v
    if origin in (list, tuple):
        if isinstance(value, _CliText):
            value = yaml.safe_load(value)
        if not isinstance(value, (list, tuple)):
            _fail(key, tp, value)
        if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
            if len(args) != len(value):
                _fail(key, tp, value)
            return tuple(_coerce(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
        elem = args[0] if args else Any
        out = [_coerce(v, elem, f"{key}[{i}]") for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    if origin is dict:
        if isinstance(value, _CliText):
            value = yaml.safe_load(value)
        if not isinstance(value, dict):
            _fail(key, tp, value)
        vt = args[1] if len(args) == 2 else Any
        return {str(k): _coerce(v, vt, f"{key}.{k}") for k, v in value.items()}
    if tp is str:
        if isinstance(value, str):
            return str(value)
        _fail(key, tp, value)
    if tp is bool:
        if isinstance(value, _CliText):
            low = value.strip().lower()
            if low in ("true", "yes", "on", "1"):
                return True
            if low in ("false", "no", "off", "0"):
                return False
        if isinstance(value, bool):
            return value
        _fail(key, tp, value)
    if tp is int:
        if isinstance(value, _CliText):
            try:
                return int(value.replace("_", ""))
            except ValueError:
                try:  # 1e6 / 150e6 on the command line
                    f = float(value)
                except ValueError:
                    _fail(key, tp, value)
                if f.is_integer():
                    return int(f)
                _fail(key, tp, value)
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        _fail(key, tp, value)
    if tp is float:
        if isinstance(value, str):  # command line, or YAML 1.1 reading "1e-5" as text
            try:
                return float(value)
            except ValueError:
                _fail(key, tp, value)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        _fail(key, tp, value)
    raise ConfigError(f"config key {key!r} has an unsupported annotation {tp!r}")


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def from_dict(cls: type, data: dict[str, Any], prefix: str = ""):
    """Build dataclass ``cls`` from a (nested) mapping, checking every key and value."""
    if not isinstance(data, dict):
        raise ConfigError(f"config section {prefix or cls.__name__!r} expects a mapping, got {data!r}")
    upgrade = getattr(cls, "upgrade_legacy", None)  # a section's translation of deprecated keys
    if upgrade is not None:
        data = upgrade(data, prefix)
    hints = _hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    for k in data:
        if k not in names:
            where = f"{prefix}.{k}" if prefix else str(k)
            raise ConfigError(
                f"unknown config key {where!r}; known keys of {prefix or 'the top level'} ({cls.__name__}): "
                + ", ".join(names)
            )
    kwargs = {k: _coerce(v, hints[k], f"{prefix}.{k}" if prefix else k) for k, v in data.items()}
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"config section {prefix or cls.__name__!r}: {e}") from e


def to_dict(obj: Any) -> Any:
    """Plain (YAML-safe) nested dict / list / scalars of a config dataclass."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {str(k): to_dict(v) for k, v in obj.items()}
    return obj


def dump_yaml(cfg: Any) -> str:
    return yaml.safe_dump(to_dict(cfg), sort_keys=False)


def _merge(base: dict, top: dict) -> dict:
    """Recursive merge: mappings merge key by key, other values (lists included) replace."""
    out = dict(base)
    for k, v in top.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def parse_override(text: str) -> tuple[list[str], _CliText]:
    """``"a.b.c=value"`` -> (["a", "b", "c"], value)."""
    if "=" not in text:
        raise ConfigError(f"override {text!r} must look like key=value (e.g. model.d_model=128)")
    key, value = text.split("=", 1)
    parts = key.strip().split(".")
    if not all(parts):
        raise ConfigError(f"override {text!r} has an empty key part")
    return parts, _CliText(value.strip())


def apply_overrides_to_dict(data: dict, overrides: list[str]) -> dict:
    """Set every ``key=value`` in a nested mapping (keys are checked later, by ``from_dict``)."""
    data = _merge({}, data)
    for text in overrides:
        parts, value = parse_override(text)
        node = data
        for i, p in enumerate(parts[:-1]):
            nxt = node.get(p)
            if nxt is None:
                nxt = node[p] = {}
            elif not isinstance(nxt, dict):
                raise ConfigError(f"override {text!r}: {'.'.join(parts[:i + 1])!r} is not a section")
            else:
                nxt = node[p] = dict(nxt)
            node = nxt
        node[parts[-1]] = value
    return data


def apply_overrides(cfg: Any, overrides: list[str]):
    """A new config of ``cfg``'s type with the ``key=value`` overrides applied (and checked)."""
    return from_dict(type(cfg), apply_overrides_to_dict(to_dict(cfg), list(overrides)))


def preset_path(name_or_path: str | os.PathLike) -> Path:
    """A preset name (``configs/<name>.yaml``) or a YAML file path -> the file; FileNotFoundError names both."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        if not p.is_file():
            raise FileNotFoundError(f"config file {str(p)!r} does not exist")
        return p
    q = CONFIG_DIR / f"{name_or_path}.yaml"
    if not q.is_file():
        known = sorted(x.stem for x in CONFIG_DIR.glob("*.yaml")) if CONFIG_DIR.is_dir() else []
        raise FileNotFoundError(
            f"no preset {str(name_or_path)!r}: {str(q)!r} does not exist (presets in {str(CONFIG_DIR)!r}: {known})"
        )
    return q


def load_preset_dict(name_or_path: str | os.PathLike, _seen: tuple[Path, ...] = ()) -> dict:
    """The preset's mapping with ``extends`` resolved (not yet type-checked)."""
    path = preset_path(name_or_path).resolve()
    if path in _seen:
        raise ConfigError(f"config {str(path)!r} extends itself (chain: {[str(s) for s in _seen]})")
    with open(path) as f:
        data = yaml.safe_load(f) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"config file {str(path)!r} must hold a mapping at the top, got {type(data).__name__}")
    base = data.pop("extends", None)
    if base is not None:
        base_path = Path(base)
        if not base_path.is_absolute() and (path.parent / base).exists():
            base = path.parent / base
        data = _merge(load_preset_dict(base, _seen + (path,)), data)
    return data


_POSITIVE = ("model.d_model", "model.n_layers", "model.context_length", "model.cnn.out_dim",
             "rollout.num_envs", "dagger.epochs", "dagger.num_mini_batch", "ppo.ppo_epoch", "ppo.num_mini_batch",
             "eval.num_envs", "sim.width", "sim.height", "sim.max_steps")


def validate_config(cfg: Config, check_schedule: bool = True) -> Config:
    """Cross-field checks a type cannot express; ConfigError naming the key. Returns ``cfg``.

    ``check_schedule`` False skips ``check_ppo_schedule`` (a finished run's config, read to evaluate it)."""
    for key in _POSITIVE:
        obj = cfg
        for part in key.split("."):
            obj = getattr(obj, part)
        if obj < 1:
            raise ConfigError(f"config key {key!r} must be >= 1, got {obj!r}")
    if cfg.model.prev_action_dim < 0:
        raise ConfigError(f"config key 'model.prev_action_dim' must be >= 0 (0: no previous-action input), "
                          f"got {cfg.model.prev_action_dim!r}")
    if cfg.model.aligned_cell_dim < 0:
        raise ConfigError(f"config key 'model.aligned_cell_dim' must be >= 0, got {cfg.model.aligned_cell_dim!r}")
    if cfg.rollout.length is not None and cfg.rollout.length < 1:
        raise ConfigError(f"config key 'rollout.length' must be >= 1 or null, got {cfg.rollout.length!r}")
    if not cfg.stages:
        raise ConfigError("config key 'stages' must name at least one stage ('dagger', 'ppo')")
    if not 0.0 <= cfg.dagger.perturb <= 1.0:
        raise ConfigError(f"config key 'dagger.perturb' must lie in [0, 1], got {cfg.dagger.perturb!r}")
    if not (math.isfinite(cfg.ppo.expert_coef) and cfg.ppo.expert_coef >= 0.0):
        raise ConfigError(f"config key 'ppo.expert_coef' must be a finite number >= 0 (0: off), got {cfg.ppo.expert_coef!r}")
    if not 0.0 <= cfg.dagger.beta <= 1.0:
        raise ConfigError(f"config key 'dagger.beta' must lie in [0, 1], got {cfg.dagger.beta!r}")
    if check_schedule:
        check_ppo_schedule(cfg)
    else:
        check_ppo_schedule_form(cfg)
    m = cfg.model
    if m.image_encoder == "siglip" or m.text_encoder == "siglip":
        if not m.siglip_path:
            raise ConfigError("config key 'model.siglip_path' must name a SigLIP checkpoint (a local directory, or a hub "
                              "id in the local HF cache) when a SigLIP encoder is selected")
    if m.backbone not in OPTIONS_TYPES:
        raise ConfigError(f"config key 'model.backbone': unknown backbone {m.backbone!r}; known backbones: "
                          f"{', '.join(OPTIONS_TYPES)}")
    try:
        type(m.options)(**m.options.as_dict())  # values assigned after construction are checked too
    except ValueError as e:
        raise ConfigError(f"config section 'model.{m.backbone}': {e}") from None
    heads = getattr(m.options, "num_heads", None)
    if heads is not None and m.d_model % heads != 0:
        raise ConfigError(f"config keys 'model.d_model' / 'model.{m.backbone}.num_heads': d_model={m.d_model} must be "
                          f"divisible by num_heads={heads}")
    return cfg


def check_ppo_schedule_form(cfg: Config) -> None:
    """ConfigError when the PPO schedule's boundaries or unit are malformed."""
    p = cfg.ppo
    for a, b in (("critic_warmup_start", "critic_update_start"), ("actor_warmup_start", "actor_update_start")):
        if getattr(p, a) < 0 or getattr(p, b) < getattr(p, a):
            raise ConfigError(f"config keys 'ppo.{a}' / 'ppo.{b}' need 0 <= {a} <= {b}, "
                              f"got {getattr(p, a)} and {getattr(p, b)}")
    if p.schedule_unit_steps is not None and p.schedule_unit_steps < 1:
        raise ConfigError(f"config key 'ppo.schedule_unit_steps' must be >= 1 or null, got {p.schedule_unit_steps!r}")


def check_ppo_schedule(cfg: Config, world_size: int = 1) -> None:
    """ConfigError when the PPO stage's schedule is malformed or its actor never reaches its full lr.

    With ``ppo.schedule_unit_steps`` None the boundaries count the run's own updates (num_envs x
    rollout length x ``world_size`` env steps), so more ranks reach them later: the trainer repeats
    this check with its world size.
    """
    check_ppo_schedule_form(cfg)
    p = cfg.ppo
    if "ppo" not in cfg.stages or p.total_steps <= 0:
        return
    per_update = cfg.rollout.num_envs * cfg.rollout_length * max(1, int(world_size))
    unit = p.schedule_unit_steps if p.schedule_unit_steps is not None else per_update
    updates = -(-p.total_steps // per_update)
    last = (updates - 1) * per_update / unit      # schedule position of the stage's last update
    if last < p.actor_update_start:
        unit_text = "the run's own update" if p.schedule_unit_steps is None else "ppo.schedule_unit_steps"
        raise ConfigError(
            f"config key 'ppo.total_steps' ({p.total_steps}) is too short for the PPO schedule: the actor reaches its "
            f"full lr at ppo.actor_update_start = {p.actor_update_start} updates of {unit} env steps ({unit_text}) = "
            f"{p.actor_update_start * unit} env steps, but the stage's {updates} updates of {per_update} env steps "
            f"({max(1, int(world_size))} rank(s)) end at {updates * per_update}; lengthen ppo.total_steps or move "
            f"the boundaries earlier")


def load_config(preset: str | os.PathLike | None = None, overrides: list[str] | tuple[str, ...] = ()) -> Config:
    """Defaults <- preset (name in configs/ or YAML path; None: defaults only) <- ``key=value`` overrides."""
    data = load_preset_dict(preset) if preset is not None else {}
    try:
        return validate_config(from_dict(Config, apply_overrides_to_dict(data, list(overrides))))
    except ConfigError as e:
        if preset is not None:
            raise ConfigError(f"{e} (in config {str(preset)!r} with overrides {list(overrides)})") from None
        raise


def config_from_dict(data: dict) -> Config:
    """A ``Config`` from a resolved dump (e.g. the one stored in a checkpoint). The PPO schedule's length
    is not re-checked: the run is over, and configs written before that check must still load."""
    return validate_config(from_dict(Config, data), check_schedule=False)

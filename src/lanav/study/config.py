"""The study's options: a typed config, loaded, checked and saved like ``lanav.config.Config``.

    cfg = load_study_config(None, ["train_steps=5000", "seeds=[0,1,2]"])     # defaults <- YAML <- key=value
    cfg = study_config_from_dict(json.loads(Path("study/study.json").read_text())["config"])
    text = dump_yaml(cfg)                                                     # lanav.config.dump_yaml

Every value is checked against its field's annotation by ``lanav.config.from_dict`` (an unknown key,
or a value of the wrong type, is a ``ConfigError`` naming the key, what it expects and what was given);
``StudyConfig.__post_init__`` adds the checks a type cannot express (known steps and backbones, counts
>= 1), naming the key too.

``lanav study`` takes ``key=value`` words: a word whose key is a StudyConfig field sets that option;
one whose first part is a section or field of the training ``Config`` (``model.d_model=128``) is a
training override for every run of the study (``StudyConfig.overrides``); anything else is an error.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from lanav.backbones import BACKBONES
from lanav.config import Config, ConfigError, apply_overrides_to_dict, from_dict, parse_override
from lanav.study import paper_numbers as paper

# The study's steps in the order they run; lanav.study.steps registers one module for each.
STEP_NAMES: tuple[str, ...] = ("train_main", "eval_main", "distance", "memory", "context", "ablation", "efficiency",
                               "trajectories", "transfer", "report")


@dataclass
class StudyConfig:
    """What the study runs. Defaults: the ``cpu`` preset's two-stage recipe (DAgger then PPO, on its
    short-episode data) at half its budget, 3 seeds, sized for ~2.3 hours on a 2-core Xeon, ~5.8 on a 2-core EPYC (docs/study)."""

    out: str = "study"
    preset: str = "cpu"
    overrides: list[str] = field(default_factory=list)        # key=value for every training run
    backbones: tuple[str, ...] = paper.BACKBONE_ORDER
    seeds: tuple[int, ...] = (0, 1, 2)
    # the budget of every planned run: the cpu preset's recipe at half its steps (300k + 600k there),
    # ~6 min per run on one core; 32 runs of it are most of the study's time
    train_steps: int = 150_000            # DAgger env steps per training run
    ppo_steps: int = 300_000              # PPO env steps per run after DAgger (0: DAgger only)
    eval_episodes: int = 100              # per split (the first N of each split: every policy sees the same ones)
    eval_num_envs: int = 30               # one batched env per split: acting is batched, ~1.7x the rate of 8
    eval_max_steps: int | None = None     # None: the preset's episode cap
    deterministic: bool = False           # evaluation actions: sampled (habitat-baselines' way) or argmax
    memory_l: tuple[int, int] = (1, 100)  # Transformer windows compared at the same budget and rollout length
    # seeds of the memory runs; None: the first of ``seeds`` (each seed costs two runs)
    memory_seeds: tuple[int, ...] | None = None
    # DAgger env steps of each memory run (None: train_steps, and its PPO stage as every run). The
    # DAgger-only study of 2026-12-13 needed 600k here: at 150k DAgger steps neither window had learned
    # enough for memory to show; the two-stage recipe learns more at its budget
    memory_train_steps: int | None = None
    # evaluation episodes per split of the memory check (None: the whole split; cpu preset: 1,114 in
    # all): the difference it looks for is a few points, so it needs more episodes than Table 1
    memory_episodes: int | None = None
    context_backbones: tuple[str, ...] = ("transformer", "wsla")
    context_l_train: tuple[int, ...] = (16, 64)     # in addition to the preset's l (own runs: restarted context)
    context_l_test: tuple[int, ...] = (8, 32, 128, 500)
    context_episodes: int = 30            # per split, for each (policy, l_test)
    # seeds of the context sweep's runs; None: the first of ``seeds`` (each seed costs one run per backbone
    # and l_train: 6 with the defaults); several: each curve point is the mean over seeds, the l_train
    # differences are paired by (seed, episode)
    context_seeds: tuple[int, ...] | None = None
    ablation_expand: int = 4              # E of the expanded variants (the paper: 4)
    # transfer: fine-tuning goes on in the checkpoint's last stage (PPO) on hssd-style homes; 100k steps are
    # ~22 % of a run's 450k, as the paper's 60M HSSD steps are of its 250M (150M DAgger + 100M PPO)
    transfer_finetune_steps: int = 100_000
    transfer_episodes: int = 100
    # seeds whose main Transformer and WSLA runs are fine-tuned (each seed: two fine-tunes, ~22 % of a run
    # each); None: every one of ``seeds`` (the table pools them, the differences are paired by (seed, episode))
    transfer_seeds: tuple[int, ...] | None = None
    trajectories: int = 4                 # paired maps
    video: bool = True
    steps: tuple[str, ...] = STEP_NAMES   # which steps to run
    progress: bool = True
    html: bool = True
    jobs: int = 2                         # training runs / evaluations in parallel processes (each uses one core)

    def __post_init__(self) -> None:
        bad = [s for s in self.steps if s not in STEP_NAMES]
        if bad:
            raise ConfigError(f"config key 'steps': unknown study step(s) {bad}; steps: {', '.join(STEP_NAMES)}")
        if not self.seeds:
            raise ConfigError("config key 'seeds': the study needs at least one seed, got ()")
        for key, none_means in (("memory_seeds", "the first of 'seeds'"), ("context_seeds", "the first of 'seeds'"),
                                ("transfer_seeds", "all of 'seeds'")):
            if getattr(self, key) is not None and not getattr(self, key):
                raise ConfigError(f"config key {key!r}: at least one seed, or null for {none_means}; got ()")
        if self.transfer_seeds is not None:
            outside = [x for x in self.transfer_seeds if x not in self.seeds]
            if outside:
                raise ConfigError(f"config key 'transfer_seeds': the transfer fine-tunes the main runs, so each seed must "
                                  f"be one of 'seeds' {list(self.seeds)}; got {outside} outside them")
        for key in ("backbones", "context_backbones"):
            badb = [b for b in getattr(self, key) if b not in BACKBONES]
            if badb:
                raise ConfigError(f"config key {key!r}: unknown backbone(s) {badb}; known: {', '.join(BACKBONES)}")
        for key in ("jobs", "train_steps", "eval_episodes", "eval_num_envs", "context_episodes", "ablation_expand",
                    "transfer_episodes", "transfer_finetune_steps"):
            if getattr(self, key) < 1:
                raise ConfigError(f"config key {key!r} must be >= 1, got {getattr(self, key)!r}")
        for key in ("ppo_steps", "trajectories"):
            if getattr(self, key) < 0:
                raise ConfigError(f"config key {key!r} must be >= 0, got {getattr(self, key)!r}")
        for key in ("eval_max_steps", "memory_train_steps", "memory_episodes"):
            v = getattr(self, key)
            if v is not None and v < 1:
                raise ConfigError(f"config key {key!r} must be >= 1 or null, got {v!r}")
        for key in ("memory_l", "context_l_train", "context_l_test"):
            if any(v < 1 for v in getattr(self, key)):
                raise ConfigError(f"config key {key!r} holds context lengths, each >= 1, got {list(getattr(self, key))}")


def smoke_config(out: str) -> StudyConfig:
    """Tiny budgets for the test suite: every step runs, nothing learns."""
    return StudyConfig(out=out, preset="tiny", seeds=(0,), train_steps=32, ppo_steps=0, eval_episodes=2,
                       eval_num_envs=2, eval_max_steps=20, memory_l=(1, 4), memory_train_steps=48, memory_episodes=2,
                       context_backbones=("transformer", "wsla"),
                       context_l_train=(4,), context_l_test=(2, 8), context_episodes=1, ablation_expand=2,
                       transfer_finetune_steps=16, transfer_episodes=2, trajectories=1, video=True, html=True,
                       progress=False, jobs=1)


STUDY_KEYS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(StudyConfig))
TRAINING_KEYS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(Config))


def study_config_from_dict(data: dict) -> StudyConfig:
    """A StudyConfig from a mapping (a YAML file, the ``config`` of a study.json); ConfigError naming the key."""
    return from_dict(StudyConfig, data)


def split_overrides(words: list[str] | tuple[str, ...]) -> tuple[list[str], list[str]]:
    """``key=value`` words -> (study options, training overrides); see the module docstring."""
    study, training = [], []
    for w in words:
        parts, _ = parse_override(w)
        if parts[0] in STUDY_KEYS and len(parts) == 1:
            study.append(w)
        elif parts[0] in TRAINING_KEYS:
            training.append(w)
        else:
            raise ConfigError(f"unknown key {'.'.join(parts)!r} in {w!r}: expected a study option "
                              f"({', '.join(STUDY_KEYS)}) or a training config key under "
                              f"{', '.join(TRAINING_KEYS)} (e.g. model.d_model=128)")
    return study, training


def load_study_config(path: str | os.PathLike | None = None, overrides: list[str] | tuple[str, ...] = (),
                      base: StudyConfig | None = None) -> StudyConfig:
    """``base`` (default: StudyConfig()) <- a YAML file of study options (None: none) <- ``key=value``
    words (study options, or training overrides appended to ``overrides``; ``split_overrides``)."""
    data = dataclasses.asdict(base if base is not None else StudyConfig())
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"study config file {str(p)!r} does not exist")
        loaded = yaml.safe_load(p.read_text()) or {}
        if not isinstance(loaded, dict):
            raise ConfigError(f"study config file {str(p)!r} must hold a mapping at the top, got {type(loaded).__name__}")
        data.update(loaded)
    study, training = split_overrides(list(overrides))
    try:
        cfg = study_config_from_dict(apply_overrides_to_dict(data, study))
    except ConfigError as e:
        where = f" (in study config {str(path)!r})" if path is not None else ""
        raise ConfigError(f"{e}{where}") from None
    return dataclasses.replace(cfg, overrides=[*cfg.overrides, *training]) if training else cfg

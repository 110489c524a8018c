"""The study's training runs as data: a pure function from a StudyConfig to name -> planned run.

    plan = training_plan(cfg, base)          # base: load_config(cfg.preset, cfg.overrides)
    for name, run in plan.items():           # ordered: main runs, memory, context, ablation
        run.step, run.meta, run.overrides    # which step needs it, what it records, its key=value overrides
    cfg = run_config(cfg, plan[name])        # the training Config: preset <- cfg.overrides <- common <- run's

Every run's training Config is the study's base config (its preset and overrides) with
``common_overrides(cfg)`` and then ``run.overrides`` applied: the study's budget (DAgger / PPO steps,
no in-training evaluation, no tensorboard), then what makes the run itself (backbone, seed, l, options). Only the dataset root is not in the
plan: the study pins it at first use (``StudyContext.dataset_root``) and the trainer gets it set.
``lanav study --plan`` prints this plan. The transfer step's fine-tuning starts from a trained
checkpoint's own config (lanav.study.transfer), so it is not a planned run.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from lanav.config import Config, apply_overrides, load_config, validate_config
from lanav.study.config import StudyConfig

# the steps whose runs are planned (and whose results record them: train_main as name -> run, the others
# under "runs")
TRAINING_STEPS: tuple[str, ...] = ("train_main", "memory", "context", "ablation")


@dataclass(frozen=True)
class PlannedRun:
    step: str                         # the step that records the run (its result's "runs")
    meta: dict[str, Any]              # what the step records beside the checkpoint (backbone, seed, l / options)
    overrides: tuple[str, ...]        # key=value on top of the study's preset, overrides and common_overrides
    variant: str = ""                 # the ablation's variant ("none", "uniform"); "" for the others


def base_config(cfg: StudyConfig) -> Config:
    """The preset with the study's overrides: what every run starts from."""
    return load_config(cfg.preset, cfg.overrides)


def memory_steps(cfg: StudyConfig) -> int:
    return int(cfg.train_steps if cfg.memory_train_steps is None else cfg.memory_train_steps)


def _or_first_seed(cfg: StudyConfig, seeds: tuple[int, ...] | None) -> tuple[int, ...]:
    return tuple(cfg.seeds[:1] if seeds is None else seeds)


def memory_seeds(cfg: StudyConfig) -> tuple[int, ...]:
    return _or_first_seed(cfg, cfg.memory_seeds)


def context_seeds(cfg: StudyConfig) -> tuple[int, ...]:
    return _or_first_seed(cfg, cfg.context_seeds)


def transfer_seeds(cfg: StudyConfig) -> tuple[int, ...]:
    """The seeds whose main runs the transfer step fine-tunes (None: all of the study's seeds)."""
    return tuple(cfg.seeds if cfg.transfer_seeds is None else cfg.transfer_seeds)


def context_run_name(backbone: str, l: int, seed: int) -> str:
    return f"{backbone}_l{int(l)}_ctxrollout_s{int(seed)}"


def ablation_variants(cfg: StudyConfig) -> dict[str, dict[str, Any]]:
    """WSLA's ablated variants: name -> backbone options (the learned-weight variant is the main runs)."""
    return {"none": {"expand": 1}, "uniform": {"expand": cfg.ablation_expand, "weighting": "uniform"}}


def common_overrides(cfg: StudyConfig) -> tuple[str, ...]:
    """The study's budget, the same for every run (a run's own overrides come after)."""
    return (f"dagger.total_steps={int(cfg.train_steps)}", f"ppo.total_steps={int(cfg.ppo_steps)}",
            "stages=[dagger, ppo]" if cfg.ppo_steps > 0 else "stages=[dagger]",
            "eval.interval_steps=0",          # the study evaluates afterwards, on fixed episodes
            "logging.tensorboard=false", f"logging.progress={str(bool(cfg.progress)).lower()}")


def _run(backbone: str, seed: int, l: int, *extra: str) -> tuple[str, ...]:
    return (f"model.backbone={backbone}", f"model.context_length={int(l)}", f"seed={int(seed)}", *extra)


def training_plan(cfg: StudyConfig, base: Config | None = None) -> dict[str, PlannedRun]:
    """Every training run the selected steps need, name -> PlannedRun, the main runs first. ``base``
    (default ``base_config(cfg)``) gives the preset's l and rollout length; nothing else is read."""
    base = base_config(cfg) if base is None else base
    on, main_l, plan = set(cfg.steps), int(base.model.context_length), {}
    if "train_main" in on:
        for bb in cfg.backbones:
            for s in cfg.seeds:
                plan[f"{bb}_l{main_l}_s{s}"] = PlannedRun("train_main", {"backbone": bb, "seed": s, "l": main_l},
                                                          _run(bb, s, main_l))
    if "memory" in on:
        rl, n = int(base.rollout_length), memory_steps(cfg)
        for s in memory_seeds(cfg):
            for l in cfg.memory_l:
                plan[f"transformer_l{l}_T{rl}_{n}_s{s}"] = PlannedRun(
                    "memory", {"backbone": "transformer", "seed": s, "l": l},
                    _run("transformer", s, l, f"rollout.length={rl}", f"dagger.total_steps={n}"))
    if "context" in on:
        for bb in cfg.context_backbones:
            # Fig. 3's l_train is the training context: every run of the sweep (the preset's l too, so not
            # the main runs) restarts it at every rollout (rollout.carry_state false, README "Training context")
            for l in sorted(set(cfg.context_l_train) | {main_l}):
                for s in context_seeds(cfg):
                    plan[context_run_name(bb, l, s)] = PlannedRun("context", {"backbone": bb, "seed": s, "l": l},
                                                                  _run(bb, s, l, "rollout.carry_state=false"))
    if "ablation" in on:
        for v, o in ablation_variants(cfg).items():
            for s in cfg.seeds:
                opts = tuple(f"model.wsla.{k}={val}" for k, val in o.items())
                plan[f"wsla-{v}_l{main_l}_s{s}"] = PlannedRun("ablation", {"backbone": "wsla", "seed": s, "options": o},
                                                              _run("wsla", s, main_l, *opts), variant=v)
    return plan


def runs_of(plan: dict[str, PlannedRun], step: str) -> dict[str, PlannedRun]:
    return {n: r for n, r in plan.items() if r.step == step}


def run_config(cfg: StudyConfig, run: PlannedRun, data_root: str | None = None) -> Config:
    """The training Config of a planned run; ``data_root``: the study's pinned dataset (None: the
    preset's default data, or test-injected datasets)."""
    c = validate_config(apply_overrides(base_config(cfg), [*common_overrides(cfg), *run.overrides]))
    # the preset's data (cpu: 1-3 m episodes; on OVON's 1-30 m ones the CPU budget does not beat
    # random, README "Main job results"), pinned; the distance step adds the full-range episodes
    c.data.root = data_root
    return c


def budget(cfg: StudyConfig, plan: dict[str, PlannedRun]) -> dict[str, int]:
    """How many training runs and evaluation episodes the selected steps need (an upper bound; the
    memory check on whole splits is not counted in ``eval_episodes``)."""
    on = set(cfg.steps)
    tr = 2 * len(transfer_seeds(cfg)) * ("transfer" in on)     # Transformer and WSLA of each transfer seed
    runs = len(plan) + tr
    steps = sum((memory_steps(cfg) if r.step == "memory" else cfg.train_steps) + cfg.ppo_steps for r in plan.values())
    steps += tr * cfg.transfer_finetune_steps          # one stage each
    eps = 3 * cfg.eval_episodes * (len(cfg.backbones) * len(cfg.seeds) * ("eval_main" in on)
                                   + 2 * len(cfg.seeds) * ("ablation" in on))
    eps += 3 * (cfg.memory_episodes or 0) * (len(cfg.memory_l) + 2) * ("memory" in on)
    eps += 3 * cfg.context_episodes * len(cfg.context_backbones) * (len(cfg.context_l_train) + 1) \
        * len(cfg.context_l_test) * len(context_seeds(cfg)) * ("context" in on)
    eps += 2 * tr * cfg.transfer_episodes              # zero-shot and fine-tuned
    return {"training_runs": runs, "training_env_steps": steps, "eval_episodes": eps}


def format_plan(cfg: StudyConfig, plan: dict[str, PlannedRun]) -> str:
    """The plan as text (``lanav study --plan``): the common overrides once, then one line per run."""
    b = budget(cfg, plan)
    lines = [f"study {cfg.out!r}: preset {cfg.preset!r}, overrides {list(cfg.overrides)}",
             f"common to every run: {' '.join(common_overrides(cfg))}; data.root: pinned at first use",
             f"{len(plan)} planned training runs (+ {b['training_runs'] - len(plan)} transfer fine-tunes), "
             f"{b['training_env_steps']} env steps; <= {b['eval_episodes']} evaluation episodes", ""]
    width = max((len(n) for n in plan), default=0)
    for name, r in plan.items():
        lines.append(f"{r.step:<10} {name:<{width}}  {' '.join(r.overrides)}")
    return "\n".join(lines)

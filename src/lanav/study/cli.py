"""``lanav study``: train + evaluate all six backbones, run the paper's analyses, write a report folder.

    lanav study --out study                 # the default study (cpu preset; ~2 h on 2 cores)
    lanav study --out study                 # again after an interruption: continues where it stopped
    lanav study --smoke --out /tmp/s        # tiny budgets: every step in minutes (what the tests run)
    lanav study --out study --report-only   # rewrite report.md / report.html from study.json
    lanav study --plan [options]            # print the training plan (run name -> overrides) and stop
    lanav study train_steps=5000 seeds=[0,1,2] model.d_model=128   # study options / training overrides
    lanav study --config study/study.yaml   # the options of an earlier study (it writes study.yaml)

``key=value`` words: a StudyConfig field (lanav.study.config) sets that study option, checked like
``lanav train``'s config keys; a training config key (``model.d_model=128``) is an override for every
training run. The flags are shorthands for study options and win over the words.
"""

from __future__ import annotations

import argparse
import sys

HELP = "train+evaluate all backbones (seeds), run the paper's analyses, write a report (resumable)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from lanav.study.config import STEP_NAMES as STEPS

    p.add_argument("--out", default=None, help="study folder: state, runs, evaluations, report/ (default: study)")
    p.add_argument("--preset", default=None, help="training preset for every run (default: cpu; smoke: tiny)")
    p.add_argument("--smoke", action="store_true", help="tiny budgets: every step runs in minutes, nothing learns")
    p.add_argument("--backbones", default=None, help="comma-separated backbones (default: all six)")
    p.add_argument("--seeds", default=None, help="comma-separated seeds (default: 0,1,2)")
    p.add_argument("--train-steps", type=int, default=None, help="DAgger env steps per training run (default 150k)")
    p.add_argument("--memory-steps", type=int, default=None,
                   help="DAgger env steps of each memory-matters run (default: --train-steps, as the other runs)")
    p.add_argument("--memory-seeds", default=None, help="comma-separated seeds of the memory runs (default: the first seed)")
    p.add_argument("--context-seeds", default=None,
                   help="comma-separated seeds of the context sweep's runs (default: the first seed)")
    p.add_argument("--transfer-seeds", default=None,
                   help="comma-separated seeds whose main Transformer and WSLA runs the transfer step fine-tunes "
                        "(default: every seed)")
    p.add_argument("--memory-episodes", default=None,
                   help="evaluation episodes per split of the memory check: a number or 'all' (default: all)")
    p.add_argument("--ppo-steps", type=int, default=None, help="PPO env steps per training run after DAgger (default 300k; 0: DAgger only)")
    p.add_argument("--episodes", type=int, default=None, help="evaluation episodes per split")
    p.add_argument("--steps", default=None, help=f"comma-separated steps to run (default all: {','.join(STEPS)})")
    p.add_argument("--jobs", type=int, default=None, help="training runs / evaluations in parallel processes (default 2)")
    p.add_argument("--report-only", action="store_true", help="only rewrite the report from study.json")
    p.add_argument("--config", default=None, metavar="YAML", help="study options from a YAML file (e.g. <out>/study.yaml)")
    p.add_argument("--plan", action="store_true", help="print the training plan (run name -> overrides) and stop")
    p.add_argument("--no-html", action="store_true")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("overrides", nargs="*", metavar="key=value",
                   help="study options (train_steps=5000, seeds=[0,1]) or training overrides for every run (model.d_model=128)")


SEED_KEYS: tuple[str, ...] = ("seeds", "memory_seeds", "context_seeds", "transfer_seeds")


def _seeds(flag: str, text: str) -> tuple[int, ...]:
    """``--seeds 0,1,2`` -> (0, 1, 2); ValueError naming ``flag`` for anything but comma-separated integers."""
    try:
        return tuple(int(x) for x in text.split(","))
    except ValueError:
        raise ValueError(f"{flag} expects comma-separated integers (e.g. 0,1,2), got {text!r}") from None


def main(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from lanav.study.config import load_study_config, smoke_config
    from lanav.study.plan import format_plan
    from lanav.study.study import Study

    try:
        base = smoke_config(args.out or "study") if args.smoke else None
        cfg = load_study_config(args.config, args.overrides, base=base)
        kw = {}
        if args.out:
            kw["out"] = args.out
        if args.preset:
            kw["preset"] = args.preset
        if args.backbones:
            kw["backbones"] = tuple(b.strip() for b in args.backbones.split(",") if b.strip())
        for key in SEED_KEYS:       # --seeds, --memory-seeds, ...: the StudyConfig key of the same name
            if getattr(args, key):
                kw[key] = _seeds("--" + key.replace("_", "-"), getattr(args, key))
        if args.train_steps is not None:
            kw["train_steps"] = args.train_steps
        if args.memory_steps is not None:
            kw["memory_train_steps"] = args.memory_steps
        if args.memory_episodes is not None:
            kw["memory_episodes"] = None if args.memory_episodes == "all" else int(args.memory_episodes)
        if args.ppo_steps is not None:
            kw["ppo_steps"] = args.ppo_steps
        if args.episodes is not None:
            kw["eval_episodes"] = args.episodes
        if args.steps:
            kw["steps"] = tuple(s.strip() for s in args.steps.split(","))
        if args.jobs is not None:
            kw["jobs"] = args.jobs
        if args.report_only:
            kw["steps"] = ("report",)
        if args.no_html:
            kw["html"] = False
        if args.quiet or args.smoke:
            kw["progress"] = False
        cfg = replace(cfg, **kw)
        study = Study(cfg)   # a bad preset or override fails here, before any work
    except (ValueError, FileNotFoundError) as e:
        print(f"lanav study: error: {e}", file=sys.stderr)
        return 2
    if args.plan:
        print(format_plan(cfg, study.ctx.plan))
        return 0
    try:
        path = study.run()
    except ValueError as e:
        print(f"lanav study: error: {e}", file=sys.stderr)
        return 2
    print(f"report: {path}")
    return 0

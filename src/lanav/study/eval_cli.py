"""``lanav eval CHECKPOINT... [--splits ...]``: SR/SPL per split, macro average, seeds mean ± std, distance bins.

    lanav eval runs/wsla/checkpoints --splits val_seen,val_seen_synonyms,val_unseen --episodes 200
    lanav eval s0/checkpoints s1/checkpoints s2/checkpoints --seeds          # one mean ± std row (Table 1)
    lanav eval wsla/checkpoints transformer/checkpoints --compare            # distance table with Δ = A - B
    lanav eval ckpt --context-length 300 --context-mode window               # test-time context l_test
    lanav eval t100 t300 w100 w300 --l-test 100,200,500,1000                 # context-scaling figure
    lanav eval transformer/checkpoints wsla/checkpoints --trajectories 4 --video   # paired maps + GIF
    lanav eval wsla-e1 wsla-uniform wsla --ablation                          # WSLA ablation table
    lanav eval --efficiency                                                  # params / FLOPs figure
    lanav eval t/ckpts w/ckpts --style hssd --finetune-steps 20000           # HSSD table (zero-shot, FT)

Writes ``--out`` (default ``eval_out``): per checkpoint ``<label>/<tag>/<split>.jsonl`` (per episode;
rerunning the same command resumes, skipping finished episodes), ``results.json`` (aggregated) and
``results.md`` (the tables). See lanav.eval.context for what l_test means for each backbone.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HELP = "evaluate checkpoints: SR/SPL per split and Avg, seeds mean±std, distance bins (resumable)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("checkpoints", nargs="*", help="checkpoint directories or run checkpoint roots (latest.json)")
    p.add_argument("--splits", default="val_seen,val_seen_synonyms,val_unseen", help="comma-separated split names")
    p.add_argument("--episodes", default="all", help="episodes per split: a number (the first N) or 'all'")
    p.add_argument("--num-envs", type=int, default=8, help="episodes run in parallel (one batched env)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--deterministic", dest="deterministic", action="store_true", default=False,
                   help="argmax actions")
    g.add_argument("--sampled", dest="deterministic", action="store_false",
                   help="sample actions from the policy, seeded by --seed (default: as habitat-baselines evaluates "
                        "and as the trainer validates)")
    p.add_argument("--context-length", type=int, default=None, help="test-time context length l_test (default: as trained)")
    p.add_argument("--context-mode", choices=("window", "reset"), default="window",
                   help="how a recurrent backbone's memory is bounded to l_test (see lanav.eval.context)")
    p.add_argument("--dataset", default=None,
                   help="dataset root (default: the episodes the checkpoints were trained on, from their config: "
                        "e.g. the cpu preset's 1-3 m version of the embedded benchmark)")
    p.add_argument("--style", default="default", help="embedded dataset style: default | hssd")
    p.add_argument("--max-steps", type=int, default=None, help="episode step cap (default: the checkpoint's, 500)")
    p.add_argument("--sliding", action="store_true", default=None, help="allow sliding along walls (OVON eval: off)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--backend", choices=("embedded", "habitat"), default="embedded",
                   help="simulator: the embedded benchmark or habitat-lab (docs/habitat.md)")
    p.add_argument("--habitat", action="append", default=[], metavar="KEY=VALUE",
                   help="with --backend habitat: override the checkpoint config's habitat section, e.g. "
                        "--habitat simulator=Sim-v0 --habitat scenes_dir=data/scene_datasets (repeatable)")
    p.add_argument("--seeds", action="store_true",
                   help="the checkpoints are seeds of ONE backbone: report one mean ± std row (error if backbones differ)")
    p.add_argument("--compare", action="store_true", help="two checkpoints (or two backbone groups): distance table with Δ")
    p.add_argument("--l-test", default=None,
                   help="context scaling: comma-separated l_test values; curves per backbone and trained l")
    p.add_argument("--trajectories", type=int, default=0,
                   help="two checkpoints (A, B): paired top-down maps of this many episodes of the first split")
    p.add_argument("--video", action="store_true", help="with --trajectories: an egocentric GIF of B's first episode")
    p.add_argument("--ablation", action="store_true",
                   help="WSLA checkpoints: ablation table by their options (expand=1 / uniform / learned weights)")
    p.add_argument("--efficiency", action="store_true", help="params and FLOPs/action against l per backbone (no checkpoints needed)")
    p.add_argument("--finetune-steps", type=int, default=0,
                   help="transfer: fine-tune each checkpoint on --style homes for this many steps of its last stage "
                        "(PPO after the two-stage recipe), evaluate before and after")
    p.add_argument("--labels", default=None, help="comma-separated names for the checkpoints")
    p.add_argument("--out", default="eval_out", help="output folder")
    p.add_argument("--fresh", action="store_true", help="discard earlier per-episode results instead of resuming")
    p.add_argument("--device", default="cpu")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def _env_factory(checkpoint: str, args: argparse.Namespace):
    """The runner's env factory of ``--backend`` for this checkpoint (its config, ``--habitat`` overrides applied)."""
    from lanav.config import apply_overrides
    from lanav.eval.loading import load_config
    from lanav.train.backends import get_backend

    if args.backend == "embedded" and args.habitat:
        raise ValueError("--habitat needs --backend habitat")
    cfg = apply_overrides(load_config(checkpoint), [f"habitat.{kv}" for kv in args.habitat])
    return get_backend(args.backend).runner_env_factory(cfg)


def parse_episodes(text: str) -> int | None:
    if str(text).lower() in ("all", "none", ""):
        return None
    try:
        n = int(text)
    except ValueError:
        raise ValueError(f"--episodes must be a positive number or 'all', got {text!r}") from None
    if n < 1:
        raise ValueError(f"--episodes must be a positive number or 'all', got {text!r}")
    return n


def main(args: argparse.Namespace) -> int:
    from lanav.eval.evaluate import EvalOptions, evaluate_checkpoint, validate_splits
    from lanav.eval.loading import load_policy
    from lanav.eval.metrics import paired_delta, seed_row
    from lanav.study.tables import bins_table, distance_table, eval_table, table1

    out = Path(args.out)
    if args.efficiency:
        _efficiency(out)
        if not args.checkpoints:
            return 0
    if not args.checkpoints:
        print("lanav eval: error: give at least one checkpoint (or --efficiency)", file=sys.stderr)
        return 2
    try:
        if args.trajectories and len(args.checkpoints) != 2:
            raise ValueError(f"--trajectories needs exactly two checkpoints (A then B), got {len(args.checkpoints)}")
        l_tests = [int(x) for x in args.l_test.split(",")] if args.l_test else []
        if any(l < 1 for l in l_tests):
            raise ValueError(f"--l-test values must be positive, got {args.l_test}")
        if args.finetune_steps < 0:      # refused before any evaluation runs (0: no fine-tuning)
            raise ValueError(f"--finetune-steps must be >= 0 (0: no fine-tuning), got {args.finetune_steps}")
        splits = validate_splits(args.splits.split(","))
        n_ep = parse_episodes(args.episodes)
        labels = args.labels.split(",") if args.labels else [None] * len(args.checkpoints)
        if len(labels) != len(args.checkpoints):
            raise ValueError(f"--labels names {len(labels)} checkpoints, {len(args.checkpoints)} given")
        if args.seeds:
            # refuse a mixed row before spending any time evaluating
            names = {c: load_policy(c).backbone for c in args.checkpoints}
            if len(set(names.values())) != 1:
                raise ValueError("--seeds: checkpoints of one mean ± std row must share a backbone; got "
                                 + ", ".join(f"{c}: {b}" for c, b in names.items()))
        dataset = args.dataset or _trained_dataset(args.checkpoints, args.style)
    except (ValueError, FileNotFoundError) as e:
        print(f"lanav eval: error: {e}", file=sys.stderr)
        return 2
    opts = EvalOptions(splits=splits, num_episodes=n_ep, num_envs=args.num_envs, deterministic=args.deterministic,
                       context_length=args.context_length, context_mode=args.context_mode, seed=args.seed,
                       dataset_root=dataset, style=args.style, sliding=args.sliding, max_steps=args.max_steps,
                       progress=not args.quiet, fresh=args.fresh, device=args.device)
    results = []
    for ck, lab in zip(args.checkpoints, labels):
        try:
            results.append(evaluate_checkpoint(ck, opts, args.out, label=lab, env_factory=_env_factory(ck, args)))
        except (ValueError, FileNotFoundError) as e:
            print(f"lanav eval: error: {ck}: {e}", file=sys.stderr)
            return 2
    out.mkdir(parents=True, exist_ok=True)
    md = [f"# lanav eval ({opts.tag()})", "", eval_table({r.label: r.summaries for r in results}, splits,
                                                        {r.label: r.avg for r in results if r.avg}), ""]
    report = {"settings": {k: v for k, v in vars(opts).items()}, "checkpoints": [r.to_json() for r in results]}
    groups: dict[str, list] = {}
    for r in results:
        groups.setdefault(r.backbone, []).append(r)
    if set(splits) >= {"val_seen", "val_seen_synonyms", "val_unseen"}:
        rows = [seed_row([(r.backbone, r.summaries) for r in rs]) for rs in groups.values()]
        md += ["## Table 1 layout (mean ± std over checkpoints of a backbone)", "", table1(rows, ["val_seen", "val_seen_synonyms", "val_unseen"]), ""]
        report["table1"] = [row.to_json() for row in rows]
    if args.compare:
        pair = results if len(results) == 2 else None
        if pair is None and len(groups) == 2:
            from lanav.eval.metrics import summarize_bins
            (na, ra), (nb, rb) = groups.items()
            a = summarize_bins([x for r in ra for sp in r.records for x in r.records[sp]])
            b = summarize_bins([x for r in rb for sp in r.records for x in r.records[sp]])
        elif pair is not None:
            na, nb, a, b = pair[0].backbone, pair[1].backbone, pair[0].bins, pair[1].bins
        else:
            print("lanav eval: error: --compare needs two checkpoints or two backbone groups", file=sys.stderr)
            return 2
        md += ["## Distance-stratified (Δ = first - second)", "", distance_table(na, a, nb, b), ""]
        report["distance_delta"] = paired_delta(a, b)
    for r in results:
        md += [f"## Distance bins: {r.label}", "", bins_table(r.bins), ""]
    try:
        if l_tests:
            md += _context(args, opts, l_tests, out, report)
        if args.ablation:
            md += _ablation(results, report)
        if args.trajectories:
            md += _trajectories(args, opts, results, out, report)
        if args.finetune_steps:
            md += _finetune(args, opts, results, out, report)
    except (ValueError, FileNotFoundError) as e:
        print(f"lanav eval: error: {e}", file=sys.stderr)
        return 2
    (out / "results.md").write_text("\n".join(md))
    (out / "results.json").write_text(json.dumps(report, indent=1, default=str))
    print("\n".join(md))
    print(f"\nwrote {out / 'results.md'} and {out / 'results.json'}")
    return 0


def _trained_dataset(checkpoints, style: str) -> str:
    """The dataset (in ``style``) that the checkpoints' configs name; they must agree: policies compared
    in one table are evaluated on the same episodes."""
    from lanav.eval.loading import load_config
    from lanav.sim.dataset import config_dataset_root

    roots = {c: str(config_dataset_root(load_config(c).data, style)) for c in checkpoints}
    if len(set(roots.values())) > 1:
        raise ValueError("the checkpoints were trained on different datasets; name the one to evaluate on with "
                         "--dataset: " + ", ".join(f"{c}: {r}" for c, r in roots.items()))
    return next(iter(roots.values()))


# ---------------------------------------------------------------------------- the other analyses


def _efficiency(out: Path) -> None:
    from lanav.study.efficiency import cost_sweep, efficiency_table, plot_efficiency

    rows = cost_sweep()
    out.mkdir(parents=True, exist_ok=True)
    plot_efficiency(rows, out / "efficiency.png")
    text = "## Efficiency (d = 512, 4 layers; lanav.backbones.cost)\n\n" + efficiency_table(rows) + "\n\n![](efficiency.png)\n"
    (out / "efficiency.md").write_text(text)
    print(text)


def _context(args, opts, l_tests, out: Path, report: dict) -> list[str]:
    from dataclasses import replace

    from lanav.study.context_scaling import context_sweep, context_table, plot_context_scaling
    from lanav.eval.loading import load_policy

    groups: dict[str, dict[int, list[str]]] = {}
    for ck in args.checkpoints:
        lp = load_policy(ck)
        groups.setdefault(lp.backbone, {}).setdefault(lp.trained_context_length, []).append(ck)
    curves = context_sweep(groups, l_tests, replace(opts, context_length=None), out)
    plot_context_scaling(curves, out / "context_scaling.png")
    report["context_scaling"] = {bb: {str(k): v for k, v in c.items()} for bb, c in curves.items()}
    return ["## Context scaling (SR averaged over the splits)", "", context_table(curves), "", "![](context_scaling.png)", ""]


def _ablation(results, report: dict) -> list[str]:
    from lanav.eval.loading import load_policy
    from lanav.eval.metrics import mean_std
    from lanav.study.tables import ablation_table

    by: dict[str, list[float]] = {}
    for r in results:
        if r.backbone != "wsla":
            raise ValueError(f"--ablation takes WSLA checkpoints; {r.path} is {r.backbone}")
        if r.avg is None:
            raise ValueError("--ablation needs the three val splits (Avg SR)")
        o = load_policy(r.path).config.model.options.as_dict()
        variant = "none" if int(o.get("expand", 4)) == 1 else ("uniform" if o.get("weighting", "learned") == "uniform" else "learned")
        by.setdefault(variant, []).append(r.avg[0])
    ms = {k: mean_std(v) for k, v in by.items()}
    report["ablation"] = {k: v.to_json() for k, v in ms.items()}
    return ["## WSLA ablation (Avg SR)", "", ablation_table(ms), ""]


def _trajectories(args, opts, results, out: Path, report: dict) -> list[str]:
    from lanav.eval.context import PolicyActor
    from lanav.eval.evaluate import open_split
    from lanav.eval.loading import eval_sim_config, load_policy
    from lanav.study.trajectories import pick_episodes, run_paired
    from lanav.eval.video import episode_video

    split = opts.splits[0]
    a, b = results
    keys = pick_episodes(a.records[split], b.records[split], args.trajectories)
    la, lb = load_policy(a.path, opts.context_length), load_policy(b.path, opts.context_length)
    sim = eval_sim_config(la.config, opts.sliding, opts.max_steps)
    ds = open_split(split, opts.dataset_root, opts.style)
    names = (a.label, b.label)
    files = run_paired(PolicyActor(la.policy, opts.context_length if la.backbone != "transformer" else None, opts.context_mode),
                       PolicyActor(lb.policy, opts.context_length if lb.backbone != "transformer" else None, opts.context_mode),
                       ds, split, keys, sim, out / "trajectories", names=names, num_envs=opts.num_envs,
                       deterministic=opts.deterministic, seed=opts.seed)
    md = [f"## Paired trajectories (red: {names[0]}, teal: {names[1]})", ""] + [f"![]({f.relative_to(out)})" for f in files]
    report["trajectories"] = [str(f) for f in files]
    if args.video and keys:
        g = episode_video(PolicyActor(lb.policy), ds, split, keys[0], sim, out / "trajectories" / f"{b.label}_episode.gif",
                          deterministic=opts.deterministic, seed=opts.seed)
        md += ["", f"[egocentric video]({g.relative_to(out)})"]
        report["video"] = str(g)
    return md + [""]


def _finetune(args, opts, results, out: Path, report: dict) -> list[str]:
    from lanav.eval.evaluate import evaluate_checkpoint
    from lanav.study.tables import hssd_table
    from lanav.study.transfer import finetune

    split = opts.splits[0]
    table: dict[str, dict] = {"zero_shot": {}, "finetune": {}}
    for r in results:
        root = finetune(r.path, out / "finetune" / r.label, args.finetune_steps, style=opts.style,
                        dataset_root=opts.dataset_root)
        ft = evaluate_checkpoint(root, opts, out, label=f"{r.label}-ft")
        table["zero_shot"][r.backbone] = r.summaries[split]
        table["finetune"][r.backbone] = ft.summaries[split]
    report["transfer"] = {s: {k: v.to_json() for k, v in d.items()} for s, d in table.items()}
    return [f"## Transfer ({opts.style} homes, {split}): zero-shot and after {args.finetune_steps} fine-tuning steps", "",
            hssd_table(table), ""]

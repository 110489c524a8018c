"""``lanav eval CHECKPOINT... [--splits ...]``: SR/SPL per split, macro average, seeds mean ± std, distance bins.

    lanav eval runs/wsla/checkpoints --splits val_seen,val_seen_synonyms,val_unseen --episodes 200
    lanav eval s0/checkpoints s1/checkpoints s2/checkpoints --seeds          # one mean ± std row (Table 1)
    lanav eval wsla/checkpoints transformer/checkpoints --compare            # distance table with Δ = A - B
    lanav eval ckpt --context-length 300 --context-mode window               # test-time context l_test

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
    p.add_argument("checkpoints", nargs="+", help="checkpoint directories or run checkpoint roots (latest.json)")
    p.add_argument("--splits", default="val_seen,val_seen_synonyms,val_unseen", help="comma-separated split names")
    p.add_argument("--episodes", default="all", help="episodes per split: a number (the first N) or 'all'")
    p.add_argument("--num-envs", type=int, default=8, help="episodes run in parallel (one batched env)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--deterministic", dest="deterministic", action="store_true", default=True,
                   help="argmax actions (default)")
    g.add_argument("--sampled", dest="deterministic", action="store_false", help="sample actions from the policy")
    p.add_argument("--context-length", type=int, default=None, help="test-time context length l_test (default: as trained)")
    p.add_argument("--context-mode", choices=("window", "reset"), default="window",
                   help="how a recurrent backbone's memory is bounded to l_test (see lanav.eval.context)")
    p.add_argument("--dataset", default=None, help="dataset root (default: the embedded benchmark)")
    p.add_argument("--style", default="default", help="embedded dataset style: default | hssd")
    p.add_argument("--max-steps", type=int, default=None, help="episode step cap (default: the checkpoint's, 500)")
    p.add_argument("--sliding", action="store_true", default=None, help="allow sliding along walls (OVON eval: off)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--seeds", action="store_true",
                   help="the checkpoints are seeds of ONE backbone: report one mean ± std row (error if backbones differ)")
    p.add_argument("--compare", action="store_true", help="two checkpoints (or two backbone groups): distance table with Δ")
    p.add_argument("--labels", default=None, help="comma-separated names for the checkpoints")
    p.add_argument("--out", default="eval_out", help="output folder")
    p.add_argument("--fresh", action="store_true", help="discard earlier per-episode results instead of resuming")
    p.add_argument("--device", default="cpu")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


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
    from lanav.eval.tables import bins_table, distance_table, eval_table, table1

    try:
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
    except (ValueError, FileNotFoundError) as e:
        print(f"lanav eval: error: {e}", file=sys.stderr)
        return 2
    opts = EvalOptions(splits=splits, num_episodes=n_ep, num_envs=args.num_envs, deterministic=args.deterministic,
                       context_length=args.context_length, context_mode=args.context_mode, seed=args.seed,
                       dataset_root=args.dataset, style=args.style, sliding=args.sliding, max_steps=args.max_steps,
                       progress=not args.quiet, fresh=args.fresh, device=args.device)
    results = []
    for ck, lab in zip(args.checkpoints, labels):
        try:
            results.append(evaluate_checkpoint(ck, opts, args.out, label=lab))
        except (ValueError, FileNotFoundError) as e:
            print(f"lanav eval: error: {ck}: {e}", file=sys.stderr)
            return 2
    out = Path(args.out)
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
    (out / "results.md").write_text("\n".join(md))
    (out / "results.json").write_text(json.dumps(report, indent=1, default=str))
    print("\n".join(md))
    print(f"\nwrote {out / 'results.md'} and {out / 'results.json'}")
    return 0

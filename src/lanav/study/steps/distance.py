"""Step ``distance``: WSLA vs Transformer per initial-distance bin on 1-30 m episodes -> distance table."""

from __future__ import annotations

from lanav.eval.metrics import paired_by_split_and_bin, paired_delta, summarize_bins
from lanav.study import evaluations as ev
from lanav.study.context import StudyContext


def run(ctx: StudyContext) -> dict:
    # OVON's full 1-30 m episodes (the preset may train on shorter ones): every bin has episodes
    opts = ev.eval_options(ctx, ctx.cfg.eval_episodes, full=True)
    groups, runs = {}, {}
    for bb in ("wsla", "transformer"):
        runs[bb] = {n: run for n, run in ctx.state.main_runs().items() if run["backbone"] == bb}
        if not runs[bb]:
            return {"skipped": f"no {bb} runs in the study"}
        groups[bb] = summarize_bins([x for n in runs[bb] for x in ev.records(ctx, n, opts)])
    pairs = ev.seed_pairs(ctx, runs["wsla"], runs["transformer"], opts)
    return {"bins": {bb: {k: v.to_json() for k, v in g.items()} for bb, g in groups.items()},
            "delta": paired_delta(groups["wsla"], groups["transformer"]),
            "paired": paired_by_split_and_bin(pairs, opts.splits) if pairs else None,
            "dataset": opts.dataset_root}

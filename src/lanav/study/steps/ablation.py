"""Step ``ablation``: WSLA without expansion (E = 1), with uniform weights, with learned weights -> ablation table."""

from __future__ import annotations

from lanav.eval.metrics import mean_std, paired_by_split_and_bin
from lanav.study import evaluations as ev
from lanav.study import training
from lanav.study.context import StudyContext
from lanav.study.plan import ablation_variants, runs_of


def run(ctx: StudyContext) -> dict:
    E = ctx.cfg.ablation_expand
    opts = ev.eval_options(ctx, ctx.cfg.eval_episodes)
    planned = runs_of(ctx.plan, "ablation")
    training.train_all(ctx, list(planned))
    runs, avg = {}, {}
    for v in ablation_variants(ctx.cfg):
        srs = []
        for name in (n for n, r in planned.items() if r.variant == v):
            runs[name] = training.record(ctx, name)
            srs.append(ev.evaluate(ctx, runs[name]["checkpoint"], opts, name).avg[0])
        avg[v] = mean_std(srs).to_json()
    main = ctx.state.main_runs()
    learned = [n for n, run in main.items() if run["backbone"] == "wsla"]
    if ctx.base.model.wsla.expand != E and learned:
        ctx.log(f"ablation: the main WSLA runs use expand={ctx.base.model.wsla.expand}, not {E}")
    avg["learned"] = mean_std([ev.evaluate(ctx, main[n]["checkpoint"], opts, n).avg[0] for n in learned]).to_json() \
        if learned else None
    # each step of the ablation, episode by episode and seed by seed (the same episodes for every variant)
    groups = {v: {n: r for n, r in runs.items() if planned[n].variant == v} for v in ablation_variants(ctx.cfg)}
    groups["learned"] = {n: main[n] for n in learned}
    paired = {}
    for hi, lo in (("uniform", "none"), ("learned", "uniform"), ("learned", "none")):
        pairs = ev.seed_pairs(ctx, groups[hi], groups[lo], opts) if hi in groups and lo in groups else {}
        if pairs:
            paired[f"{hi}-{lo}"] = paired_by_split_and_bin(pairs, opts.splits)
    return {"runs": runs, "avg_sr": avg, "paired": paired}

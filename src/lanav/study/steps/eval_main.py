"""Step ``eval_main``: each checkpoint on the three val splits -> Table 1 (mean ± std over seeds), beside
the teacher expert and a random policy on the same episodes."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from lanav.eval.actors import ExpertActor, RandomActor
from lanav.eval.evaluate import EvalOptions, open_split
from lanav.eval.loading import eval_sim_config
from lanav.eval.metrics import VAL_SPLITS, macro_average, paired_by_split_and_bin, seed_row, summarize
from lanav.eval.runner import RunSettings, run_split
from lanav.study import evaluations as ev
from lanav.study.context import StudyContext
from lanav.study.plan import runs_of


def run(ctx: StudyContext) -> dict:
    opts = ev.eval_options(ctx, ctx.cfg.eval_episodes)
    main = ctx.state.main_runs()
    # every evaluation of a finished run that later steps need, in parallel now
    on = set(ctx.cfg.steps)
    jobs = [(run["checkpoint"], opts, n) for n, run in main.items()]
    if "distance" in on:
        full = ev.eval_options(ctx, ctx.cfg.eval_episodes, full=True)
        jobs += [(run["checkpoint"], full, n) for n, run in main.items() if run["backbone"] in ("wsla", "transformer")]
    if "memory" in on:
        jobs += [j for j in ev.memory_jobs(ctx) if Path(j[0]).parent.joinpath("train_done.json").exists()]
    if "ablation" in on:
        jobs += [(ctx.paths.run_checkpoint(n), opts, n) for n in runs_of(ctx.plan, "ablation") if ctx.paths.trained(n)]
    ev.evaluate_all(ctx, jobs)
    per = {name: ev.evaluate(ctx, run["checkpoint"], opts, name).to_json() for name, run in main.items()}
    rows = []
    for bb in ctx.cfg.backbones:
        names = [n for n, run in main.items() if run["backbone"] == bb]
        rows.append(seed_row([(bb, ev.summaries(ctx, n, opts)) for n in names]).to_json())
    return {"per_checkpoint": per, "table1": rows, "options": asdict(opts), "references": references(ctx, opts),
            "paired": paired_against(ctx, main, "wsla", opts)}


def paired_against(ctx: StudyContext, main: dict, ours: str, opts: EvalOptions) -> dict:
    """``ours`` minus every other backbone, episode by episode and seed by seed (the same episodes and
    evaluation seed for every checkpoint): over all episodes, per split and per distance bin."""
    mine = {n: r for n, r in main.items() if r["backbone"] == ours}
    out = {}
    for bb in ctx.cfg.backbones:
        other = {n: r for n, r in main.items() if r["backbone"] == bb}
        pairs = ev.seed_pairs(ctx, mine, other, opts) if bb != ours else {}
        if pairs:
            out[bb] = paired_by_split_and_bin(pairs, opts.splits)
    return out


def references(ctx: StudyContext, opts: EvalOptions) -> dict:
    """The teacher expert and a random policy on the same episodes (the benchmark's ceiling and floor)."""
    sim = eval_sim_config(ctx.base, opts.sliding, opts.max_steps)
    out = {}
    for kind, actor in (("teacher", ExpertActor("teacher")), ("random", RandomActor(opts.seed))):
        sums = {}
        for sp in opts.splits:
            ds = (ctx.datasets or {}).get(sp) or open_split(sp, opts.dataset_root, opts.style)
            rs = RunSettings(num_envs=opts.num_envs, num_episodes=opts.num_episodes, progress=False, seed=opts.seed)
            jl = ctx.paths.eval_dir / f"reference-{kind}" / opts.tag() / f"{sp}.jsonl"
            sums[sp] = summarize(run_split(actor, ds, sp, rs, sim, jsonl=jl, env_factory=ctx.env_factory).records)
        avg = macro_average(sums) if all(sp in sums for sp in VAL_SPLITS) else (float("nan"), float("nan"))
        out[kind] = {"splits": {k: v.to_json() for k, v in sums.items()}, "avg_sr": avg[0], "avg_spl": avg[1]}
    return out

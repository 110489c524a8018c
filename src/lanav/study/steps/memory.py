"""Step ``memory``: Transformer with l = 1 vs l = 100, same budget and rollout length, on whole splits;
paired per-episode differences, SR split by goal in sight at the start -> "memory matters"."""

from __future__ import annotations

from lanav.eval.evaluate import EvalOptions, open_split
from lanav.eval.metrics import macro_average, paired_episodes, paired_over_seeds, summarize_splits
from lanav.study import evaluations as ev
from lanav.study import training
from lanav.study.context import StudyContext
from lanav.study.plan import memory_steps, runs_of
from lanav.study.start_sight import by_start_sight, start_sight


def run(ctx: StudyContext) -> dict:
    out, runs = {}, {}
    memory_runs = runs_of(ctx.plan, "memory")
    training.train_all(ctx, list(memory_runs))   # in parallel when run alone
    for name in memory_runs:
        runs[name] = training.record(ctx, name)
    jobs = ev.memory_jobs(ctx)
    ev.evaluate_all(ctx, jobs)
    opts = jobs[0][1]
    sight = goal_in_sight(ctx, opts)
    recs: dict[int, dict[int, list]] = {}      # l -> seed -> records
    for name, run in runs.items():
        r = ev.evaluate(ctx, run["checkpoint"], opts, name)
        recs.setdefault(run["l"], {})[run["seed"]] = [x for sp in opts.splits for x in r.records[sp]]
    for l, by_seed in recs.items():
        pooled = [x for rs in by_seed.values() for x in rs]
        splits = summarize_splits(pooled, opts.splits)
        avg = macro_average(splits, opts.splits)
        out[str(l)] = {"splits": {k: v.to_json() for k, v in splits.items()}, "avg_sr": avg[0], "avg_spl": avg[1],
                       "seeds": {str(s): macro_average(summarize_splits(rs, opts.splits), opts.splits)
                                 for s, rs in by_seed.items()},
                       "start_sight": None if sight is None else by_start_sight(pooled, sight)}
    # the longer window minus the shorter one, episode by episode (same episodes, start and goal), per
    # seed and over all seeds (each seed's episodes count as their own pairs)
    paired, per_seed = None, {}
    if len(recs) == 2:
        lo, hi = recs[min(recs)], recs[max(recs)]
        seeds = sorted(set(lo) & set(hi))
        per_seed = {str(s): paired_episodes(hi[s], lo[s]) for s in seeds}
        paired = paired_over_seeds({s: (hi[s], lo[s]) for s in seeds})
    if len(jobs) > len(runs):
        # WSLA trained with the preset's l, evaluated with its memory cut to 1 token (l_test = 1)
        (ck, full, label), (_, cut, _) = jobs[len(runs):]
        rf, r1 = ev.evaluate(ctx, ck, full, label), ev.evaluate(ctx, ck, cut, label)
        out["wsla_l_test"] = {"1": {"avg_sr": r1.avg[0], "avg_spl": r1.avg[1]},
                              "full": {"avg_sr": rf.avg[0], "avg_spl": rf.avg[1]}}
    return {"runs": runs, "results": out, "rollout_length": int(ctx.base.rollout_length),
            "paired": paired, "paired_per_seed": per_seed, "train_steps": memory_steps(ctx.cfg),
            "ppo_steps": int(ctx.cfg.ppo_steps),
            "episodes": ctx.cfg.memory_episodes}


def goal_in_sight(ctx: StudyContext, opts: EvalOptions) -> dict[str, bool] | None:
    """Goal in sight from the start, for every episode of ``opts``' splits (lanav.study.start_sight);
    None for injected datasets without homes (test fakes)."""
    out: dict[str, bool] = {}
    for sp in opts.splits:
        ds = (ctx.datasets or {}).get(sp) or open_split(sp, opts.dataset_root, opts.style)
        if not hasattr(ds, "home"):
            return None
        out.update(start_sight(ds))
    return out

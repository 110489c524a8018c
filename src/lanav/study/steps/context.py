"""Step ``context``: policies trained with several l_train, evaluated at every l_test -> context-scaling figure."""

from __future__ import annotations

from lanav.study import evaluations as ev
from lanav.study import training
from lanav.study.context import StudyContext
from lanav.study.context_scaling import context_paired, context_se, context_sweep, context_table, plot_context_scaling
from lanav.study.plan import context_run_name, context_seeds, runs_of


def run(ctx: StudyContext) -> dict:
    seeds, main = context_seeds(ctx.cfg), ctx.main_l
    extra = runs_of(ctx.plan, "context")
    training.train_all(ctx, list(extra))
    runs, cks = {}, {}
    for bb in ctx.cfg.context_backbones:
        cks[bb] = {}
        for l in sorted(set(ctx.cfg.context_l_train) | {main}):
            cks[bb][l] = []
            for s in seeds:        # the same seed order for every l_train: context_paired pairs by position
                name = context_run_name(bb, l, s)
                runs[name] = training.record(ctx, name)
                cks[bb][l].append(runs[name]["checkpoint"])
    recs: dict = {}
    curves = context_sweep(cks, ctx.cfg.context_l_test, ev.eval_options(ctx, ctx.cfg.context_episodes),
                           ctx.paths.eval_dir, env_factory=ctx.env_factory, datasets=ctx.datasets, records=recs)
    se = context_se(recs)
    plot_context_scaling(curves, ctx.paths.report_dir / "context_scaling.png", se=se)
    return {"runs": runs, "curves": _json_keys(curves), "se": _json_keys(se), "table": context_table(curves, se),
            "paired": context_paired(recs),
            "episodes_per_split": ctx.cfg.context_episodes, "seeds": list(seeds)}


def _json_keys(d: dict) -> dict:
    """backbone -> l_train -> l_test -> value with string keys (JSON)."""
    return {bb: {str(k): {str(a): b for a, b in v.items()} for k, v in c.items()} for bb, c in d.items()}

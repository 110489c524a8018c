"""The study's evaluations: options from the StudyConfig, memoised and resumable evaluate, and the
worker-pool pass that runs many at once so that later ``evaluate`` calls find their episode files."""

from __future__ import annotations

from dataclasses import replace
from typing import Mapping

from lanav.eval.evaluate import CheckpointEval, EvalOptions, evaluate_checkpoint
from lanav.eval.metrics import VAL_SPLITS, Summary
from lanav.eval.records import EpisodeRecord
from lanav.eval.runner import default_env_factory
from lanav.study.context import StudyContext
from lanav.study.plan import runs_of
from lanav.study.pool import run_in_workers

Job = tuple[str, EvalOptions, str]      # (checkpoint, options, label)


def eval_options(ctx: StudyContext, episodes: int | None, splits=VAL_SPLITS, style: str = "default",
                 full: bool = False, **kw) -> EvalOptions:
    """The study's evaluation options for ``episodes`` per split of ``splits`` on its pinned ``style`` data."""
    c = ctx.cfg
    return EvalOptions(splits=tuple(splits), num_episodes=episodes, num_envs=c.eval_num_envs,
                       deterministic=c.deterministic, max_steps=c.eval_max_steps, progress=c.progress, style=style,
                       dataset_root=ctx.dataset_root(style, full), **kw)


def evaluate(ctx: StudyContext, ck: str, opts: EvalOptions, label: str, hssd: bool = False) -> CheckpointEval:
    """evaluate_checkpoint, memoised for this process (the files make it resumable across processes)."""
    key = (str(ck), label, opts.tag(), tuple(opts.splits), opts.num_episodes, hssd)
    if key not in ctx.eval_cache:
        ctx.eval_cache[key] = evaluate_checkpoint(ck, opts, ctx.paths.eval_dir, label=label, env_factory=ctx.env_factory,
                                                  datasets=ctx.hssd_datasets if hssd else ctx.datasets)
    return ctx.eval_cache[key]


def evaluate_all(ctx: StudyContext, jobs: list[Job]) -> None:
    """Run the (checkpoint, options, label) evaluations ``cfg.jobs`` at a time in worker processes;
    their per-episode files then let ``evaluate`` return without running an episode again.
    Serial (a no-op here) when tests inject environments or datasets."""
    if ctx.cfg.jobs == 1 or ctx.datasets is not None or ctx.env_factory is not default_env_factory:
        return
    run_in_workers(ctx.cfg.jobs, "evaluation", [(label, evaluate_checkpoint, (ck, replace(o, progress=False),
                                                                              ctx.paths.eval_dir, label))
                                                for ck, o, label in jobs], ctx.log)


def summaries(ctx: StudyContext, name: str, opts: EvalOptions, hssd: bool = False) -> dict[str, Summary]:
    """Per-split summaries of the recorded run ``name``."""
    return evaluate(ctx, ctx.state.run_by_name(name)["checkpoint"], opts, name, hssd).summaries


def records(ctx: StudyContext, name: str, opts: EvalOptions) -> list[EpisodeRecord]:
    """Every episode record of the recorded run ``name``, split after split."""
    r = evaluate(ctx, ctx.state.run_by_name(name)["checkpoint"], opts, name)
    return [x for sp in r.records for x in r.records[sp]]


def seed_pairs(ctx: StudyContext, a: Mapping[str, Mapping], b: Mapping[str, Mapping], opts: EvalOptions
               ) -> dict[int, tuple[list[EpisodeRecord], list[EpisodeRecord]]]:
    """seed -> (records of A's run, records of B's run) on ``opts``' episodes, for the seeds both groups
    have; ``a`` / ``b``: recorded run name -> its record (with "seed")."""
    by_a, by_b = ({int(r["seed"]): n for n, r in g.items()} for g in (a, b))
    return {s: (records(ctx, by_a[s], opts), records(ctx, by_b[s], opts)) for s in sorted(set(by_a) & set(by_b))}


def memory_jobs(ctx: StudyContext) -> list[Job]:
    """The memory step's evaluations: both Transformers, and the seed-0 WSLA main run with l_test =
    full and = 1, all on ``memory_episodes`` per split."""
    opts = eval_options(ctx, ctx.cfg.memory_episodes)
    jobs = [(ctx.paths.run_checkpoint(n), opts, n) for n in runs_of(ctx.plan, "memory")]
    s = ctx.cfg.seeds[0]
    for n, run in ctx.state.data.get("results", {}).get("train_main", {}).items():
        if run["backbone"] == "wsla" and run["seed"] == s:
            jobs += [(run["checkpoint"], opts, n), (run["checkpoint"], replace(opts, context_length=1), n)]
            break
    return jobs

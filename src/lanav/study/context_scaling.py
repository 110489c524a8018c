"""Context scaling (the paper's Fig. context scaling): SR against l_test, one curve per l_train.

For each backbone, policies trained with several l_train are evaluated at every l_test (see
lanav.eval.context for what l_test does to each backbone); the y value is the SR averaged over the
evaluated splits (the paper: over all three validation splits), mean over seeds.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from lanav.eval.evaluate import EvalOptions, evaluate_checkpoint
from lanav.eval.metrics import paired_over_seeds
from lanav.eval.runner import default_env_factory
from lanav.study.figures import save_figure
from lanav.study.tables import fmt_number, markdown_table


def context_sweep(checkpoints: Mapping[str, Mapping[int, Sequence[str | Path]]], l_tests: Sequence[int],
                  options: EvalOptions, out_dir: str | Path | None, env_factory: Callable[..., Any] = default_env_factory,
                  datasets: dict | None = None, records: dict | None = None) -> dict[str, dict[int, dict[int, float]]]:
    """backbone -> l_train -> [checkpoints]  ==>  backbone -> l_train -> l_test -> SR (split-average, seed-mean).

    ``records``: a dict to fill with backbone -> l_train -> l_test -> [each checkpoint's split -> episode
    records] (for ``context_se`` and ``context_paired``)."""
    out: dict[str, dict[int, dict[int, float]]] = {}
    for bb, by_l in checkpoints.items():
        out[bb] = {}
        for l_train, cks in by_l.items():
            if not cks:
                raise ValueError(f"context sweep: no checkpoint for {bb} with l_train={l_train}")
            out[bb][int(l_train)] = {}
            for l_test in l_tests:
                srs, evals = [], []
                for ck in cks:
                    res = evaluate_checkpoint(ck, replace(options, context_length=int(l_test)), out_dir,
                                              env_factory=env_factory, datasets=datasets)
                    if res.backbone != bb:
                        raise ValueError(f"context sweep: {ck} is a {res.backbone} checkpoint, listed under {bb}")
                    srs.append(float(np.mean([s.sr for s in res.summaries.values()])))
                    evals.append(res.records)
                out[bb][int(l_train)][int(l_test)] = float(np.mean(srs))
                if records is not None:
                    records.setdefault(bb, {}).setdefault(int(l_train), {})[int(l_test)] = evals
    return out


def point_se(evals: Sequence[Mapping[str, Sequence[Any]]]) -> float:
    """Standard error (percent points) of the mean over checkpoints of the mean over splits of SR, from
    each (checkpoint, split)'s per-episode successes (sample variance / n; NaN with one episode)."""
    terms = []
    for recs in evals:
        for rs in recs.values():
            x = np.array([r.success for r in rs], np.float64)
            terms.append(x.var(ddof=1) / len(x) if len(x) > 1 else np.nan)
    return float(100.0 * np.sqrt(np.sum(terms)) / len(terms)) if terms else float("nan")


def context_se(records: Mapping[str, Mapping[int, Mapping[int, Sequence]]]) -> dict[str, dict[int, dict[int, float]]]:
    """The standard error of every point of a sweep (``context_sweep``'s ``records``; ``point_se``)."""
    return {bb: {lt: {l: point_se(ev) for l, ev in c.items()} for lt, c in by.items()} for bb, by in records.items()}


def context_paired(records: Mapping[str, Mapping[int, Mapping[int, Sequence]]]) -> dict[str, dict[str, dict]]:
    """Per backbone, the longest l_train minus the shortest at every l_test, episode by episode (the
    sweep runs the same episodes for every point; the i-th checkpoint of each l_train shares a seed):
    backbone -> str(l_test) -> ``paired_over_seeds`` over every split's episodes, with "l_train" = [lo, hi]."""
    out: dict[str, dict[str, dict]] = {}
    for bb, by in records.items():
        if len(by) < 2:
            continue
        lo, hi = min(by), max(by)
        out[bb] = {}
        for lt in sorted(set(by[lo]) & set(by[hi])):
            pairs = {i: ([x for rs in a.values() for x in rs], [x for rs in b.values() for x in rs])
                     for i, (a, b) in enumerate(zip(by[hi][lt], by[lo][lt]))}
            out[bb][str(lt)] = {**paired_over_seeds(pairs), "l_train": [lo, hi]}
    return out


def context_table(curves: Mapping[str, Mapping[int, Mapping[int, float]]],
                  se: Mapping[str, Mapping[int, Mapping[int, float]]] | None = None) -> str:
    """SR per (backbone, l_train) row and l_test column; ``se``: each cell as "SR ± s.e."."""
    l_tests = sorted({lt for by in curves.values() for c in by.values() for lt in c})
    rows = []
    for bb, by in curves.items():
        for l_train, c in sorted(by.items()):
            e = (se or {}).get(bb, {}).get(l_train, {})
            rows.append([bb, str(l_train)] + [("-" if lt not in c else f"{c[lt]:.1f} ± {fmt_number(e[lt])}" if lt in e
                                               else f"{c[lt]:.1f}") for lt in l_tests])
    return markdown_table(["Backbone", "l_train"] + [f"l_test={lt}" for lt in l_tests], rows)


def plot_context_scaling(curves: Mapping[str, Mapping[int, Mapping[int, float]]], path: str | Path,
                         se: Mapping[str, Mapping[int, Mapping[int, float]]] | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lanav.study.paper_numbers import TITLES

    n = len(curves)
    fig, axes = plt.subplots(1, n, figsize=(4 * n, 3.4), squeeze=False, sharey=True)
    for ax, (bb, by) in zip(axes[0], curves.items()):
        for l_train, c in sorted(by.items()):
            xs = sorted(c)
            e = (se or {}).get(bb, {}).get(l_train)
            ax.errorbar(xs, [c[x] for x in xs], yerr=[e[x] for x in xs] if e else None, marker="o", ms=3, capsize=2,
                        label=f"l_train={l_train}")
        ax.set_xscale("log")
        ax.set_title(TITLES.get(bb, bb))
        ax.set_xlabel("l_test")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel("SR (avg over splits, %)")
    fig.tight_layout()
    return save_figure(fig, path)

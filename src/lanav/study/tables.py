"""Markdown tables in the paper's layouts, ours beside the paper's numbers.

Every function returns a markdown string; ``None``/NaN cells print as '-'. 'ours' cells are
mean ± std over seeds where there are several (sample std), the episode count is shown so a reader
can judge the noise of small evaluations.
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

from lanav.study import paper_numbers as paper
from lanav.eval.metrics import DISTANCE_BINS, SPLIT_TITLES, VAL_SPLITS, MeanStd, SeedRow, Summary


def fmt_number(v: float | None, digits: int = 1, sign: bool = False) -> str:
    """``v`` with ``digits`` decimals (a sign when asked); "-" for None or NaN (what tables print)."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{v:+.{digits}f}" if sign else f"{v:.{digits}f}"


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A GitHub markdown table; every row must have len(header) cells."""
    for r in rows:
        if len(r) != len(header):
            raise ValueError(f"table row has {len(r)} cells, header has {len(header)}: {r}")
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _paper_split_cells(name: str, splits: Sequence[str]) -> list[str]:
    row = paper.TABLE1.get(name)
    cells = []
    for sp in splits:
        v = row.get(sp) if row else None
        cells += ["-", "-"] if v is None else [f"{v[0]:.1f} ± {v[1]:.1f}", f"{v[2]:.1f} ± {v[3]:.1f}"]
    avg = row.get("avg") if row else None
    cells.append("-" if avg is None else f"{avg[0]:.1f} ± {avg[1]:.1f}")
    return cells


def table1(rows: Sequence[SeedRow], splits: Sequence[str], with_paper: bool = True, n_episodes: Mapping[str, int] | None = None) -> str:
    """Table 1's layout: one row per backbone (ours, and the paper's row under it)."""
    header = ["Method", "Source", "Seeds"]
    for sp in splits:
        t = SPLIT_TITLES.get(sp, sp)
        header += [f"{t} SR", f"{t} SPL"]
    header += ["Avg SR", "Avg SPL"]
    out_rows = []
    for r in rows:
        cells = [paper.TITLES.get(r.backbone, r.backbone), "ours", str(r.n_seeds)]
        for sp in splits:
            cells += [r.splits[sp]["sr"].fmt(), r.splits[sp]["spl"].fmt()]
        cells += [r.avg_sr.fmt(), r.avg_spl.fmt()]
        out_rows.append(cells)
        if with_paper and r.backbone in paper.TABLE1:
            pc = _paper_split_cells(r.backbone, splits)
            out_rows.append(["", "paper", "3"] + pc + ["-"])
    text = markdown_table(header, out_rows)
    if n_episodes:
        text += "\n\nEpisodes per split (ours): " + ", ".join(f"{SPLIT_TITLES.get(k, k)} {v}" for k, v in n_episodes.items())
    return text


def eval_table(per_checkpoint: Mapping[str, Mapping[str, Summary]], splits: Sequence[str], avg: Mapping[str, tuple[float, float]] | None = None) -> str:
    """One row per checkpoint: SR/SPL per split (+ n) and the macro average when all splits are there."""
    header = ["Checkpoint"]
    for sp in splits:
        t = SPLIT_TITLES.get(sp, sp)
        header += [f"{t} SR", f"{t} SPL", f"{t} n"]
    header += ["Avg SR", "Avg SPL"]
    rows = []
    for name, sums in per_checkpoint.items():
        cells = [name]
        for sp in splits:
            s = sums[sp]
            cells += [fmt_number(s.sr), fmt_number(s.spl), str(s.n)]
        a = (avg or {}).get(name)
        cells += [fmt_number(a[0]), fmt_number(a[1])] if a else ["-", "-"]
        rows.append(cells)
    return markdown_table(header, rows)


def distance_table(a_name: str, a: Mapping[str, Summary], b_name: str, b: Mapping[str, Summary], with_paper: bool = True) -> str:
    """The paper's distance table: SR/SPL of A and B per bin, Δ = A - B; paper's numbers beside."""
    pa = paper.DISTANCE
    use_paper = with_paper and a_name == "wsla" and b_name == "transformer"
    header = ["Distance", "Metric", f"{paper.TITLES.get(a_name, a_name)}", f"{paper.TITLES.get(b_name, b_name)}", "Δ", "n (A/B)"]
    if use_paper:
        header += ["paper WSLA", "paper Transformer", "paper Δ"]
    rows = []
    for name, _, _ in DISTANCE_BINS:
        for mi, metric in enumerate(("sr", "spl")):
            va, vb = getattr(a[name], metric), getattr(b[name], metric)
            cells = [name if mi == 0 else "", metric.upper(), fmt_number(va, 2), fmt_number(vb, 2), fmt_number(va - vb, 2, sign=True),
                     f"{a[name].n}/{b[name].n}" if mi == 0 else ""]
            if use_paper:
                cells += [fmt_number(pa[name]["wsla"][mi], 2), fmt_number(pa[name]["transformer"][mi], 2), fmt_number(pa[name]["delta"][mi], 2, sign=True)]
            rows.append(cells)
    return markdown_table(header, rows)


def ablation_table(ours: Mapping[str, MeanStd]) -> str:
    """WSLA ablation: Avg SR per variant (none / uniform / learned), paper's beside."""
    header = ["State expansion", "Weighted", "Avg SR (ours)", "Avg SR (paper)"]
    marks = {"none": ("", ""), "uniform": ("✓", ""), "learned": ("✓", "✓")}
    rows = []
    for v in ("none", "uniform", "learned"):
        e, w = marks[v]
        rows.append([e, w, ours[v].fmt() if v in ours else "-", fmt_number(paper.WSLA_ABLATION[v])])
    return markdown_table(header, rows)


def hssd_table(ours: Mapping[str, Mapping[str, Summary]]) -> str:
    """HSSD: setting ('zero_shot' / 'finetune') -> policy -> Summary; paper's beside."""
    header = ["Setting", "Method", "SR (ours)", "SPL (ours)", "n", "SR (paper)", "SPL (paper)"]
    titles = {"zero_shot": "Zero-shot", "finetune": "HSSD FT"}
    rows = []
    for setting in ("zero_shot", "finetune"):
        for i, (pol, s) in enumerate(ours.get(setting, {}).items()):
            p = paper.HSSD.get(setting, {}).get(pol)
            rows.append([titles[setting] if i == 0 else "", paper.TITLES.get(pol, pol), fmt_number(s.sr, 2), fmt_number(s.spl, 2), str(s.n),
                         fmt_number(p[0], 2) if p else "-", fmt_number(p[1], 2) if p else "-"])
    return markdown_table(header, rows)


def bins_table(bins: Mapping[str, Summary]) -> str:
    """SR / SPL / n per distance bin of one policy."""
    return markdown_table(["Distance", "SR", "SPL", "n"],
                          [[k, fmt_number(v.sr, 2), fmt_number(v.spl, 2), str(v.n)] for k, v in bins.items()])


def fmt_paired(d: Mapping | None, metric: str = "success") -> str:
    """A paired difference cell: "+1.2 ± 0.8" (points ± one standard error), starred when it is more
    than two standard errors from zero; "-" for a group without pairs."""
    if not d or d[metric]["n"] == 0 or math.isnan(d[metric]["diff"]):
        return "-"
    v = d[metric]
    return f"{v['diff']:+.1f} ± {v['se']:.1f}" + ("*" if is_clear(v) else "")


def is_clear(v: Mapping) -> bool:
    """More than two standard errors from zero (a paired difference ``{"diff", "se", "n"}``)."""
    return not math.isnan(v["se"]) and abs(v["diff"]) > 2 * v["se"]


# the columns of a paired table: (title, where in a lanav.eval.metrics.paired_by_split_and_bin result, metric)
PAIRED_SPLIT_COLUMNS: tuple[tuple[str, tuple[str, ...], str], ...] = (
    *((f"{SPLIT_TITLES[sp]} SR", ("splits", sp), "success") for sp in VAL_SPLITS),
    ("all SR", ("all",), "success"), ("all SPL", ("all",), "spl"), ("all SoftSPL", ("all",), "soft_spl"))
PAIRED_BIN_COLUMNS: tuple[tuple[str, tuple[str, ...], str], ...] = tuple(
    (f"{name} {title}", ("bins", name), m) for name, _, _ in DISTANCE_BINS for title, m in (("SR", "success"), ("SPL", "spl")))


def _dig(d: Mapping, path: Sequence[str]) -> Mapping | None:
    for k in path:
        d = d.get(k) if d else None
    return d


def paired_table(rows: Mapping[str, Mapping], columns: Sequence[tuple[str, Sequence[str], str]],
                 paper_delta: Mapping[str, float | None] | None = None) -> str:
    """One row per comparison (label -> a ``paired_by_split_and_bin`` result), a column per ``columns``
    entry, then the pairs, the per-seed SR differences and (``paper_delta``) the paper's Δ Avg SR."""
    header = ["A - B", *(c[0] for c in columns), "pairs", "per seed (SR)"] + (["paper Δ Avg SR"] if paper_delta else [])
    out = []
    for label, p in rows.items():
        seeds = ", ".join(f"{s}: {fmt_paired(v)}" for s, v in (p.get("seeds") or {}).items())
        cells = [label, *(fmt_paired(_dig(p, path), m) for _, path, m in columns), str(p["all"]["success"]["n"]), seeds or "-"]
        if paper_delta:
            cells.append(fmt_number(paper_delta.get(label), sign=True))
        out.append(cells)
    return markdown_table(header, out)

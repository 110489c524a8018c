"""Aggregation of per-episode records: SR/SPL per split, the macro average, mean +- std over seeds,
distance bins and paired differences.

All rates are reported in percent (as the paper's tables). Standard deviations over seeds are sample
standard deviations (ddof=1, NaN for a single seed: one run says nothing about spread).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np

from lanav.eval.records import EpisodeRecord

# The paper's three validation splits, in Table 1's order, with its column titles.
VAL_SPLITS: tuple[str, ...] = ("val_seen", "val_seen_synonyms", "val_unseen")
SPLIT_TITLES: dict[str, str] = {
    "train": "TRAIN",
    "val_seen": "VAL SEEN",
    "val_seen_synonyms": "VAL SEEN SYN",
    "val_unseen": "VAL UNSEEN",
}

# Initial geodesic distance bins of the paper's distance table: [lo, hi) metres.
DISTANCE_BINS: tuple[tuple[str, float, float], ...] = (
    ("0-8m", 0.0, 8.0),
    ("8-15m", 8.0, 15.0),
    ("15m+", 15.0, math.inf),
)


@dataclass
class Summary:
    """Aggregate of n episodes: sr, spl, soft_spl in percent; means of distance_to_goal, num_steps."""

    n: int
    sr: float
    spl: float
    soft_spl: float
    distance_to_goal: float
    num_steps: float

    def to_json(self) -> dict:
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in asdict(self).items()}


def rates(records: Sequence[EpisodeRecord]) -> tuple[float, float, float]:
    """(success rate, SPL, SoftSPL) over ``records`` as fractions in [0, 1]; NaNs for no records."""
    if not records:
        return math.nan, math.nan, math.nan
    s = np.array([r.success for r in records], dtype=np.float64)
    spl = np.array([r.spl for r in records], dtype=np.float64)
    soft = np.array([r.soft_spl for r in records], dtype=np.float64)
    return float(s.mean()), float(spl.mean()), float(soft.mean())


def summarize(records: Sequence[EpisodeRecord]) -> Summary:
    """Mean metrics over ``records`` (an empty list gives n=0 and NaNs, which tables print as '-')."""
    if not records:
        nan = math.nan
        return Summary(0, nan, nan, nan, nan, nan)
    sr, spl, soft = rates(records)
    d = np.array([r.distance_to_goal for r in records], dtype=np.float64)
    steps = np.array([r.num_steps for r in records], dtype=np.float64)
    return Summary(
        n=len(records),
        sr=100.0 * sr,
        spl=100.0 * spl,
        soft_spl=100.0 * soft,
        distance_to_goal=float(np.nanmean(d)) if np.isfinite(d).any() else math.nan,
        num_steps=float(steps.mean()),
    )


def by_split(records: Iterable[EpisodeRecord]) -> dict[str, list[EpisodeRecord]]:
    out: dict[str, list[EpisodeRecord]] = {}
    for r in records:
        out.setdefault(r.split, []).append(r)
    return out


def summarize_splits(records: Iterable[EpisodeRecord], splits: Sequence[str]) -> dict[str, Summary]:
    """Summary per requested split; a requested split without records is an error (nothing silently empty)."""
    groups = by_split(records)
    out = {}
    for sp in splits:
        if not groups.get(sp):
            raise ValueError(f"no finished episodes for split {sp!r}; splits with records: {sorted(groups)}")
        out[sp] = summarize(groups[sp])
    return out


def macro_average(summaries: Mapping[str, Summary], splits: Sequence[str] = VAL_SPLITS) -> tuple[float, float]:
    """Table 1's 'Avg': the unweighted mean over splits of SR (and of SPL), each split counting once."""
    missing = [s for s in splits if s not in summaries]
    if missing:
        raise ValueError(f"macro average needs splits {list(splits)}; missing {missing}")
    return (
        float(np.mean([summaries[s].sr for s in splits])),
        float(np.mean([summaries[s].spl for s in splits])),
    )


@dataclass
class MeanStd:
    mean: float
    std: float
    n: int

    def fmt(self, digits: int = 1) -> str:
        if math.isnan(self.mean):
            return "-"
        if self.n < 2 or math.isnan(self.std):
            return f"{self.mean:.{digits}f}"
        return f"{self.mean:.{digits}f} ± {self.std:.{digits}f}"

    def to_json(self) -> dict:
        return {"mean": None if math.isnan(self.mean) else self.mean,
                "std": None if math.isnan(self.std) else self.std, "n": self.n}


def mean_std(values: Sequence[float]) -> MeanStd:
    """Mean and sample std (ddof=1) of per-seed values; std NaN for one value."""
    v = np.asarray(list(values), dtype=np.float64)
    if v.size == 0:
        raise ValueError("mean_std needs at least one value")
    std = float(v.std(ddof=1)) if v.size > 1 else math.nan
    return MeanStd(float(v.mean()), std, int(v.size))


@dataclass
class SeedRow:
    """One row of Table 1: a backbone's per-split SR/SPL and Avg as mean +- std over its checkpoints (seeds)."""

    backbone: str
    n_seeds: int
    splits: dict[str, dict[str, MeanStd]]   # split -> {"sr": MeanStd, "spl": MeanStd}
    avg_sr: MeanStd
    avg_spl: MeanStd

    def to_json(self) -> dict:
        return {
            "backbone": self.backbone,
            "n_seeds": self.n_seeds,
            "splits": {s: {m: v.to_json() for m, v in d.items()} for s, d in self.splits.items()},
            "avg_sr": self.avg_sr.to_json(),
            "avg_spl": self.avg_spl.to_json(),
        }


def seed_row(runs: Sequence[tuple[str, Mapping[str, Summary]]], splits: Sequence[str] = VAL_SPLITS) -> SeedRow:
    """Combine the per-split summaries of several checkpoints of ONE backbone into a Table-1 row.

    runs: (backbone name, {split: Summary}) per checkpoint. Mixing backbones in one row is an error:
    a mean over different models is not a seed variance.
    """
    if not runs:
        raise ValueError("a mean +- std row needs at least one checkpoint")
    names = sorted({b for b, _ in runs})
    if len(names) != 1:
        raise ValueError(f"checkpoints of one mean +- std row must share a backbone; got {names}")
    per_split = {}
    for sp in splits:
        for b, sums in runs:
            if sp not in sums:
                raise ValueError(f"a {b} checkpoint has no result for split {sp!r}")
        per_split[sp] = {
            "sr": mean_std([sums[sp].sr for _, sums in runs]),
            "spl": mean_std([sums[sp].spl for _, sums in runs]),
        }
    avgs = [macro_average(sums, splits) for _, sums in runs]
    return SeedRow(
        backbone=names[0],
        n_seeds=len(runs),
        splits=per_split,
        avg_sr=mean_std([a[0] for a in avgs]),
        avg_spl=mean_std([a[1] for a in avgs]),
    )


def distance_bin(d0: float) -> str:
    """Name of the bin of an initial geodesic distance (metres); NaN/negative -> ValueError."""
    if not (d0 >= 0.0):  # also catches NaN
        raise ValueError(f"initial geodesic distance must be a non-negative number, got {d0!r}")
    for name, lo, hi in DISTANCE_BINS:
        if lo <= d0 < hi:
            return name
    raise AssertionError("bins cover [0, inf)")


def summarize_bins(records: Sequence[EpisodeRecord]) -> dict[str, Summary]:
    """Summary per distance bin (every bin present; an empty bin has n=0)."""
    groups: dict[str, list[EpisodeRecord]] = {name: [] for name, _, _ in DISTANCE_BINS}
    for r in records:
        groups[distance_bin(r.geodesic_distance)].append(r)
    return {name: summarize(rs) for name, rs in groups.items()}


def paired_delta(a: Mapping[str, Summary], b: Mapping[str, Summary]) -> dict[str, dict[str, float]]:
    """A - B of SR and SPL per key (bins or splits) present in both (the paper's Δ = WSLA - Transformer)."""
    if set(a) != set(b):
        raise ValueError(f"paired difference needs the same groups; got {sorted(a)} and {sorted(b)}")
    return {k: {"sr": a[k].sr - b[k].sr, "spl": a[k].spl - b[k].spl} for k in a}


PAIRED_METRICS: tuple[str, ...] = ("success", "spl", "soft_spl")


def paired_episodes(a: Iterable[EpisodeRecord], b: Iterable[EpisodeRecord],
                    metrics: Sequence[str] = PAIRED_METRICS) -> dict[str, dict[str, float]]:
    """A - B per episode, over the episodes both ran (matched by split, scene and id): for each metric
    the mean difference and its standard error (percent points; s.e. = std(d, ddof=1) / sqrt(n)).
    Pairing removes the spread of episode difficulty, so it detects a smaller difference than two
    independent proportions. Episodes that only one side ran are an error, not dropped."""
    a, b = list(a), list(b)
    ra, rb = {r.key: r for r in a}, {r.key: r for r in b}
    for side, recs, by in (("A", a, ra), ("B", b, rb)):
        if len(by) != len(recs):
            raise ValueError(f"paired comparison: {len(recs) - len(by)} episode(s) of side {side} appear more than once "
                             "(several seeds' records of one episode: use paired_over_seeds)")
    if set(ra) != set(rb):
        only = sorted(set(ra) ^ set(rb))
        raise ValueError(f"paired comparison needs the same episodes on both sides; {len(only)} differ, e.g. {only[:3]}")
    keys = sorted(ra)
    out = {}
    for m in metrics:
        d = 100.0 * np.array([getattr(ra[k], m) - getattr(rb[k], m) for k in keys], np.float64)
        se = float(d.std(ddof=1) / math.sqrt(len(d))) if len(d) > 1 else math.nan
        out[m] = {"diff": float(d.mean()) if len(d) else math.nan, "se": se, "n": len(d)}
    return out


def seed_tagged(records: Iterable[EpisodeRecord], seed: int) -> list[EpisodeRecord]:
    """``records`` with the seed in their episode id, so that the same episode run by several seeds'
    checkpoints counts as one pair per seed in ``paired_episodes``."""
    return [replace(r, episode_id=f"s{seed}/{r.episode_id}") for r in records]


def paired_over_seeds(pairs: Mapping[int, tuple[Sequence[EpisodeRecord], Sequence[EpisodeRecord]]],
                      metrics: Sequence[str] = PAIRED_METRICS) -> dict[str, dict[str, float]]:
    """A - B per episode, pooled over seeds: ``pairs`` maps a seed to (A's records, B's records) on the
    same episodes (A and B trained with that seed); every (seed, episode) is one pair (``seed_tagged``). The standard
    error counts episode pairs, so the spread between seeds shows only through the pairs it moves; the
    caller reports the seeds alone beside it (``paired_episodes`` per seed)."""
    if not pairs:
        raise ValueError("paired_over_seeds needs at least one seed's (A, B) records, got none")
    a = [x for s, (ra, _) in sorted(pairs.items()) for x in seed_tagged(ra, s)]
    b = [x for s, (_, rb) in sorted(pairs.items()) for x in seed_tagged(rb, s)]
    return paired_episodes(a, b, metrics)


def paired_groups(pairs: Mapping[int, tuple[Sequence[EpisodeRecord], Sequence[EpisodeRecord]]],
                  group: Callable[[EpisodeRecord], str], groups: Sequence[str],
                  metrics: Sequence[str] = PAIRED_METRICS) -> dict[str, dict[str, dict[str, float]]]:
    """``paired_over_seeds`` within each group (a split, a distance bin: ``group(record)``, the same for
    both sides of a pair), every name of ``groups`` present; a group without episodes has n = 0 and NaN."""
    out = {}
    for g in groups:
        sub = {s: ([x for x in ra if group(x) == g], [x for x in rb if group(x) == g]) for s, (ra, rb) in pairs.items()}
        if any(ra for ra, _ in sub.values()) or any(rb for _, rb in sub.values()):
            out[g] = paired_over_seeds(sub, metrics)
        else:
            out[g] = {m: {"diff": math.nan, "se": math.nan, "n": 0} for m in metrics}
    return out


def paired_by_split_and_bin(pairs: Mapping[int, tuple[Sequence[EpisodeRecord], Sequence[EpisodeRecord]]],
                            splits: Sequence[str]) -> dict[str, dict]:
    """A - B paired over seeds: "all" (every episode), per split, and per distance bin (pooled splits)."""
    return {"all": paired_over_seeds(pairs),
            "splits": paired_groups(pairs, lambda r: r.split, splits),
            "bins": paired_groups(pairs, lambda r: distance_bin(r.geodesic_distance), [n for n, _, _ in DISTANCE_BINS]),
            "seeds": {str(s): paired_episodes(ra, rb) for s, (ra, rb) in sorted(pairs.items())}}


# ---------------------------------------------------------------- JSON round trips (study state -> report)
def _num(v) -> float:
    return math.nan if v is None else float(v)


def summary_from_json(d: Mapping) -> Summary:
    return Summary(int(d["n"]), _num(d["sr"]), _num(d["spl"]), _num(d["soft_spl"]), _num(d["distance_to_goal"]),
                   _num(d["num_steps"]))


def mean_std_from_json(d: Mapping) -> MeanStd:
    return MeanStd(_num(d["mean"]), _num(d["std"]), int(d["n"]))


def seed_row_from_json(d: Mapping) -> SeedRow:
    return SeedRow(d["backbone"], int(d["n_seeds"]),
                   {s: {m: mean_std_from_json(v) for m, v in ms.items()} for s, ms in d["splits"].items()},
                   mean_std_from_json(d["avg_sr"]), mean_std_from_json(d["avg_spl"]))

"""Learning curves of training runs, from the ``log.jsonl`` that ``lanav train`` writes, as one PNG.

    python -m lanav.study.curves OUT.png runs/cpu_s0=seed0 runs/cpu_s1=seed1 [--smooth 15]

One row per stage present in the runs' logs (DAgger, PPO), against env steps (the run's own count, so
PPO continues where DAgger ended):

* DAgger (``train_dagger`` rows): the (inflection-weighted) NLL of the expert's labels, how often the
  executed action equals the expert's, and the SR and length (steps) of the training episodes that
  ended in each update;
* PPO (``train_ppo`` rows): the SR and length of the training episodes that ended, the policy's
  entropy and the value loss (a policy that learns to stop at once shows as short episodes and SR 0).

Training-episode SR and length are running means weighted by the episodes each update finished (an
update that ended no episode carries no weight). It counts episodes as they end, so short (successful) episodes
weigh in earlier than timeouts: it is a curve's shape, not an evaluation (``lanav eval`` is that).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# (stage tag in log.jsonl, the stage's name, the panels: (log key, title))
PANELS: tuple[tuple[str, str, tuple[tuple[str, str], ...]], ...] = (
    ("train_dagger", "DAgger", (("nll", "expert-label NLL (weighted)"), ("expert_agreement", "executed = expert"),
                                ("sr", "training-episode SR"), ("episode_num_steps", "training-episode length"))),
    ("train_ppo", "PPO", (("sr", "training-episode SR"), ("episode_num_steps", "training-episode length"),
                          ("entropy", "policy entropy (nats)"), ("value_loss", "value loss"))),
)
PER_EPISODE = ("sr", "episode_num_steps")   # means over the episodes an update ended: weighted by their count


@dataclass
class Curve:
    step: np.ndarray                         # env steps at each logged update
    values: dict[str, np.ndarray]            # log key -> value per update (NaN where absent)
    episodes: np.ndarray                     # training episodes that ended in each update


def read_logs(run: Path) -> dict[str, Curve]:
    """The training stages' rows of ``run/log.jsonl``, by tag (a stage that did not run is absent), read
    once; a bad file is a ValueError naming it and its line."""
    path = run / "log.jsonl"
    if not path.is_file():
        raise FileNotFoundError(f"{str(run)!r} is not a run directory: expected {str(path)!r} (written by lanav train)")
    tags = {tag for tag, _, _ in PANELS}
    rows: dict[str, list[dict]] = {}
    for i, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as e:
            raise ValueError(f"{str(path)!r} line {i}: expected one JSON object per line, got {line[:60]!r} ({e.msg})") from None
        if row.get("tag") in tags:
            rows.setdefault(row["tag"], []).append(row)
    keys = {k for _, _, panels in PANELS for k, _ in panels}
    return {tag: Curve(step=np.array([r["step"] for r in rs], float),
                       values={k: np.array([r.get(k, np.nan) for r in rs], float) for k in keys},
                       episodes=np.array([r.get("episode_episodes", 0.0) for r in rs], float))
            for tag, rs in rows.items()}


def running_mean(y: np.ndarray, k: int, weights: np.ndarray | None = None) -> np.ndarray:
    """Mean of the last ``k`` finite values of ``y`` at each index (weighted; NaN where no weight yet)."""
    if k < 1:
        raise ValueError(f"smoothing window: expected >= 1 update, got {k}")
    w = np.ones_like(y) if weights is None else np.asarray(weights, float).copy()
    w[~np.isfinite(y)] = 0.0
    yw = np.where(w > 0, y, 0.0) * w
    cw, cy = np.concatenate([[0.0], np.cumsum(w)]), np.concatenate([[0.0], np.cumsum(yw)])
    lo = np.maximum(np.arange(1, len(y) + 1) - k, 0)
    num, den = cy[1:] - cy[lo], cw[1:] - cw[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)


def plot(out: Path, runs: list[tuple[Path, str]], smooth: int = 15) -> list[str]:
    """Write the figure; returns the stage names drawn. ValueError when no run logged a training stage."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    logs = [(label, read_logs(path)) for path, label in runs]
    curves = {tag: [(label, log.get(tag)) for label, log in logs] for tag, _, _ in PANELS}
    stages = [(tag, name, panels) for tag, name, panels in PANELS if any(c is not None for _, c in curves[tag])]
    if not stages:
        raise ValueError(f"no train_dagger or train_ppo rows in the logs of {[str(p) for p, _ in runs]}")
    cols = max(len(panels) for _, _, panels in stages)
    fig, axes = plt.subplots(len(stages), cols, figsize=(4.4 * cols, 3.4 * len(stages)), squeeze=False)
    for row, (tag, name, panels) in zip(axes, stages):
        for ax, (key, title) in zip(row, panels):
            for label, c in curves[tag]:
                if c is None:
                    continue
                weights = c.episodes if key in PER_EPISODE else None
                ax.plot(c.step / 1000, running_mean(c.values[key], smooth, weights), label=label)
            ax.set_title(f"{name}: {title}")
            ax.set_xlabel("env steps (k)")
        row[0].legend(fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return [name for _, name, _ in stages]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lanav.study.curves", description=__doc__.split("\n\n")[0])
    p.add_argument("out", type=Path, help="the PNG to write")
    p.add_argument("runs", nargs="+", metavar="RUN[=LABEL]", help="run directories (lanav train --out)")
    p.add_argument("--smooth", type=int, default=15, help="running-mean window in updates (default 15)")
    a = p.parse_args(argv)
    runs = []
    for spec in a.runs:
        path, _, label = spec.partition("=")
        runs.append((Path(path), label or Path(path).name))
    try:
        stages = plot(a.out, runs, a.smooth)
    except (FileNotFoundError, ValueError) as e:
        p.error(str(e))
    print(f"wrote {a.out} ({', '.join(stages)}; {len(runs)} run(s))")
    return 0


if __name__ == "__main__":
    sys.exit(main())

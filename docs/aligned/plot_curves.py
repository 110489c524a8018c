"""Training curves of DAgger runs from their log.jsonl: inflection-weighted NLL, agreement of the executed
action with the expert, and the SR of finished training episodes (smoothed), against env steps.

    python docs/aligned/plot_curves.py OUT.png RUN_DIR[=LABEL] ...
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np


def load(run: Path) -> dict[str, np.ndarray]:
    rows = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines() if '"train_dagger"' in line]
    keys = ("step", "nll", "expert_agreement", "sr", "beta")
    return {k: np.array([r.get(k, np.nan) for r in rows], float) for k in keys}


def smooth(y: np.ndarray, k: int = 15) -> np.ndarray:
    ok = np.isfinite(y)
    out = np.full_like(y, np.nan)
    for i in range(len(y)):
        w = ok[max(0, i - k + 1): i + 1]
        if w.any():
            out[i] = y[max(0, i - k + 1): i + 1][w].mean()
    return out


def main(argv: list[str]) -> int:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out, runs = Path(argv[0]), argv[1:]
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.6))
    for spec in runs:
        path, _, label = spec.partition("=")
        d = load(Path(path))
        x = d["step"] / 1000
        for a, k, name in zip(ax, ("nll", "expert_agreement", "sr"), ("weighted NLL", "executed = expert", "training-episode SR")):
            a.plot(x, smooth(d[k]), label=label or Path(path).name)
            a.set_title(name)
            a.set_xlabel("env steps (k)")
    ax[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

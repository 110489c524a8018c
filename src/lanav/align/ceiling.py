"""How far the 78 train categories can teach the look map: a zero-shot ceiling with exact looks.

    python -m lanav.align.ceiling [--out docs/aligned/ceiling.json]

A category's look is ``p = 2 u W / sqrt(384)`` of its standardised MiniLM embedding ``u``
(lanav.sim.vocabulary): colours sigmoid(p[0:6]), pattern argmax(p[6:10]), sizes sigmoid(p[10:13]).
Here an observer is handed the **exact** look vector of each unseen category (what a perfect image
tower could read off the pixels at best) and must name it among the 26 unseen texts, having learnt the
text -> look map only from the 78 train categories by ridge regression (``p ~ A e``, e the MiniLM
embedding). Each unseen category is ranked against the 26 predicted looks by three scores:

* ``dot``:      <p_true, A e>              (what a dot product with the text can express)
* ``cosine``:   cos(p_true, A e)           (the same with the text side normalised)
* ``distance``: -|p_true - A e|^2          (nearest predicted look)

Top-1 over the 26 unseen categories (chance 1/26), for several ridge strengths. It bounds what the
*text side* allows; the tower's shortfall below it is the image side's (it memorises the 78 classes
instead of learning the map).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from lanav.encoders.appearance import canonical_embeddings
from lanav.sim import vocabulary as vocab

RIDGE = (1e-2, 1e-1, 1.0, 10.0)
SCORES = ("dot", "cosine", "distance")


def look_vectors(emb: np.ndarray) -> np.ndarray:
    """float64 [N, 13] the look map's pre-squash vector p of the canonical embeddings (vocabulary.py, steps 1-3)."""
    mu, sigma = vocab.normalisation(emb)
    u = (np.round(emb.astype(np.float64), 4) - mu) / sigma
    w = np.random.default_rng(vocab.APPEARANCE_SEED).standard_normal((emb.shape[1], 13))
    return vocab.APPEARANCE_GAIN * (u @ w) / math.sqrt(emb.shape[1])


def top1(scores: np.ndarray) -> float:
    """scores [n, n] (row: true category, column: candidate text) -> share of rows whose own text wins."""
    return float((scores.argmax(1) == np.arange(len(scores))).mean())


def _unit(m: np.ndarray) -> np.ndarray:
    return m / np.linalg.norm(m, axis=1, keepdims=True)


def ceiling(emb: np.ndarray, train: np.ndarray, ridge=RIDGE) -> dict[str, dict[str, float]]:
    """{ridge: {score: unseen top-1}} for embeddings [N, 384] and a bool train mask [N]."""
    p = look_vectors(emb)
    e = emb.astype(np.float64)
    x, y = e[train], p[train]
    out = {}
    for lam in ridge:
        a = np.linalg.solve(x.T @ x + lam * np.eye(x.shape[1]), x.T @ y)       # [384, 13]
        pred, true = e[~train] @ a, p[~train]                                   # [n, 13] each
        out[f"{lam:g}"] = {"dot": top1(true @ pred.T), "cosine": top1(_unit(true) @ _unit(pred).T),
                           "distance": top1(-((true[:, None] - pred[None]) ** 2).sum(-1))}
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="write the table as JSON here")
    args = ap.parse_args(argv)
    emb = canonical_embeddings()
    train = np.asarray([c.split == "train" for c in vocab.CATEGORIES])
    res = ceiling(emb, train)
    print(f"unseen top-1 with exact looks, text->look ridge fitted on {int(train.sum())} train categories "
          f"({int((~train).sum())} unseen, chance {1 / (~train).sum():.3f})")
    print("ridge    " + "  ".join(f"{s:>8}" for s in SCORES))
    for lam, row in res.items():
        print(f"{lam:<8} " + "  ".join(f"{row[s]:8.3f}" for s in SCORES))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"unseen_top1": res, "train": int(train.sum()),
                                              "unseen": int((~train).sum())}, indent=1) + "\n")
    return res


if __name__ == "__main__":  # pragma: no cover
    main()


__all__ = ["ceiling", "look_vectors", "top1", "main"]

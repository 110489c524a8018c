"""lanav.align.ceiling: its look vectors are the simulator's, and its ranking finds exact linear looks."""

from __future__ import annotations

import numpy as np

from lanav.align.ceiling import ceiling, look_vectors, top1
from lanav.encoders.appearance import canonical_embeddings
from lanav.sim import vocabulary as vocab


def test_look_vectors_reproduce_the_committed_appearance_table():
    p = look_vectors(canonical_embeddings())
    table = vocab.appearance_table()
    s = 1.0 / (1.0 + np.exp(-p))
    for k, name in enumerate(vocab.CATEGORY_NAMES):
        look = table[name]
        assert np.allclose(s[k, 0:3], look.primary_rgb, atol=2e-4), name
        assert np.allclose(s[k, 3:6], look.secondary_rgb, atol=2e-4), name
        assert int(np.argmax(p[k, 6:10])) == look.pattern, name


def test_top1_counts_rows_whose_own_column_wins():
    assert top1(np.array([[2.0, 1.0, 0.0], [0.0, 1.0, 3.0], [0.0, 0.0, 1.0]])) == 2 / 3


def test_ceiling_is_perfect_when_looks_are_learnable_and_uninformative_otherwise():
    """Many train points: the ridge map is recovered and the nearest predicted look names every held-out
    item; embeddings that carry nothing (one train point) give no better than a constant guess."""
    rng = np.random.default_rng(0)
    emb = rng.standard_normal((600, 384))
    emb /= np.linalg.norm(emb, axis=1, keepdims=True)
    train = np.arange(600) < 574
    res = ceiling(emb, train, ridge=(1e-3,))
    assert res["0.001"]["distance"] == 1.0 and res["0.001"]["cosine"] > 0.9
    one = np.zeros(600, bool)
    one[0] = True
    assert ceiling(emb[:27], one[:27], ridge=(1e-3,))["0.001"]["distance"] < 0.5

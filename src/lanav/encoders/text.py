"""Goal-text encoders behind one cache.

``CachedTextEncoder`` encodes each distinct goal string once (the paper: the goal embedding is computed
once per episode and fixed; here it is also shared across episodes with the same goal text) and keeps
the results on the CPU in float32.

``HashTextEncoder`` is an offline, weight-free bag-of-words embedding (each lower-cased word maps to a
fixed random unit vector by a stable hash; the text's embedding is their normalised mean). It exists for
tests and for runs where no language model may be loaded; it knows nothing about synonyms.
"""

from __future__ import annotations

import hashlib
from typing import Iterable

import numpy as np
import torch
from torch import Tensor

from lanav.encoders.base import TextEncoder


class CachedTextEncoder:
    """Per-string embedding cache over a frozen ``TextEncoder``.

    ``encoder(texts)`` -> float32 [N, out_dim] on ``device`` (CPU unless given).
    """

    def __init__(self, encoder: TextEncoder, prefetch: Iterable[str] = ()):
        self.encoder = encoder
        self.out_dim = int(encoder.out_dim)
        self._cache: dict[str, Tensor] = {}
        self.num_encoded = 0  # distinct strings sent to the encoder (for reports and tests)
        self.num_calls = 0    # encoder calls
        # encoded together with the first miss: one batched call instead of one call per new goal
        # string during training (a MiniLM call costs ~0.1-0.5 s on a busy CPU, batching ~10x less per string)
        self._prefetch = [str(t) for t in prefetch]

    def prefetch(self, texts: Iterable[str]) -> None:
        """Encode every not yet cached string of ``texts`` now, in one batch."""
        self._encode_missing([str(t) for t in texts])

    def _encode_missing(self, texts: list[str]) -> None:
        missing = sorted({t for t in texts if t not in self._cache})
        if not missing:
            return
        with torch.inference_mode():
            emb = torch.as_tensor(self.encoder.encode(missing))
        self.num_calls += 1
        if emb.dim() != 2 or emb.shape != (len(missing), self.out_dim):
            raise ValueError(
                f"text encoder {type(self.encoder).__name__} returned shape {tuple(emb.shape)}, "
                f"expected [{len(missing)}, {self.out_dim}]"
            )
        emb = emb.detach().to("cpu", torch.float32).clone()
        for t, e in zip(missing, emb):
            self._cache[t] = e
        self.num_encoded += len(missing)

    def __len__(self) -> int:
        return len(self._cache)

    def __call__(self, texts: Iterable[str], device=None) -> Tensor:
        texts = [str(t) for t in texts]
        if any(t not in self._cache for t in texts):
            extra, self._prefetch = self._prefetch, []
            self._encode_missing(texts + extra)
        if not texts:
            out = torch.zeros(0, self.out_dim)
        else:
            out = torch.stack([self._cache[t] for t in texts])
        return out if device is None else out.to(device)


def vocabulary_names() -> list[str]:
    """Every goal text of the embedded benchmark (canonical names and synonyms of lanav.sim.vocabulary)."""
    from lanav.sim.vocabulary import CATEGORIES

    return [n for c in CATEGORIES for n in c.names]


class HashTextEncoder:
    """Bag of hashed words -> [N, dim] unit vectors; deterministic across processes and machines."""

    def __init__(self, dim: int = 384):
        if dim < 1:
            raise ValueError(f"hash text encoder dim must be >= 1, got {dim}")
        self.out_dim = int(dim)

    def _word(self, w: str) -> np.ndarray:
        seed = int.from_bytes(hashlib.sha256(w.encode()).digest()[:8], "little")
        v = np.random.default_rng(seed).standard_normal(self.out_dim)
        return v / np.linalg.norm(v)

    def encode(self, texts: list[str]) -> Tensor:
        rows = []
        for t in texts:
            words = t.lower().replace("_", " ").split() or [""]
            v = np.mean([self._word(w) for w in words], axis=0)
            rows.append(v / max(np.linalg.norm(v), 1e-12))
        return torch.as_tensor(np.stack(rows), dtype=torch.float32) if rows else torch.zeros(0, self.out_dim)


class MiniLMAdapter:
    """lanav.encoders.minilm (all-MiniLM-L6-v2, offline, 384-d) seen through the TextEncoder protocol."""

    def __init__(self):
        from lanav.encoders.minilm import EMBED_DIM, shared_encoder  # imported on use (loads in seconds)

        # text embeddings are computed once per string on the CPU and cached, so one process-wide model
        self.model = shared_encoder("cpu")
        self.out_dim = int(EMBED_DIM)

    def encode(self, texts: list[str]) -> Tensor:
        return self.model.encode(list(texts)).float()

"""The process-wide cache of goal distance fields, shared by the vector env's resets and the experts.

    field = GOAL_FIELDS.get(home, episode, targets)     # targets: float64 [K, 2] goal view points

A goal field is the geodesic distance from every cell of a home to the nearest of an episode's goal
view points (:func:`lanav.sim.geodesic.distance_field`, a Dijkstra of ~2 ms). It is a deterministic
function of (home, targets), so an episode whose (home, goal category) was seen before costs a
lookup. One cache serves both users: the env needs the field at every reset (distance to goal,
metrics, rewards) and the oracle / teacher expert of that episode needs the same field at its first
query; before they shared it, the experts' own count-bounded cache (256 fields) missed on most
resets of a training split with ~1.2k (home, goal) pairs and recomputed a field the env had just
fetched.

Entries are evicted least recently used first once their bytes exceed ``max_bytes``; they keep their
home alive, so the ``id(home)`` in the key cannot be reused by another home.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from lanav.sim.geodesic import distance_field
from lanav.sim.types import Episode, Home

FIELD_CACHE_BYTES = 256 << 20    # the goal fields kept (a home's field: nz*nx float32, ~40-100 kB)


class GoalFieldCache:
    """Goal distance fields by (home, goal view points), LRU once their bytes exceed ``max_bytes``."""

    def __init__(self, max_bytes: int = FIELD_CACHE_BYTES):
        self.max_bytes = int(max_bytes)
        self.bytes = 0
        self.computed = 0            # misses so far (fields computed)
        self._d: "OrderedDict[tuple, tuple]" = OrderedDict()

    def __len__(self) -> int:
        return len(self._d)

    def get(self, home: Home, ep: Episode, targets: np.ndarray):
        """The field of ``home`` to ``targets`` (the view points of ``ep``'s goals, float64 [K, 2], K >= 1)."""
        if targets.ndim != 2 or targets.shape[1] != 2 or targets.shape[0] == 0:
            raise ValueError(f"episode {ep.episode_id!r}: goal targets must be float [K >= 1, 2], "
                             f"got shape {tuple(targets.shape)}")
        key = (id(home), home.home_id, targets.tobytes())
        hit = self._d.get(key)
        if hit is not None:
            self._d.move_to_end(key)
            return hit[1]
        field = distance_field(home, targets)
        self.computed += 1
        size = int(field.nbytes) + int(field.targets.nbytes)
        self._d[key] = (home, field, size)
        self.bytes += size
        while self.bytes > self.max_bytes and len(self._d) > 1:
            _, (_, _, sz) = self._d.popitem(last=False)
            self.bytes -= sz
        return field


GOAL_FIELDS = GoalFieldCache()

__all__ = ["GOAL_FIELDS", "GoalFieldCache", "FIELD_CACHE_BYTES"]

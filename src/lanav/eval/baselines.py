"""Reference actors on the same episodes as the policies: the simulator's expert and a random policy.

They bracket what a policy can reach on the embedded benchmark (the expert: near the ceiling; random:
the floor), so a report can tell "did not learn" from "the benchmark is hard".
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lanav.sim.types import NUM_ACTIONS


class ExpertActor:
    """The env's privileged expert ("oracle": shortest path then stop; "teacher": OVON's frontier teacher)."""

    def __init__(self, kind: str = "oracle"):
        self.kind = kind
        self.env = None

    def bind_env(self, env: Any) -> None:
        if not hasattr(env, "expert_action"):
            raise ValueError(f"{type(env).__name__} has no expert_action; the expert baseline needs the simulator's env")
        self.env = env

    def reset(self, num_envs: int) -> None:
        pass

    def act(self, obs, episode_start, deterministic) -> np.ndarray:
        if self.env is None:
            raise RuntimeError("ExpertActor.act before bind_env: the runner binds the env it creates")
        return np.asarray(self.env.expert_action(self.kind), dtype=np.int64)


class RandomActor:
    """Uniform over the six actions (seeded)."""

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def reset(self, num_envs: int) -> None:
        pass

    def act(self, obs, episode_start, deterministic) -> np.ndarray:
        return self.rng.integers(0, NUM_ACTIONS, size=len(np.asarray(obs["prev_action"])))

"""A single embedded-OVON environment (``gymnasium.Env``), one episode at a time.

It runs on the same machinery as :class:`~lanav.sim.vector_env.OVONVectorEnv` (one env, no
auto-reset), so ``OVONEnv(dataset, config, seed=s + i)`` reproduces env ``i`` of
``OVONVectorEnv(dataset, N, config, seed=s)`` frame for frame.

* ``reset()`` starts the next episode of the stream (train: shuffled passes over the dataset, forever;
  ``episodes_per_env="all"``/``shuffle=False``: each episode once, then ``reset`` raises
  ``StopIteration``) and returns ``(obs, info)``; ``info["episode_id"]``.
* ``step(action)`` -> ``(obs, reward, terminated, truncated, info)``; the obs after the final action
  is the episode's real last frame; ``info`` then holds the episode metrics (success, spl, soft_spl,
  distance_to_goal, collisions, num_steps, path_length, geodesic_distance, episode_id, scene_id,
  object_category) and ``info["_final"] = True``. Stepping an ended episode raises RuntimeError;
  an action outside 0..5 raises ValueError.
* Observation: ``rgb`` uint8 [H, W, 3], ``goal`` str, ``prev_action`` int (-1 at the start), plus
  ``depth`` float32 [H, W] when ``SimConfig.depth``. Action space ``Discrete(6)``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from lanav.sim.agent import AgentState, check_action
from lanav.sim.types import Episode, Home, SimConfig
from lanav.sim.vector_env import OVONVectorEnv


class OVONEnv(gym.Env):
    """One embedded-OVON env (see the module doc)."""

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, dataset, config: SimConfig = SimConfig(), seed: int = 0, shuffle: bool = True,
                 episodes_per_env: Any = "auto", expert: str = "teacher", reward: Any = None):
        self._v = OVONVectorEnv(dataset, 1, config=config, seed=seed, shuffle=shuffle,
                                episodes_per_env=episodes_per_env, expert=expert, reward=reward, autoreset=False)
        self.config = config
        self.observation_space = self._v.single_observation_space
        self.action_space = self._v.single_action_space
        self._last_rgb: np.ndarray | None = None
        self._ended = True

    @staticmethod
    def _unbatch(obs: dict) -> dict:
        out = {"rgb": obs["rgb"][0], "goal": str(obs["goal"][0]), "prev_action": int(obs["prev_action"][0])}
        if "depth" in obs:
            out["depth"] = obs["depth"][0]
        return out

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        v = self._v
        if seed is not None or not v._started:
            obs, _ = v.reset(seed=seed)
        else:
            v.reset_env(0)
            obs = v.observe()
        if not v.active[0]:
            raise StopIteration("every episode of this env has been run (finite episode mode)")
        self._ended = False
        o = self._unbatch(obs)
        self._last_rgb = o["rgb"]
        return o, {"episode_id": v._episodes[0].episode_id}

    def step(self, action):
        a = check_action(action)
        if self._ended:
            raise RuntimeError("the episode has ended (or not started): call reset()")
        obs, reward, terminated, truncated, info = self._v.step(np.array([a], np.int64))
        o = self._unbatch(obs)
        self._last_rgb = o["rgb"]
        inf: dict[str, Any] = {"collided": bool(info["collided"][0])}
        if info["_final"][0]:
            self._ended = True
            inf["_final"] = True
            for k in ("success", "spl", "soft_spl", "distance_to_goal", "collisions", "num_steps", "path_length",
                      "geodesic_distance"):
                inf[k] = float(info[k][0])
            for k in ("episode_id", "scene_id", "object_category"):
                inf[k] = info[k][0]
        return o, float(reward[0]), bool(terminated[0]), bool(truncated[0]), inf

    def render(self):
        return self._last_rgb

    def expert_action(self, kind: str | None = None) -> int:
        """The ``"teacher"`` or ``"oracle"`` action for the current state."""
        return int(self._v.expert_action(kind)[0])

    def current_episode(self) -> Episode:
        return self._v.current_episodes()[0]

    def agent_state(self) -> AgentState:
        return self._v.agent_states()[0]

    def home(self) -> Home | None:
        return self._v.homes()[0]

    @property
    def metrics(self) -> dict[str, float]:
        """Running metrics of the current episode."""
        v = self._v
        return {"distance_to_goal": float(v.d[0]), "geodesic_distance": float(v.d0[0]),
                "path_length": float(v.path_length[0]), "collisions": float(v.collisions[0]),
                "num_steps": float(v.num_steps[0])}


__all__ = ["OVONEnv"]

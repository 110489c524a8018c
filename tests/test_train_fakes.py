"""Stand-ins shared by the trainer tests (no tests here): a tiny recurrent actor-critic with the
``ActorCritic`` interface whose ``evaluate_actions`` runs a separate sequence form (so that the
rollout-exactness test compares two code paths)."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from lanav.backbones.state import State
from lanav.train.fake_env import GOALS


class TinyGRUPolicy(nn.Module):
    def __init__(self, hidden: int = 16, size: int = 8, dtype=torch.float32):
        super().__init__()
        self.vis = nn.Linear(3, hidden)
        self.goal = nn.Embedding(len(GOALS), hidden)
        self.prev = nn.Embedding(7, hidden)
        self.cell = nn.GRUCell(hidden, hidden)
        self.actor = nn.Linear(hidden, 6)
        self.critic = nn.Linear(hidden, 1)
        self.hidden = hidden
        self.to(dtype)

    def prepare(self, obs):
        rgb = torch.as_tensor(obs["rgb"])
        goal = torch.as_tensor([GOALS.index(g) for g in obs["goal"]])
        return {"rgb": rgb, "goal": goal, "prev_action": torch.as_tensor(obs["prev_action"]) + 1}

    def initial_state(self, n: int) -> State:
        return State("tinygru", {"h": torch.zeros(n, self.hidden, dtype=self.vis.weight.dtype)})

    def _embed(self, rgb, goal, prev):
        v = rgb.to(self.vis.weight.dtype).mean(dim=(-3, -2)) / 255.0
        return torch.tanh(self.vis(v) + self.goal(goal) + self.prev(prev))

    def _cell(self, x, h, start):
        h = torch.where(start[:, None], torch.zeros_like(h), h)
        return self.cell(x, h)

    def act(self, inputs, state, episode_start, deterministic=False):
        x = self._embed(inputs["rgb"], inputs["goal"], inputs["prev_action"])
        h = self._cell(x, state.get("h"), episode_start)
        dist = torch.distributions.Categorical(logits=self.actor(h))
        a = dist.probs.argmax(-1) if deterministic else dist.sample()
        return a, dist.log_prob(a), self.critic(h).squeeze(-1), State("tinygru", {"h": h})

    def evaluate_actions(self, inputs, state, episode_start, actions):
        B, T = actions.shape
        x = self._embed(inputs["rgb"].flatten(0, 1), inputs["goal"].flatten(0, 1), inputs["prev_action"].flatten(0, 1))
        x = x.view(B, T, -1)
        h = state.get("h")
        hs = []
        for t in range(T):
            h = self._cell(x[:, t], h, episode_start[:, t])
            hs.append(h)
        y = torch.stack(hs, 1)
        dist = torch.distributions.Categorical(logits=self.actor(y))
        return dist.log_prob(actions), dist.entropy(), self.critic(y).squeeze(-1)

"""model.prev_action_dim=0: the policy does not read its previous action (episode starts still reset memory)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lanav.config import ConfigError, load_config
from lanav.policy import LANavPolicy
import dataclasses

from tests.policy.test_policy import make_obs, tiny_cfg


def test_no_previous_action_input_makes_the_action_irrelevant_but_keeps_resets():
    torch.manual_seed(0)
    pol = LANavPolicy(dataclasses.replace(tiny_cfg(), prev_action_dim=0))
    assert pol.fuse.in_features == 10 + 8
    rng = np.random.default_rng(0)
    obs = make_obs(rng, 3, np.array([0, 1, 2]), ["chair", "bed", "tv"])
    a = pol.act(obs, episode_start=torch.zeros(3, dtype=torch.bool), deterministic=True)
    other = dict(obs, prev_action=np.array([3, 4, 5]))
    b = pol.act(other, episode_start=torch.zeros(3, dtype=torch.bool), deterministic=True)
    assert torch.equal(a.logits, b.logits)
    # two steps with and without a reset before the second: the reset changes the output
    s1 = pol.act(obs, deterministic=True).state
    kept = pol.act(obs, s1, episode_start=torch.zeros(3, dtype=torch.bool)).logits
    reset = pol.act(obs, s1, episode_start=torch.ones(3, dtype=torch.bool)).logits
    assert not torch.allclose(kept, reset)
    with_prev = LANavPolicy(tiny_cfg())
    assert with_prev.fuse.in_features == 10 + 8 + 6


def test_negative_previous_action_size_is_a_config_error():
    with pytest.raises(ConfigError, match="prev_action_dim"):
        load_config("tiny", ["model.prev_action_dim=-1"])
    assert load_config("tiny", ["model.prev_action_dim=0"]).model.prev_action_dim == 0

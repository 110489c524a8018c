"""Importing this module registers LANav's habitat-baselines policy, rollout storages and agent access manager
(and, through :mod:`lanav.habitat.register`, LANav's simulator, dataset and goal sensor in habitat-lab)."""

import habitat  # noqa: F401  (first: habitat's submodules import each other in an order that needs the package imported)

import lanav.habitat.register  # noqa: F401
from lanav.habitat.baselines import agent, policy, storage  # noqa: F401
from lanav.habitat.baselines.agent import AGENT_NAME
from lanav.habitat.baselines.policy import POLICY_NAME
from lanav.habitat.baselines.storage import STORAGE_NAME, VER_STORAGE_NAME

__all__ = ["AGENT_NAME", "POLICY_NAME", "STORAGE_NAME", "VER_STORAGE_NAME"]

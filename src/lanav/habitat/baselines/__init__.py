"""habitat-baselines integration: its PPO (``ppo`` / ``ddppo``) and VER (``ver``) trainers train LANav policies.

``import lanav.habitat.baselines.register`` registers, in habitat-baselines' ``baseline_registry``:

* policy ``LANavNetPolicy`` (:mod:`~lanav.habitat.baselines.policy`): a thin ``NetPolicy`` over
  :class:`lanav.policy.LANavPolicy` with any LANav backbone; its state travels as one float vector per
  env (:mod:`~lanav.habitat.baselines.state_layout`);
* storages ``LANavRolloutStorage`` / ``LANavVERRolloutStorage`` (:mod:`~lanav.habitat.baselines.storage`):
  only the rollout-start state is kept, the update re-runs the backbone over each env's whole chunk;
* agent access manager ``LANavAgentAccessMgr`` (:mod:`~lanav.habitat.baselines.agent`): gives VER's
  trainer the LANav storage.

:mod:`~lanav.habitat.baselines.run` runs habitat-baselines' own trainers on such a config
(``lanav habitat baselines CONFIG [overrides]``). Needs habitat-baselines (and, through it,
torchvision), which the ``[habitat]`` extra does not install: see docs/habitat.md.
"""

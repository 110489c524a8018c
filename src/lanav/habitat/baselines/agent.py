"""habitat-baselines' agent access manager, registered as ``LANavAgentAccessMgr``, that gives VER LANav's storage.

    habitat_baselines.rl.agent.type: LANavAgentAccessMgr
    habitat_baselines.rollout_storage_name: LANavVERRolloutStorage     # with trainer_name: ver

habitat-baselines' ``ver`` trainer builds its rollout storage itself (``VERRolloutStorage``, which keeps a
recurrent state per step) and hands the agent a function that does so (``agent.post_init(fn)``). This
manager is :class:`SingleAgentAccessMgr` except there: when ``rollout_storage_name`` names a VER storage
class, it builds that class from the same inputs VER uses (``ppo.num_steps``, the envs,
``rl.ver.variable_experience``, the rollout observation space, the policy), moved to the device and put
in shared memory as VER's function does. With any other storage name it changes nothing (PPO takes
``rollout_storage_name`` itself).
"""

from __future__ import annotations

from habitat_baselines.common.baseline_registry import baseline_registry
from habitat_baselines.rl.ppo.single_agent_access_mgr import SingleAgentAccessMgr, get_rollout_obs_space
from habitat_baselines.rl.ver.ver_rollout_storage import VERRolloutStorage
from habitat_baselines.utils.common import inference_mode

AGENT_NAME = "LANavAgentAccessMgr"


@baseline_registry.register_agent_access_mgr(name=AGENT_NAME)
class LANavAgentAccessMgr(SingleAgentAccessMgr):
    def post_init(self, create_rollouts_fn=None) -> None:
        hb = self._config.habitat_baselines
        cls = baseline_registry.get_storage(hb.rollout_storage_name)
        if create_rollouts_fn is None or cls is None or not issubclass(cls, VERRolloutStorage):
            return super().post_init(create_rollouts_fn)
        if hb.rl.ver.overlap_rollouts_and_learn:
            raise ValueError(f"{hb.rollout_storage_name} does not support rl.ver.overlap_rollouts_and_learn=true "
                             "(VER then copies every step into a second VERRolloutStorage of its own)")
        obs_space = get_rollout_obs_space(self._env_spec.observation_space, self._actor_critic, self._config)
        with inference_mode():
            rollouts = cls(numsteps=hb.rl.ppo.num_steps, num_envs=self._num_envs, observation_space=obs_space,
                           action_space=self._env_spec.action_space, actor_critic=self._actor_critic,
                           variable_experience=hb.rl.ver.variable_experience)
            rollouts.to(self._device)
            rollouts.share_memory_()
        self._rollouts = rollouts


__all__ = ["LANavAgentAccessMgr", "AGENT_NAME"]

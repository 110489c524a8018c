"""habitat-baselines rollout storages that keep only the rollout-start recurrent state.

    habitat_baselines.rollout_storage_name: LANavRolloutStorage        # trainer ppo / ddppo
    habitat_baselines.rollout_storage_name: LANavVERRolloutStorage     # trainer ver (variable_experience: false)
    habitat_baselines.rl.agent.type: LANavAgentAccessMgr               # builds the VER one (lanav.habitat.baselines.agent)

habitat-baselines' ``RolloutStorage`` keeps a recurrent state for every step, ``[T+1, N, layers,
hidden]``: fine for a GRU's 512 floats, not for LANav's memories (a WSLA state at d = 512 is 4 MiB per
env; at T = 500 and 32 envs that is ~62 GiB). LANav's own PPO keeps the state before the rollout's
first step and re-runs the backbone over the whole chunk in the update (``lanav.train.rollout``);
these storages do the same inside habitat-baselines' trainers:

* states kept: ``state_start`` [N, 1, size] (before step 0 of this rollout; what the update starts
  from) and ``state_now`` [N, 1, size] (the actors' current state) - 2 states per env instead of T + 1;
* the trainer's per-step writes of the next state go to ``state_now``; ``get_current_step`` /
  ``get_last_step`` hand it out as ``recurrent_hidden_states``; ``after_update`` makes it the next
  rollout's start;
* ``data_generator``: minibatches of whole env rows (a random split of the N envs, as
  habitat-baselines' own), steps flattened ``[T * n]`` time-major, ``recurrent_hidden_states`` =
  ``state_start`` of those envs, ``rnn_build_seq_info`` from the dones: the policy
  (:class:`~lanav.habitat.baselines.policy.LANavNetPolicy`) re-runs its backbone from there.

Everything else (observations, actions, rewards, returns, GAE) is habitat-baselines' own code.

VER (``LANavVERRolloutStorage``): VER's inference worker writes the state fed to every step into the
storage (``_update_storage_no_ver``: ``dst[step, env].copy_(...)``). Here that key is a zero-stride
view of one [N, 1, size] buffer, so every write lands in the env's single slot (no memory per step)
and after the rollout the slot holds the state of the bootstrap step, which is what VER's
``after_update`` hands on as the next start; ``state_start`` is taken from VER's
``next_hidden_states`` at each ``after_update``. Only ``variable_experience: false`` is supported:
with variable experience VER mixes stale steps of older rollouts into the update and re-sorts the
whole buffer (``index_select`` over every step), which needs a state per step.
"""

from __future__ import annotations

from types import SimpleNamespace

import torch
from habitat_baselines.common.baseline_registry import baseline_registry
from habitat_baselines.common.rollout_storage import RolloutStorage
from habitat_baselines.rl.models.rnn_state_encoder import build_pack_info_from_dones, build_rnn_build_seq_info
from habitat_baselines.rl.ver.ver_rollout_storage import VERRolloutStorage

STORAGE_NAME = "LANavRolloutStorage"
VER_STORAGE_NAME = "LANavVERRolloutStorage"
STATE_KEY = "recurrent_hidden_states"


def _stateless(actor_critic):
    """What RolloutStorage.__init__ reads of the policy, with 0 layers: it allocates no per-step state."""
    return SimpleNamespace(num_recurrent_layers=0, recurrent_hidden_size=actor_critic.recurrent_hidden_size)


def _state_shape(actor_critic, num_envs: int) -> tuple[int, int, int]:
    return (num_envs, int(actor_critic.num_recurrent_layers), int(actor_critic.recurrent_hidden_size))


def _env_row_batches(storage, advantages, num_mini_batch: int, state_start):
    """Minibatches of whole env rows: every buffer but the state, [T * n] time-major, with the rows' start state."""
    N, T = storage._num_envs, storage.current_rollout_step_idx
    if num_mini_batch < 1 or num_mini_batch > N:
        raise ValueError(f"num_mini_batch must be in 1..{N} (the number of envs), got {num_mini_batch}")
    dones = torch.logical_not(storage.buffers["masks"]).cpu().view(-1, N).numpy()
    keys = [k for k in storage.buffers.keys() if k != STATE_KEY]
    for inds in torch.randperm(N).chunk(num_mini_batch):
        batch = storage.buffers.slice_keys(keys)[(slice(0, T), inds)]
        if advantages is not None:
            batch["advantages"] = advantages[(slice(0, T), inds)]
        batch.map_in_place(lambda v: v.flatten(0, 1))
        batch[STATE_KEY] = state_start[inds.to(state_start.device)]
        batch["rnn_build_seq_info"] = build_rnn_build_seq_info(
            device=storage.device, build_fn_result=build_pack_info_from_dones(dones[0:T, inds.numpy()].reshape(-1, len(inds))))
        yield batch.to_tree()


@baseline_registry.register_storage(name=STORAGE_NAME)
class LANavRolloutStorage(RolloutStorage):
    """habitat-baselines' RolloutStorage with the rollout-start state only (see the module doc)."""

    def __init__(self, numsteps, num_envs, observation_space, action_space, actor_critic, is_double_buffered: bool = False):
        super().__init__(numsteps, num_envs, observation_space, action_space, _stateless(actor_critic), is_double_buffered)
        del self.buffers[STATE_KEY]
        self.state_start = torch.zeros(_state_shape(actor_critic, num_envs))
        self.state_now = torch.zeros_like(self.state_start)

    @property
    def state_bytes(self) -> int:
        """Bytes of recurrent state held (both buffers)."""
        return self.state_start.numel() * self.state_start.element_size() * 2

    def to(self, device):
        super().to(device)
        self.state_start = self.state_start.to(device)
        self.state_now = self.state_now.to(device)

    def _env_slice(self, buffer_index: int) -> slice:
        n = self._num_envs // self._nbuffers
        return slice(buffer_index * n, (buffer_index + 1) * n)

    def insert(self, next_observations=None, next_recurrent_hidden_states=None, actions=None, action_log_probs=None,
               value_preds=None, rewards=None, next_masks=None, buffer_index: int = 0, **kwargs):
        should = kwargs.get("should_inserts")
        if should is not None and not bool(torch.as_tensor(should).all()):
            raise NotImplementedError(f"{STORAGE_NAME} does not take partial inserts (should_inserts)")
        if next_recurrent_hidden_states is not None:
            self.state_now[self._env_slice(buffer_index)] = next_recurrent_hidden_states
        super().insert(next_observations=next_observations, actions=actions, action_log_probs=action_log_probs,
                       value_preds=value_preds, rewards=rewards, next_masks=next_masks, buffer_index=buffer_index)

    def get_current_step(self, env_slice, buffer_index):
        step = super().get_current_step(env_slice, buffer_index)
        step[STATE_KEY] = self.state_now[env_slice]
        return step

    def get_last_step(self):
        step = super().get_last_step()
        step[STATE_KEY] = self.state_now
        return step

    def after_update(self):
        super().after_update()
        self.state_start.copy_(self.state_now)

    def data_generator(self, advantages, num_mini_batch):
        yield from _env_row_batches(self, advantages, num_mini_batch, self.state_start)


@baseline_registry.register_storage(name=VER_STORAGE_NAME)
class LANavVERRolloutStorage(VERRolloutStorage):
    """VER's storage with the rollout-start state only (``variable_experience: false``; see the module doc)."""

    def __init__(self, numsteps, num_envs, observation_space, action_space, actor_critic, variable_experience: bool,
                 is_double_buffered: bool = False):
        if variable_experience:
            raise ValueError(f"{VER_STORAGE_NAME} needs habitat_baselines.rl.ver.variable_experience=false: with "
                             "variable experience VER keeps stale steps of older rollouts and re-sorts every step, "
                             "which needs a stored state per step (habitat-baselines' VERRolloutStorage)")
        super().__init__(numsteps, num_envs, observation_space, action_space, _stateless(actor_critic),
                         variable_experience, is_double_buffered)
        shape = _state_shape(actor_critic, num_envs)
        self._aux_buffers["next_hidden_states"] = torch.zeros(shape)
        self._aux_buffers["state_start"] = torch.zeros(shape)
        self.aux_buffers_on_device.update({"next_hidden_states", "state_start"})
        self._sink = torch.zeros(shape)
        self._install_sink()
        self._set_aux_buffers()

    # VERRolloutStorage binds the aux buffers its class annotates to attributes (self.__annotations__, read
    # through the instance): the subclass carries exactly the parent's; state_start is a property instead
    __annotations__ = dict(VERRolloutStorage.__annotations__)

    @property
    def state_start(self) -> torch.Tensor:
        """[N, 1, size]: the state before this rollout's first step (VER's next_hidden_states at the last update)."""
        return self._aux_buffers["state_start"]

    def _install_sink(self) -> None:
        s = self._sink
        self.buffers[STATE_KEY] = s.as_strided((self.num_steps + 1, *s.shape), (0, *s.stride()))

    @property
    def state_bytes(self) -> int:
        """Bytes of recurrent state held (start, VER's next state, the write slot)."""
        return self._sink.numel() * self._sink.element_size() * 3

    def to(self, device):
        del self.buffers[STATE_KEY]          # moving a zero-stride view would materialise every step
        super().to(device)
        self._sink = self._sink.to(device)
        self._install_sink()

    def share_memory_(self):
        del self.buffers[STATE_KEY]
        super().share_memory_()
        self._sink.share_memory_()
        self._install_sink()

    def copy(self, other):
        raise NotImplementedError(f"{VER_STORAGE_NAME} does not support overlap_rollouts_and_learn")

    def after_update(self):
        super().after_update()                    # next_hidden_states <- the slot (the bootstrap step's state)
        self.state_start.copy_(self.next_hidden_states)

    def data_generator(self, advantages, num_mini_batch):
        yield from _env_row_batches(self, advantages, num_mini_batch, self.state_start)


__all__ = ["LANavRolloutStorage", "LANavVERRolloutStorage", "STORAGE_NAME", "VER_STORAGE_NAME"]

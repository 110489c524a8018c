"""The LANav policy as a habitat-baselines ``NetPolicy`` (registered as ``LANavNetPolicy``).

    habitat_baselines.rl.policy.main_agent.name: LANavNetPolicy
    lanav: {preset: tiny, backbone: wsla, overrides: []}        # the LANav model (lanav.config)

A thin adapter over :class:`lanav.policy.LANavPolicy` (encoders -> projection -> backbone -> action
head + critic); everything it computes is LANavPolicy's ``act`` / ``evaluate_actions``. What it maps:

* observations: ``rgb`` uint8 [B, H, W, 3] and the goal's embedding ``clip_objectgoal`` float32
  [B, Dg] (OVON's ``ClipObjectGoalSensor``, :mod:`lanav.habitat.goal_sensor`; the cache must be
  written with the policy's own text encoder, ``Dg`` = its ``text_dim``, checked);
* ``prev_actions`` [B, 1] and ``masks`` [B, 1] (False at an episode start) -> LANav's
  ``prev_action`` (-1 at an episode start) and ``episode_start`` = not mask;
* the recurrent state: LANav's :class:`~lanav.backbones.state.State` <-> ``[B, 1, size]`` float32
  (:class:`~lanav.habitat.baselines.state_layout.StateLayout`);
* ``act`` -> ``PolicyActionData`` with actions / log-probs / values as [B, 1];
* ``evaluate_actions`` on habitat-baselines' flattened minibatch ``[M]`` (PPO: ``[T * n]``
  time-major over n envs; VER: its sequences) with ``rnn_build_seq_info``: the steps are put back
  into LANav's ``[rows, T]`` form - one row per sequence habitat-baselines built (a piece of one
  env's rollout up to an episode end, in time order), its state at the row start
  ``rnn_hidden_states[rnn_state_batch_inds]`` (the env's stored state; a row that begins an episode
  is reset by its episode-start flag), padded at the end (causal: the pad never reaches a real step)
  - then ``LANavPolicy.evaluate_actions`` runs the backbone's chunked forward over the rows, and the
  results are taken back to ``[M, 1]``. With PPO's by-env minibatches this is the same computation
  LANav's own PPO makes (tested: the log-probs equal the acting log-probs, ratio 1).

The action head and the critic are LANav's (``action_head``, ``critic``), not habitat-baselines'
``CategoricalNet`` / ``CriticHead``; ``policy_parameters`` are LANavPolicy's trainable parameters
(a frozen image encoder is not among them, nor the modules the ``lanav`` preset's ``ppo.frozen_modules``
names: frozen as LANav's own PPO freezes them). The actions must be LANav's six in LANav's order
(stop, move_forward, turn_left, turn_right, look_up, look_down): habitat's ObjectNav task has them.
"""

from __future__ import annotations

from typing import Iterable

import torch
from habitat_baselines.common.baseline_registry import baseline_registry
from habitat_baselines.rl.ppo.policy import NetPolicy, Policy, PolicyActionData
from habitat_baselines.utils.common import get_num_actions
from torch import Tensor, nn

from lanav.config import load_config
from lanav.habitat.baselines.state_layout import StateLayout
from lanav.habitat.goal_sensor import UUID as GOAL_UUID
from lanav.policy import LANavPolicy, PolicyInputs
from lanav.policy.freeze import module_parameters
from lanav.sim.types import NUM_ACTIONS

POLICY_NAME = "LANavNetPolicy"
RGB_UUID = "rgb"


def lanav_config(config):
    """The LANav ``Config`` a habitat-baselines config names in its ``lanav`` section (``preset``: a name
    in configs/ or a YAML path; ``backbone``: ``model.backbone``, e.g. wsla or transformer; ``overrides``:
    further ``key=value`` strings of lanav.config). Its ``model`` builds the policy and its
    ``ppo.frozen_modules`` are frozen in habitat-baselines' PPO, as in LANav's own."""
    if "lanav" not in config:
        raise ValueError(f"{POLICY_NAME} needs a top-level 'lanav' section in the config "
                         "(lanav: {preset: ..., overrides: [...]}); see configs/habitat/baselines_embedded.yaml")
    sec = config.lanav
    overrides = ([f"model.backbone={sec.backbone}"] if sec.get("backbone") else []) + [str(o) for o in sec.get("overrides", [])]
    return load_config(str(sec.get("preset", "cpu")), overrides)


def lanav_model_config(config):
    """The ``ModelConfig`` of :func:`lanav_config`."""
    return lanav_config(config).model


def rows_from_seq_info(rnn_build_seq_info) -> tuple[Tensor, Tensor, Tensor]:
    """habitat-baselines' packing of a minibatch -> (index [R, L] into the [M] steps, valid [R, L] bool,
    state_row [R]): row r is sequence r, its step t is ``index[r, t]`` where ``valid``, and its state
    is row ``state_row[r]`` of the minibatch's recurrent states."""
    select = rnn_build_seq_info["select_inds"]
    per_step = rnn_build_seq_info["cpu_num_seqs_at_step"].to(torch.long)          # [L], non-increasing
    offsets = torch.cumsum(per_step, 0) - per_step
    R, L = int(per_step[0]), int(per_step.numel())
    r = torch.arange(R)[:, None]
    valid = r < per_step[None, :]                                                 # [R, L]
    packed = (offsets[None, :] + r).clamp_max(select.numel() - 1)
    index = select.cpu()[packed]
    index = torch.where(valid, index, index[:, :1])                               # pads repeat the row's first step
    return index.to(select.device), valid.to(select.device), rnn_build_seq_info["rnn_state_batch_inds"]


@baseline_registry.register_policy(name=POLICY_NAME)
class LANavNetPolicy(NetPolicy):
    """See the module doc. ``policy``: a LANavPolicy; ``action_space``: habitat's (6 discrete actions);
    ``frozen_modules``: the policy's modules that take no gradient (``ppo.frozen_modules``: their
    parameters are set ``requires_grad=False``, so habitat-baselines' PPO, which optimises and clips the
    parameters that require grad, leaves them as they are)."""

    def __init__(self, policy: LANavPolicy, action_space, goal_uuid: str = GOAL_UUID, rgb_uuid: str = RGB_UUID,
                 frozen_modules: Iterable[str] = ()):
        Policy.__init__(self, action_space)
        nn.Module.__init__(self)
        n = get_num_actions(action_space)
        if n != NUM_ACTIONS:
            raise ValueError(f"{POLICY_NAME} acts with LANav's {NUM_ACTIONS} actions (stop, move_forward, turn_left, "
                             f"turn_right, look_up, look_down), got an action space of {n}")
        self.lanav = policy
        self.dim_actions = n
        self.action_distribution_type = "categorical"
        self.aux_loss_modules = nn.ModuleDict()
        self.layout = StateLayout.of(policy)
        self.goal_uuid, self.rgb_uuid = goal_uuid, rgb_uuid
        for p in module_parameters(policy, frozen_modules):
            p.requires_grad_(False)

    @classmethod
    def from_config(cls, config, observation_space, action_space, **kwargs):
        cfg = lanav_config(config)
        for key in (RGB_UUID, GOAL_UUID):
            if key not in observation_space.spaces:
                raise ValueError(f"{POLICY_NAME} needs the observation {key!r}; the env gives {sorted(observation_space.spaces)}")
        return cls(LANavPolicy(cfg.model), action_space, frozen_modules=cfg.ppo.frozen_modules)

    # ------------------------------------------------------------------ what habitat-baselines asks
    @property
    def num_recurrent_layers(self) -> int:
        return 1

    @property
    def recurrent_hidden_size(self) -> int:
        return self.layout.size

    @property
    def hidden_state_shape(self):
        return (1, self.layout.size)

    @property
    def hidden_state_shape_lens(self):
        return [self.layout.size]

    @property
    def visual_encoder(self):
        return None          # habitat-baselines' static-encoder path is not used (rl.ddppo.train_encoder: true)

    def _get_policy_components(self) -> list[nn.Module]:
        return [self.lanav]

    def policy_parameters(self) -> Iterable[Tensor]:
        return (p for p in self.lanav.parameters() if p.requires_grad)

    # ------------------------------------------------------------------ mapping
    def _inputs(self, observations, prev_actions: Tensor, masks: Tensor) -> PolicyInputs:
        goal = observations[self.goal_uuid]
        not_start = masks.reshape(-1).to(torch.bool)
        prev = torch.where(not_start, prev_actions.reshape(-1).long(), torch.full_like(prev_actions.reshape(-1).long(), -1))
        return self.lanav.encode_with_goal(observations[self.rgb_uuid], goal.float(), prev)

    def act(self, observations, rnn_hidden_states, prev_actions, masks, deterministic=False, **kwargs):
        inputs = self._inputs(observations, prev_actions, masks)
        state = self.layout.decode(rnn_hidden_states)
        out = self.lanav.act(inputs, state, ~masks.reshape(-1).to(torch.bool), deterministic=deterministic)
        return PolicyActionData(values=out.value[:, None], actions=out.action[:, None],
                                action_log_probs=out.log_prob[:, None], rnn_hidden_states=self.layout.encode(out.state))

    def get_value(self, observations, rnn_hidden_states, prev_actions, masks, **kwargs):
        return self.act(observations, rnn_hidden_states, prev_actions, masks, deterministic=True).values

    def evaluate_actions(self, observations, rnn_hidden_states, prev_actions, masks, action, rnn_build_seq_info):
        if rnn_build_seq_info is None:
            raise ValueError(f"{POLICY_NAME}.evaluate_actions needs rnn_build_seq_info (habitat-baselines' storages give it)")
        inputs = self._inputs(observations, prev_actions, masks)                     # [M]
        index, valid, state_row = rows_from_seq_info(rnn_build_seq_info)
        rows = inputs[index]                                                         # [R, L]
        start = (~masks.reshape(-1).to(torch.bool))[index]
        state0 = self.layout.decode(rnn_hidden_states.index_select(0, state_row))
        ev = self.lanav.evaluate_actions(rows, action.reshape(-1)[index], state0, start)
        flat = index[valid]                       # every step of the minibatch exactly once
        out = []
        for x in (ev.values, ev.log_probs, ev.entropy):
            out.append(x.new_zeros(masks.shape[0]).index_put((flat,), x[valid])[:, None])
        values, log_probs, entropy = out
        return values, log_probs, entropy, rnn_hidden_states, {}


__all__ = ["LANavNetPolicy", "POLICY_NAME", "lanav_config", "lanav_model_config", "rows_from_seq_info"]

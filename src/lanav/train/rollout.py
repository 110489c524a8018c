"""Rollout storage and collection: N vectorised envs stepped for ``T`` (= context length l) steps.

    buffer = RolloutBuffer(num_envs, T)
    state, obs = collect(policy, env, buffer, state, obs, ...)   # fills buffer, returns carried state

What is stored (all batch-first, row = environment, column = step, so a minibatch of whole rows
is ``buffer.rows(idx)`` and the update re-runs ``backbone.forward`` over [rows, T]):

    inputs[k]      [N, T, ...]  the policy's per-step inputs (``policy.prepare(obs)``: uint8 RGB or
                                frozen image features, cached goal embeddings, previous action)
    episode_start  [N, T] bool  token t of row n begins an episode (prev_action == -1 in the obs)
    actions        [N, T] int64 executed actions          expert [N, T] the expert's actions
    log_probs      [N, T]       log pi(action) at collection   values [N, T + 1] (last: bootstrap)
    rewards, dones [N, T]       dones[n, t]: the episode ended by action t (terminated or truncated)
    state0         State        the backbone state BEFORE step 0 (detached)

``state0`` is what makes the update exact: the update starts ``backbone.forward`` from it, so token
t sees the same history the actor saw at collection time. What it holds is the training context
(``Collector.carry_state``, config ``rollout.carry_state``):

    carry_state=True   the backbone state (recurrent matrices, or the Transformer's KV window) after
                       the previous rollout, detached: a recurrent backbone's context is the whole
                       episode, the rollout length only truncates back-propagation
    carry_state=False  a fresh ``policy.initial_state`` at every rollout start, mid-episode too:
                       acting and the update both restart there, so no backbone ever sees more than
                       the rollout length (l) tokens in training (eq. 4's Z_t; OVON's Transformer
                       update re-runs every rollout chunk from scratch the same way)

Variable Experience Rollout (VER) can follow without changing the update: VER lets each env
contribute a different number of steps per rollout; store per-row lengths, pad rows to the longest
one with ``valid`` = False, and mask the losses with ``valid`` (the update already averages over a
mask, see ``RolloutBuffer.valid``); the state carried for a row is the one after its last valid step.
"""

from __future__ import annotations

import dataclasses
import time
from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol

import numpy as np
import torch
from torch import Tensor

from lanav.backbones.state import State
from lanav.policy.compiled import CompiledActCore
from lanav.sim.types import NUM_ACTIONS

EPISODE_METRICS = ("success", "spl", "soft_spl", "distance_to_goal", "num_steps")


class ActorCritic(Protocol):
    """What the trainer needs from a policy (``lanav.policy.LANavPolicy`` implements it)."""

    def encode_obs(self, obs: dict[str, Any]) -> Any: ...          # -> PolicyInputs [N]
    def initial_state(self, batch_size: int) -> State: ...
    def act(self, inputs, state: State, episode_start: Tensor, deterministic: bool = False): ...
    #  -> .action [N], .log_prob [N], .value [N], .state, .inputs (what to store)
    def evaluate_actions(self, inputs, actions: Tensor, state0: State, episode_start: Tensor): ...
    #  -> .log_probs [B, T], .entropy [B, T], .values [B, T] (.logits [B, T, A]: PPO with ppo.expert_coef > 0)


@dataclass
class RolloutBuffer:
    rollouts: ClassVar[int] = 1            # rollouts whose rows it holds (lanav.train.replay.ReplayRows: several)
    num_envs: int
    length: int
    dtype: torch.dtype = torch.float32     # of log_probs / values / rewards (float64 in exactness tests)
    inputs: dict[str, Tensor] = field(default_factory=dict)
    state0: State | None = None

    def __post_init__(self) -> None:
        N, T = self.num_envs, self.length
        if N < 1 or T < 1:
            raise ValueError(f"rollout needs num_envs >= 1 and length >= 1, got {N} and {T}")
        self.episode_start = torch.zeros(N, T, dtype=torch.bool)
        self.actions = torch.zeros(N, T, dtype=torch.long)
        self.expert = torch.zeros(N, T, dtype=torch.long)
        self.log_probs = torch.zeros(N, T, dtype=self.dtype)
        self.values = torch.zeros(N, T + 1, dtype=self.dtype)
        self.rewards = torch.zeros(N, T, dtype=self.dtype)
        self.dones = torch.zeros(N, T, dtype=torch.bool)
        self.valid = torch.ones(N, T, dtype=torch.bool)  # all True without VER
        self._inputs_type: type | None = None

    def store_inputs(self, t: int, inputs) -> None:
        """Write step t's inputs (a dict of [N, ...] tensors or a dataclass of them, e.g. the policy's
        ``PolicyInputs``); storage is allocated on first use with the inputs' dtypes."""
        if self._inputs_type is None:
            self._inputs_type = type(inputs)
        for k, v in _as_dict(inputs).items():
            if k not in self.inputs:
                self.inputs[k] = torch.zeros((self.num_envs, self.length, *v.shape[1:]), dtype=v.dtype, device=v.device)
            self.inputs[k][:, t] = v.detach()

    def stored_inputs(self, idx=slice(None)):
        """Rows ``idx`` of the stored inputs, [rows, T, ...], in the type the policy gave them."""
        # index_select, not v[idx], for index tensors: the same rows, ~3x faster for the cpu preset's [32, 32, 1553]
        # image features (advanced indexing goes element by element; measured 0.57 -> 0.18 ms per minibatch)
        if isinstance(idx, Tensor) and idx.dim() == 1 and idx.dtype in (torch.long, torch.int):
            d = {k: v.index_select(0, idx.to(v.device)) for k, v in self.inputs.items()}
        else:
            d = {k: v[idx] for k, v in self.inputs.items()}
        return d if self._inputs_type in (None, dict) else self._inputs_type(**d)

    def rows(self, idx: Tensor) -> dict[str, Any]:
        """A minibatch of whole env rows (indices ``idx``), every field [len(idx), T, ...]."""
        assert self.state0 is not None, "collect() must run before rows()"
        return dict(
            inputs=self.stored_inputs(idx), state0=self.state0[idx],
            episode_start=self.episode_start[idx], actions=self.actions[idx], expert=self.expert[idx],
            log_probs=self.log_probs[idx], values=self.values[idx, :-1], valid=self.valid[idx],
        )


def _as_dict(inputs) -> dict[str, Tensor]:
    if isinstance(inputs, dict):
        return inputs
    if dataclasses.is_dataclass(inputs):
        return {f.name: getattr(inputs, f.name) for f in dataclasses.fields(inputs)}
    raise ValueError(f"policy inputs must be a dict or a dataclass of tensors, got {type(inputs).__name__}")


class EpisodeStats:
    """Metrics of finished episodes (from the env's ``info`` at ``_final`` rows), drained at log time."""

    def __init__(self) -> None:
        self.values: dict[str, list[float]] = defaultdict(list)

    def record(self, info: dict[str, Any], returns: np.ndarray | None = None) -> None:
        final = np.asarray(info.get("_final", np.zeros(0, bool)), dtype=bool)
        if not final.any():
            return
        for k in EPISODE_METRICS:
            if k in info:
                self.values[k].extend(np.asarray(info[k], dtype=np.float64)[final].tolist())
        if returns is not None:
            self.values["return"].extend(returns[final].tolist())

    @property
    def count(self) -> int:
        return len(self.values.get("success", []))

    def drain(self) -> dict[str, float]:
        out = {k: float(np.mean(v)) for k, v in self.values.items() if v}
        out["episodes"] = float(self.count)
        self.values = defaultdict(list)
        return out


def perturbed_actions(actions: Tensor, p: float, rng: np.random.Generator) -> Tensor:
    """Each row, with probability ``p``, replaced by a uniformly random action other than STOP (0).

    DART-style noise injection (Laskey et al. 2017): the executed trajectory leaves the one the
    policy would follow, so the expert labels recovery from states a student reaches by its own
    occasional mistakes (a tilted camera, a wrong turn, a bump) more often than those mistakes alone
    would show them. STOP is never injected: it would only end episodes. The labels are unchanged
    (the expert's action in the state reached); only which action is executed changes.
    """
    n = actions.shape[0]
    coin = torch.as_tensor(rng.random(n) < p)
    noise = torch.as_tensor(rng.integers(1, NUM_ACTIONS, size=n), dtype=actions.dtype)
    return torch.where(coin, noise, actions)


@dataclass
class Collector:
    """Steps the envs for one rollout; keeps what crosses rollout boundaries (obs, state, returns).

    Args:
        policy: an ``ActorCritic``; env: an OVONVectorEnv-like vector env (same-step auto-reset).
        carry_state: carry the backbone state across rollouts (True) or restart it at every
            rollout start (False); see the module docstring.
        need_expert: query ``env.expert_action`` every step (DAgger) or not (PPO).
        beta: probability of executing the expert's action instead of the student's sample.
        rng: numpy Generator for the beta coin flips (saved with checkpoints).
        expert_thread: query the expert on a worker thread while the policy encodes and acts on the
            same observation (DAgger). Exact: the expert reads only the envs' current states, which
            nothing changes until ``env.step`` after both are done, and the policy never touches the
            env; the expert's Python runs while torch's kernels have released the GIL (the cpu
            preset's oracle: ~1.5 ms of CPU a step for 32 envs, beside ~5.5 ms of encoding + acting;
            measured on the 2-core machine under load ~8: a 32-step collect 758 -> 727 ms wall; more
            is hidden when a second core is free). False: query it in turn, as before.
        compile_act: act through ``lanav.policy.compiled.CompiledActCore`` (the policy's ``act_core``
            under ``torch.compile``; equal to eager acting to float rounding). False: eager acting.
    """

    policy: Any
    env: Any
    expert_kind: str = "teacher"
    autocast: bool = False
    carry_state: bool = True
    obs: dict[str, Any] | None = None
    state: State | None = None
    ep_return: np.ndarray | None = None
    expert_thread: bool = True
    compile_act: bool = False
    timings: dict[str, float] = field(default_factory=lambda: defaultdict(float))
    _pool: ThreadPoolExecutor | None = field(default=None, repr=False)
    core: CompiledActCore | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.compile_act and self.core is None:
            self.core = CompiledActCore(self.policy)

    def _act(self, inputs, state: State, start: Tensor):
        if self.core is None:
            return self.policy.act(inputs, state, start)
        return self.policy.act(inputs, state, start, core=self.core)

    def _expert_future(self):
        """The expert's actions for the envs' current states, being computed on the worker thread."""
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="lanav-expert")
        return self._pool.submit(self.env.expert_action, self.expert_kind)

    def close(self) -> None:
        """Stop the expert's worker thread (a later ``collect`` starts a new one)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def reset(self, seed: int | None = None) -> None:
        """Fresh episodes in every env and a fresh backbone state."""
        self.obs = self.env.reset(seed=seed) if seed is not None else self.env.reset()
        if isinstance(self.obs, tuple):  # gymnasium-style (obs, info)
            self.obs = self.obs[0]
        self.state = self.policy.initial_state(self.env.num_envs)
        self.ep_return = np.zeros(self.env.num_envs)

    def collect(self, buffer: RolloutBuffer, stats: EpisodeStats, need_expert: bool, beta: float = 0.0,
                rng: np.random.Generator | None = None, perturb: float = 0.0) -> None:
        """Fill ``buffer`` with ``buffer.length`` steps of every env; the state carries on (or, with
        ``carry_state`` False, starts fresh at this rollout). ``perturb`` (DAgger): probability per step
        of executing a uniformly random action other than STOP instead (``perturbed_actions``)."""
        if perturb > 0.0 and rng is None:
            raise ValueError(f"collect(perturb={perturb}) needs rng, the generator of the perturbation's draws")
        if self.obs is None:
            self.reset()
        if not self.carry_state:
            self.state = self.policy.initial_state(self.env.num_envs)
        buffer.state0 = self.state.detach()
        state = buffer.state0
        tm = self.timings
        for t in range(buffer.length):
            t0 = time.perf_counter()
            pending = self._expert_future() if need_expert and self.expert_thread else None
            try:
                inputs = self.policy.encode_obs(self.obs)          # frozen encoders run here
                start = torch.as_tensor(np.asarray(self.obs["prev_action"]) < 0, device=self.policy.device)
                t1 = time.perf_counter()
                with torch.no_grad(), torch.autocast(self.policy.device.type, dtype=torch.bfloat16,
                                                     enabled=self.autocast):
                    out = self._act(inputs, state, start)
            except BaseException:
                if pending is not None:   # let the expert finish before anyone touches the envs again
                    pending.exception()
                raise
            state = out.state
            action = out.action.cpu()
            t2 = time.perf_counter()
            executed = action
            if need_expert:
                labels = pending.result() if pending is not None else self.env.expert_action(self.expert_kind)
                expert = torch.as_tensor(labels, dtype=torch.long)
                buffer.expert[:, t] = expert
                if beta > 0.0:
                    coin = torch.as_tensor(rng.random(buffer.num_envs) < beta)
                    executed = torch.where(coin, expert, action)
                if perturb > 0.0:
                    executed = perturbed_actions(executed, perturb, rng)
            t3 = time.perf_counter()
            buffer.store_inputs(t, out.inputs)
            buffer.episode_start[:, t] = start.cpu()
            buffer.actions[:, t] = executed
            # rows where beta swapped in the expert's action keep the sample's log-prob; they only
            # occur in DAgger, whose loss does not use log_probs
            buffer.log_probs[:, t] = out.log_prob.cpu().to(buffer.dtype)
            buffer.values[:, t] = out.value.cpu().to(buffer.dtype)
            t4 = time.perf_counter()
            self.obs, reward, term, trunc, info = self.env.step(executed.numpy())
            t5 = time.perf_counter()
            done = np.asarray(term, bool) | np.asarray(trunc, bool)
            buffer.rewards[:, t] = torch.as_tensor(np.asarray(reward), dtype=buffer.dtype)
            buffer.dones[:, t] = torch.as_tensor(done)
            self.ep_return += np.asarray(reward, np.float64)
            stats.record(info, self.ep_return)
            self.ep_return[done] = 0.0
            tm["encoders"] += t1 - t0
            tm["act"] += t2 - t1
            tm["expert"] += t3 - t2
            tm["store"] += t4 - t3
            tm["sim"] += t5 - t4
        # bootstrap value of the obs after the last step; the state it returns is discarded (the
        # next rollout acts on this obs again from ``state``)
        t0 = time.perf_counter()
        with torch.no_grad(), torch.autocast(self.policy.device.type, dtype=torch.bfloat16, enabled=self.autocast):
            inputs = self.policy.encode_obs(self.obs)
            start = torch.as_tensor(np.asarray(self.obs["prev_action"]) < 0, device=self.policy.device)
            buffer.values[:, -1] = self._act(inputs, state, start).value.cpu().to(buffer.dtype)
        tm["act"] += time.perf_counter() - t0
        self.state = state.detach()

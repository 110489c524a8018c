"""The training loop: stages (DAgger, then PPO from the DAgger weights), checkpoints, validation, logs.

    trainer = Trainer(cfg)            # cfg: lanav.config.Config; torchrun ranks join DD-PPO
    result = trainer.run(resume=False)

One update = one rollout of ``rollout_length`` (= context length l) steps in each of the
``rollout.num_envs`` envs of every rank, then the stage's update (lanav.train.dagger / ppo).

The PPO stage is OVON's fine-tuning (``lanav.train.schedules.ppo_lrs``): two Adam groups, critic and
actor (every other trainable parameter but ``ppo.frozen_modules``); the actor's parameters take no
gradient at all until its warm-up starts (OVON freezes them: no Adam state, not in the grad norm),
and the envs slide along walls as ``ppo.allow_sliding`` says.

Reproducible resume. Updates are grouped in segments of ``checkpoint.interval_steps``; at the start of
every segment the envs are reset and torch / NumPy RNGs re-seeded from (seed, rank, stage, update),
and a checkpoint is written at the end of every segment. A run resumed from a checkpoint therefore
redoes exactly what the uninterrupted run did from that point (bit-for-bit, tested). The cost: the
episodes in flight at a segment boundary are cut (a negligible share at real interval sizes).
Validation runs only at segment ends (before the re-seed), so it does not perturb the training RNGs.
A stage's last checkpoint may end a short segment; a run resumed from it with a larger total for that stage
(``--resume ppo.total_steps=...``: training longer) starts a segment at that update. From a checkpoint at a
segment boundary (``checkpoint.keep_last`` keeps the one before the last) it goes on exactly as a single run with
the larger total would.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from lanav.config import Config, check_ppo_schedule, dump_yaml, from_dict, to_dict
from lanav.eval import checkpoint as ckpt
from lanav.eval.validation import evaluate_split
from lanav.policy.freeze import module_parameters
from lanav.sim.types import SimConfig
from lanav.train.dagger import dagger_update
from lanav.train.distributed import DistContext, init_distributed
from lanav.train.logging import TrainLogger
from lanav.train.ppo import ppo_update
from lanav.train.replay import RolloutReplay
from lanav.train.rollout import EPISODE_METRICS, Collector, EpisodeStats, RolloutBuffer
from lanav.train.schedules import dagger_beta, ppo_lrs, schedule_position
from lanav.train.update import FOREACH

STAGES = ("dagger", "ppo")


def derive_seed(*parts: int) -> int:
    """A 31-bit seed from a tuple of ints (seed, rank, stage, update)."""
    return int(np.random.SeedSequence([int(p) for p in parts]).generate_state(1)[0] & 0x7FFFFFFF)


def limit_numba_threads() -> int:
    """Run the simulator's numba-parallel kernels (the renderer) on ``LANAV_NUMBA_THREADS`` threads (default 1).

    Why: between calls numba's OpenMP workers spin-wait, and in a process that also runs torch they
    steal the cores torch needs; on this 2-core machine the policy's forward became ~10x slower
    (measured: act 9 ms -> 0.8 ms per env step with one numba thread). Returns the count set (0: no numba).

    Torch's intra-op thread count is left as it was. The first ``numba.set_num_threads`` in a process
    launches numba's OpenMP pool in the libgomp that torch shares; once torch has used OpenMP in the
    process (any parallel op, even ``torch.get_num_threads()``), that launch resets torch's count to
    ``NUMBA_NUM_THREADS`` (the core count). Under pytest (conftest asks for the count first) the first
    trainer of a process thus ran with 2 threads despite ``num_threads=1`` and later ones with 1, and a
    resumed run differed from the uninterrupted one in the last bits (2-thread reductions split sums).
    """
    import os

    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a dependency
        return 0
    n = max(1, min(int(os.environ.get("LANAV_NUMBA_THREADS", "1")), numba.config.NUMBA_NUM_THREADS))
    torch_threads = torch.get_num_threads()
    numba.set_num_threads(n)
    if torch.get_num_threads() != torch_threads:
        torch.set_num_threads(torch_threads)
    return n


def resolve_device(name: str, ctx: DistContext) -> torch.device:
    if name == "auto":
        return ctx.device if ctx.enabled else torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def default_make_policy(cfg, device) -> torch.nn.Module:
    from lanav.policy.lanav_policy import LANavPolicy

    return LANavPolicy(cfg.model, device=device).to(device)


def default_make_env(cfg, num_envs: int, seed: int):
    """The embedded benchmark's training split in ``num_envs`` vectorised envs."""
    if getattr(cfg, "backend", "embedded") != "embedded":
        raise ValueError(f"backend {cfg.backend!r}: pass make_env=lanav.train.backends.get_backend({cfg.backend!r})"
                         ".make_env (lanav train does); default_make_env runs the embedded benchmark only")
    from lanav.sim.dataset import dataset_from_config
    from lanav.sim.vector_env import OVONVectorEnv

    dataset = dataset_from_config(cfg.data, cfg.data.train_split, progress=True)
    # the env reads the trainer-style reward options (kind, slack, success, collision, distance_coef)
    return OVONVectorEnv(dataset, num_envs=num_envs, config=cfg.sim, seed=seed, shuffle=cfg.rollout.shuffle,
                         expert=cfg.dagger.expert, reward=cfg.ppo.reward)


@dataclass
class Counters:
    stage: int = 0             # index into cfg.stages
    update: int = 0            # updates done in the current stage
    env_steps: int = 0         # over all ranks and stages
    next_eval: int = 0         # env_steps at which validation is next due
    best: float = -math.inf    # best validation metric so far
    best_steps: int = -1

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class Trainer:
    cfg: Any
    out_dir: str | Path | None = None
    make_policy: Callable = default_make_policy
    make_env: Callable = default_make_env
    evaluate: Callable | None = None          # (kind, policy) -> metrics; default: lanav.eval.validation
    ctx: DistContext | None = None
    stream: Any = None
    stop_after_updates: int | None = None     # tests: stop (as if killed) after this many updates
    timings: dict[str, float] = field(default_factory=dict)
    _segment_open: bool = field(default=False, init=False, repr=False)   # a segment's seeds and envs are set

    def __post_init__(self) -> None:
        cfg = self.cfg
        for s in cfg.stages:
            if s not in STAGES:
                raise ValueError(f"unknown stage {s!r} in cfg.stages; expected some of {STAGES}")
            src = self.stage_init_from(s)   # a stage's starting checkpoint must exist before any data is built
            if src:
                try:
                    ckpt.resolve_checkpoint(src)
                except FileNotFoundError as e:
                    raise FileNotFoundError(f"{s}.init_from={src!r}: {e} (train the run it names first)") from e
        self.ctx = self.ctx or init_distributed()
        self.out = Path(self.out_dir or cfg.out_dir)
        self.ckpt_root = self.out / "checkpoints"
        limit_numba_threads()       # first: launching numba's pool once reset torch's thread count
        if cfg.num_threads > 0:
            torch.set_num_threads(cfg.num_threads)
        if cfg.deterministic_torch:
            torch.use_deterministic_algorithms(True)
        self.device = resolve_device(cfg.device, self.ctx)
        torch.manual_seed(cfg.seed)   # the same initial weights on every rank (then broadcast anyway)
        self.policy = self.make_policy(cfg, self.device)
        self.ctx.broadcast_module(self.policy)
        self.params = [p for p in self.policy.parameters() if p.requires_grad]
        self.T = cfg.rollout_length
        self.N = cfg.rollout.num_envs
        self.steps_per_update = self.N * self.T * self.ctx.world_size
        check_ppo_schedule(cfg, self.ctx.world_size)   # the schedule's unit may be this run's own update
        self.env = self.make_env(cfg, self.N, derive_seed(cfg.seed, self.ctx.rank))
        self.collector = Collector(self.policy, self.env, expert_kind=cfg.dagger.expert, autocast=cfg.bf16,
                                   carry_state=cfg.rollout.carry_state, compile_act=cfg.rollout.compile_act)
        self.buffer = RolloutBuffer(self.N, self.T)
        self.replay = RolloutReplay(cfg.dagger.replay)   # DAgger's past rollouts (cleared at segment starts)
        self.stats = EpisodeStats()
        self.counters = Counters(next_eval=cfg.eval.interval_steps)
        total = sum(self.stage_updates(s) for s in cfg.stages) * self.steps_per_update
        self.log = TrainLogger(self.out, total, enabled=self.ctx.is_main, tensorboard=cfg.logging.tensorboard,
                               stream=self.stream)
        if self.evaluate is None:
            self.evaluate = lambda kind, policy: evaluate_split(self.cfg, kind, policy=policy)

    # ------------------------------------------------------------------ sizes
    def stage_updates(self, stage: str) -> int:
        total = self.cfg.dagger.total_steps if stage == "dagger" else self.cfg.ppo.total_steps
        return math.ceil(total / self.steps_per_update) if total > 0 else 0

    def segment_updates(self, n_updates: int) -> int:
        every = self.cfg.checkpoint.interval_steps
        return max(1, every // self.steps_per_update) if every > 0 else max(1, n_updates)

    # ------------------------------------------------------------------ optimisers
    def make_optimizer(self, stage: str) -> torch.optim.Optimizer:
        o = self.cfg.optim
        if stage == "dagger":
            for p in self.params:
                p.requires_grad_(True)
            lr = self.cfg.dagger.lr if self.cfg.dagger.lr is not None else o.lr
            return torch.optim.Adam(self.params, lr=lr, eps=o.eps, weight_decay=o.weight_decay, foreach=FOREACH)
        actor, critic, frozen = self.ppo_groups()
        for p in frozen:
            p.requires_grad_(False)
            p.grad = None
        groups = [{"params": actor, "name": "actor"}, {"params": critic, "name": "critic"}]
        return torch.optim.Adam(groups, lr=self.cfg.ppo.lr, eps=o.eps, weight_decay=o.weight_decay, foreach=FOREACH)

    def ppo_groups(self) -> tuple[list, list, list]:
        """(actor, critic, frozen) trainable parameters of the PPO stage: the critic head; the modules
        ``ppo.frozen_modules`` names; everything else."""
        frozen = {id(p) for p in module_parameters(self.policy, self.cfg.ppo.frozen_modules)}
        critic = {id(p) for p in self.policy.critic.parameters()}
        if critic & frozen:
            raise ValueError(f"ppo.frozen_modules {self.cfg.ppo.frozen_modules} freezes the critic")
        return ([p for p in self.params if id(p) not in critic and id(p) not in frozen],
                [p for p in self.params if id(p) in critic], [p for p in self.params if id(p) in frozen])

    def set_lr(self, opt: torch.optim.Optimizer, stage: str, update: int, n_updates: int) -> dict[str, float]:
        """Stage-wise schedule: DAgger constant; PPO OVON's PIRLNav schedule per group
        (``schedules.ppo_lrs``). In PPO the actor group takes gradients only from its warm-up start on."""
        if stage == "dagger":
            return {"lr": opt.param_groups[0]["lr"]}
        p = self.cfg.ppo
        lrs = ppo_lrs(update, self.steps_per_update, self.cfg.optim.lr, p)
        actor_on = schedule_position(update, self.steps_per_update, p) >= p.actor_warmup_start
        out = {}
        for g in opt.param_groups:
            g["lr"] = lrs[g["name"]]
            out[f"lr_{g['name']}"] = g["lr"]
            if g["name"] == "actor":
                for q in g["params"]:
                    if q.requires_grad != actor_on:
                        q.requires_grad_(actor_on)
                        q.grad = None
        return out

    def stage_init_from(self, stage: str) -> str | None:
        """The checkpoint ``stage`` starts from (``dagger.init_from`` / ``ppo.init_from``; None: go on as is)."""
        return getattr(self.cfg, stage).init_from

    def set_sliding(self, stage: str) -> bool:
        """Sliding along walls in the training envs for ``stage`` (DAgger: sim.allow_sliding; PPO:
        ppo.allow_sliding unless null). Returns the setting."""
        want = self.cfg.sim.allow_sliding
        if stage == "ppo" and self.cfg.ppo.allow_sliding is not None:
            want = bool(self.cfg.ppo.allow_sliding)
        conf = getattr(self.env, "config", None)
        if isinstance(conf, SimConfig):
            if conf.allow_sliding != want:
                self.env.config = dataclasses.replace(conf, allow_sliding=want)
        elif want != self.cfg.sim.allow_sliding:
            self.log.info(f"{stage}: allow_sliding={want} not applied: the env {type(self.env).__name__} has no "
                          f"SimConfig (it has no walls to slide along)")
        return want

    # ------------------------------------------------------------------ the loop
    def run(self, resume: bool = False) -> dict[str, Any]:
        cfg, c = self.cfg, self.counters
        opt_state = None
        if resume:
            opt_state = self._resume()
        self.log.start_clock(c.env_steps)
        if self.ctx.is_main:
            (self.out / "config.yaml").parent.mkdir(parents=True, exist_ok=True)
            (self.out / "config.yaml").write_text(dump_yaml(cfg))
        updates_done = 0
        while c.stage < len(cfg.stages):
            stage = cfg.stages[c.stage]
            n_updates = self.stage_updates(stage)
            seg = self.segment_updates(n_updates)
            opt = self.make_optimizer(stage)
            self.set_sliding(stage)
            if opt_state is not None:
                opt.load_state_dict(opt_state)
                opt_state = None
            elif c.update == 0 and (src := self.stage_init_from(stage)):
                ckpt.load_checkpoint(src, model=self.policy)
                self.ctx.broadcast_module(self.policy)
                self.log.info(f"{stage}: initialised from {src}")
            elif stage == "ppo" and c.update == 0 and "dagger" not in cfg.stages[:c.stage]:
                start = ("a random policy" if self.make_policy is default_make_policy
                         else f"the weights {getattr(self.make_policy, '__name__', 'make_policy')} built")
                self.log.info(f"ppo: no DAgger stage before it and no ppo.init_from: fine-tuning starts from {start}")
            while c.update < n_updates:
                # a run resumed from a stage's last checkpoint with a larger total for that stage (training
                # longer) goes on mid-segment: a segment starts there, as the docstring says
                if c.update % seg == 0 or not self._segment_open:
                    self._start_segment(c.stage, c.update)
                info = self._one_update(stage, opt, c.update, n_updates)
                c.update += 1
                c.env_steps += self.steps_per_update
                updates_done += 1
                self._log_update(stage, info)
                if c.update % seg == 0 or c.update == n_updates:
                    self._segment_end(opt)
                if self.stop_after_updates is not None and updates_done >= self.stop_after_updates:
                    return {"stopped": True, "counters": c.as_dict()}
            c.stage += 1
            c.update = 0
        return self._final()

    def _start_segment(self, stage_idx: int, update: int) -> None:
        self._segment_open = True
        s = derive_seed(self.cfg.seed, self.ctx.rank, stage_idx, update)
        torch.manual_seed(s)
        np.random.seed(s)
        self.beta_rng = np.random.default_rng(s)
        self.perm_gen = torch.Generator().manual_seed(s)
        self.collector.reset(seed=s)
        self.replay.clear()        # a resumed run starts here with an empty replay too: resume stays exact
        self.stats = EpisodeStats()

    def _one_update(self, stage: str, opt, update: int, n_updates: int) -> dict[str, float]:
        cfg = self.cfg
        info = self.set_lr(opt, stage, update, n_updates)
        t0 = time.perf_counter()
        # frozen parameters (PPO) take no gradient on any rank, so they stay out of the reduction
        reduce = (lambda: self.ctx.allreduce_grads([p for p in self.params if p.requires_grad])) \
            if self.ctx.enabled else None
        common = dict(autocast=cfg.bf16, reduce_grads=reduce, generator=self.perm_gen, timings=self.timings)
        self.policy.train()
        if stage == "dagger":
            beta = dagger_beta(update, cfg.dagger.beta, cfg.dagger.beta_decay)
            self.collector.collect(self.buffer, self.stats, need_expert=True, beta=beta, rng=self.beta_rng,
                                   perturb=cfg.dagger.perturb)
            t1 = time.perf_counter()
            out = dagger_update(self.policy, opt, self.replay.view(self.buffer), cfg.dagger, cfg.optim.max_grad_norm,
                                **common, entropy_coef=cfg.dagger.entropy_coef,
                                inflection_coef=cfg.dagger.inflection_weight)
            self.replay.push(self.buffer)
            out["beta"] = beta
        else:
            # ppo.expert_coef > 0: the expert labels the states the policy reaches (beta = 0), for DAgger's loss term
            self.collector.collect(self.buffer, self.stats, need_expert=cfg.ppo.expert_coef > 0)
            t1 = time.perf_counter()
            out = ppo_update(self.policy, opt, self.buffer, cfg.ppo, cfg.optim.max_grad_norm, **common,
                             expert_coef=cfg.ppo.expert_coef, inflection_coef=cfg.dagger.inflection_weight)
            out["reward"] = float(self.buffer.rewards.mean())
        t2 = time.perf_counter()
        self.timings["collect"] = self.timings.get("collect", 0.0) + (t1 - t0)
        self.timings["learn"] = self.timings.get("learn", 0.0) + (t2 - t1)
        out.update(info)
        return out

    def _episode_metrics(self) -> dict[str, float]:
        """Finished-episode metrics since the last log, averaged over ranks weighted by episode counts."""
        keys = list(EPISODE_METRICS) + ["return"]
        vals = self.stats.values
        n = len(vals.get("success", []))
        sums = torch.tensor([float(n)] + [float(np.sum(vals.get(k, []))) for k in keys], dtype=torch.float64)
        sums = self.ctx.sum_tensor(sums)
        self.stats = EpisodeStats()
        total = float(sums[0])
        if total == 0:
            return {"episodes": 0.0}
        out = {k: float(v) / total for k, v in zip(keys, sums[1:])}
        out["episodes"] = total
        out["sr"], out["spl"] = out.pop("success"), out["spl"]
        return out

    def _log_update(self, stage: str, info: dict[str, float]) -> None:
        c = self.counters
        if c.update % max(1, self.cfg.logging.log_interval) != 0 and c.update != self.stage_updates(stage):
            return
        ep = self._episode_metrics()
        info = self.ctx.mean_scalars(info)
        sps = self.log.steps_per_second(c.env_steps)
        scalars = dict(info, **{f"episode_{k}" if k not in ("sr", "spl") else k: v for k, v in ep.items()},
                       steps_per_s=sps, update=c.update, **self.time_shares())
        self.log.scalars(f"train_{stage}", c.env_steps, scalars)
        if self.cfg.logging.progress:
            loss_key = "nll" if stage == "dagger" else "loss"
            extra = f"{loss_key} {info.get(loss_key, float('nan')):.3f}"
            if ep.get("episodes", 0) > 0:
                extra += f"  SR {ep['sr']:.2f}  SPL {ep['spl']:.2f}  ({int(ep['episodes'])} eps)"
            self.log.progress(c.env_steps, stage, extra)

    def time_shares(self) -> dict[str, float]:
        """Cumulative share of the iteration time per phase (simulation, expert, encoders, acting,
        update forward / backward / all-reduce / optimiser)."""
        t = dict(self.collector.timings)
        t.update({k: self.timings.get(k, 0.0) for k in ("forward", "backward", "allreduce", "optimizer")})
        total = self.timings.get("collect", 0.0) + self.timings.get("learn", 0.0)
        if total <= 0:
            return {}
        return {f"time_share_{k}": v / total for k, v in t.items()}

    def _segment_end(self, opt) -> None:
        c, cfg = self.counters, self.cfg
        pointers = ["latest"]
        due = cfg.eval.interval_steps > 0 and c.env_steps >= c.next_eval
        if due:
            while c.next_eval <= c.env_steps:
                c.next_eval += cfg.eval.interval_steps
            metrics = self._validate()
            value = metrics.get("sr" if cfg.eval.metric == "success" else cfg.eval.metric, float("nan"))
            if cfg.checkpoint.keep_best and value == value and value > c.best:
                c.best, c.best_steps = float(value), c.env_steps
                pointers.append("best")
        if self.ctx.is_main:
            ckpt.save_checkpoint(self.ckpt_root, model=self.policy, optimizers={"main": opt},
                                 counters=c.as_dict(), config=cfg, pointers=tuple(pointers),
                                 keep_last=cfg.checkpoint.keep_last,
                                 extra={"stage_name": cfg.stages[c.stage], "env_rng": self._env_rng()})
        self.ctx.barrier()

    def _env_rng(self):
        get = getattr(self.env, "get_rng_state", None)
        return get() if get is not None else None

    def _validate(self) -> dict[str, float]:
        metrics: dict[str, float] = {}
        if self.ctx.is_main:
            t0 = time.perf_counter()
            metrics = self.evaluate("policy", self.policy)
            metrics["seconds"] = time.perf_counter() - t0
            self.log.scalars("val", self.counters.env_steps, metrics)
            self.log.info(f"[val {self.cfg.data.val_split}] step {self.counters.env_steps}: SR {metrics['sr']:.3f} "
                          f"SPL {metrics['spl']:.3f} ({int(metrics['episodes'])} episodes, {metrics['seconds']:.0f}s)")
        # every rank learns rank 0's numbers (the best pointer is written by rank 0 only anyway)
        vec = torch.tensor([metrics.get("sr", 0.0), metrics.get("spl", 0.0)] if self.ctx.is_main else [0.0, 0.0],
                           dtype=torch.float64)
        vec = self.ctx.sum_tensor(vec)
        return dict(metrics, sr=float(vec[0]), spl=float(vec[1]))

    def _resume(self):
        root = self.ckpt_root
        if not (root / "latest.json").is_file():
            raise FileNotFoundError(f"--resume: no checkpoint to resume under {str(root)!r} (no latest.json)")
        ck = ckpt.load_checkpoint(root, model=self.policy)
        # through the dataclasses, so keys added since the checkpoint was written compare as their defaults
        saved_cfg = to_dict(from_dict(Config, ck.config)) if ck.config else {}
        mine = to_dict(self.cfg)
        for key in ("model", "rollout", "stages", "seed"):
            if key in saved_cfg and saved_cfg[key] != mine[key]:
                raise ckpt.CheckpointError(
                    f"--resume: checkpoint {str(ck.path)!r} was written with {key}={saved_cfg[key]!r}, "
                    f"this run has {key}={mine[key]!r}")
        for k, v in ck.counters.items():
            if hasattr(self.counters, k):
                setattr(self.counters, k, v)
        self.log.info(f"resumed from {ck.path} at stage {self.counters.stage}, update {self.counters.update}, "
                      f"{self.counters.env_steps} env steps")
        return ck.optimizers.get("main")

    def _final(self) -> dict[str, Any]:
        c = self.counters
        core = self.collector.core
        if self.ctx.is_main:
            self.log.info(f"training done: {c.env_steps} env steps"
                          + (f"; best validation SR {c.best:.3f} at {c.best_steps} steps" if c.best_steps >= 0 else ""))
            if core is not None:
                self.log.info(f"acting step: compiled in {core.compile_seconds:.1f} s" if core.status == "compiled"
                              else f"acting step: {core.status} ({core.error or 'never called'})")
        self.ctx.barrier()
        out: dict[str, Any] = {"counters": c.as_dict(), "stopped": False}
        if core is not None:
            out["compiled_act"] = core.summary()
        return out

    def final_evaluation(self, kinds=("policy", "random", "expert")) -> dict[str, dict[str, float]]:
        """The trained policy, a random policy and the expert on the same validation episodes (rank 0)."""
        out: dict[str, dict[str, float]] = {}
        if not self.ctx.is_main:
            return out
        for kind in kinds:
            t0 = time.perf_counter()
            m = self.evaluate(kind, self.policy if kind == "policy" else None)
            m["seconds"] = time.perf_counter() - t0
            out[kind] = m
            self.log.scalars(f"final_{kind}", self.counters.env_steps, m)
        return out

    def close(self) -> None:
        self.log.close()
        self.collector.close()
        close = getattr(self.env, "close", None)
        if close is not None:
            close()

"""Would overlapping collection with the update pay on this CPU? A measurement, not a training mode.

    python benchmarks/bench_overlap.py                     # cpu preset, DAgger and PPO, table + JSON
    python benchmarks/bench_overlap.py --updates 6 --json out.json
    python benchmarks/bench_overlap.py --fake-env --envs 4 --updates 1   # the tests' corridor env (smoke)

Issue 11 part 3 asks for the simulator on its own core while the learner runs (VER-style overlap). The
cheapest form in one process: a worker thread collects rollout n+1 with a copy of the weights of update n
(the actor) while the main thread runs update n on rollout n; then the actor takes the new weights. (That
collection is one update stale, so PPO's data would be slightly off-policy and no longer equal to the
sequential loop's; DAgger's labels stay exact.) Before building it into the trainer, this measures the
speed-up it could give: the same collector and update functions the trainer uses, ``--updates`` rounds
sequential (collect then update, one thread) and the same rounds overlapped (collect on a thread beside the
update), torch on 1 thread, from one trainer after one warm-up round; wall env steps/s and per CPU-second of
the process. Run it on a quiet machine: with other jobs on the cores the second thread has no core to run on.
"""

from __future__ import annotations

import argparse
import copy
import json
import platform
import sys
import tempfile
import threading
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))   # bench_train (which puts the repo root on the path too)

from bench_train import BENCH_OVERRIDES, env_kwargs, warm_trainer  # noqa: E402


def measure(stage: str, updates: int, fake_env: bool = False, envs: int = 0) -> dict:
    from lanav.config import load_config
    from lanav.train.dagger import dagger_update
    from lanav.train.ppo import ppo_update
    from lanav.train.rollout import Collector, EpisodeStats, RolloutBuffer
    from lanav.train.trainer import Trainer

    extra = [f"stages=[{stage}]"] + BENCH_OVERRIDES + ([f"rollout.num_envs={envs}"] if envs else [])
    cfg = load_config("cpu", extra)
    with tempfile.TemporaryDirectory() as out:
        tr = Trainer(cfg, out_dir=out, **env_kwargs(fake_env))
        warm_trainer(tr)            # homes in the renderer's atlas and goal fields now, not in the timing
        opt = tr.make_optimizer(stage)
        tr._start_segment(0, 0)
        tr.policy.train()
        actor = copy.deepcopy(tr.policy)
        col = Collector(actor, tr.env, expert_kind=cfg.dagger.expert, carry_state=cfg.rollout.carry_state)
        bufs = [RolloutBuffer(tr.N, tr.T), RolloutBuffer(tr.N, tr.T)]
        stats, dagger = EpisodeStats(), stage == "dagger"

        def collect(b):
            col.collect(b, stats, need_expert=dagger, beta=0.5 if dagger else 0.0, rng=tr.beta_rng)

        def learn(b):
            if dagger:
                dagger_update(tr.policy, opt, b, cfg.dagger, cfg.optim.max_grad_norm, generator=tr.perm_gen)
            else:
                ppo_update(tr.policy, opt, b, cfg.ppo, cfg.optim.max_grad_norm, generator=tr.perm_gen)

        collect(bufs[0])
        learn(bufs[0])
        w, c = time.perf_counter(), time.process_time()
        for _ in range(updates):
            collect(bufs[0])
            learn(bufs[0])
            actor.load_state_dict(tr.policy.state_dict())   # the actor acts with the new weights, as overlapped
        seq_wall, seq_cpu = time.perf_counter() - w, time.process_time() - c
        collect(bufs[0])
        w, c = time.perf_counter(), time.process_time()
        for u in range(updates):
            th = threading.Thread(target=collect, args=(bufs[(u + 1) % 2],))
            th.start()
            learn(bufs[u % 2])
            th.join()
            actor.load_state_dict(tr.policy.state_dict())
        ovl_wall, ovl_cpu = time.perf_counter() - w, time.process_time() - c
        col.close()
        tr.close()
    steps = updates * tr.steps_per_update
    return {"stage": stage, "updates": updates, "env_steps": steps,
            "sequential_steps_per_s": steps / seq_wall, "sequential_steps_per_cpu_s": steps / seq_cpu,
            "overlapped_steps_per_s": steps / ovl_wall, "overlapped_steps_per_cpu_s": steps / ovl_cpu,
            "speedup_wall": seq_wall / ovl_wall}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--stages", nargs="+", default=["dagger", "ppo"], choices=["dagger", "ppo"])
    ap.add_argument("--updates", type=int, default=6)
    ap.add_argument("--envs", type=int, default=0, help="override rollout.num_envs (0: the preset's 32)")
    ap.add_argument("--fake-env", action="store_true")
    ap.add_argument("--json", default="benchmarks/bench_overlap.json")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    if not args.fake_env:
        from lanav.sim.dataset import default_dataset

        default_dataset()   # generated outside the timing
    rows = []
    print(f"{'stage':>8} {'seq steps/s':>12} {'/cpu-s':>8} {'overlap steps/s':>16} {'/cpu-s':>8} {'speed-up':>9}")
    for stage in args.stages:
        r = measure(stage, args.updates, args.fake_env, args.envs)
        rows.append(r)
        print(f"{stage:>8} {r['sequential_steps_per_s']:12.0f} {r['sequential_steps_per_cpu_s']:8.0f} "
              f"{r['overlapped_steps_per_s']:16.0f} {r['overlapped_steps_per_cpu_s']:8.0f} {r['speedup_wall']:8.2f}x",
              flush=True)
    meta = {"torch": torch.__version__, "machine": platform.machine(), "processor": platform.processor()}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps({"meta": meta, "rows": rows}, indent=2))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

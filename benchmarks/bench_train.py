"""Training throughput: env steps/s of DAgger and PPO updates and where an iteration's time goes.

    python benchmarks/bench_train.py                       # cpu preset + paper dims (l=100, 500), table + JSON
    python benchmarks/bench_train.py --cases cpu --updates 3 --json out.json
    python benchmarks/bench_train.py --fake-env            # the corridor stand-in env (no simulator cost)
    python benchmarks/bench_train.py --cases cpu --threads 1 --cpu-kernels torch auto --repeats 2
                                   # the gated delta rule's chunked PyTorch form vs the fused numba kernel, interleaved
    python benchmarks/bench_train.py --cases cpu --threads 1 --compile-act off on --repeats 2
                                   # eager vs compiled acting (rollout.compile_act), interleaved

Cases (offline encoders everywhere: cached MiniLM text; images as each case says):
    cpu          the cpu preset as is (the frozen aligned tower: features stored, never re-run)
    cpu_cnn      the cpu preset with the trainable goal-conditioned CNN (the preset before issue 11)
    cpu_long     the cpu-long preset's stages: 1-30 m episodes, l = 64, DAgger with the exploring teacher
    paper_l100   paper dims: d=512, 4 layers, 32 envs, context = rollout length l = 100
    paper_l500   the same with l = 500
Columns "steps/s" (wall) and "/cpu-s" (env steps per second of this process's CPU time: on a shared
machine the wall rate understates a dedicated one). Each case runs ``--warmup`` untimed updates then ``--updates`` timed ones per stage, from a fresh
trainer (the default dataset is generated first if needed, outside the timing). Columns: env
steps/s, and shares of the iteration in simulation (env.step), the expert (DAgger labels; the part not
hidden behind encoding and acting, where the collector queries it on its worker thread), encoders
(encode_obs: text cache, frozen features), policy forward while acting, writing the step into the
rollout (store), and in the update the
forward (backbone.forward over [rows, l], the chunked form), backward, gradient all-reduce and
optimiser. The target is simulation < 20% of an iteration. Homes and the training split's goal
distance fields are built, and every home is added to the renderer's atlas, before the timing
(``--cold-fields``: not the fields), because a run pays for each once and then finds them cached, while a few timed updates would charge those one-time
first-use misses to every iteration. With ``rollout.compile_act`` (the cpu preset's default) the acting step
is compiled in the first warm-up update, outside the timing (``compile_seconds`` in the JSON; with
``--warmup 0`` the compile is charged to the timed updates).
"""

from __future__ import annotations

import argparse
import itertools
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

# --fake-env uses the tests' corridor env (tests/fakes/corridor.py): the repo root goes on the path
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

# case -> (preset, overrides)
CASES = {
    "cpu": ("cpu", []),
    # the cpu preset before issue 11: the trainable goal-conditioned CNN run again in every update
    "cpu_cnn": ("cpu", ["model.image_encoder=cnn", "model.cnn.goal_film=true"]),
    # the cpu-long preset as it is (configs/cpu-long.yaml: OVON's 1-30 m episodes, l = 64, the exploring teacher),
    # from fresh weights instead of its curriculum's start (dagger.init_from: runs/cpu): the speed is the same
    "cpu_long": ("cpu-long", ["dagger.init_from=null"]),
    "paper_l100": ("cpu", ["model.d_model=512", "model.n_layers=4", "rollout.num_envs=32", "model.context_length=100",
                           "model.cnn.out_dim=256", "model.cnn.channels=[32, 64, 64]"]),
    "paper_l500": ("cpu", ["model.d_model=512", "model.n_layers=4", "rollout.num_envs=32", "model.context_length=500",
                           "model.cnn.out_dim=256", "model.cnn.channels=[32, 64, 64]"]),
}
PHASES = ("sim", "expert", "encoders", "act", "store", "forward", "backward", "allreduce", "optimizer")


def warm_goal_fields(ds) -> dict:
    """Compute the goal distance field of every (home, goal) of the training split now, as a run does
    once (they stay in the simulator's cache: ~1.2k fields, ~125 MB for the cpu preset's split) and not
    per step: a few timed updates would otherwise charge the run's one-time misses to every iteration."""
    from lanav.sim.metrics import goal_targets
    from lanav.sim.vector_env import GOAL_FIELDS

    t, before = time.perf_counter(), GOAL_FIELDS.computed
    for ep in ds.episodes:
        GOAL_FIELDS.get(ds.home(ep.scene_id), ep, goal_targets(ep))
    return {"fields": GOAL_FIELDS.computed - before, "seconds": time.perf_counter() - t}


# a benchmark trainer: no validation, checkpoints or logs; stages that never end; PPO's actor trains from update 0
BENCH_OVERRIDES = ["eval.interval_steps=0", "checkpoint.interval_steps=0", "logging.tensorboard=false",
                   "logging.progress=false", "dagger.total_steps=1000000000", "ppo.total_steps=1000000000",
                   "ppo.critic_warmup_start=0", "ppo.critic_update_start=0", "ppo.actor_warmup_start=0",
                   "ppo.actor_update_start=0"]


def env_kwargs(fake_env: bool) -> dict:
    """Trainer kwargs: with ``fake_env`` the tests' corridor env (no simulator cost), else the default env."""
    if not fake_env:
        return {}
    from tests.fakes.corridor import CorridorVectorEnv

    return {"make_env": lambda c, n, seed: CorridorVectorEnv(n, length=9, max_steps=c.sim.max_steps, size=c.sim.width,
                                                             seed=seed)}


def warm_trainer(tr, warm_fields: bool = True) -> dict:
    """One-time costs of a run paid before the timing: every home built and added to the renderer's atlas
    (~15 ms a home, once) and (``warm_fields``) the training split's goal fields; returns the fields' warm-up."""
    ds = getattr(tr.env, "dataset", None)
    atlas = getattr(tr.env, "atlas", None)
    for sid in getattr(ds, "scene_ids", []):
        home = ds.home(sid)
        if atlas is not None:
            atlas.index(home)
    return warm_goal_fields(ds) if warm_fields and ds is not None else {"fields": 0, "seconds": 0.0}


def run_case(name: str, preset: str, overrides: list[str], stage: str, updates: int, warmup: int, fake_env: bool,
             bf16: bool, backbone: str, warm_fields: bool = True, cpu_kernel: str = "auto",
             compile_act: bool | None = None) -> dict:
    from lanav import ops
    from lanav.config import load_config
    from lanav.train.trainer import Trainer

    ops.set_cpu_kernel(cpu_kernel)

    extra = [f"model.backbone={backbone}", f"stages=[{stage}]", f"bf16={str(bf16).lower()}"] + BENCH_OVERRIDES
    if compile_act is not None:   # None: the case's own setting
        extra.append(f"rollout.compile_act={str(compile_act).lower()}")
    cfg = load_config(preset, overrides + extra)
    with tempfile.TemporaryDirectory() as out:
        tr = Trainer(cfg, out_dir=out, **env_kwargs(fake_env))
        fields = warm_trainer(tr, warm_fields)
        opt = tr.make_optimizer(stage)
        n_updates = tr.stage_updates(stage)
        tr._start_segment(0, 0)
        for u in range(warmup):
            tr._one_update(stage, opt, u, n_updates)
        tr.timings.clear()
        tr.collector.timings.clear()
        t0, c0 = time.perf_counter(), time.process_time()
        for u in range(updates):
            tr._one_update(stage, opt, warmup + u, n_updates)
        total, cpu = time.perf_counter() - t0, time.process_time() - c0
        core = getattr(tr.collector, "core", None)   # (getattr: the bench also times older code, side by side)
        tr.close()
    t = dict(tr.collector.timings)
    t.update({k: tr.timings.get(k, 0.0) for k in ("forward", "backward", "allreduce", "optimizer")})
    steps = updates * tr.steps_per_update
    row = {"case": name, "preset": preset, "stage": stage, "backbone": backbone, "bf16": bf16, "num_envs": tr.N,
           "rollout_length": tr.T,
           "d_model": cfg.model.d_model, "n_layers": cfg.model.n_layers, "resolution": f"{cfg.sim.width}x{cfg.sim.height}",
           "updates": updates, "env_steps": steps, "seconds": total, "steps_per_s": steps / total,
           "cpu_seconds": cpu, "steps_per_cpu_s": steps / cpu, "cpu_kernel": cpu_kernel,
           "params": sum(p.numel() for p in tr.policy.parameters() if p.requires_grad), "fake_env": fake_env,
           "warm_fields": warm_fields, "field_warmup": fields, "compile_act": getattr(cfg.rollout, "compile_act", False),
           "compiled_act": core.summary() if core is not None else None}
    for k in PHASES:
        row[f"share_{k}"] = t.get(k, 0.0) / total
    row["share_other"] = 1.0 - sum(row[f"share_{k}"] for k in PHASES)
    return row


def bf16_curve(updates: int, fake_env: bool, backbone: str, preset: str, overrides: list[str]) -> dict:
    """DAgger from one seed twice, fp32 and bf16 autocast: the per-update loss curves and the speed."""
    from lanav.config import load_config
    from lanav.train.trainer import Trainer

    out: dict = {}
    for bf16 in (False, True):
        cfg = load_config(preset, overrides + [f"model.backbone={backbone}", "stages=[dagger]", "eval.interval_steps=0",
                                              "checkpoint.interval_steps=0", "logging.tensorboard=false",
                                              "logging.progress=false", f"bf16={str(bf16).lower()}",
                                              "dagger.total_steps=1000000000"])
        with tempfile.TemporaryDirectory() as d:
            tr = Trainer(cfg, out_dir=d, **env_kwargs(fake_env))
            opt = tr.make_optimizer("dagger")
            tr._start_segment(0, 0)
            nll, learn_s = [], 0.0
            t0 = time.perf_counter()
            for u in range(updates):
                before = tr.timings.get("learn", 0.0)
                nll.append(tr._one_update("dagger", opt, u, 10**9)["nll"])
                learn_s += tr.timings["learn"] - before
            total = time.perf_counter() - t0
            tr.close()
        out["bf16" if bf16 else "fp32"] = {"nll": nll, "seconds": total, "learn_seconds": learn_s}
    a, b = np.asarray(out["fp32"]["nll"]), np.asarray(out["bf16"]["nll"])
    out["max_abs_diff"] = float(np.max(np.abs(a - b)))
    out["mean_abs_diff"] = float(np.mean(np.abs(a - b)))
    out["learn_speedup"] = out["fp32"]["learn_seconds"] / out["bf16"]["learn_seconds"]
    out["iteration_speedup"] = out["fp32"]["seconds"] / out["bf16"]["seconds"]
    return out


def print_table(rows: list[dict]) -> None:
    cols = ["case", "stage", "kernel", "act", "N", "l", "steps/s", "/cpu-s"] + [p[:7] for p in PHASES] + ["other"]
    print(" ".join(f"{c:>10}" for c in cols))
    for r in rows:
        c = r.get("compiled_act")
        act = "eager" if c is None else ("compiled" if c["status"] == "compiled" else "failed")
        vals = [r["case"], r["stage"], r.get("cpu_kernel", "auto"), act, r["num_envs"], r["rollout_length"],
                f"{r['steps_per_s']:.0f}",
                f"{r['steps_per_cpu_s']:.0f}"]
        vals += [f"{100 * r[f'share_{p}']:.1f}%" for p in PHASES] + [f"{100 * r['share_other']:.1f}%"]
        print(" ".join(f"{v:>10}" for v in vals), flush=True)


def write_json(path: str, rows: list[dict]) -> None:
    meta = {"torch": torch.__version__, "threads": torch.get_num_threads(), "machine": platform.machine(),
            "processor": platform.processor(), "note": "2 CPU cores shared with other jobs: timings are pessimistic"}
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps({"meta": meta, "rows": rows}, indent=2))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--stages", nargs="+", default=["dagger", "ppo"], choices=["dagger", "ppo"])
    ap.add_argument("--updates", type=int, default=1)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--envs", type=int, default=0, help="override rollout.num_envs of every case (0: keep)")
    ap.add_argument("--backbone", default="wsla")
    ap.add_argument("--bf16", action="store_true", help="also run every case with bf16 autocast")
    ap.add_argument("--fake-env", action="store_true")
    ap.add_argument("--cold-fields", action="store_true",
                    help="do not precompute the training split's goal fields (charge first-use misses to the timed updates)")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: leave the default)")
    ap.add_argument("--cpu-kernels", nargs="+", default=["auto"], choices=["auto", "torch", "fused"],
                    help="CPU form(s) of the gated delta rule (lanav.ops.set_cpu_kernel), run one after the other")
    ap.add_argument("--compile-act", nargs="+", default=["case"], choices=["case", "on", "off"],
                    help="acting step compiled or eager (rollout.compile_act; case: the case's own setting), "
                         "run one after the other")
    ap.add_argument("--repeats", type=int, default=1,
                    help="run every (case, stage, kernel, compile-act) this many times, interleaved")
    ap.add_argument("--json", default="benchmarks/bench_train.json")
    ap.add_argument("--bf16-curve", type=int, default=0, metavar="UPDATES",
                    help="instead: DAgger fp32 vs bf16 for this many updates (the first case), loss curves + speed-up")
    args = ap.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    if not args.fake_env:
        from lanav.sim.dataset import default_dataset

        default_dataset()  # generate outside the timing
    if args.bf16_curve:
        res = bf16_curve(args.bf16_curve, args.fake_env, args.backbone, *CASES[args.cases[0]])
        for k in ("fp32", "bf16"):
            print(f"{k}: nll " + " ".join(f"{v:.3f}" for v in res[k]["nll"]) + f"  ({res[k]['seconds']:.1f}s)")
        print(f"max |nll_fp32 - nll_bf16| = {res['max_abs_diff']:.4f}, mean {res['mean_abs_diff']:.4f}; "
              f"update speed-up {res['learn_speedup']:.2f}x, iteration speed-up {res['iteration_speedup']:.2f}x")
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(res, indent=2))
        print(f"wrote {args.json}")
        return 0
    rows = []
    for name in args.cases:
        for stage in args.stages:
            for bf16, _, kernel, comp in itertools.product([False, True] if args.bf16 else [False], range(args.repeats),
                                                           args.cpu_kernels, args.compile_act):
                print(f"... {name} {stage} bf16={bf16} cpu kernel {kernel} compile-act {comp}", file=sys.stderr,
                      flush=True)
                preset, ov = CASES[name]
                ov = ov + ([f"rollout.num_envs={args.envs}"] if args.envs else [])
                rows.append(run_case(name, preset, ov, stage, args.updates, args.warmup, args.fake_env, bf16,
                                     args.backbone, warm_fields=not args.cold_fields, cpu_kernel=kernel,
                                     compile_act={"case": None, "on": True, "off": False}[comp]))
                fw = rows[-1]["field_warmup"]
                if fw["fields"]:
                    print(f"    (goal fields precomputed outside the timing: {fw['fields']} in {fw['seconds']:.1f} s, "
                          "once per run)", file=sys.stderr)
                print_table(rows[-1:])
                write_json(args.json, rows)   # after every case: a long sweep that is stopped keeps its rows
    print()
    print_table(rows)
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

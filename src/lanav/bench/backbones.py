"""``lanav bench backbones``: training-form and acting-form speed of the six backbones, and their cost.

Sections (each printed as a table and stored in the JSON):

1. train   -- forward + backward of the chunked training form, B x T tokens, per backbone (the
              Transformer with its window l=100), plus the kernel helper's rows
              (``lanav.bench.kernels.run_kernel_bench``: chunked vs token loop vs fla's naive forms).
2. acting  -- one ``step()`` per call at batch 1 and 32 once the context holds l tokens, l in
              {100, 500, 1000}; the Transformer with its KV cache (window l) and with full recompute.
              The state is filled synthetically (random values, cache lengths full) rather than by
              running l real steps, since only its size matters for the time.
3. cost    -- parameters and GFLOPs per action by formula (``lanav.backbones.cost``) beside the paper's.
4. weights -- WSLA's batch-1 acting step time against the time to read its weights once
              (weight bytes / measured memory-copy bandwidth).

Targets (reported, not asserted): linear-attention acting latency flat in l (l=1000 within 15% of
l=100); WSLA's batch-1 step within 3x of the weight-read time.

Memory: the full run's training rows keep the autograd graph of B*T = 16,000 tokens. WSLA's (16
sub-head states of 128 x 128 per layer inside the chunked kernel) passed 14.7 GB resident on a CPU and
was OOM-killed on a 24 GB machine shared with other jobs; ``--backbones`` / ``--sections`` run subsets.

Times are medians over repeats after one warm-up call (the full run's training rows: one call, no
warm-up, as each takes minutes on a CPU), with ``threads`` intra-op threads (default 1:
the numbers are single-core and not disturbed by other jobs competing for the cores).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import torch

from lanav.backbones import BACKBONES, build
from lanav.backbones.cost import cost_table, param_count

HELP = "speed of the six backbones (training and acting forms), FLOPs/params vs the paper, weight-read bound"

LA_FAMILY = ("linear_transformer", "deltanet", "gated_deltanet", "wsla")
SECTIONS = ("train", "kernels", "acting", "cost", "weights")


@dataclass
class BackboneBenchConfig:
    """What to measure. ``quick()`` is the about-a-minute version; the defaults are the full run."""

    d_model: int = 512
    n_layers: int = 4
    train_batch: int = 32
    train_T: int = 500
    train_repeats: int = 1
    train_warmup: bool = False          # at B=32, T=500 one call takes long enough to time on its own
    act_batches: tuple[int, ...] = (1, 32)
    act_ls: tuple[int, ...] = (100, 500, 1000)
    act_repeats: int = 20
    recompute_repeats: int = 1          # a recompute step at l=1000, B=32 is ~1 TFLOP
    recompute_batches: tuple[int, ...] = (1, 32)
    kernel: dict = field(default_factory=lambda: {"B": 8, "T": 512, "H": 4, "K": 128, "V": 128, "repeats": 3})
    copy_mbytes: int = 256
    threads: int = 1
    device: str = "cpu"
    backbones: tuple[str, ...] = BACKBONES
    sections: tuple[str, ...] = ("train", "kernels", "acting", "cost", "weights")

    @classmethod
    def quick(cls) -> "BackboneBenchConfig":
        return cls(train_batch=2, train_T=100, train_repeats=1, train_warmup=True, act_ls=(100, 1000), act_repeats=3,
                   recompute_repeats=1, recompute_batches=(1,),
                   kernel={"B": 1, "T": 128, "H": 4, "K": 64, "V": 64, "repeats": 1}, copy_mbytes=128)

    @classmethod
    def tiny(cls) -> "BackboneBenchConfig":
        """For tests: every code path at toy sizes."""
        return cls(d_model=32, n_layers=2, train_batch=2, train_T=20, train_repeats=1, train_warmup=True, act_batches=(1, 2),
                   act_ls=(4, 8), act_repeats=1, recompute_repeats=1, recompute_batches=(1,),
                   kernel={"B": 1, "T": 16, "H": 2, "K": 8, "V": 8, "repeats": 1}, copy_mbytes=4)


# --------------------------------------------------------------------- helpers
class Progress:
    """One line per measurement on stderr, with elapsed time and a rough ETA."""

    def __init__(self, total: int):
        self.total, self.done, self.t0 = total, 0, time.perf_counter()

    def tick(self, what: str) -> None:
        self.done += 1
        el = time.perf_counter() - self.t0
        eta = el / self.done * (self.total - self.done)
        print(f"  [{self.done}/{self.total}] {what}  (elapsed {el:.0f}s, eta {eta:.0f}s)", file=sys.stderr, flush=True)


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def time_ms(fn: Callable[[], object], repeats: int, device: str = "cpu", warmup: bool = True) -> float:
    """Median wall time of ``fn()`` in ms over ``repeats`` calls (after one warm-up call unless told not)."""
    if warmup:
        fn()
        _sync(device)
    ts = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        fn()
        _sync(device)
        ts.append((time.perf_counter() - t0) * 1e3)
    ts.sort()
    return ts[len(ts) // 2]


def _model(name: str, cfg: BackboneBenchConfig, **opts):
    torch.manual_seed(0)
    return build(name, cfg.d_model, cfg.n_layers, **opts).to(cfg.device)


def full_state(bb, batch: int, l: int):
    """A state as after l-1 tokens of one episode: float tensors random (positive, small: no
    denormals, no overflow), cache lengths full, positions l-1."""
    s = bb.initial_state(batch)
    out = {}
    for k, t in s.tensors.items():
        if t.is_floating_point():
            out[k] = torch.rand_like(t) * 0.1
        elif k.endswith("len"):
            width = s.tensors[k.replace("len", "x") if k == "len" else k.replace("len", "k")].shape[-2]
            out[k] = torch.full_like(t, min(width, l - 1))
        elif k.endswith("pos"):
            out[k] = torch.full_like(t, l - 1)
        else:
            out[k] = t
    return type(s)(s.kind, out)


# -------------------------------------------------------------------- sections
def bench_train(cfg: BackboneBenchConfig, prog: Progress) -> list[dict]:
    rows = []
    B, T = cfg.train_batch, cfg.train_T
    for name in cfg.backbones:
        opts = {"context_length": 100} if name == "transformer" else {}
        bb = _model(name, cfg, **opts)
        g = torch.Generator().manual_seed(0)
        x = torch.randn(B, T, cfg.d_model, generator=g).to(cfg.device)
        es = (torch.rand(B, T, generator=g) < 0.01).to(cfg.device)  # a few episode starts inside
        es[:, 0] = True

        def fwd_bwd():
            bb.zero_grad(set_to_none=True)
            y, _ = bb(x, None, es)
            y.square().mean().backward()

        ms = time_ms(fwd_bwd, cfg.train_repeats, cfg.device, warmup=cfg.train_warmup)
        rows.append({"backbone": name, "B": B, "T": T, "ms": round(ms, 1), "ktok_per_s": round(B * T / ms, 2)})
        prog.tick(f"train {name}: {ms:.0f} ms")
    return rows


def bench_kernels(cfg: BackboneBenchConfig, prog: Progress) -> list[dict]:
    try:
        from lanav.bench.kernels import run_kernel_bench
    except ImportError as e:  # the kernel helper's module is optional for this command
        prog.tick("kernels: skipped")
        return [{"form": "skipped", "note": f"lanav.bench.kernels not importable: {e}"}]
    rows = run_kernel_bench(**cfg.kernel, device=cfg.device)
    prog.tick("kernels")
    return rows


def _act_variants(cfg: BackboneBenchConfig):
    for name in cfg.backbones:
        if name == "transformer":
            yield "transformer[kv_cache]", name, {"acting": "kv_cache"}
            yield "transformer[recompute]", name, {"acting": "recompute"}
        else:
            yield name, name, {}


def bench_acting(cfg: BackboneBenchConfig, prog: Progress) -> list[dict]:
    rows = []
    for label, name, opts in _act_variants(cfg):
        recompute = opts.get("acting") == "recompute"
        batches = cfg.recompute_batches if recompute else cfg.act_batches
        for l in cfg.act_ls:
            # recurrent backbones do not depend on l, but the l-th step is timed the same way for all
            bb = _model(name, cfg, **opts, **({"context_length": l} if name == "transformer" else {}))
            for B in batches:
                state = full_state(bb, B, l)
                x = torch.randn(B, cfg.d_model, device=cfg.device)
                box = [state]

                @torch.inference_mode()
                def one():
                    # keep the state the same size (full window) each repeat: step from the same state
                    return bb.step(x, box[0])

                ms = time_ms(one, cfg.recompute_repeats if recompute else cfg.act_repeats, cfg.device)
                rows.append({"backbone": label, "B": B, "l": l, "ms_per_step": round(ms, 3)})
                prog.tick(f"act {label} B={B} l={l}: {ms:.2f} ms")
    return rows


def copy_bandwidth_gbs(mbytes: int, device: str = "cpu", repeats: int = 5) -> float:
    """Memory-copy bandwidth in GB/s counting bytes read plus bytes written (STREAM 'copy')."""
    n = mbytes * (1 << 20) // 4
    src = torch.rand(n, device=device)
    dst = torch.empty_like(src)
    ms = time_ms(lambda: dst.copy_(src), repeats, device)
    return 2 * n * 4 / (ms / 1e3) / 1e9


def bench_weight_read(cfg: BackboneBenchConfig, acting: list[dict], prog: Progress) -> dict:
    bw = copy_bandwidth_gbs(cfg.copy_mbytes, cfg.device)
    params = param_count("wsla", cfg.d_model, cfg.n_layers)
    weight_bytes = params * 4
    read_ms = weight_bytes / (bw * 1e9) * 1e3
    l0 = min(cfg.act_ls)
    step = [r["ms_per_step"] for r in acting if r["backbone"] == "wsla" and r["B"] == 1 and r["l"] == l0]
    prog.tick(f"copy bandwidth {bw:.1f} GB/s")
    out = {"copy_bandwidth_gbs": round(bw, 2), "wsla_params": params, "wsla_weight_mbytes": round(weight_bytes / 1e6, 2),
           "weight_read_ms": round(read_ms, 3)}
    if step:
        out.update({"wsla_b1_step_ms": step[0], "step_over_read": round(step[0] / read_ms, 2)})
    return out


def targets(acting: list[dict], weights: dict, ls: tuple[int, ...]) -> dict:
    """The two reported targets: LA latency flat in l; WSLA batch-1 within 3x of weight-read time."""
    out = {}
    lo, hi = min(ls), max(ls)
    by = {(r["backbone"], r["B"], r["l"]): r["ms_per_step"] for r in acting}
    for (name, B, l), ms in sorted(by.items()):
        if name in LA_FAMILY and l == hi and (name, B, lo) in by:
            ratio = ms / by[(name, B, lo)]
            out[f"{name} B={B} l={hi}/l={lo}"] = {"ratio": round(ratio, 3), "met": ratio <= 1.15}
    if "step_over_read" in weights:
        out["wsla B=1 step / weight read"] = {"ratio": weights["step_over_read"], "met": weights["step_over_read"] <= 3.0}
    return out


# ---------------------------------------------------------------------- output
def table(rows: list[dict], cols: list[str] | None = None) -> str:
    if not rows:
        return "(none)"
    cols = cols or list(dict.fromkeys(k for r in rows for k in r))
    cells = [[("" if r.get(c) is None else f"{r[c]:.4g}" if isinstance(r.get(c), float) else str(r[c])) for c in cols]
             for r in rows]
    w = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(cols)]
    line = lambda vals: "  ".join(v.rjust(w[i]) if i else v.ljust(w[i]) for i, v in enumerate(vals))
    return "\n".join([line(cols), line(["-" * x for x in w])] + [line(r) for r in cells])


def run(cfg: BackboneBenchConfig, json_path: str | Path | None = None, out=None) -> dict:
    """Run every section, print the tables to ``out`` (default stdout), write the JSON if asked; returns
    the result dict."""
    out = sys.stdout if out is None else out
    old_threads = torch.get_num_threads()
    torch.set_num_threads(cfg.threads)
    try:
        unknown = set(cfg.sections) - set(SECTIONS)
        if unknown:
            raise ValueError(f"unknown sections {sorted(unknown)}; known: {', '.join(SECTIONS)}")
        on = set(cfg.sections)
        n_act = sum(len(cfg.act_ls) * len(cfg.recompute_batches if o.get("acting") == "recompute" else cfg.act_batches)
                    for _, _, o in _act_variants(cfg))
        prog = Progress(len(cfg.backbones) * ("train" in on) + ("kernels" in on) + n_act * ("acting" in on)
                        + ("weights" in on))
        t0 = time.perf_counter()
        train = bench_train(cfg, prog) if "train" in on else []
        kernels = bench_kernels(cfg, prog) if "kernels" in on else []
        acting = bench_acting(cfg, prog) if "acting" in on else []
        cost = cost_table(cfg.act_ls, cfg.d_model, cfg.n_layers, names=cfg.backbones) if "cost" in on else []
        weights = bench_weight_read(cfg, acting, prog) if "weights" in on else {}
        result = {
            "config": {**asdict(cfg)},
            "env": {"torch": torch.__version__, "python": platform.python_version(), "machine": platform.machine(),
                    "threads": torch.get_num_threads(), "device": cfg.device},
            "train": train, "kernels": kernels, "acting": acting, "cost": cost, "weights": weights,
            "targets": targets(acting, weights, cfg.act_ls),
            "seconds": round(time.perf_counter() - t0, 1),
        }
    finally:
        torch.set_num_threads(old_threads)

    p = lambda *a: print(*a, file=out)
    p(f"\n== backbones: d={cfg.d_model}, {cfg.n_layers} layers, {cfg.threads} thread(s), {cfg.device}, torch {torch.__version__}")
    p(f"\n-- (1) training form: forward+backward, B={cfg.train_batch}, T={cfg.train_T}")
    p(table(train))
    p("\n-- (1b) kernels (lanav.bench.kernels.run_kernel_bench, forward+backward)")
    p(table(kernels))
    p("\n-- (2) acting form: ms per step with a full context of l tokens")
    p(table(acting))
    p("\n-- (3) cost by formula (lanav.backbones.cost) vs the paper (GFLOPs/action)")
    p(table(cost))
    p("\n-- (4) WSLA batch-1 step vs reading its weights once (bandwidth = (read+write bytes)/time of a copy)")
    p(table([weights]))
    p("\n-- targets (reported, not asserted)")
    p(table([{"target": k, **v} for k, v in result["targets"].items()]))
    p(f"\n({result['seconds']} s)")
    if json_path:
        path = Path(json_path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result, indent=2, default=str))
        p(f"wrote {path}")
    return result


# --------------------------------------------------------------------- the CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true", help="small sizes, few repeats (about a minute on a laptop CPU)")
    parser.add_argument("--json", metavar="PATH", help="write the results as JSON here")
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads (default 1: single-core numbers)")
    parser.add_argument("--device", default="cpu", help="torch device (default cpu)")
    parser.add_argument("--backbones", default=",".join(BACKBONES),
                        help=f"comma-separated subset of {','.join(BACKBONES)}")
    parser.add_argument("--sections", default=",".join(SECTIONS),
                        help=f"comma-separated subset of {','.join(SECTIONS)} (weights uses acting's WSLA row)")


def main(args: argparse.Namespace) -> int:
    cfg = BackboneBenchConfig.quick() if args.quick else BackboneBenchConfig()
    names = tuple(n.strip() for n in args.backbones.split(",") if n.strip())
    unknown = [n for n in names if n not in BACKBONES]
    if unknown or not names:
        raise SystemExit(f"--backbones: unknown {unknown or names}; known: {', '.join(BACKBONES)}")
    if args.threads < 1:
        raise SystemExit(f"--threads must be >= 1, got {args.threads}")
    sections = tuple(n.strip() for n in args.sections.split(",") if n.strip())
    bad = [n for n in sections if n not in SECTIONS]
    if bad or not sections:
        raise SystemExit(f"--sections: unknown {bad or sections}; known: {', '.join(SECTIONS)}")
    cfg.backbones, cfg.threads, cfg.device, cfg.sections = names, args.threads, args.device, sections
    run(cfg, args.json)
    return 0

"""Kernel benchmark: forward + backward time of the gated delta rule forms on identical inputs (CPU or CUDA).

Rows (``run_kernel_bench``): lanav chunked kernel (the PyTorch form), on CPU lanav's fused numba kernel
(``ops/gated_delta_rule/cpu_fused.py``, which ``chunk_gated_delta_rule`` runs on CPU for heads up to
``ops.backend.CPU_FUSED_MAX_HEAD``), lanav token recurrence, fla's ``naive_recurrent_gated_delta_rule``
and ``naive_chunk_gated_delta_rule`` (plain PyTorch references; skipped with a note where fla does not import).
Each row: best of ``repeats`` wall-clock times (ms; rounds over all forms in turn) of forward + backward of
sum(o) + sum(S), and the ratio of that row's time to ours (``x_vs_ours`` > 1 means slower than our chunked kernel).
Prints nothing; the CLI (``lanav bench backbones``) formats it.

``run_memory_bench``: peak resident memory (``ru_maxrss`` of a fresh subprocess) of one forward + backward of the
chunked kernel with its memory-lean backward (default) and with autograd's plain graph (``memory_lean=False``),
minus the same process's peak after only building the inputs (so the number is the kernel's own working set).
"""

from __future__ import annotations

import time
from typing import Callable

import torch
import torch.nn.functional as F

from lanav.ops import chunk_gated_delta_rule, fused_recurrent_gated_delta_rule
from lanav.ops.backend import using_cpu_kernel


def _inputs(B, T, H, K, V, device, dtype, seed=0):
    gen = torch.Generator().manual_seed(seed)
    q = torch.randn(B, T, H, K, generator=gen)
    k = F.normalize(torch.randn(B, T, H, K, generator=gen), dim=-1)
    v = torch.randn(B, T, H, V, generator=gen)
    g = F.logsigmoid(torch.randn(B, T, H, generator=gen)) / 4
    beta = torch.rand(B, T, H, generator=gen).clamp(0.05, 0.95)
    h0 = torch.randn(B, H, K, V, generator=gen) * 0.1
    return [x.to(device=device, dtype=dtype) for x in (q, k, v, g, beta)] + [h0.to(device)]


def _time_once(fn: Callable, args, device) -> float:
    """Seconds of one forward + backward of ``fn`` on fresh leaves (made before the clock starts: copying the
    inputs is not the kernel's time)."""
    leaves = [a.detach().clone().requires_grad_(True) for a in args]
    if device.type == "cuda":
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    o, s = fn(*leaves)
    (o.float().sum() + s.float().sum()).backward()
    if device.type == "cuda":
        torch.cuda.synchronize()
    return time.perf_counter() - t0


def _with_cpu_kernel(mode: str, fn: Callable) -> Callable:
    """``fn`` run with ``chunk_gated_delta_rule``'s CPU form set to ``mode`` (then set back)."""
    def run(*args):
        with using_cpu_kernel(mode):
            return fn(*args)
    return run


def _forms(chunk_size: int, device: torch.device = torch.device("cpu")):
    def chunk(q, k, v, g, b, h0):
        return chunk_gated_delta_rule(q, k, v, g, b, initial_state=h0, output_final_state=True, chunk_size=chunk_size)

    forms = {"lanav chunk": _with_cpu_kernel("torch", chunk)}
    if device.type == "cpu":
        forms["lanav cpu-fused"] = _with_cpu_kernel("fused", chunk)
    forms["lanav recurrent"] = lambda q, k, v, g, b, h0: fused_recurrent_gated_delta_rule(
        q, k, v, g, b, initial_state=h0, output_final_state=True)
    notes = {}
    try:
        from fla.ops.gated_delta_rule.naive import naive_chunk_gated_delta_rule, naive_recurrent_gated_delta_rule
        forms["fla naive recurrent"] = lambda q, k, v, g, b, h0: naive_recurrent_gated_delta_rule(
            q, k, v, b, g, initial_state=h0, output_final_state=True)
        forms["fla naive chunk"] = lambda q, k, v, g, b, h0: naive_chunk_gated_delta_rule(
            q, k, v, g, b, chunk_size=chunk_size, initial_state=h0, output_final_state=True)
    except Exception as err:  # fla-core not installed
        notes["fla"] = f"fla naive references unavailable: {err}"
    return forms, notes


def run_kernel_bench(B: int = 8, T: int = 512, H: int = 4, K: int = 128, V: int = 128, repeats: int = 3,
                     device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32, chunk_size: int = 64,
                     threads: int | None = None, progress: Callable[[str], None] | None = None) -> list[dict]:
    """Time forward + backward of each form; returns one dict per form:
    {"form", "B", "T", "H", "K", "V", "dtype", "device", "threads", "ms", "x_vs_ours"} (+ "note" if skipped).
    ``threads`` sets torch's intra-op threads for the run (restored afterwards); None keeps the current setting.
    ``progress`` (optional) is called with a short line after each timed run (they take up to seconds each).
    The ``repeats`` runs go round-robin over the forms; each row keeps its best."""
    device = torch.device(device)
    old_threads = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(threads)
    try:
        args = _inputs(B, T, H, K, V, device, dtype)
        forms, notes = _forms(chunk_size, device)
        for fn in forms.values():  # warm-up
            _time_once(fn, args, device)
        # rounds of every form in turn (not all repeats of one form, then the next): on a shared machine each
        # form's best time then comes from the same stretch of load, which keeps the ratios comparable
        best = {name: float("inf") for name in forms}
        for r in range(repeats):
            for name, fn in forms.items():
                best[name] = min(best[name], _time_once(fn, args, device))
                if progress is not None:
                    progress(f"[round {r + 1}/{repeats}] {name}: {best[name] * 1e3:.1f} ms (best so far)")
        rows = [{"form": name, "B": B, "T": T, "H": H, "K": K, "V": V, "dtype": str(dtype).replace("torch.", ""),
                 "device": device.type, "threads": torch.get_num_threads(), "chunk_size": chunk_size,
                 "ms": round(t * 1e3, 3)} for name, t in best.items()]
        ours = rows[0]["ms"]
        for r in rows:
            r["x_vs_ours"] = round(r["ms"] / ours, 2)
        for name, note in notes.items():
            rows.append({"form": name, "note": note})
        return rows
    finally:
        torch.set_num_threads(old_threads)


_MEMORY_CHILD = """
import resource, sys, torch
from lanav.bench.kernels import _inputs
from lanav.ops import chunk_gated_delta_rule
B, T, H, K, V, C, lean, threads, fwd = (int(x) for x in sys.argv[1:10])
torch.set_num_threads(threads)
for a_ in (True, False):  # warm-up at a toy size: library and allocator set-up is not the kernel's memory
    w = [a.requires_grad_(True) for a in _inputs(1, 70, 2, 8, 8, torch.device("cpu"), torch.float32)]
    wo, ws = chunk_gated_delta_rule(*w[:5], initial_state=w[5], output_final_state=True, memory_lean=a_)
    (wo.sum() + ws.sum()).backward()
leaves = [a.requires_grad_(True) for a in _inputs(B, T, H, K, V, torch.device("cpu"), torch.float32)]
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
o, s = chunk_gated_delta_rule(*leaves[:5], initial_state=leaves[5], output_final_state=True, chunk_size=C,
                              memory_lean=bool(lean))
if not fwd:
    (o.sum() + s.sum()).backward()
print(base, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def run_memory_bench(B: int = 32, T: int = 500, H: int = 16, K: int = 128, V: int = 128, chunk_size: int = 64,
                     threads: int = 1, progress: Callable[[str], None] | None = None) -> list[dict]:
    """Peak memory of forward + backward (and forward alone, with autograd on) of the chunked kernel, memory-lean
    and plain, each in its own subprocess (CPU, float32). Returns one dict per run: {"form", "pass", "B", "T", "H",
    "K", "V", "inputs_mb", "peak_mb" (peak RSS minus the RSS after building the inputs)}."""
    import subprocess
    import sys

    rows = []
    for lean in (1, 0):
        for fwd in (1, 0):
            args = [str(x) for x in (B, T, H, K, V, chunk_size, lean, threads, fwd)]
            out = subprocess.run([sys.executable, "-c", _MEMORY_CHILD, *args], capture_output=True, text=True,
                                 check=True).stdout.split()
            base, peak = int(out[-2]) / 1024, int(out[-1]) / 1024  # ru_maxrss is in KiB on Linux
            rows.append({"form": "lanav chunk " + ("memory-lean" if lean else "plain graph"),
                         "pass": "forward" if fwd else "forward+backward", "B": B, "T": T, "H": H, "K": K, "V": V,
                         "inputs_mb": round(4 * B * T * H * (2 * K + V + 2) / 2**20 + 4 * B * H * K * V / 2**20, 1),
                         "peak_mb": round(peak - base, 1)})
            if progress is not None:
                progress(f"[{len(rows)}/4] {rows[-1]['form']} {rows[-1]['pass']}: {rows[-1]['peak_mb']:.0f} MiB")
    return rows


def format_memory_rows(rows: list[dict]) -> str:
    """A plain-text table of ``run_memory_bench`` rows."""
    lines = [f"{'form':<26}{'pass':<18}{'inputs MiB':>11}{'peak MiB':>10}"]
    for r in rows:
        lines.append(f"{r['form']:<26}{r['pass']:<18}{r['inputs_mb']:>11.0f}{r['peak_mb']:>10.0f}")
    return "\n".join(lines)


def format_rows(rows: list[dict]) -> str:
    """A plain-text table of ``run_kernel_bench`` rows."""
    lines = [f"{'form':<22}{'ms (fwd+bwd)':>14}{'x vs ours':>11}"]
    for r in rows:
        if "note" in r:
            lines.append(f"{r['form']:<22}  {r['note']}")
        else:
            lines.append(f"{r['form']:<22}{r['ms']:>14.1f}{r['x_vs_ours']:>11.2f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m lanav.bench.kernels [--T 512 ...] [--memory] [--json out.json]``: print the table, optionally
    write JSON. ``--memory`` measures peak memory instead of time (defaults there: B=32, T=500, H=16)."""
    import argparse
    import json
    import sys

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name, default in (("B", None), ("T", None), ("H", None), ("K", 128), ("V", 128), ("repeats", 3),
                          ("chunk-size", 64)):
        ap.add_argument(f"--{name}", type=int, default=default,
                        help="B, T, H default to 8, 512, 4 (time) or 32, 500, 16 (--memory)" if default is None else None)
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads (default 1: single core)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--json", default=None, help="write the rows to this JSON file")
    ap.add_argument("--memory", action="store_true",
                    help="peak memory (subprocess ru_maxrss) of fwd+bwd, memory-lean vs plain graph, instead of time")
    a = ap.parse_args(argv)
    for name in ("B", "T", "H", "K", "V", "repeats", "chunk_size", "threads"):
        value = getattr(a, name)
        if value is not None and value < 1:
            ap.error(f"--{name.replace('_', '-')} must be a positive integer, got {value}")
    progress = lambda line: print(line, file=sys.stderr, flush=True)  # noqa: E731
    if a.memory:
        size = {n: (getattr(a, n) or m) for n, m in (("B", 32), ("T", 500), ("H", 16))}
        rows = run_memory_bench(**size, K=a.K, V=a.V, chunk_size=a.chunk_size, threads=a.threads, progress=progress)
        print(format_memory_rows(rows))
    else:
        rows = run_kernel_bench(B=a.B or 8, T=a.T or 512, H=a.H or 4, K=a.K, V=a.V, repeats=a.repeats,
                                device=a.device, chunk_size=a.chunk_size, threads=a.threads, progress=progress)
        print(format_rows(rows))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

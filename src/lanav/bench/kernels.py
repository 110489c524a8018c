"""Kernel benchmark: forward + backward time of the gated delta rule forms on identical inputs (CPU or CUDA).

Rows (``run_kernel_bench``): lanav chunked kernel, lanav token recurrence, fla's ``naive_recurrent_gated_delta_rule``
and ``naive_chunk_gated_delta_rule`` (plain PyTorch references; skipped with a note where fla does not import).
Each row: best of ``repeats`` wall-clock times (ms) of forward + backward of sum(o * w) + sum(S * w_s), and the ratio
of that row's time to ours (``x_vs_ours`` > 1 means slower than our chunked kernel). Prints nothing; the CLI
(``lanav bench backbones``) formats it.
"""

from __future__ import annotations

import time
from typing import Callable

import torch
import torch.nn.functional as F

from lanav.ops import chunk_gated_delta_rule, fused_recurrent_gated_delta_rule


def _inputs(B, T, H, K, V, device, dtype, seed=0):
    gen = torch.Generator().manual_seed(seed)
    q = torch.randn(B, T, H, K, generator=gen)
    k = F.normalize(torch.randn(B, T, H, K, generator=gen), dim=-1)
    v = torch.randn(B, T, H, V, generator=gen)
    g = F.logsigmoid(torch.randn(B, T, H, generator=gen)) / 4
    beta = torch.rand(B, T, H, generator=gen).clamp(0.05, 0.95)
    h0 = torch.randn(B, H, K, V, generator=gen) * 0.1
    return [x.to(device=device, dtype=dtype) for x in (q, k, v, g, beta)] + [h0.to(device)]


def _time(fn: Callable, args, repeats: int, device) -> float:
    def once():
        leaves = [a.detach().clone().requires_grad_(True) for a in args]
        o, s = fn(*leaves)
        (o.float().sum() + s.float().sum()).backward()
    once()  # warm-up
    best = float("inf")
    for _ in range(repeats):
        if device.type == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        once()
        if device.type == "cuda":
            torch.cuda.synchronize()
        best = min(best, time.perf_counter() - t0)
    return best * 1000.0


def _forms(chunk_size: int):
    forms = {
        "lanav chunk": lambda q, k, v, g, b, h0: chunk_gated_delta_rule(
            q, k, v, g, b, initial_state=h0, output_final_state=True, chunk_size=chunk_size),
        "lanav recurrent": lambda q, k, v, g, b, h0: fused_recurrent_gated_delta_rule(
            q, k, v, g, b, initial_state=h0, output_final_state=True),
    }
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
    ``progress`` (optional) is called with a short line after each form (the forms take seconds to minutes)."""
    device = torch.device(device)
    old_threads = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(threads)
    try:
        args = _inputs(B, T, H, K, V, device, dtype)
        forms, notes = _forms(chunk_size)
        rows = []
        for name, fn in forms.items():
            ms = _time(fn, args, repeats, device)
            rows.append({"form": name, "B": B, "T": T, "H": H, "K": K, "V": V, "dtype": str(dtype).replace("torch.", ""),
                         "device": device.type, "threads": torch.get_num_threads(), "chunk_size": chunk_size,
                         "ms": round(ms, 3)})
            if progress is not None:
                progress(f"[{len(rows)}/{len(forms)}] {name}: {ms:.1f} ms")
        ours = rows[0]["ms"]
        for r in rows:
            r["x_vs_ours"] = round(r["ms"] / ours, 2)
        for name, note in notes.items():
            rows.append({"form": name, "note": note})
        return rows
    finally:
        torch.set_num_threads(old_threads)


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
    """``python -m lanav.bench.kernels [--T 512 ...] [--json out.json]``: print the table, optionally write JSON."""
    import argparse
    import json
    import sys

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name, default in (("B", 8), ("T", 512), ("H", 4), ("K", 128), ("V", 128), ("repeats", 3), ("chunk-size", 64)):
        ap.add_argument(f"--{name}", type=int, default=default)
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads (default 1: single core)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--json", default=None, help="write the rows to this JSON file")
    a = ap.parse_args(argv)
    rows = run_kernel_bench(B=a.B, T=a.T, H=a.H, K=a.K, V=a.V, repeats=a.repeats, device=a.device,
                            chunk_size=a.chunk_size, threads=a.threads,
                            progress=lambda line: print(line, file=sys.stderr, flush=True))
    print(format_rows(rows))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

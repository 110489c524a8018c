"""GPU check (< 5 min on one GPU): ``python benchmarks/gpu_check.py [--json PATH]``.

Three sections, each a table row set and a JSON record:

1. ``kernels``: the gated delta rule (WSLA's and Gated DeltaNet's kernel) and the delta rule (DeltaNet,
   ``g=None``) with episode starts inside the rows and an initial state, at fp32 and bf16, paper sizes
   (B 4, T 500, 16 heads of 128 x 128). Forms on CUDA: fla's Triton chunk and fused-recurrent kernels
   reached through ``lanav.ops`` (episode starts packed as fla's varlen sequences) and our PyTorch chunk
   and recurrence (``set_force_torch``). Every form's output, final state and gradients (q, k, v, g,
   beta, initial state; loss = <o, W_o> + <S, W_S> with fixed random W) are compared with our token
   recurrence in float64 on the same (dtype-rounded) inputs; a form passes when its largest relative
   error is within ``TOLERANCES[dtype]``. Also reported: fla vs ours directly.
   On CPU (``--device cpu``) fla's Triton path cannot run; fla's plain-PyTorch
   ``naive_recurrent_gated_delta_rule``, run episode segment by episode segment, stands in for it, and our
   fused numba CPU kernel (``set_cpu_kernel("fused")``) is checked beside the PyTorch forms.
2. ``train``: one training step (forward, backward, Adam) of a paper-dimension WSLA policy core in bf16
   autocast: fused inputs 768 + 768 + 32 -> Linear to d = 512, the 4-layer WSLA backbone (l = 500),
   action and value heads, on one mini-batch (32 envs x 500 steps / 16 mini-batches = 2 x 500 tokens);
   steps/s, tokens/s and peak memory (CUDA: ``max_memory_allocated``).
3. ``siglip``: SigLIP's towers built from a random-weight ``transformers.SiglipConfig`` (ViT-B/16 at
   256 px, base text tower; nothing downloaded): lanav's ``SiglipImageEncoder`` on 32 OVON frames
   (360 x 640 uint8, resized by our preprocessing) and the text tower on 8 prompts of 64 tokens, in
   bf16; ms per batch, peak memory, output sizes, finite outputs.

``--device cpu --quick`` runs all three at small sizes on CPU (what the test suite runs). Without CUDA
and without ``--device cpu`` the script says so and exits 2. Exit 1 when a kernel form is outside its
tolerance or a check fails. ``--budget-s`` skips the sections that would start after the budget.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import torch
import torch.nn.functional as F
from torch import nn

# largest relative error (||x - ref|| / ||ref||) of any output, state or gradient, vs the float64 recurrence
TOLERANCES: dict[str, float] = {"float32": 5e-3, "bfloat16": 5e-2}
DTYPES: dict[str, torch.dtype] = {"float32": torch.float32, "bfloat16": torch.bfloat16}
GRAD_NAMES: tuple[str, ...] = ("q", "k", "v", "g", "beta", "h0")


@dataclass
class Sizes:
    B: int = 4
    T: int = 500
    H: int = 16
    K: int = 128
    V: int = 128
    start_prob: float = 0.01      # probability of an episode start at each token (plus row 1 at t = 0)
    # training step
    d_model: int = 512
    n_layers: int = 4
    context: int = 500
    minibatch_envs: int = 2       # 32 envs / 16 mini-batches
    train_steps: int = 10
    # SigLIP
    siglip: str = "base"          # "base": ViT-B/16 at 256 px; "tiny": a small config for CPU smoke runs
    images: int = 32
    frame_hw: tuple[int, int] = (360, 640)


QUICK = Sizes(B=2, T=40, H=2, K=16, V=16, start_prob=0.08, d_model=64, n_layers=1, context=32, minibatch_envs=2,
              train_steps=2, siglip="tiny", images=2, frame_hw=(36, 64))


# ----------------------------------------------------------------------------- pure helpers
def rel_err(a: torch.Tensor, ref: torch.Tensor) -> float:
    """||a - ref|| / ||ref|| in float64 (0 when both are zero; inf when ``a`` is not finite)."""
    a64, r64 = a.detach().double(), ref.detach().double()
    if a64.shape != r64.shape:
        raise ValueError(f"shapes differ: {tuple(a64.shape)} vs reference {tuple(r64.shape)}")
    if not torch.isfinite(a64).all():
        return float("inf")
    den = r64.norm().item()
    num = (a64 - r64).norm().item()
    return 0.0 if num == 0.0 else num / max(den, 1e-300)


def compare(result: dict[str, torch.Tensor], ref: dict[str, torch.Tensor]) -> dict[str, float]:
    """Relative error of every entry (o, S, d<name>) of ``result`` against ``ref``; ``result`` must have
    at least the output ``o`` and the state ``S`` (gradients are absent for forward-only forms)."""
    missing = ({"o", "S"} - set(result)) | (set(result) - set(ref))
    if missing:
        raise ValueError(f"cannot compare {sorted(missing)}: result has {sorted(result)}, reference {sorted(ref)}")
    return {name: rel_err(result[name], ref[name]) for name in result}


def within(errors: dict[str, float], dtype: str) -> bool:
    """All errors finite and at most ``TOLERANCES[dtype]``."""
    if dtype not in TOLERANCES:
        raise ValueError(f"no tolerance for dtype {dtype!r}; expected one of {sorted(TOLERANCES)}")
    return bool(errors) and all(e <= TOLERANCES[dtype] for e in errors.values())


def segments(starts_row: torch.Tensor) -> list[tuple[int, int]]:
    """[(t0, t1), ...]: the episode segments of one row of ``episode_start`` (bool [T]); a segment
    begins at t = 0 and at every start."""
    T = int(starts_row.shape[0])
    cuts = sorted({0, *(int(t) for t in torch.nonzero(starts_row).flatten().tolist())})
    return [(a, b) for a, b in zip(cuts, cuts[1:] + [T]) if b > a]


def table(rows: list[dict], cols: list[str]) -> str:
    def f(x):
        return f"{x:.2e}" if isinstance(x, float) and (x == 0 or abs(x) < 1e-2 or abs(x) >= 1e4) else \
            (f"{x:.3f}" if isinstance(x, float) else str(x))
    cells = [[f(r.get(c, "")) for c in cols] for r in rows]
    w = [max(len(c), *(len(x[i]) for x in cells)) if cells else len(c) for i, c in enumerate(cols)]
    line = lambda xs: "  ".join(x.ljust(w[i]) for i, x in enumerate(xs))  # noqa: E731
    return "\n".join([line(cols), line(["-" * n for n in w])] + [line(x) for x in cells])


# ----------------------------------------------------------------------------- 1. kernels
def kernel_inputs(s: Sizes, dtype: torch.dtype, device: str, gated: bool, seed: int = 0) -> dict[str, torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    B, T, H, K, V = s.B, s.T, s.H, s.K, s.V
    x = {"q": torch.randn(B, T, H, K, generator=gen),
         "k": F.normalize(torch.randn(B, T, H, K, generator=gen), dim=-1),
         "v": torch.randn(B, T, H, V, generator=gen),
         "g": F.logsigmoid(torch.randn(B, T, H, generator=gen) + 3.0) if gated else None,
         "beta": torch.rand(B, T, H, generator=gen).clamp(0.05, 0.95),
         "h0": torch.randn(B, H, K, V, generator=gen) * 0.1}
    starts = torch.rand(B, T, generator=gen) < s.start_prob
    starts[min(1, B - 1), 0] = True
    out = {k: (None if t is None else t.to(device=device, dtype=dtype if k != "h0" else torch.float32))
           for k, t in x.items()}
    out["episode_start"] = starts.to(device)
    out["w_o"] = torch.randn(B, T, H, V, generator=gen).to(device)
    out["w_s"] = torch.randn(B, H, K, V, generator=gen).to(device)
    return out


def run_form(fn: Callable, x: dict, dtype: torch.dtype | None = None, backward: bool = True) -> dict[str, torch.Tensor]:
    """o, S and (``backward``) the gradients of <o, W_o> + <S, W_S> for one kernel form. ``dtype``: cast
    the leaves to it first (float64 for the reference)."""
    leaves = {}
    for name in GRAD_NAMES:
        t = x[name]
        if t is not None:
            t = t.detach().clone()
            if dtype is not None:
                t = t.to(dtype)
            leaves[name] = t.requires_grad_(backward)
    o, S = fn(leaves["q"], leaves["k"], leaves["v"], leaves.get("g"), leaves["beta"], leaves["h0"], x["episode_start"])
    out = {"o": o.detach(), "S": S.detach()}
    if backward:
        loss = (o.double() * x["w_o"].double()).sum() + (S.double() * x["w_s"].double()).sum()
        loss.backward()
        out.update({f"d{n}": t.grad for n, t in leaves.items()})
    return out


def _lanav(name: str, force_torch: bool, expect_backend: str | None = None) -> Callable:
    import lanav.ops as ops
    from lanav.ops import backend

    op = getattr(ops, name)

    def fn(q, k, v, g, beta, h0, es):
        ops.set_force_torch(force_torch)
        try:
            o, S = op(q, k, v, g, beta, initial_state=h0, output_final_state=True, episode_start=es)
        finally:
            ops.set_force_torch(False)
        if expect_backend is not None and backend.last_backend() != expect_backend:
            raise RuntimeError(f"{name} ran on {backend.last_backend()!r}, expected {expect_backend!r}")
        return o, S
    return fn


def fla_naive_segments(q, k, v, g, beta, h0, es):
    """fla's plain-PyTorch recurrence, run on each episode segment of each row alone (the state is zero
    at a start; a row's first segment starts from its initial state unless the row starts at t = 0)."""
    from fla.ops.gated_delta_rule.naive import naive_recurrent_gated_delta_rule

    B, T, H, _ = q.shape
    g = torch.zeros(B, T, H, dtype=q.dtype, device=q.device) if g is None else g
    rows_o, rows_s = [], []
    for b in range(B):
        outs, S = [], None
        for t0, t1 in segments(es[b]):
            init = h0[b:b + 1] if (t0 == 0 and not bool(es[b, 0])) else torch.zeros_like(h0[b:b + 1])
            sl = lambda x: x[b:b + 1, t0:t1]  # noqa: E731
            o, S = naive_recurrent_gated_delta_rule(sl(q), sl(k), sl(v), sl(beta), sl(g), initial_state=init,
                                                    output_final_state=True)
            outs.append(o)
        rows_o.append(torch.cat(outs, 1))
        rows_s.append(S)
    return torch.cat(rows_o).to(q.dtype), torch.cat(rows_s)


def kernel_forms(device: str) -> dict[str, tuple[Callable, bool]]:
    """form name -> (function, whether it has a backward). fla's fused recurrent kernel has none (its
    backward raises NotImplementedError): it is checked forward only."""
    from lanav.ops import backend

    forms = {"lanav chunk (torch)": (_lanav("chunk_gated_delta_rule", True, backend.TORCH), True),
             "lanav recurrent (torch)": (_lanav("fused_recurrent_gated_delta_rule", True, backend.TORCH), True)}
    if device == "cuda":
        forms["fla chunk (triton)"] = (_lanav("chunk_gated_delta_rule", False, backend.FLA), True)
        forms["fla recurrent (triton)"] = (_lanav("fused_recurrent_gated_delta_rule", False, backend.FLA), False)
    else:
        forms["lanav cpu-fused (numba)"] = (_cpu_fused(), True)
        forms["fla naive recurrent (segments)"] = (fla_naive_segments, True)
    return forms


def _cpu_fused() -> Callable:
    """``chunk_gated_delta_rule`` on the fused numba CPU kernel (``lanav.ops.set_cpu_kernel("fused")``)."""
    import lanav.ops as ops
    from lanav.ops import backend

    def fn(q, k, v, g, beta, h0, es):
        with backend.using_cpu_kernel("fused"):
            o, S = ops.chunk_gated_delta_rule(q, k, v, g, beta, initial_state=h0, output_final_state=True,
                                              episode_start=es)
        if backend.last_backend() != backend.CPU_FUSED:
            raise RuntimeError(f"chunk_gated_delta_rule ran on {backend.last_backend()!r}, "
                               f"expected {backend.CPU_FUSED!r}")
        return o, S
    return fn


def check_kernels(s: Sizes, device: str, log=print) -> list[dict]:
    rows = []
    reference = _lanav("fused_recurrent_gated_delta_rule", True)
    for gated in (True, False):
        for dname, dtype in DTYPES.items():
            x = kernel_inputs(s, dtype, device, gated)
            ref = run_form(reference, x, torch.float64)
            results = {}
            for form, (fn, has_backward) in kernel_forms(device).items():
                row = {"kernel": "gated_delta_rule" if gated else "delta_rule", "dtype": dname, "form": form,
                       "checked": "fwd+bwd" if has_backward else "fwd"}
                t0 = time.perf_counter()
                try:
                    res = run_form(fn, x, backward=has_backward)
                    if device == "cuda":
                        torch.cuda.synchronize()
                    row["seconds"] = time.perf_counter() - t0
                    err = compare(res, ref)
                    results[form] = res
                    row.update({f"err_{k}": v for k, v in err.items()})
                    row["max_err"] = max(err.values())
                    row["tol"] = TOLERANCES[dname]
                    row["pass"] = within(err, dname)
                except Exception as e:  # a form that cannot run is a failed check, reported with its reason
                    row.update({"pass": False, "error": f"{type(e).__name__}: {e}"[:300]})
                rows.append(row)
                log(f"  kernels: {row['kernel']} {dname} {form}: "
                    + (f"max rel err {row['max_err']:.2e} (tol {row['tol']:.0e})" if "max_err" in row else row["error"]))
            fla = [f for f in results if f.startswith("fla")]
            for f in fla:     # fla vs ours, same dtype, directly
                mine = "lanav chunk (torch)" if "chunk" in f else "lanav recurrent (torch)"
                if mine in results:
                    err = compare(results[f], {k: v for k, v in results[mine].items() if k in results[f]})
                    rows.append({"kernel": rows[-1]["kernel"], "dtype": dname, "form": f"{f} vs {mine}",
                                 "max_err": max(err.values()), "info": "not a pass/fail check"})
    return rows


# ----------------------------------------------------------------------------- 2. training step
class PolicyCore(nn.Module):
    """The trainable part of the paper's policy: fusion Linear(768 + 768 + 32 -> d), backbone, heads."""

    def __init__(self, d_model: int, n_layers: int, context: int, in_dim: int = 768 + 768 + 32, n_actions: int = 6):
        super().__init__()
        from lanav.backbones import registry

        self.fuse = nn.Linear(in_dim, d_model)
        self.backbone = registry.build("wsla", d_model, n_layers, context_length=context)
        self.actor = nn.Linear(d_model, n_actions)
        self.critic = nn.Linear(d_model, 1)

    def forward(self, x, episode_start):
        y, _ = self.backbone(self.fuse(x), None, episode_start)
        return self.actor(y), self.critic(y).squeeze(-1)


def check_train_step(s: Sizes, device: str, log=print) -> list[dict]:
    torch.manual_seed(0)
    model = PolicyCore(s.d_model, s.n_layers, s.context).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=2.5e-4, eps=1e-5)
    B, T = s.minibatch_envs, s.context
    x = torch.randn(B, T, 768 + 768 + 32, device=device)
    es = torch.rand(B, T, device=device) < 0.01
    es[:, 0] = True
    actions = torch.randint(0, 6, (B, T), device=device)
    returns = torch.randn(B, T, device=device)

    def step():
        with torch.autocast(device_type=device, dtype=torch.bfloat16):
            logits, value = model(x, es)
            loss = F.cross_entropy(logits.float().flatten(0, 1), actions.flatten()) + \
                0.5 * F.mse_loss(value.float(), returns)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(model.parameters(), 0.2)
        opt.step()
        return loss.detach()

    for _ in range(2):   # warm-up (kernel compilation, allocator)
        step()
    if device == "cuda":
        torch.cuda.synchronize()
        torch.cuda.reset_peak_memory_stats()
    t0 = time.perf_counter()
    losses = [step() for _ in range(s.train_steps)]
    if device == "cuda":
        torch.cuda.synchronize()
    dt = time.perf_counter() - t0
    finite = all(torch.isfinite(v).item() for v in losses) and all(
        torch.isfinite(p.grad).all().item() for p in model.parameters() if p.grad is not None)
    row = {"check": f"wsla d{s.d_model} L{s.n_layers} train step (bf16 autocast)", "batch": f"{B} x {T}",
           "params_M": sum(p.numel() for p in model.parameters()) / 1e6, "steps_per_s": s.train_steps / dt,
           "tokens_per_s": s.train_steps * B * T / dt, "peak_mem_gib": _peak_gib(device), "loss": float(losses[-1]),
           "pass": bool(finite), "peak_mem_kind": _peak_kind(device)}
    log(f"  train: {row['steps_per_s']:.2f} steps/s, peak {row['peak_mem_gib']:.2f} GiB, loss {row['loss']:.3f}")
    return [row]


def _peak_gib(device: str) -> float:
    if device == "cuda":
        return torch.cuda.max_memory_allocated() / 2 ** 30
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 20   # KiB on Linux


def _peak_kind(device: str) -> str:
    return "cuda max_memory_allocated" if device == "cuda" else "process ru_maxrss (whole process)"


# ----------------------------------------------------------------------------- 3. SigLIP towers
def siglip_config(kind: str):
    from transformers import SiglipConfig

    if kind == "base":   # ViT-B/16 at 256 px (timm vit_base_patch16_siglip_256) and the base text tower
        vision = dict(image_size=256, patch_size=16, hidden_size=768, intermediate_size=3072, num_hidden_layers=12,
                      num_attention_heads=12)
        text = dict(hidden_size=768, intermediate_size=3072, num_hidden_layers=12, num_attention_heads=12,
                    max_position_embeddings=64, vocab_size=32000)
    elif kind == "tiny":
        vision = dict(image_size=32, patch_size=16, hidden_size=64, intermediate_size=128, num_hidden_layers=2,
                      num_attention_heads=2)
        text = dict(hidden_size=64, intermediate_size=128, num_hidden_layers=2, num_attention_heads=2,
                    max_position_embeddings=64, vocab_size=1000)
    else:
        raise ValueError(f"unknown SigLIP config {kind!r}; expected 'base' or 'tiny'")
    return SiglipConfig(vision_config=vision, text_config=text)


def check_siglip(s: Sizes, device: str, log=print) -> list[dict]:
    from transformers import SiglipModel

    from lanav.encoders.siglip import SiglipBundle, SiglipImageEncoder

    cfg = siglip_config(s.siglip)
    torch.manual_seed(0)
    dtype = torch.bfloat16
    model = SiglipModel(cfg).to(device=device, dtype=dtype).eval()
    size = int(cfg.vision_config.image_size)
    bundle = SiglipBundle(path=Path(f"<random {s.siglip} config>"), model=model, tokenizer=None,
                          image_size=(size, size), image_mean=(0.5, 0.5, 0.5), image_std=(0.5, 0.5, 0.5),
                          resample="bicubic", do_resize=True, do_normalize=True, text_max_length=64)
    enc = SiglipImageEncoder(bundle, batch_size=s.images)
    rgb = torch.randint(0, 256, (s.images, *s.frame_hw, 3), dtype=torch.uint8, device=device)
    ids = torch.randint(0, int(cfg.text_config.vocab_size), (8, 64), device=device)
    rows = []
    for name, run, n in (("image tower (lanav SiglipImageEncoder)", lambda: enc(rgb), s.images),
                         ("text tower", lambda: _text(model, ids), ids.shape[0])):
        run()
        if device == "cuda":
            torch.cuda.synchronize()
            torch.cuda.reset_peak_memory_stats()
        t0 = time.perf_counter()
        out = run()
        if device == "cuda":
            torch.cuda.synchronize()
        dt = time.perf_counter() - t0
        row = {"check": f"siglip {s.siglip} {name} (bf16, random weights)", "batch": n, "ms": dt * 1e3,
               "per_s": n / dt, "out_dim": int(out.shape[-1]), "peak_mem_gib": _peak_gib(device),
               "pass": bool(torch.isfinite(out.float()).all().item()) and out.shape[0] == n,
               "peak_mem_kind": _peak_kind(device)}
        rows.append(row)
        log(f"  siglip: {name}: {row['ms']:.1f} ms for {n}, out {row['out_dim']}")
    return rows


def _text(model, ids):
    with torch.inference_mode():
        return model.text_model(input_ids=ids).pooler_output.float().clone()


# ----------------------------------------------------------------------------- driver
def machine() -> dict:
    info = {"python": platform.python_version(), "torch": torch.__version__, "platform": platform.platform()}
    for mod in ("fla", "triton", "transformers"):
        try:
            info[mod] = __import__(mod).__version__
        except Exception as e:
            info[mod] = f"not importable ({type(e).__name__})"
    if torch.cuda.is_available():
        info["gpu"] = torch.cuda.get_device_name(0)
    for key, cmd in (("cpu", "lscpu | grep 'Model name'"), ("load", "uptime")):
        try:
            info[key] = subprocess.run(cmd, shell=True, capture_output=True, text=True, timeout=5).stdout.strip()
        except Exception:
            info[key] = "unknown"
    return info


SECTIONS: dict[str, Callable] = {"kernels": check_kernels, "train": check_train_step, "siglip": check_siglip}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--device", choices=["cuda", "cpu"], default="cuda")
    p.add_argument("--quick", action="store_true", help="small sizes (the CPU smoke run)")
    p.add_argument("--sections", default=",".join(SECTIONS), help=f"comma list of {list(SECTIONS)}")
    p.add_argument("--budget-s", type=float, default=280.0, help="skip sections that would start after this")
    p.add_argument("--json", default="out/gpu_check.json")
    a = p.parse_args(argv)
    sections = [x for x in a.sections.split(",") if x]
    bad = [x for x in sections if x not in SECTIONS]
    if bad:
        p.error(f"unknown section(s) {bad}; expected some of {list(SECTIONS)}")
    if a.device == "cuda" and not torch.cuda.is_available():
        print("gpu_check: no CUDA device here (torch.cuda.is_available() is False). Run it on a GPU machine, or "
              "`python benchmarks/gpu_check.py --device cpu --quick` for the parts a CPU can check.", file=sys.stderr)
        return 2
    sizes = QUICK if a.quick else Sizes()
    t_start = time.perf_counter()
    report = {"machine": machine(), "device": a.device, "quick": a.quick, "sizes": asdict(sizes),
              "tolerances": TOLERANCES, "sections": {}}
    ok = True
    for name in sections:
        if time.perf_counter() - t_start > a.budget_s:
            report["sections"][name] = {"skipped": f"budget of {a.budget_s} s spent"}
            ok = False
            continue
        print(f"gpu_check: {name} ...", flush=True)
        t0 = time.perf_counter()
        rows = SECTIONS[name](sizes, a.device)
        report["sections"][name] = {"rows": rows, "seconds": time.perf_counter() - t0}
        ok &= all(r.get("pass", True) for r in rows)
    report["seconds"] = time.perf_counter() - t_start
    report["pass"] = ok
    for name, sec in report["sections"].items():
        print(f"\n== {name} ({sec.get('seconds', 0):.1f} s)")
        if "skipped" in sec:
            print(sec["skipped"])
            continue
        rows = sec["rows"]
        cols = list(dict.fromkeys(c for r in rows for c in r if not c.startswith("err_") and c != "peak_mem_kind"))
        print(table(rows, cols))
    out = Path(a.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=1, default=str))
    print(f"\ngpu_check: {'PASS' if ok else 'FAIL'} in {report['seconds']:.1f} s; wrote {out}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

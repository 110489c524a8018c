"""Which implementation ran last, and the lazy, optional import of fla's Triton kernels.

``last_backend()`` returns "lanav-torch" (our plain-PyTorch chunked / recurrent forms), "lanav-cpu-fused"
(our numba kernel of the gated delta rule, ``gated_delta_rule/cpu_fused.py``: CPU tensors with heads up to
``CPU_FUSED_MAX_HEAD``) or "fla-triton" (fla's GPU kernels, used only for CUDA tensors when ``fla`` imports).
Every dispatch also writes one debug line to the ``lanav.ops`` logger. ``set_cpu_kernel`` picks the CPU form
of ``chunk_gated_delta_rule`` ("auto", "torch", "fused"; tests compare the two).
"""

from __future__ import annotations

import logging
from contextlib import contextmanager
from functools import lru_cache

logger = logging.getLogger("lanav.ops")

TORCH = "lanav-torch"
CPU_FUSED = "lanav-cpu-fused"
FLA = "fla-triton"
# Head sizes (K and V) up to which "auto" runs the gated delta rule's training form on CPU in the fused numba
# kernel rather than the chunked PyTorch form. Forward + backward side by side, one thread, B 8, T 32, 16 heads
# (`lanav bench kernels --B 8 --T 32 --H 16 --K 16 --V 16`, then K = V = 32 / 64 / 128; AMD EPYC, loaded;
# benchmarks/results/bench_kernels_cpu_fused.json): K = 16 (the cpu preset's WSLA sub-heads) 2.9x faster, 32 1.6x,
# 64 1.1x; at 128 (the paper's heads) the chunked form is 1.7x faster (its batched matmuls win there).
CPU_FUSED_MAX_HEAD = 64
CPU_KERNELS = ("auto", "torch", "fused")

_last: dict[str, str | None] = {"backend": None, "op": None}


def record(op: str, backend: str) -> None:
    _last["backend"], _last["op"] = backend, op
    logger.debug("lanav.ops.%s ran on %s", op, backend)


def last_backend() -> str | None:
    """The backend of the most recent lanav.ops call ("lanav-torch" / "fla-triton"), None before any."""
    return _last["backend"]


def last_op() -> str | None:
    """The name of the most recent lanav.ops call."""
    return _last["op"]


@lru_cache(maxsize=1)
def fla_gated_delta_rule():
    """fla's (chunk, fused_recurrent) gated-delta-rule functions, or None where fla does not import."""
    try:
        from fla.ops.gated_delta_rule import chunk_gated_delta_rule, fused_recurrent_gated_delta_rule
    except Exception as err:  # ImportError, or Triton failing to initialise
        logger.debug("fla not usable (%s); lanav.ops uses its PyTorch kernels", err)
        return None
    return chunk_gated_delta_rule, fused_recurrent_gated_delta_rule


_force_torch = {"on": False}


def set_force_torch(on: bool) -> None:
    """Force our PyTorch kernels even on CUDA (for comparing against fla on the GPU), and on CPU the chunked
    PyTorch form over the fused numba kernel."""
    _force_torch["on"] = bool(on)


def use_fla(*tensors) -> bool:
    """True when all tensors are on CUDA, fla imports, and the torch path is not forced."""
    if _force_torch["on"] or not all(t is None or t.is_cuda for t in tensors):
        return False
    return fla_gated_delta_rule() is not None


_cpu_kernel = {"mode": "auto"}


def set_cpu_kernel(mode: str) -> None:
    """The CPU form of ``chunk_gated_delta_rule``: "auto" (fused for heads up to ``CPU_FUSED_MAX_HEAD``, else the
    chunked PyTorch form), "torch" (always the chunked form) or "fused" (always the numba kernel)."""
    if mode not in CPU_KERNELS:
        raise ValueError(f"cpu kernel must be one of {CPU_KERNELS}, got {mode!r}")
    _cpu_kernel["mode"] = mode


def cpu_kernel() -> str:
    return _cpu_kernel["mode"]


@contextmanager
def using_cpu_kernel(mode: str):
    """``with using_cpu_kernel("fused"): ...``: ``set_cpu_kernel(mode)`` inside the block, the previous mode after."""
    old = _cpu_kernel["mode"]
    set_cpu_kernel(mode)
    try:
        yield
    finally:
        _cpu_kernel["mode"] = old


def use_cpu_fused(q, v, memory_lean: bool = True) -> bool:
    """True where ``chunk_gated_delta_rule`` runs the fused numba kernel: CPU tensors, ``set_force_torch`` off, and
    the mode ("fused"; "auto": heads K, V <= CPU_FUSED_MAX_HEAD and the memory-lean form asked for)."""
    mode = _cpu_kernel["mode"]
    if mode == "torch" or _force_torch["on"] or q.device.type != "cpu":
        return False
    if mode == "fused":
        return True
    return bool(memory_lean) and max(q.shape[-1], v.shape[-1]) <= CPU_FUSED_MAX_HEAD

"""Which implementation ran last, and the lazy, optional import of fla's Triton kernels.

``last_backend()`` returns "lanav-torch" (our plain-PyTorch chunked / recurrent forms) or "fla-triton"
(fla's GPU kernels, used only for CUDA tensors when ``fla`` imports). Every dispatch also writes one
debug line to the ``lanav.ops`` logger.
"""

from __future__ import annotations

import logging
from functools import lru_cache

logger = logging.getLogger("lanav.ops")

TORCH = "lanav-torch"
FLA = "fla-triton"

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
    """Force our PyTorch kernels even on CUDA (for comparing against fla on the GPU)."""
    _force_torch["on"] = bool(on)


def use_fla(*tensors) -> bool:
    """True when all tensors are on CUDA, fla imports, and the torch path is not forced."""
    if _force_torch["on"] or not all(t is None or t.is_cuda for t in tensors):
        return False
    return fla_gated_delta_rule() is not None

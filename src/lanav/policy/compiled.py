"""The acting step through ``torch.compile``: ``LANavPolicy.act_core`` fused into a few generated kernels.

    core = CompiledActCore(policy)
    out = policy.act(inputs, state, start, core=core)     # the same ActOutput as policy.act(inputs, state, start)

Acting at the cpu preset's size (d = 64, 2 layers, 32 rows) is bound by the per-op cost of its ~200 small ops,
not by arithmetic; inductor fuses the elementwise ones into a few C++ loops around the matmuls (measured on a
2-core AMD EPYC, one thread, WSLA: embed + step + heads 5.66 -> 2.70 ms; README "Issue 11 part 3, the compiled
acting step"). What is compiled is the deterministic part only (embedding, ``backbone.step``, heads, log-softmax):
the check of prev_action's values stays in ``act``, the backbone's checks of shapes and dtypes become the
graph's guards, and the sampling (torch's RNG stream) stays eager. The compiled graph reads the
parameters on every call, so optimiser steps and ``load_state_dict`` need no recompile; it is compiled for one
batch size and dtype (``dynamic=False``: the training collector's fixed number of envs) and recompiles, by
torch's own guards, when those change.

The results equal the eager step's to float rounding (tested at 1e-5 in float32 and 1e-12 in float64), not
bit for bit: a seeded run acts slightly differently with and without it (config ``rollout.compile_act``).

Compiling needs a C++ compiler (inductor's CPU backend). Where the first call fails to compile, the core
says why once (a warning naming the error and the config key), records it (``status`` "eager", ``error``)
and runs ``act_core`` eagerly from then on. A call that fails eagerly as well (bad input: a state of another
backbone, say) raises eager acting's own error and changes nothing.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import torch


class CompiledActCore:
    """``policy.act_core`` compiled on first call; see the module docstring.

    Attributes: ``status`` "pending" (not called yet), "compiled" or "eager" (compiling failed);
    ``compile_seconds`` (the first call's time, compile included); ``error`` (why it fell back, or None).
    """

    def __init__(self, policy: Any):
        self.policy = policy
        self.status = "pending"
        self.compile_seconds = 0.0
        self.error: str | None = None
        self._fn = torch.compile(policy.act_core, dynamic=False)

    def __call__(self, inputs, state, episode_start):
        if self.status == "compiled":
            return self._fn(inputs, state, episode_start)
        if self.status == "eager":
            return self.policy.act_core(inputs, state, episode_start)
        t0 = time.perf_counter()
        try:
            out = self._fn(inputs, state, episode_start)
        except Exception as e:  # inductor / dynamo raise many types; eager acting below re-raises real errors
            out = self.policy.act_core(inputs, state, episode_start)
            self.status, self.error = "eager", f"{type(e).__name__}: {(str(e).strip().splitlines() or [''])[0][:300]}"
            warnings.warn(f"the compiled acting step failed to compile ({self.error}); acting eagerly instead "
                          "(the same math, per-op slower; rollout.compile_act=false skips the attempt)",
                          RuntimeWarning, stacklevel=2)
            return out
        self.status, self.compile_seconds = "compiled", time.perf_counter() - t0
        return out

    def summary(self) -> dict:
        return {"status": self.status, "compile_seconds": round(self.compile_seconds, 3), "error": self.error}


__all__ = ["CompiledActCore"]

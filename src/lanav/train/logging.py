"""Training logs: TensorBoard scalars, a JSONL file (one record per log call) and a progress line
with steps/s and ETA. Only rank 0 writes; other ranks get a logger that does nothing.

    log = TrainLogger(out_dir, total_steps, enabled=ctx.is_main)
    log.scalars("train", step, {"sr": 0.3, "loss": 1.2})   # -> tb "train/sr", jsonl {"tag": "train", ...}
    log.progress(step, "dagger", extra="SR 0.31")            # one line: step/total, steps/s, ETA
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path


def _fmt_time(s: float) -> str:
    if s != s or s == float("inf"):
        return "?"
    s = int(s)
    return f"{s // 3600:d}:{s % 3600 // 60:02d}:{s % 60:02d}"


class TrainLogger:
    def __init__(self, out_dir: str | Path, total_steps: int, enabled: bool = True, tensorboard: bool = True,
                 stream=None, min_interval_s: float = 2.0):
        self.enabled = enabled
        self.total_steps = total_steps
        self.stream = stream or sys.stdout
        self.t_start = time.perf_counter()
        self.step_start = 0
        self.min_interval_s = min_interval_s
        self._last_print = -float("inf")
        self.tb = None
        self.jsonl = None
        if not enabled:
            return
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        self.jsonl = open(out / "log.jsonl", "a", encoding="utf-8")
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(out / "tb"))

    def start_clock(self, step: int) -> None:
        """Steps/s and ETA count from here (a resumed run restarts the clock at its step)."""
        self.t_start = time.perf_counter()
        self.step_start = step

    def steps_per_second(self, step: int) -> float:
        dt = time.perf_counter() - self.t_start
        return (step - self.step_start) / dt if dt > 0 else 0.0

    def scalars(self, tag: str, step: int, values: dict[str, float]) -> None:
        if not self.enabled:
            return
        for k, v in values.items():
            if self.tb is not None:
                self.tb.add_scalar(f"{tag}/{k}", float(v), step)
        rec = {"tag": tag, "step": int(step), "time": round(time.time(), 3)}
        rec.update({k: float(v) for k, v in values.items()})
        self.jsonl.write(json.dumps(rec) + "\n")
        self.jsonl.flush()

    def progress(self, step: int, stage: str, extra: str = "", force: bool = False) -> None:
        """One progress line, at most every ``min_interval_s`` seconds (``force`` or the last step: always)."""
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and step < self.total_steps and now - self._last_print < self.min_interval_s:
            return
        self._last_print = now
        sps = self.steps_per_second(step)
        eta = (self.total_steps - step) / sps if sps > 0 else float("inf")
        frac = min(1.0, step / max(1, self.total_steps))
        bar = "#" * int(20 * frac) + "-" * (20 - int(20 * frac))
        print(f"[{stage}] [{bar}] {step}/{self.total_steps} steps  {sps:.0f} steps/s  ETA {_fmt_time(eta)}  {extra}",
              file=self.stream, flush=True)

    def info(self, msg: str) -> None:
        if self.enabled:
            print(msg, file=self.stream, flush=True)

    def close(self) -> None:
        if self.tb is not None:
            self.tb.close()
        if self.jsonl is not None:
            self.jsonl.close()

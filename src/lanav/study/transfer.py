"""Transfer to the second home distribution ("hssd" style), zero-shot and after fine-tuning.

Zero-shot: a policy trained on the default homes is evaluated on the hssd-style dataset's validation
split(s) unchanged. Fine-tuning: training goes on from the checkpoint on the hssd-style training split,
by default in the checkpoint's own last stage (for the two-stage recipe PPO, with its reward, lr
schedule and frozen modules: the paper's "60M-step HSSD fine-tuning", as
``configs/habitat/hssd_finetune.yaml`` runs it in habitat), the first stage's ``init_from`` set to the
checkpoint and the optimiser fresh, as a new stage's; then the fine-tuned checkpoint is evaluated on the
same hssd episodes. DAgger on a PPO checkpoint (``stages=("dagger",)``) is possible but was measured to
undo the PPO stage (README, "The study": 30 % -> 1 % SR after 20k steps).
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any, Callable, Sequence

from lanav.config import apply_overrides, validate_config
from lanav.eval.checkpoint import resolve_checkpoint
from lanav.eval.loading import load_config as checkpoint_config
from lanav.train.trainer import Trainer


DONE_FILE = "finetune_done.json"     # in a fine-tune's folder once it finished: what it ran


def finetune_record(out_dir: str | Path) -> dict | None:
    """A finished fine-tune's record {"from", "steps", "stages", "style"} (None: not finished)."""
    done = Path(out_dir) / DONE_FILE
    return json.loads(done.read_text()) if done.exists() else None


def finetune_config(base_cfg: Any, checkpoint: str | Path, out_dir: str | Path, steps: int,
                    stages: Sequence[str] | None = None, style: str = "hssd", seed: int | None = None,
                    dataset_root: str | None = None) -> Any:
    """The fine-tuning run's config: the checkpoint's own config ``base_cfg`` on ``style`` homes with
    ``steps`` env steps in each of ``stages`` (None: the checkpoint's last stage), the first of them
    starting from ``checkpoint``. ConfigError when the result is not a valid config."""
    if int(steps) < 1:
        raise ValueError(f"fine-tuning steps must be >= 1, got {steps}")
    stages = list(stages) if stages is not None else [base_cfg.stages[-1]]
    cfg = copy.deepcopy(base_cfg)
    cfg.data.style = style
    cfg.data.root = dataset_root        # None: the embedded default dataset of ``style``
    cfg.stages = stages
    for s in stages:
        getattr(cfg, s).total_steps = int(steps)
        getattr(cfg, s).init_from = None
    getattr(cfg, stages[0]).init_from = str(checkpoint)
    cfg.eval.interval_steps = 0
    cfg.out_dir = str(out_dir)
    if seed is not None:
        cfg.seed = int(seed)
    return validate_config(cfg)     # e.g. a budget shorter than the PPO schedule's warm-up: an error naming the key


def finetune(checkpoint: str | Path, out_dir: str | Path, steps: int, stages: Sequence[str] | None = None,
             style: str = "hssd", overrides: Sequence[str] = (), make_env: Callable | None = None,
             dataset_root: str | None = None) -> Path:
    """Fine-tune ``checkpoint`` on ``style`` homes (see the module docstring); returns the new run's
    checkpoint root. Resumable; a finished fine-tune is returned as it is."""
    out_dir = Path(out_dir)
    root = out_dir / "checkpoints"
    if finetune_record(out_dir) is not None:
        return root
    src = resolve_checkpoint(checkpoint)
    cfg = finetune_config(checkpoint_config(src), src, out_dir, steps, stages, style, dataset_root=dataset_root)
    if overrides:
        cfg = apply_overrides(cfg, list(overrides))
    kw = {"make_env": make_env} if make_env is not None else {}
    trainer = Trainer(cfg, out_dir=out_dir, **kw)
    try:
        trainer.run(resume=(root / "latest.json").exists())
    finally:
        trainer.close()
    (out_dir / DONE_FILE).write_text(json.dumps({"from": str(src), "steps": steps, "stages": cfg.stages, "style": style}))
    return root

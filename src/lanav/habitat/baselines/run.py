"""Run habitat-baselines' own trainers (``ppo``, ``ddppo``, ``ver``) on a LANav habitat-baselines config.

    lanav habitat baselines configs/habitat/baselines_embedded.yaml habitat_baselines.trainer_name=ver
    python -m lanav.habitat.baselines.run CONFIG [KEY=VALUE ...]

What this adds to ``python -m habitat_baselines.run``:

* the registrations (:mod:`lanav.habitat.baselines.register`) in this process and - through
  ``multiprocessing.set_forkserver_preload`` - in every env / inference worker habitat-baselines
  starts (habitat's ``VectorEnv`` and VER's workers are forkserver processes that would otherwise not
  know ``LANavEmbeddedSim-v0``, ``LANavOVON-v1`` or the goal sensor);
* the config is a file path (habitat-baselines' wheel ships no experiment YAMLs; ours are composed with
  its structured configs, see configs/habitat/baselines_embedded.yaml);
* the goal-embedding cache (``habitat.task.lab_sensors.clip_objectgoal_sensor.cache``), when the file
  does not exist, is written from the LANav model's own text encoder for every goal text of the
  config's split, so the vectors are the ones the policy was built for.
"""

from __future__ import annotations

import multiprocessing
import sys
from pathlib import Path
from typing import Sequence

REGISTER = "lanav.habitat.baselines.register"


def load(config_path: str, overrides: Sequence[str] = ()):
    """habitat-baselines' composed config of ``config_path`` (a YAML file) with ``overrides``."""
    from habitat_baselines.config.default import get_config

    p = Path(config_path)
    if not p.is_file():
        raise FileNotFoundError(f"habitat-baselines config {config_path!r} does not exist")
    return get_config(str(p.resolve()), list(overrides))


def ensure_goal_cache(config) -> Path | None:
    """Write the goal sensor's cache from the LANav model's text encoder if the file is missing; returns its path."""
    sensors = config.habitat.task.lab_sensors
    if "clip_objectgoal_sensor" not in sensors:
        return None
    path = Path(str(sensors.clip_objectgoal_sensor.cache))
    if path.exists():
        return path
    from lanav.encoders import CachedTextEncoder, build_text_encoder
    from lanav.habitat.baselines.policy import lanav_model_config
    from lanav.habitat.dataset import dataset_root
    from lanav.habitat.goal_cache import write_goal_cache
    from lanav.sim.dataset import EpisodeDataset

    d = config.habitat.dataset
    names = sorted({e.object_category for e in EpisodeDataset(dataset_root(str(d.data_path), str(d.split)),
                                                               str(d.split)).episodes})
    enc = CachedTextEncoder(build_text_encoder(lanav_model_config(config)))    # as LANavPolicy.text
    vecs = enc(names).detach().float().cpu().numpy()
    write_goal_cache(path, {n: vecs[i] for i, n in enumerate(names)})
    print(f"wrote {path}: {len(names)} goal texts x {vecs.shape[1]} (the model's text encoder)", flush=True)
    return path


def preload_in_workers(modules: Sequence[str] = (REGISTER,)) -> None:
    """Modules every forkserver worker imports first (must run before the first worker starts)."""
    multiprocessing.set_forkserver_preload(list(modules))


def train(config_path: str, overrides: Sequence[str] = (), preload: Sequence[str] = (REGISTER,)):
    """Register, load the config, write a missing goal cache, run the configured trainer's ``train()``;
    returns the trainer (its ``num_updates_done`` / ``num_steps_done``)."""
    import importlib

    for m in preload:
        importlib.import_module(m)
    from habitat_baselines.common.baseline_registry import baseline_registry

    config = load(config_path, overrides)
    ensure_goal_cache(config)
    preload_in_workers(preload)
    trainer_cls = baseline_registry.get_trainer(config.habitat_baselines.trainer_name)
    if trainer_cls is None:
        raise ValueError(f"habitat-baselines has no trainer {config.habitat_baselines.trainer_name!r}")
    import random

    import numpy as np
    import torch

    random.seed(config.habitat.seed)
    np.random.seed(config.habitat.seed)
    torch.manual_seed(config.habitat.seed)
    trainer = trainer_cls(config)
    _report_losses(trainer)
    trainer.train()
    return trainer


def _report_losses(trainer) -> None:
    """Print each update's losses (habitat-baselines sends them to tensorboard only) and keep them in
    ``trainer.lanav_losses``: wraps the trainer instance's ``_update_agent``, which returns them."""
    update = trainer._update_agent
    trainer.lanav_losses = []

    def update_and_report():
        losses = update()
        trainer.lanav_losses.append(dict(losses))
        keys = ("action_loss", "value_loss", "dist_entropy", "grad_norm")
        parts = "  ".join(f"{k} {losses[k]:.4f}" for k in keys if k in losses)
        print(f"lanav: {trainer.config.habitat_baselines.trainer_name} update {len(trainer.lanav_losses)}: {parts}",
              flush=True)
        return losses

    trainer._update_agent = update_and_report


def main(argv: Sequence[str] | None = None) -> int:
    """``CONFIG [KEY=VALUE ...] [--preload MODULE ...]``: ``--preload`` modules are imported before the
    registrations, here and in every worker (tests use it for their habitat-sim stand-ins)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if argv else 2
    preload, rest = [], []
    it = iter(argv)
    for a in it:
        if a == "--preload":
            preload.append(next(it, ""))
        else:
            rest.append(a)
    if not rest or "" in preload:
        raise ValueError(f"usage: CONFIG [KEY=VALUE ...] [--preload MODULE ...], got {argv}")
    t = train(rest[0], rest[1:], preload=(*preload, REGISTER))
    print(f"habitat-baselines {t.config.habitat_baselines.trainer_name}: {t.num_updates_done} updates, "
          f"{int(t.num_steps_done)} env steps", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

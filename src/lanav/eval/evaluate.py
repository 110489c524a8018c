"""Evaluate checkpoints on splits: the programmatic core of ``lanav eval`` (and of the study).

    res = evaluate_checkpoint("runs/wsla/checkpoints", EvalOptions(num_episodes=100), out_dir="eval_out")
    res.summaries["val_seen"].sr, res.avg, res.bins

Per checkpoint and settings, files go to ``out_dir/<label>/<tag>/``: ``<split>.jsonl`` (one record per
episode, appended as it ends: the resume log), ``settings.json`` (what produced them; a resume with
other settings is refused) and ``summary.json``. ``tag`` encodes the settings that change results
(action selection, l_test and its mode, dataset style, episode cap, seed), so runs with different
settings never mix.
"""

from __future__ import annotations

import json
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from lanav.eval.context import PolicyActor
from lanav.eval.metrics import VAL_SPLITS, Summary, macro_average, summarize, summarize_bins
from lanav.eval.records import EpisodeRecord
from lanav.eval.runner import RunSettings, default_env_factory, run_split


@dataclass
class EvalOptions:
    splits: tuple[str, ...] = VAL_SPLITS
    num_episodes: int | None = None      # per split; None: the whole split
    num_envs: int = 8
    deterministic: bool = False          # sampled actions, as habitat-baselines evaluates (and our trainer)
    context_length: int | None = None    # l_test (see lanav.eval.context); None: as trained
    context_mode: str = "window"         # recurrent backbones: "window" (exact) or "reset"
    seed: int = 0
    dataset_root: str | None = None      # None: the data the checkpoint was trained on, in ``style``
    style: str = "default"
    sliding: bool | None = None          # None: OVON's eval (no sliding)
    max_steps: int | None = None         # None: the checkpoint's sim config (500)
    progress: bool = True
    fresh: bool = False                  # discard earlier per-episode files instead of resuming
    device: str = "cpu"
    record_paths: bool = False

    def tag(self) -> str:
        parts = ["det" if self.deterministic else f"sample{self.seed}",
                 f"l{self.context_length}" + ("" if self.context_length is None else f"{self.context_mode}"),
                 self.style if self.dataset_root is None else "data-" + _slug(Path(self.dataset_root).name)]
        parts.append("nall" if self.num_episodes is None else f"n{self.num_episodes}")
        if self.max_steps is not None:
            parts.append(f"T{self.max_steps}")
        if self.sliding:
            parts.append("slide")
        return "_".join(p.replace("None", "full") for p in parts)


@dataclass
class CheckpointEval:
    label: str
    path: str
    backbone: str
    summaries: dict[str, Summary]
    records: dict[str, list[EpisodeRecord]]
    avg: tuple[float, float] | None                  # macro average SR, SPL when all three val splits ran
    bins: dict[str, Summary]                         # distance bins over every evaluated episode
    out_dir: Path | None = None
    paths: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict:
        return {
            "label": self.label, "path": self.path, "backbone": self.backbone,
            "splits": {k: v.to_json() for k, v in self.summaries.items()},
            "avg": None if self.avg is None else {"sr": self.avg[0], "spl": self.avg[1]},
            "distance_bins": {k: v.to_json() for k, v in self.bins.items()},
        }


def _slug(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", s).strip("-") or "x"


def validate_splits(splits: Sequence[str]) -> tuple[str, ...]:
    from lanav.sim.types import SPLITS

    splits = tuple(s.strip() for s in splits if s.strip())
    if not splits:
        raise ValueError(f"no split given; known splits: {', '.join(SPLITS)}")
    bad = [s for s in splits if s not in SPLITS]
    if bad:
        raise ValueError(f"unknown split(s) {bad}; known splits: {', '.join(SPLITS)}")
    if len(set(splits)) != len(splits):
        raise ValueError(f"split listed twice in {list(splits)}")
    return splits


def open_split(split: str, root: str | None, style: str) -> Any:
    """The EpisodeDataset of a split (the embedded default of ``style`` when ``root`` is None)."""
    from lanav.sim.dataset import EpisodeDataset, default_dataset

    r = Path(root) if root is not None else default_dataset(style=style)
    ds = EpisodeDataset(r, split)
    if not ds.episodes:
        raise ValueError(f"split {split!r} of dataset {str(r)!r} has no episodes")
    return ds


def default_label(path: str | Path) -> str:
    """A readable name for a checkpoint path: its run folder (and checkpoint dir when given explicitly)."""
    p = Path(path).resolve()
    if p.name.startswith("ckpt-"):
        return _slug(f"{p.parent.parent.name}-{p.name}" if p.parent.name == "checkpoints" else f"{p.parent.name}-{p.name}")
    if p.name == "checkpoints":
        return _slug(p.parent.name)
    return _slug(p.name)


def _check_settings(d: Path, settings: dict, fresh: bool) -> None:
    f = d / "settings.json"
    if fresh and d.exists():
        for old in d.glob("*.jsonl"):
            old.unlink()
    if f.exists() and not fresh:
        old = json.loads(f.read_text())
        if old != settings:
            diff = sorted(k for k in set(old) | set(settings) if old.get(k) != settings.get(k))
            raise ValueError(f"{str(d)!r} holds an evaluation with other settings ({diff}); "
                             "use another --out or --fresh")
    d.mkdir(parents=True, exist_ok=True)
    f.write_text(json.dumps(settings, indent=1, sort_keys=True))


def evaluate_checkpoint(path: str | Path, options: EvalOptions, out_dir: str | Path | None = None,
                        label: str | None = None, env_factory: Callable[..., Any] = default_env_factory,
                        datasets: dict[str, Any] | None = None) -> CheckpointEval:
    """Evaluate one checkpoint on ``options.splits``; resumable through ``out_dir``."""
    from lanav.eval.loading import eval_sim_config, load_policy

    splits = validate_splits(options.splits)
    loaded = load_policy(path, options.context_length, options.device)
    if options.dataset_root is None and datasets is None:
        from dataclasses import replace

        from lanav.sim.dataset import config_dataset_root

        options = replace(options, dataset_root=str(config_dataset_root(loaded.config.data, options.style)))
    sim = eval_sim_config(loaded.config, options.sliding, options.max_steps)
    label = label or default_label(path)
    d = None
    if out_dir is not None:
        d = Path(out_dir) / _slug(label) / options.tag()
        settings = {"checkpoint": str(loaded.path), "backbone": loaded.backbone, **{k: v for k, v in asdict(options).items()
                    if k not in ("splits", "progress", "fresh", "device", "num_envs", "record_paths")}}
        _check_settings(d, json.loads(json.dumps(settings, default=str)), options.fresh)
    actor = PolicyActor(loaded.policy, options.context_length if loaded.backbone != "transformer" else None,
                        options.context_mode)
    summaries, records, paths = {}, {}, {}
    for sp in splits:
        ds = (datasets or {}).get(sp) or open_split(sp, options.dataset_root, options.style)
        rs = RunSettings(num_envs=options.num_envs, num_episodes=options.num_episodes, deterministic=options.deterministic,
                         seed=options.seed, progress=options.progress, record_paths=options.record_paths)
        res = run_split(actor, ds, sp, rs, sim, jsonl=None if d is None else d / f"{sp}.jsonl",
                        env_factory=env_factory, label=f"{label} {sp}")
        records[sp] = res.records
        summaries[sp] = summarize(res.records)
        paths.update(res.paths)
    avg = macro_average(summaries) if all(s in summaries for s in VAL_SPLITS) else None
    allrecs = [r for sp in splits for r in records[sp]]
    out = CheckpointEval(label, str(loaded.path), loaded.backbone, summaries, records, avg, summarize_bins(allrecs), d, paths)
    if d is not None:
        (d / "summary.json").write_text(json.dumps(out.to_json(), indent=1))
    return out

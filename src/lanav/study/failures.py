"""Why a trained policy fails: episode outcomes by kind, and its actions against the oracle's labels.

    python -m lanav.study.failures runs/cpu/checkpoints --episodes 300 --modes sampled,deterministic
    report = diagnose(policy, dataset, sim_config, num_episodes=300, deterministic=False)

The policy acts on the first ``num_episodes`` episodes of a split (as ``lanav eval`` picks them, the
evaluation's simulator settings: no sliding), and at every step of its *own* trajectory this records

* the shortest-path oracle's label for the state it is in (``lanav.sim.experts.OracleExpert``, the
  DAgger teacher of the cpu preset; its label is a function of the state, so querying it along the
  student's trajectory is what DAgger trains on),
* the executed action and the policy's argmax action,
* whether an instance of the goal is **in view**: it covers >= ``IN_VIEW_PIXELS`` pixels of the frame
  (the renderer's per-pixel object ids; the aligned tower's "visible in a frame" threshold,
  lanav.align.labels.FRAME_MIN_PIXELS),
* the geodesic distance to the nearest goal view point (the env's ``distance_to_goal``).

Each episode gets one outcome, the first that applies:

    success             stopped within the success distance
    timeout             ran out of steps (``max_steps``) without stopping
    near_miss           stopped outside the success distance, but had come within ``NEAR`` (1 m)
    stop_far_seen       stopped farther than 1 m all along, after having had the goal in view
    stop_far_unseen     stopped farther than 1 m all along, never having had the goal in view

Timeouts are split the same way (came within 1 m / had it in view / neither). The oracle's labels are
also counted by where the goal is in the frame (the horizontal third holding its pixels' mean column,
or not in view): a label a student cannot tell from what it sees shows as an even split. The action confusion
is ``confusion[label, action]`` step counts (rows: the oracle's label; columns: the executed action;
and separately the argmax action), with per-label recall; a row's recall is how often the student
does what the oracle says, in the states the student reaches.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lanav.align.labels import FRAME_MIN_PIXELS
from lanav.eval.loading import eval_sim_config, load_policy
from lanav.eval.runner import SubsetDataset, select_episodes
from lanav.sim.render import Renderer
from lanav.sim.types import NUM_ACTIONS, STOP
from lanav.train.trainer import limit_numba_threads

IN_VIEW_PIXELS = FRAME_MIN_PIXELS   # pixels of a goal instance that make it "in view" (the tower's threshold)
NEAR = 1.0                  # metres: "came within 1 m"
ACTION_NAMES = ("stop", "forward", "left", "right", "look_up", "look_down")
OUTCOMES = ("success", "timeout", "near_miss", "stop_far_seen", "stop_far_unseen")
SIGHT_BINS = ("left_third", "centre", "right_third", "not_in_view")


@dataclass
class EpisodeTrace:
    """What one episode did (filled step by step)."""

    episode_id: str = ""
    steps: int = 0
    seen: bool = False               # the goal was in view at some step
    first_seen: int = -1             # step at which it was first in view (-1: never)
    seen_at_start: bool = False
    min_distance: float = math.inf   # geodesic metres to the nearest goal view point, over the episode
    start_distance: float = math.nan
    final_distance: float = math.nan
    success: bool = False
    stopped: bool = False            # ended by STOP (else: timed out)

    def outcome(self) -> str:
        if self.success:
            return "success"
        if not self.stopped:
            return "timeout"
        if self.min_distance < NEAR:
            return "near_miss"
        return "stop_far_seen" if self.seen else "stop_far_unseen"


@dataclass
class Diagnosis:
    mode: str
    episodes: list[EpisodeTrace] = field(default_factory=list)
    confusion: np.ndarray = field(default_factory=lambda: np.zeros((NUM_ACTIONS, NUM_ACTIONS), np.int64))
    confusion_argmax: np.ndarray = field(default_factory=lambda: np.zeros((NUM_ACTIONS, NUM_ACTIONS), np.int64))
    # the same confusion split by whether the goal is in view at that step
    confusion_in_view: np.ndarray = field(default_factory=lambda: np.zeros((NUM_ACTIONS, NUM_ACTIONS), np.int64))
    # the oracle's labels by where the goal is in the frame (SIGHT_BINS: the horizontal third of its
    # pixels' mean column, or not in view): can a student tell the label from what it sees?
    labels_by_sight: np.ndarray = field(default_factory=lambda: np.zeros((len(SIGHT_BINS), NUM_ACTIONS), np.int64))
    seconds: float = 0.0

    def summary(self) -> dict[str, Any]:
        n = len(self.episodes)
        out: dict[str, Any] = {"mode": self.mode, "episodes": n, "seconds": self.seconds}
        counts = {k: 0 for k in OUTCOMES}
        for e in self.episodes:
            counts[e.outcome()] += 1
        out["outcomes"] = {k: {"count": v, "share": v / max(n, 1)} for k, v in counts.items()}
        to = [e for e in self.episodes if e.outcome() == "timeout"]
        out["timeout_split"] = {"came_within_1m": sum(e.min_distance < NEAR for e in to),
                                "seen_not_within_1m": sum(e.seen and e.min_distance >= NEAR for e in to),
                                "never_seen": sum((not e.seen) and e.min_distance >= NEAR for e in to)}
        out["sr"] = counts["success"] / max(n, 1)
        out["goal_ever_in_view"] = float(np.mean([e.seen for e in self.episodes])) if n else math.nan
        out["goal_in_view_at_start"] = float(np.mean([e.seen_at_start for e in self.episodes])) if n else math.nan
        out["sr_seen_at_start"] = _rate([e.success for e in self.episodes if e.seen_at_start])
        out["sr_not_seen_at_start"] = _rate([e.success for e in self.episodes if not e.seen_at_start])
        out["mean_steps"] = float(np.mean([e.steps for e in self.episodes])) if n else math.nan
        for name, m in (("executed", self.confusion), ("argmax", self.confusion_argmax)):
            out[f"confusion_{name}"] = m.tolist()
            out[f"recall_{name}"] = _recall(m)
            out[f"agreement_{name}"] = float(np.trace(m) / max(m.sum(), 1))
        out_view = self.confusion - self.confusion_in_view
        out["agreement_in_view"] = float(np.trace(self.confusion_in_view) / max(self.confusion_in_view.sum(), 1))
        out["agreement_out_of_view"] = float(np.trace(out_view) / max(out_view.sum(), 1))
        out["label_share"] = (self.confusion.sum(1) / max(self.confusion.sum(), 1)).tolist()
        out["labels_by_sight"] = {b: {"steps": int(r.sum()), "share": (r / max(r.sum(), 1)).tolist()}
                                  for b, r in zip(SIGHT_BINS, self.labels_by_sight)}
        return out


def _rate(xs) -> float:
    return float(np.mean(xs)) if len(xs) else math.nan


def _recall(m: np.ndarray) -> dict[str, float]:
    return {ACTION_NAMES[a]: (float(m[a, a] / m[a].sum()) if m[a].sum() else math.nan) for a in range(NUM_ACTIONS)}


def goal_object_indices(home, episode) -> np.ndarray:
    """Indices into ``home.objects`` of the episode's goal instances."""
    index = {o.object_id: k for k, o in enumerate(home.objects)}
    ids = [index[g.object_id] for g in episode.goals if g.object_id in index]
    if not ids:
        raise ValueError(f"episode {episode.episode_id!r}: none of its goal objects is in home {home.home_id!r}")
    return np.asarray(ids, np.int64)


@torch.no_grad()
def diagnose(policy, dataset, sim_config, num_episodes: int | None, deterministic: bool, num_envs: int = 32,
             seed: int = 0, split: str = "val_seen", progress: bool = True) -> Diagnosis:
    """Run ``policy`` on the first ``num_episodes`` of ``dataset`` and record the traces (module docstring)."""
    from lanav.sim.vector_env import OVONVectorEnv

    t0 = time.perf_counter()
    chosen = select_episodes(dataset.episodes, num_episodes, split)
    n_env = min(num_envs, len(chosen))
    env = OVONVectorEnv(SubsetDataset(dataset, chosen), num_envs=n_env, config=sim_config, seed=seed, shuffle=False,
                        expert="oracle")
    labeller = Renderer(replace(sim_config, depth=True))
    torch.manual_seed(seed)
    diag = Diagnosis("deterministic" if deterministic else "sampled")
    obs, _ = env.reset()
    state = policy.initial_state(n_env)
    traces = [EpisodeTrace() for _ in range(n_env)]
    goals: list[np.ndarray | None] = [None] * n_env
    done = 0
    budget = 2 * (math.ceil(len(chosen) / n_env) + 1) * (int(sim_config.max_steps) + 1)
    last = time.perf_counter()
    for _ in range(budget):
        if done >= len(chosen):
            break
        start = np.asarray(obs["prev_action"]) < 0
        active = env.active.copy()
        eps, homes = env.current_episodes(), env.homes()
        for i in np.flatnonzero(start & active):
            traces[i] = EpisodeTrace(episode_id=eps[i].episode_id, start_distance=float(env.d[i]))
            goals[i] = goal_object_indices(homes[i], eps[i])
        # which goal instances each frame shows (the same pose the policy sees)
        home_idx = np.array([labeller.atlas.index(h) if h is not None else 0 for h in homes], np.int64)
        _, _, obj = labeller.render_labels(home_idx, env.x, env.z, env.heading, env.tilt)
        labels = env.expert_action("oracle")
        out = policy.act(obs, state, torch.as_tensor(start), deterministic=deterministic)
        state = out.state
        action = out.action.numpy().astype(np.int64)
        argmax = out.logits.argmax(-1).numpy()
        for i in np.flatnonzero(active):
            tr = traces[i]
            mask = np.isin(obj[i], goals[i])
            in_view = bool(mask.sum() >= IN_VIEW_PIXELS)
            col = float(np.nonzero(mask)[1].mean()) / max(mask.shape[1] - 1, 1) if in_view else math.nan
            b = 3 if not in_view else (0 if col < 1 / 3 else (2 if col > 2 / 3 else 1))
            diag.labels_by_sight[b, labels[i]] += 1
            if in_view and not tr.seen:
                tr.seen, tr.first_seen = True, tr.steps
            if tr.steps == 0:
                tr.seen_at_start = in_view
            tr.min_distance = min(tr.min_distance, float(env.d[i]))
            diag.confusion[labels[i], action[i]] += 1
            diag.confusion_argmax[labels[i], argmax[i]] += 1
            if in_view:
                diag.confusion_in_view[labels[i], action[i]] += 1
            tr.steps += 1
        obs, _, term, trunc, info = env.step(action)
        final = np.asarray(info["_final"], bool)
        for i in np.flatnonzero(final & active):
            tr = traces[i]
            tr.success = bool(info["success"][i] > 0.5)
            tr.final_distance = float(info["distance_to_goal"][i])
            tr.min_distance = min(tr.min_distance, tr.final_distance)
            tr.stopped = bool(term[i]) and action[i] == STOP
            diag.episodes.append(tr)
            done += 1
        if progress and time.perf_counter() - last > 10:
            last = time.perf_counter()
            print(f"[failures {diag.mode}] {done}/{len(chosen)} episodes, {last - t0:.0f}s", file=sys.stderr, flush=True)
    else:
        raise RuntimeError(f"only {done} of {len(chosen)} episodes finished within {budget} steps")
    diag.seconds = time.perf_counter() - t0
    return diag


def format_summary(s: dict[str, Any]) -> str:
    lines = [f"== {s['mode']}: {s['episodes']} episodes, SR {100 * s['sr']:.1f} %, mean steps {s['mean_steps']:.0f}, "
             f"goal ever in view {100 * s['goal_ever_in_view']:.0f} % (at start {100 * s['goal_in_view_at_start']:.0f} %: "
             f"SR {100 * s['sr_seen_at_start']:.1f} % vs {100 * s['sr_not_seen_at_start']:.1f} % not)"]
    lines.append("outcomes: " + ", ".join(f"{k} {v['count']} ({100 * v['share']:.1f} %)" for k, v in s["outcomes"].items()))
    t = s["timeout_split"]
    lines.append(f"timeouts: came within 1 m {t['came_within_1m']}, had it in view but not within 1 m "
                 f"{t['seen_not_within_1m']}, never saw it {t['never_seen']}")
    lines.append(f"agreement with the oracle: executed {100 * s['agreement_executed']:.1f} %, argmax "
                 f"{100 * s['agreement_argmax']:.1f} % (executed: goal in view {100 * s['agreement_in_view']:.1f} %, "
                 f"not {100 * s['agreement_out_of_view']:.1f} %)")
    lines.append("label share: " + ", ".join(f"{n} {100 * v:.1f} %" for n, v in zip(ACTION_NAMES, s["label_share"])))
    lines.append("the oracle's labels by where the goal is in the frame (% of the row):")
    for b, r in s["labels_by_sight"].items():
        lines.append(f"  {b:>12} (n={r['steps']}): " + ", ".join(f"{n} {100 * v:.1f}" for n, v in zip(ACTION_NAMES, r["share"])))
    for name in ("executed", "argmax"):
        m = np.asarray(s[f"confusion_{name}"])
        lines.append(f"confusion ({name}): rows = oracle label, columns = student action, % of the row")
        lines.append("            " + " ".join(f"{n[:7]:>8}" for n in ACTION_NAMES))
        for a in range(NUM_ACTIONS):
            tot = m[a].sum()
            row = " ".join(f"{(100 * m[a, b] / tot if tot else 0):8.1f}" for b in range(NUM_ACTIONS))
            lines.append(f"{ACTION_NAMES[a]:>10}  {row}   (n={tot})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lanav.study.failures", description=__doc__.split("\n\n")[0])
    p.add_argument("checkpoint", help="a checkpoint directory or a run's checkpoint root (latest.json)")
    p.add_argument("--split", default=None, help="default: the checkpoint config's data.val_split")
    p.add_argument("--episodes", type=int, default=300)
    p.add_argument("--num-envs", type=int, default=32)
    p.add_argument("--modes", default="sampled,deterministic", help="comma-separated: sampled, deterministic")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="write the summaries as JSON here")
    p.add_argument("--quiet", action="store_true")
    a = p.parse_args(argv)
    from lanav.sim.dataset import dataset_from_config

    modes = [m.strip() for m in a.modes.split(",") if m.strip()]
    bad = [m for m in modes if m not in ("sampled", "deterministic")]
    if bad or not modes:
        raise SystemExit(f"--modes expects a comma-separated subset of sampled, deterministic; got {a.modes!r}")
    limit_numba_threads()      # first: numba's spinning OpenMP pool otherwise slows torch ~10x (see there)
    torch.set_num_threads(1)
    try:   # bad input (no such checkpoint, a wrong split name) ends as argparse's one-line error, exit 2
        loaded = load_policy(a.checkpoint)
        cfg = loaded.config
        split = a.split or cfg.data.val_split
        dataset = dataset_from_config(cfg.data, split, progress=not a.quiet)
    except (ValueError, FileNotFoundError) as e:
        p.error(" ".join(str(e).split()))
    sim = eval_sim_config(cfg)
    out = {"checkpoint": str(loaded.path), "split": split, "env_steps": loaded.counters.get("env_steps")}
    for m in modes:
        d = diagnose(loaded.policy, dataset, sim, a.episodes, deterministic=(m == "deterministic"),
                     num_envs=a.num_envs, seed=a.seed, split=split, progress=not a.quiet)
        s = d.summary()
        out[m] = s
        print(format_summary(s), flush=True)
    if a.out:
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``lanav sim view``: egocentric frames and top-down maps of a few episodes, as PNG files.

For each of the first ``--episodes`` episodes of a split, an expert (default: the oracle) drives the
agent to the end of the episode; written to ``--out``:

* ``<split>_<episode>_frames.png``: a strip of the first ``--frames`` egocentric RGB frames (the
  start frame first), each labelled by the action that led to it;
* ``<split>_<episode>_map.png``: the home's top-down map (lanav.sim.topdown) with the agent's path,
  its start pose, the goal objects, their view points and where it stopped;
* ``<split>_<episode>_tilt.png``: the start view looking up, level and down (the camera's pitch).

Example: ``lanav sim view --split val_seen --episodes 3 --out sim_view``.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
from pathlib import Path

import numpy as np

HELP = "write egocentric frames and top-down maps of a few episodes"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--root", default=None, help="dataset folder (default: the cached default dataset)")
    parser.add_argument("--style", default="default", choices=("default", "hssd"), help="default dataset's style")
    parser.add_argument("--split", default="val_seen", help="split to view (default val_seen)")
    parser.add_argument("--episodes", type=int, default=2, help="how many episodes (default 2)")
    parser.add_argument("--frames", type=int, default=8, help="frames in each strip (default 8)")
    parser.add_argument("--expert", default="oracle", choices=("oracle", "teacher"), help="who drives")
    parser.add_argument("--width", type=int, default=128)
    parser.add_argument("--height", type=int, default=128)
    parser.add_argument("--scale", type=int, default=4, help="top-down map pixels per cell")
    parser.add_argument("--out", default="sim_view", help="output folder (default ./sim_view)")


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def _strip(frames: list[np.ndarray], labels: list[str]) -> np.ndarray:
    """Frames [H, W, 3] side by side with a 2-pixel gap, labels drawn on top. uint8 [H+12, k*(W+2), 3]."""
    from PIL import Image, ImageDraw

    h, w = frames[0].shape[:2]
    im = Image.new("RGB", (len(frames) * (w + 2), h + 12), (255, 255, 255))
    dr = ImageDraw.Draw(im)
    for k, (f, lab) in enumerate(zip(frames, labels)):
        im.paste(Image.fromarray(f), (k * (w + 2), 12))
        dr.text((k * (w + 2) + 2, 0), lab, fill=(0, 0, 0))
    return np.asarray(im)


def view_episodes(dataset, split: str, out: Path, episodes: int = 2, frames: int = 8, expert: str = "oracle",
                  config=None, scale: int = 4) -> list[Path]:
    """Run ``expert`` over the first ``episodes`` episodes of ``dataset``; write PNGs to ``out``.
    Returns the files written."""
    from PIL import Image

    from lanav.sim.agent import AgentState
    from lanav.sim.render import Renderer
    from lanav.sim.topdown import render_topdown
    from lanav.sim.types import ACTIONS, SimConfig
    from lanav.sim.vector_env import OVONVectorEnv

    config = config or SimConfig(width=128, height=128)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    n = min(int(episodes), len(dataset.episodes))
    if n < 1:
        raise ValueError(f"need at least one episode to view, the {split!r} split has {len(dataset.episodes)}")
    env = OVONVectorEnv(_Subset(dataset, n), 1, config, seed=0, shuffle=False, episodes_per_env="all", expert=expert)
    obs, _ = env.reset()
    renderer = Renderer(config)
    while not env.done:
        ep = env.current_episodes()[0]
        home = env.homes()[0]
        state = env.agent_states()[0]
        path = [(state.x, state.z)]
        strip, labels = [obs["rgb"][0].copy()], ["start"]
        tilt = renderer.render([home] * 3, [AgentState(state.x, state.z, state.heading, t)
                                            for t in np.radians([config.max_tilt, 0.0, -config.max_tilt])])
        if config.depth:
            tilt = tilt[0]
        while True:
            a = int(env.expert_action(expert)[0])
            prev_state = env.agent_states()[0]
            obs, _, _, _, info = env.step(np.array([a]))
            if info["_final"][0]:
                # the env already moved on: replay the last action for the end point
                from lanav.sim.agent import step_agent
                end, _, _ = step_agent(home, prev_state, a, config)
                path.append((end.x, end.z))
                break
            s = env.agent_states()[0]
            path.append((s.x, s.z))
            if len(strip) < frames:
                strip.append(obs["rgb"][0].copy())
                labels.append(ACTIONS[a])
        stem = f"{_safe(split)}_{_safe(ep.episode_id)}"
        p = out / f"{stem}_frames.png"
        Image.fromarray(_strip(strip, labels)).save(p)
        written.append(p)
        p = out / f"{stem}_tilt.png"
        Image.fromarray(_strip(list(tilt), ["look up", "level", "look down"])).save(p)
        written.append(p)
        goal_objs = [o for o in home.objects if o.object_id in {g.object_id for g in ep.goals}]
        vps = [(vp.position[0], vp.position[2]) for g in ep.goals for vp in g.view_points]
        colour = (30, 160, 60) if info["success"][0] else (230, 120, 20)
        m = render_topdown(home, paths=[(np.asarray(path), colour)], start=(path[0][0], path[0][1], _heading(ep)),
                           goals=goal_objs, view_points=vps, ends=[path[-1]], scale=scale)
        p = out / f"{stem}_map.png"
        Image.fromarray(m).save(p)
        written.append(p)
        print(f"{stem}: '{ep.object_category}', {len(path) - 1} steps, success {info['success'][0]:.0f}, "
              f"SPL {info['spl'][0]:.3f} (d0 {info['geodesic_distance'][0]:.2f} m)")
    return written


def _heading(ep) -> float:
    from lanav.sim.agent import heading_from_quaternion

    return heading_from_quaternion(ep.start_rotation)


class _Subset:
    """The first n episodes of a dataset (same homes)."""

    def __init__(self, base, n: int):
        self._base, self.episodes = base, list(base.episodes[:n])

    def home(self, scene_id: str):
        return self._base.home(scene_id)


def main(args: argparse.Namespace) -> int:
    from lanav.sim.dataset import EpisodeDataset, default_dataset
    from lanav.sim.types import SimConfig

    if args.episodes < 1 or args.frames < 1:
        raise SystemExit(f"--episodes and --frames must be >= 1, got {args.episodes}, {args.frames}")
    root = args.root if args.root is not None else default_dataset(style=args.style)
    ds = EpisodeDataset(root, args.split)
    cfg = dataclasses.replace(SimConfig(), width=int(args.width), height=int(args.height))
    files = view_episodes(ds, args.split, Path(args.out), args.episodes, args.frames, args.expert, cfg, args.scale)
    print(f"wrote {len(files)} files to {args.out}")
    return 0


__all__ = ["add_arguments", "main", "view_episodes"]

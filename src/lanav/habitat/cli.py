"""``lanav habitat``: tools for the habitat backend (training and evaluation are ``lanav train`` /
``lanav eval`` with ``--backend habitat``; docs/habitat.md).

    lanav habitat goal-cache --encoder minilm --out goals_minilm.pkl                 # every embedded goal text
    lanav habitat goal-cache --encoder minilm --dataset data/datasets/ovon/hm3d/v1 --out goals.pkl
    lanav habitat goal-cache --encoder siglip --siglip-path /models/siglip --names names.txt --out goals.pkl
    lanav habitat baselines configs/habitat/baselines_embedded.yaml habitat_baselines.trainer_name=ver

``baselines`` runs habitat-baselines' own trainers (ppo, ddppo, ver) on a LANav policy
(:mod:`lanav.habitat.baselines.run`; needs habitat-baselines, which the extra does not install).

Writes OVON's ``ClipObjectGoalSensor`` cache, a pickle of ``{goal text: float32 [D]}``
(:mod:`lanav.habitat.goal_cache`). Goal texts: ``--names`` (one a line), else every
``object_category`` of ``--dataset``'s splits (HM3D-OVON's or ours), else the embedded
benchmark's vocabulary (names and synonyms). Needs no habitat-lab.
"""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "habitat backend tools: goal-embedding caches (OVON's ClipObjectGoalSensor form), habitat-baselines' trainers"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="habitat_command", metavar="TOOL", required=True)
    g = sub.add_parser("goal-cache", help="write a {goal text: vector} pickle for the goal sensor")
    g.add_argument("--encoder", choices=("minilm", "siglip"), required=True)
    g.add_argument("--out", required=True, help="the cache file to write (.pkl)")
    g.add_argument("--siglip-path", default=None, help="local SigLIP folder (--encoder siglip; nothing is downloaded)")
    g.add_argument("--names", default=None, help="a text file with one goal text per line")
    g.add_argument("--dataset", default=None, help="an OVON-v1 dataset root: encode every goal text of its splits")
    g.add_argument("--splits", default="train,val_seen,val_seen_synonyms,val_unseen",
                   help="splits of --dataset to read (comma-separated; missing ones are an error)")
    g.add_argument("--device", default="cpu")
    b = sub.add_parser("baselines", help="habitat-baselines' trainers on a LANav policy: CONFIG [KEY=VALUE ...]")
    b.add_argument("args", nargs=argparse.REMAINDER, help="CONFIG [KEY=VALUE ...] [--preload MODULE ...]")


def goal_names(names_file: str | None, dataset: str | None, splits: str) -> list[str]:
    """The goal texts to encode (see the module doc), sorted and unique."""
    if names_file:
        names = [ln.strip() for ln in Path(names_file).read_text().splitlines() if ln.strip()]
        if not names:
            raise ValueError(f"--names {names_file}: no goal text in the file")
        return sorted(set(names))
    if dataset:
        from lanav.sim.dataset import EpisodeDataset

        found: set[str] = set()
        for s in [x.strip() for x in splits.split(",") if x.strip()]:
            found.update(e.object_category for e in EpisodeDataset(dataset, s).episodes)
        return sorted(found)
    from lanav.encoders.text import vocabulary_names

    return sorted(set(vocabulary_names()))


def main(args: argparse.Namespace) -> int:
    from lanav.habitat.goal_cache import encode_names, write_goal_cache

    if args.habitat_command == "baselines":
        from lanav.habitat.baselines.run import main as run_baselines

        return run_baselines(args.args)
    if args.habitat_command == "goal-cache":
        names = goal_names(args.names, args.dataset, args.splits)
        vecs = encode_names(names, args.encoder, siglip_path=args.siglip_path, device=args.device)
        path = write_goal_cache(args.out, vecs)
        dim = next(iter(vecs.values())).shape[0]
        print(f"wrote {path}: {len(vecs)} goal texts x {dim} ({args.encoder})", flush=True)
        return 0
    raise ValueError(f"unknown habitat tool {args.habitat_command!r}")

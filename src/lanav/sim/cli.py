"""``lanav sim``: generate datasets, view homes and frames, check the embedded benchmark.

    lanav sim generate --root DIR [--style default|hssd] [--splits train,val_seen,...] [--seed 0]
                       [--homes N] [--episodes-per-home N]
    lanav sim view ...            (lanav.sim.view: frames and top-down maps)
    lanav sim check [--root DIR] [--style default] [--episodes 1000] [--json PATH] [--no-speed]
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys

from lanav.sim.types import SPLITS

HELP = "embedded OVON benchmark: generate datasets, view homes, check experts and speed"


def _splits(text: str) -> list[str]:
    out = [s.strip() for s in text.split(",") if s.strip()]
    bad = [s for s in out if s not in SPLITS]
    if bad or not out:
        raise argparse.ArgumentTypeError(f"splits must be a comma-separated subset of {','.join(SPLITS)}, got {text!r}")
    return out


def _experts(text: str) -> list[str]:
    out = [s.strip() for s in text.split(",") if s.strip()]
    bad = [s for s in out if s not in ("oracle", "teacher")]
    if bad:
        raise argparse.ArgumentTypeError(f"experts must be a comma-separated subset of oracle,teacher, got {text!r}")
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="sim_command", metavar="SIM_COMMAND")

    g = sub.add_parser("generate", help="generate an embedded OVON-v1 dataset (homes + episodes)")
    g.add_argument("--root", required=True, help="output folder")
    g.add_argument("--style", default="default", choices=("default", "hssd"), help="home generator")
    g.add_argument("--splits", type=_splits, default=list(SPLITS), help="comma-separated splits (default: all)")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--homes", type=int, default=None, help="homes per split (default: the default dataset's sizes)")
    g.add_argument("--episodes-per-home", type=int, default=None, help="episodes per home")
    g.set_defaults(_sim_main=_generate)

    v = sub.add_parser("view", help="write frames and top-down maps of episodes (lanav.sim.view)")
    try:
        view_mod = importlib.import_module("lanav.sim.view")
    except ModuleNotFoundError as e:
        if e.name != "lanav.sim.view":
            raise
        v.set_defaults(_sim_main=_view_missing)
    else:
        view_mod.add_arguments(v)
        v.set_defaults(_sim_main=view_mod.main)

    c = sub.add_parser("check", help="expert SR/SPL per split, start-distance bins, env speed")
    c.add_argument("--root", default=None, help="dataset folder (default: the cached default dataset)")
    c.add_argument("--style", default="default", choices=("default", "hssd"), help="default dataset's style")
    c.add_argument("--splits", type=_splits, default=list(SPLITS))
    c.add_argument("--episodes", type=int, default=1000, help="episodes per split (default 1000)")
    c.add_argument("--experts", type=_experts, default=["oracle", "teacher"])
    c.add_argument("--num-envs", type=int, default=8, help="envs stepped together for the expert runs")
    c.add_argument("--no-speed", action="store_true", help="skip the env speed measurement")
    c.add_argument("--speed-seconds", type=float, default=3.0)
    c.add_argument("--json", default=None, help="also write the report as JSON here")
    c.set_defaults(_sim_main=_check)


def _view_missing(args: argparse.Namespace) -> int:
    print("lanav sim view: lanav.sim.view is not available in this checkout", file=sys.stderr)
    return 2


def _generate(args: argparse.Namespace) -> int:
    from lanav.sim.dataset import DEFAULT_SIZES, generate_dataset

    sizes = {}
    for s in args.splits:
        h, e = DEFAULT_SIZES[s]
        sizes[s] = (args.homes if args.homes is not None else h, args.episodes_per_home if args.episodes_per_home is not None else e)
        if sizes[s][0] < 1 or sizes[s][1] < 1:
            raise SystemExit(f"--homes and --episodes-per-home must be >= 1, got {sizes[s]}")
    report = generate_dataset(args.root, style=args.style, splits=args.splits, seed=args.seed, sizes=sizes, progress=True)
    for split, st in report.items():
        rejected = {k: v for k, v in st.items() if k in ("unreachable", "too_close", "too_far", "low_ratio",
                                                          "object_no_view_point", "bin_unavailable", "episodes_short")}
        print(f"{split}: {st.get('homes', 0)} homes, {st.get('episodes', 0)} episodes in {st['seconds']}s; "
              f"rejected/short: {json.dumps(rejected)}")
    print(f"wrote {args.root}")
    return 0


def _check(args: argparse.Namespace) -> int:
    from lanav.sim.check import format_report, run_check, write_json

    if args.episodes < 1:
        raise SystemExit(f"--episodes must be >= 1, got {args.episodes}")
    report = run_check(root=args.root, style=args.style, splits=args.splits, episodes=args.episodes,
                       experts=args.experts, num_envs=args.num_envs, speed=not args.no_speed,
                       speed_seconds=args.speed_seconds)
    print(format_report(report))
    if args.json:
        write_json(report, args.json)
        print(f"wrote {args.json}")
    return 0


def main(args: argparse.Namespace) -> int:
    fn = getattr(args, "_sim_main", None)
    if fn is None:
        print("usage: lanav sim {generate,view,check} ... (see lanav sim --help)", file=sys.stderr)
        return 2
    return int(fn(args) or 0)

"""``lanav bench <name>``: the benchmarks, one module per sub-benchmark.

A sub-benchmark module defines ``HELP``, ``add_arguments(parser)`` and ``main(args)`` (like the top-level
commands) and is imported only when its name is given.
"""

from __future__ import annotations

import argparse
import importlib

HELP = "benchmarks: `lanav bench backbones [--quick] [--json PATH]`"

# name -> module. Add new sub-benchmarks here.
BENCHES: dict[str, str] = {
    "backbones": "lanav.bench.backbones",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bench", metavar="BENCH")
    for name, modname in BENCHES.items():
        mod = importlib.import_module(modname)
        p = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_bench_main=mod.main)
    parser.set_defaults(_bench_parser=parser)


def main(args: argparse.Namespace) -> int:
    if not getattr(args, "bench", None):
        args._bench_parser.print_help()
        return 2
    return int(args._bench_main(args) or 0)

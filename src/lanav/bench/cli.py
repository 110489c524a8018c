"""``lanav bench <name>``: the benchmarks, one module per sub-benchmark.

Two kinds of sub-benchmark module, both imported only when their name is given:

- ``BENCHES``: modules that define ``HELP``, ``add_arguments(parser)`` and ``main(args)`` (like the
  top-level commands); their options appear in ``lanav bench <name> --help``.
- ``ARGV_BENCHES``: modules with an argv-style ``main(argv: list[str]) -> int`` that parse their own
  options (``lanav bench kernels --T 1024`` runs ``lanav.bench.kernels.main(["--T", "1024"])``).
"""

from __future__ import annotations

import argparse
import importlib

HELP = "benchmarks: `lanav bench backbones [--quick] [--json PATH]`, `lanav bench kernels [...]`"

# name -> module with HELP / add_arguments / main(args)
BENCHES: dict[str, str] = {
    "backbones": "lanav.bench.backbones",
}
# name -> (module with main(argv), one-line help)
ARGV_BENCHES: dict[str, tuple[str, str]] = {
    "kernels": ("lanav.bench.kernels", "chunked delta-rule kernel vs token loop vs fla's naive forms (options: --help)"),
}


def _argv_main(modname: str):
    def run(args: argparse.Namespace) -> int:
        return importlib.import_module(modname).main(list(args.argv))
    return run


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bench", metavar="BENCH")
    for name, modname in BENCHES.items():
        mod = importlib.import_module(modname)
        p = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_bench_main=mod.main)
    for name, (modname, help_) in ARGV_BENCHES.items():
        # prefix_chars="+": this parser treats "--T", "--help" as plain strings and hands them all on
        p = sub.add_parser(name, help=help_, description=help_, add_help=False, prefix_chars="+")
        p.add_argument("argv", nargs="*", help="options passed to the benchmark")
        p.set_defaults(_bench_main=_argv_main(modname))
    parser.set_defaults(_bench_parser=parser)


def main(args: argparse.Namespace) -> int:
    if not getattr(args, "bench", None):
        args._bench_parser.print_help()
        return 2
    return int(args._bench_main(args) or 0)

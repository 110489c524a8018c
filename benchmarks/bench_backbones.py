"""Thin script for ``lanav bench backbones``: ``python benchmarks/bench_backbones.py [--quick] [--json PATH]``."""

import argparse
import sys

from lanav.bench import backbones

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=backbones.HELP)
    backbones.add_arguments(parser)
    sys.exit(backbones.main(parser.parse_args()))

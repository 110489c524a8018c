"""The ``lanav`` command line.

Each sub-command lives in its own module, imported only when used (so ``lanav --help`` stays fast
and a missing optional dependency of one command cannot break another). A command module defines::

    HELP: str                                   # one line for ``lanav --help``
    def add_arguments(parser: argparse.ArgumentParser) -> None
    def main(args: argparse.Namespace) -> int | None

User errors end a command with one line on stderr, ``lanav <command>: error: <what was expected and
given>``, and exit status 2; ``lanav --debug <command> ...`` shows the traceback instead. A user error
is what the project's checks raise for bad input -- ``ValueError`` and its subclasses (``ConfigError``,
``CheckpointError``, ``DatasetError``, the shape checks of ``lanav.ops.checks``), a path that does not
exist or cannot be read (``FileNotFoundError``, ``NotADirectoryError``, ``IsADirectoryError``,
``PermissionError``), and ``SystemExit("message")``; so is a missing optional package that a chosen
backend or tool needs (``OPTIONAL_PACKAGES``: habitat-lab, habitat-baselines, habitat-sim), named with
how to install it. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# name -> module implementing it. Later issues add entries here.
COMMANDS: dict[str, str] = {
    "bench": "lanav.bench.cli",
    "sim": "lanav.sim.cli",
    "train": "lanav.train.cli",
    "eval": "lanav.study.eval_cli",
    "study": "lanav.study.cli",
    "encoders": "lanav.align.cli",
    "robot": "lanav.robot.cli",
    "serve": "lanav.robot.serve_cli",
    "habitat": "lanav.habitat.cli",
}


def _available() -> dict[str, object]:
    mods = {}
    for name, modname in COMMANDS.items():
        try:
            mods[name] = importlib.import_module(modname)
        except ModuleNotFoundError as e:
            # Only hide commands whose module is not written yet; a broken import inside one is a bug.
            if e.name != modname:
                raise
    return mods


# What bad input raises (see the module docstring); everything else is a bug and shows its traceback.
USER_ERRORS: tuple[type[BaseException], ...] = (
    ValueError, FileNotFoundError, NotADirectoryError, IsADirectoryError, PermissionError)


# Optional packages a command may need (their top-level module -> how to get it): a ModuleNotFoundError
# for one of them is a user error naming the install, any other missing module is a bug.
OPTIONAL_PACKAGES: dict[str, str] = {
    "habitat": 'habitat-lab, the habitat extra: pip install -e ".[habitat]" (docs/habitat.md)',
    "habitat_baselines": "habitat-baselines: pip install --no-deps habitat-baselines==0.3.320260507 (docs/habitat.md)",
    "habitat_sim": "habitat-sim, from conda (docs/habitat.md, 'HM3D-OVON with habitat-sim')",
}


def _habitat_backend():
    from lanav.habitat.backend import BACKEND

    return BACKEND


def register_backends() -> None:
    """Backends from packages above train (train cannot import them): lanav.habitat's, loaded on first use."""
    from lanav.train.backends import register_backend

    register_backend("habitat", _habitat_backend)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="lanav", description="LANav: linear-attention navigation policies.")
    parser.add_argument("--debug", action="store_true",
                        help="show the Python traceback of an error instead of its one-line message")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, mod in _available().items():
        p = sub.add_parser(name, help=getattr(mod, "HELP", ""), description=getattr(mod, "HELP", ""))
        mod.add_arguments(p)
        p.set_defaults(_main=mod.main)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    register_backends()
    if args.debug:
        return int(args._main(args) or 0)
    try:
        return int(args._main(args) or 0)
    except USER_ERRORS as e:
        return _user_error(args.command, e)
    except ModuleNotFoundError as e:
        need = OPTIONAL_PACKAGES.get((e.name or "").split(".")[0])
        if need is None:
            raise
        return _user_error(args.command, f"this needs {need}; module {e.name!r} is not installed")
    except SystemExit as e:
        if isinstance(e.code, str):  # raise SystemExit("message"): a user error too, but exit 2 and our format
            return _user_error(args.command, e.code)
        raise


def _user_error(command: str, error: BaseException | str) -> int:
    text = error if isinstance(error, str) else (str(error) or type(error).__name__)
    if isinstance(error, OSError) and error.filename is not None and str(error.filename) not in text:
        text = f"{text}: {error.filename}"
    line = " ".join(text.split())  # one line, whatever the message held
    print(f"lanav {command}: error: {line} (lanav --debug {command} ... shows the traceback)", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())

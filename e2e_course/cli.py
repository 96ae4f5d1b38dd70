"""The ``e2e-course`` command line. Each subcommand lives in ``e2e_course/commands/<name>.py``
and exposes ``register(subparsers)``; modules there are discovered automatically."""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from . import __version__, commands


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="e2e-course", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"e2e_course {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            importlib.import_module(f"{commands.__name__}.{info.name}").register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from .backends import BackendError
    from .controls import ControlsError
    from .dataset import DatasetError
    from .presets import PresetError
    user_errors = (CLIError, DatasetError, PresetError, BackendError, ControlsError)
    try:
        extra = tuple(getattr(importlib.import_module(m), "USER_ERRORS", ()) for m in
                      [f"{commands.__name__}.{i.name}" for i in pkgutil.iter_modules(commands.__path__)])
        user_errors = user_errors + tuple(e for group in extra for e in group)
        return int(args.func(args) or 0)
    except user_errors as exc:
        print(f"e2e-course {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"e2e-course {args.command}: interrupted; what was written so far is kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

"""The ``e2e-course`` command line. Each subcommand lives in ``e2e_course/commands/<name>.py``
and exposes ``register(subparsers)``; modules there are discovered automatically."""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from . import __version__, commands


def command_modules() -> list:
    """The subcommand modules, in name order."""
    return [importlib.import_module(f"{commands.__name__}.{info.name}")
            for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name)
            if not info.name.startswith("_")]


def build_parser(modules=None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="e2e-course", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"e2e_course {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in modules or command_modules():
        module.register(sub)
    return parser


def main(argv=None) -> int:
    from .backends import BackendError
    from .controls import ControlsError
    from .dataset import DatasetError
    from .presets import PresetError
    modules = command_modules()
    parser = build_parser(modules)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    user_errors = (DatasetError, PresetError, BackendError, ControlsError) + \
        tuple(e for m in modules for e in getattr(m, "USER_ERRORS", ()))
    try:
        return int(args.func(args) or 0)
    except user_errors as exc:
        print(f"e2e-course {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"e2e-course {args.command}: interrupted; what was written so far is kept", file=sys.stderr)
        return 130

if __name__ == "__main__":
    sys.exit(main())

"""The ``e2e-course`` command line: one explicit table of commands (notebook 00 lists them).

Each command lives in ``e2e_course/commands/<module>.py`` with ``add_arguments(parser)`` and
``run(args)``. Only the command being run is imported, and command modules import torch and
highway-env inside ``run``, so ``e2e-course --help`` starts in a fraction of a second.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from ._version import __version__
from .errors import CourseError

DESCRIPTION = ("Learn highway driving end to end from demonstrations: record an expert (or yourself), "
               "balance and augment, train PilotNet against transfer models, let them drive and score "
               "them, on highway-env or GTA V.")
EPILOG = "Start with: e2e-course pipeline --preset quick   (then open the course: jupyter lab notebooks/00_overview.ipynb)"

# name: (module in e2e_course.commands, one line of help, aliases)
COMMANDS = {
    "collect": ("collect", "record the scripted expert driving: frames + steering/throttle labels", ()),
    "record-human": ("record_human", "record a person driving (keyboard or Xbox pad; highway-env or GTA V)",
                     ("record-pad",)),
    "dataset-info": ("dataset_info", "summarise a recorded dataset: counts, strategy mix, label histograms", ()),
    "train": ("train", "train PilotNet or a transfer model on a dataset", ()),
    "evaluate": ("evaluate", "drive held-out episodes and score a model or a baseline (JSON metrics)", ()),
    "compare": ("compare", "the paired difference of two evaluations on the same seeds, with its interval", ()),
    "drive": ("drive", "let a trained model drive one episode, optionally saved as a video", ()),
    "explain": ("explain", "where a model looks: saliency maps, their sanity check, the share per scene class", ()),
    "pipeline": ("pipeline", "the whole course: collect, train, evaluate, write a report", ()),
    "fetch-weights": ("fetch_weights", "download VGG-19's ImageNet weights for offline use", ()),
    "gamepad-test": ("gamepad", "show an Xbox pad's sticks and buttons, calibrate and save the mapping", ()),
}


def command_for(argv) -> str | None:
    """The command named in ``argv`` (its first word that is not an option), if it is one we know."""
    names = {alias: name for name, (_, _, aliases) in COMMANDS.items() for alias in (name, *aliases)}
    first = next((a for a in argv if not a.startswith("-")), None)
    return names.get(first)


class CommandLineParser(argparse.ArgumentParser):
    """argparse with the course's one-line errors (the option, what it accepts, where to read more)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; only ``command``'s module is imported to add its arguments."""
    parser = CommandLineParser(prog="e2e-course", description=DESCRIPTION, epilog=EPILOG)
    parser.add_argument("--version", action="version", version=f"e2e_course {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    for name, (module, help_, aliases) in COMMANDS.items():
        p = sub.add_parser(name, help=help_, description=help_[0].upper() + help_[1:] + ".", aliases=list(aliases))
        if name == command:
            mod = importlib.import_module(f"{__package__}.commands.{module}")
            mod.add_arguments(p)
            p.set_defaults(run=mod.run)
    return parser


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(command_for(argv))
    args = parser.parse_args(argv)
    if not getattr(args, "run", None):
        parser.print_help()
        return 2
    try:
        return int(args.run(args) or 0)
    except CourseError as exc:
        print(f"e2e-course {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"e2e-course {args.command}: interrupted; what was written so far is kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

"""``nf-pin``: the command-line interface.

Each sub-command lives in its own module of :mod:`nf_pin.cli` with two functions,
``add_arguments(parser)`` and ``run(args) -> int``. Errors a user can cause (any
:class:`~nf_pin.exceptions.NfPinError`, or a bad argument) print one line to stderr and exit 2,
without a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import difflib
import errno
import importlib
import os
import re
import sys
import warnings
from importlib import metadata
from pathlib import Path

from nf_pin.arm.urdf import PACKAGE_DIRS_ENV
from nf_pin.escape import terminal_text
from nf_pin.exceptions import InvalidInputError, NfPinError


def _version() -> str:
    """The installed nf-pin's version (the package metadata; ``nf_pin.__version__`` is the same string)."""
    try:
        return metadata.version("nf-pin")
    except metadata.PackageNotFoundError:  # a source tree that is not installed
        return "unknown"


#: sub-command -> (module, one-line help)
COMMANDS = {
    "verify": ("nf_pin.cli.verify",
               "check the paper's assumptions (Properties 1-2, Remark 2, G^-1 = M, (30)) on an arm"),
    "identify": ("nf_pin.cli.identify", "identify a dynamic T-S fuzzy model of an arm (GK clustering + least squares)"),
    "simulate": ("nf_pin.cli.simulate", "run one controller on one scenario of the paper"),
    "animate": ("nf_pin.cli.animate", "write a self-contained meshcat HTML animation of a run"),
    "reproduce": ("nf_pin.cli.reproduce", "reproduce the paper's Figs. 2-4: identification, all controllers, report"),
    "readings": ("nf_pin.cli.readings", "the paper as written and each of its ambiguities changed: the readings study"),
    "sweep": ("nf_pin.cli.sweep", "run a parameter sweep (payload, disturbance, gains, ...) on Dask"),
    "config": ("nf_pin.cli.config", "print the resolved settings of a controller on an arm (gains, NF variant, ...)"),
    "tasks": ("nf_pin.cli.tasks", "write a seeded train or test suite of task files (docs/tasks.md)"),
    "bench": ("nf_pin.cli.bench", "the league: every controller on every task of a suite (docs/league.md)"),
    "cache": ("nf_pin.cli.cache", "list or clear the cached T-S models simulate identifies without --model"),
    "tune": ("nf_pin.cli.tune", "tune a controller's settings on seeded train tasks (Optuna TPE), write a preset"),
}


#: Sub-commands that load no arm (no ``--package-dir``).
_NO_ARM = frozenset({"cache"})


def use_package_dirs(dirs) -> None:
    """``--package-dir DIR ...``: checked, then put first in :data:`~nf_pin.arm.urdf.PACKAGE_DIRS_ENV`
    (inherited by the worker processes a command starts)."""
    folders = [Path(d).expanduser().resolve() for d in dirs]
    for d in folders:
        if not d.is_dir():
            raise InvalidInputError(f"--package-dir {d}: no such folder (give a folder holding ROS packages)")
    old = [d for d in os.environ.get(PACKAGE_DIRS_ENV, "").split(os.pathsep) if d]
    os.environ[PACKAGE_DIRS_ENV] = os.pathsep.join([str(d) for d in folders] + old)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse's own convention), with a "did you mean"
        self.exit(2, f"{self.prog}: error: {message}{self.suggestion(message)}\n")

    def suggestion(self, message: str) -> str:
        """``" (did you mean --controller?)"`` for a mistyped option or choice value, else ``""``."""
        if message.startswith("unrecognized arguments:"):
            options = [o for o in self._option_string_actions if o.startswith("--")]
            guesses = [close for word in message.split(":", 1)[1].split() if word.startswith("-")
                       for close in _close(word.split("=")[0], options)[:1]]
            return f" (did you mean {', '.join(guesses)}?)" if guesses else ""
        found = re.match(r"argument (\S+): invalid choice: '([^']*)'", message)
        if found:
            for action in self._actions:
                names = [*action.option_strings, action.metavar, action.dest]
                if found.group(1) in [str(n) for n in names if n] and action.choices:
                    guesses = _close(found.group(2), [str(c) for c in action.choices])
                    if guesses:
                        return f" (did you mean {guesses[0]}?)"
        return ""


def _close(word: str, choices: list[str]) -> list[str]:
    """The choices close to ``word``: the same but for case first, then difflib's close matches."""
    same = [c for c in choices if c.lower() == word.lower()]
    return same + [c for c in difflib.get_close_matches(word, choices, n=3, cutoff=0.6) if c not in same]


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="nf-pin", description="Neuro-fuzzy adaptive control by dynamic inversion on Pinocchio arms.")
    parser.add_argument("--version", action="version", version=f"nf-pin {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        mod = importlib.import_module(module)
        mod.add_arguments(p)
        if name not in _NO_ARM:
            p.add_argument("--package-dir", action="append", default=[], metavar="DIR",
                           help="also look for the URDF's package:// meshes in DIR (repeatable; searched first, "
                                "before the URDF's ancestor folders, ROS_PACKAGE_PATH, AMENT_PREFIX_PATH and "
                                "example-robot-data)")
        p.set_defaults(_run=mod.run)
    return parser


def _subparser(parser: argparse.ArgumentParser, command: str) -> argparse.ArgumentParser:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction) and command in action.choices:
            return action.choices[command]
    return parser


def _one_line_warning(message, category, filename, lineno, line=None) -> str:
    return f"nf-pin: warning: {message}\n"


def main(argv: list[str] | None = None) -> int:
    warnings.formatwarning = _one_line_warning  # a warning is one line, like an error
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # the sub-command's own parser says so, naming the sub-command and the close option
        command = getattr(args, "command", None)
        where = _subparser(parser, command) if command else parser
        where.error(f"unrecognized arguments: {' '.join(extra)}")
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    try:
        use_package_dirs(getattr(args, "package_dir", None) or ())
        code = int(args._run(args) or 0)
        sys.stdout.flush()  # here, not at exit: a full or broken stdout is this command's error
        return code
    except NfPinError as exc:
        print(f"nf-pin {args.command}: error: {terminal_text(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"nf-pin {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head` and the like: not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:  # stdout on a full device (`> /dev/full`), a lost terminal: one line, exit 2
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO):
            raise
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit
        print(f"nf-pin {args.command}: error: cannot write the output: {exc.strerror or exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

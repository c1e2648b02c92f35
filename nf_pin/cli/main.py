"""``nf-pin``: the command-line interface.

Each sub-command lives in its own module of :mod:`nf_pin.cli` with two functions,
``add_arguments(parser)`` and ``run(args) -> int``. Errors a user can cause (any
:class:`~nf_pin.exceptions.NfPinError`, or a bad argument) print one line to stderr and exit 2,
without a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import sys
import warnings

from nf_pin.escape import terminal_text
from nf_pin.exceptions import NfPinError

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
    "tune": ("nf_pin.cli.tune", "tune a controller's settings on seeded train tasks (Optuna TPE), write a preset"),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse's own convention)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="nf-pin", description="Neuro-fuzzy adaptive control by dynamic inversion on Pinocchio arms.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        mod = importlib.import_module(module)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def _one_line_warning(message, category, filename, lineno, line=None) -> str:
    return f"nf-pin: warning: {message}\n"


def main(argv: list[str] | None = None) -> int:
    warnings.formatwarning = _one_line_warning  # a warning is one line, like an error
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    try:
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
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:  # stdout on a full device (`> /dev/full`), a lost terminal: one line, exit 2
        import errno
        import os

        if exc.errno not in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO):
            raise
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit
        print(f"nf-pin {args.command}: error: cannot write the output: {exc.strerror or exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

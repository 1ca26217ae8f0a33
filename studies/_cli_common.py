"""What every ``vcpm`` subcommand module shares: exit codes, the parser and the error handling.

``studies.cli`` (the ``vcpm`` command) and ``studies.cli_strength`` (which also runs alone) both
build their parser and run a command through :func:`run_main`, so neither imports the other.
"""

from __future__ import annotations

import argparse
import sys
import warnings

from rve.errors import ConvergenceError, VcpmError

from .outputs import check_outputs
from .provenance import vcpm_version
from .scenefile import input_files

__all__ = ["EXIT_FAILED", "EXIT_INPUT", "EXIT_INTERNAL", "EXIT_INTERRUPTED", "Parser", "make_parser", "run_main",
           "one_line"]

EXIT_FAILED = 1
EXIT_INPUT = 2
EXIT_INTERNAL = 3
EXIT_INTERRUPTED = 130


class Parser(argparse.ArgumentParser):
    """argparse with one-line usage errors (exit code 2)."""

    def error(self, message):
        self.exit(EXIT_INPUT, f"error: {self.prog}: {message} (see `{self.prog} --help`)\n")


def make_parser(registrars) -> argparse.ArgumentParser:
    """The ``vcpm`` parser with the subcommands that each ``registrars`` function adds."""
    p = Parser(prog="vcpm", description="Effective elastic constants with the VCPM lattice particle model.")
    p.add_argument("--version", action="version", version=f"vcpm {vcpm_version()}")
    p.add_argument("--traceback", action="store_true", help="on an unexpected (internal) error, show the traceback")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=Parser)
    for add in registrars:
        add(sub)
    return p


def one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line (an OSError as ``strerror: filename``)."""
    if isinstance(exc, OSError) and exc.strerror:
        text = f"{exc.strerror}: {exc.filename}" if exc.filename else exc.strerror
    else:
        text = str(exc) or type(exc).__name__
    return " ".join(text.split())


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"warning: {' '.join(str(message).split())}", file=sys.stderr)


def _run(args) -> int:
    try:
        inputs = tuple(getattr(args, k) for k in getattr(args, "inputs", ()))
        check_outputs(args, inputs + tuple(str(f) for x in inputs if x for f in input_files(x)))
        return args.func(args)
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except ConvergenceError as exc:
        print(f"error: {one_line(exc)}", file=sys.stderr)
        return EXIT_FAILED
    except (ValueError, TypeError, OSError) as exc:
        print(f"error: {one_line(exc)}", file=sys.stderr)
        return EXIT_INPUT
    except (VcpmError, MemoryError) as exc:
        print(f"error: {type(exc).__name__}: {one_line(exc)}", file=sys.stderr)
        return EXIT_FAILED
    except Exception as exc:
        if args.traceback:
            raise
        print(f"error: internal error ({type(exc).__name__}: {one_line(exc)}); rerun with "
              "`vcpm --traceback ...` and report it", file=sys.stderr)
        return EXIT_INTERNAL


def run_main(parser: argparse.ArgumentParser, argv) -> int:
    """Parse ``argv`` and run its command: the exit code, every error as one line on stderr."""
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version and usage errors (already printed)
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else EXIT_INPUT)
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        return _run(args)


def remove_checkpoint(ck, meta_of) -> None:
    """Delete the checkpoint ``ck`` of a completed run, if the file there is (still) a vcpm checkpoint
    (``meta_of(ck)`` is not None); a file that cannot be removed is a warning, not an error."""
    try:
        if ck.exists() and meta_of(ck) is not None:
            ck.unlink()
    except OSError as exc:
        print(f"warning: the checkpoint {ck} of the completed run could not be removed ({exc.strerror})",
              file=sys.stderr)

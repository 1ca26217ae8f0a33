"""Command line of studies: ``vcpm sweep STUDY --store DIR`` and ``vcpm report STORE -o DIR``.

``register(subparsers)`` adds both commands to the ``vcpm`` parser (``studies.cli``); the
handlers return the exit code: 0 on success, 2 with a one-line ``error: ...`` on bad input (an
invalid study, a damaged or incompatible store, an unreachable scheduler), 130 on Ctrl-C. A
sweep interrupted by Ctrl-C or killed keeps every case that finished; rerunning it computes only
the rest.
"""

from __future__ import annotations

import argparse
import math
import sys

from rve.errors import VcpmError

__all__ = ["register", "sweep_command", "report_command", "main"]


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _guarded(func):
    def run(args) -> int:
        try:
            return func(args)
        except KeyboardInterrupt:
            print("interrupted; finished cases are in the store (rerun to continue)", file=sys.stderr)
            return 130
        except (VcpmError, ValueError, TypeError, OSError) as exc:
            print(f"error: {_one_line(exc)}", file=sys.stderr)
            return 2

    run.__name__ = func.__name__
    run.__doc__ = func.__doc__
    return run


@_guarded
def sweep_command(args) -> int:
    """Run (or resume, or extend) a study into a store."""
    from .runners import run_study

    df = run_study(args.study, args.store, workers=args.workers, scheduler=args.scheduler,
                   retry_failed=args.retry_failed, progress=args.progress, log=print,
                   connect_timeout=args.connect_timeout)
    failed = df[df["status"] == "failed"] if len(df) else df
    for _, r in failed.iterrows():
        print(f"failed case {r['case_index']}: {r['error_type']}: {_one_line(r['error_message'] or '')}")
    return 0


@_guarded
def report_command(args) -> int:
    """Write the HTML (and markdown) report of a store."""
    from pathlib import Path

    from .report import write_report

    out = Path(args.output)
    if not out.exists() and not out.parent.is_dir():
        raise ValueError(f"cannot create {out}: {out.parent} does not exist; create it first.")
    path = write_report(args.store, out, markdown=args.markdown, force=args.force)
    print(f"wrote {path}" + (f" and {path.with_name('report.md')}" if args.markdown else ""))
    return 0


def _number(kind, requirement: str):
    """An argparse ``type`` that accepts ``kind`` (int or float) values meeting ``requirement``
    (positive, finite), with a message saying so instead of Python's conversion error."""
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            value = None
        if value is None or not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"must be {requirement}; got {text!r}")
        return value

    return parse


def register(subparsers) -> None:
    """Add ``sweep`` and ``report`` to an ``argparse`` subparsers object."""
    s = subparsers.add_parser("sweep", help="run a study file into a store (resumes; computes only missing cases)")
    s.add_argument("study", help="study file (.toml or .json)")
    s.add_argument("--store", required=True, help="store directory (created if missing)")
    where = s.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_number(int, "a positive integer"),
                       help="start a local Dask cluster with N worker processes")
    where.add_argument("--scheduler", help="address of a Dask scheduler, e.g. tcp://host:8786")
    s.add_argument("--retry-failed", action="store_true", help="rerun the cases recorded as failed")
    s.add_argument("--progress", action="store_true", help="show a progress bar (cases done, failed, running, ETA)")
    s.add_argument("--connect-timeout", type=_number(float, "a positive number of seconds"), default=10.0,
                   help="seconds to wait for --scheduler (10)")
    s.set_defaults(func=sweep_command)
    r = subparsers.add_parser("report", help="write the HTML report (figures, CSV tables) of a study store")
    r.add_argument("store", help="store directory")
    r.add_argument("-o", "--output", required=True, help="output directory")
    r.add_argument("--markdown", action="store_true", help="also write report.md")
    r.add_argument("--force", action="store_true", help="replace the report in an output directory that has one")
    r.set_defaults(func=report_command)


def main(argv=None) -> int:
    """Entry point with only the study commands (the ``vcpm`` parser registers them too)."""
    p = argparse.ArgumentParser(prog="vcpm")
    register(p.add_subparsers(dest="command", required=True))
    args = p.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

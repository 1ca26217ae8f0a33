"""Provenance of a result: the vcpm version, the git commit and the facts of the process.

Every record a study, a sweep or the command line writes carries :func:`vcpm_version`; study
cases also carry :func:`provenance` (code versions, host, threads, load) and the peak memory of
the case (:func:`reset_peak_rss`, :func:`peak_rss_mib`). This is the one place they are computed.
"""

from __future__ import annotations

import os
import platform
import socket
import subprocess
from pathlib import Path

__all__ = ["vcpm_version", "git_commit", "provenance", "reset_peak_rss", "peak_rss_mib"]

_PROCESS: dict = {}


def vcpm_version() -> str:
    """The installed version of vcpm ("unknown" in a source checkout that was never installed)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("vcpm")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "unknown"


def git_commit() -> str | None:
    """HEAD of the source tree (with ``+dirty`` when tracked files changed), or None outside git."""
    root = Path(__file__).resolve().parents[1]
    try:
        r = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        if r.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return r.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


def provenance() -> dict:
    """Code and machine facts of this process (the fixed ones computed once per process)."""
    import numba

    if not _PROCESS:
        import numpy as np
        import scipy

        _PROCESS.update({
            "vcpm_version": vcpm_version(), "git_commit": git_commit(), "python_version": platform.python_version(),
            "numpy_version": np.__version__, "scipy_version": scipy.__version__, "numba_version": numba.__version__,
            "host": socket.gethostname(), "platform": platform.platform(terse=True), "cpu_count": os.cpu_count(),
        })
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    # the 1-minute load average when the case ended: timings on a shared machine need it beside them
    return {**_PROCESS, "numba_threads": numba.get_num_threads(), "pid": os.getpid(), "load_avg_1min": load}


def reset_peak_rss() -> bool:
    """Reset the resident high-water mark of this process (Linux >= 4.0); False where it cannot."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")  # resets VmHWM
        return True
    except OSError:
        return False


def peak_rss_mib(reset_ok: bool) -> float:
    """The resident high-water mark [MiB] since :func:`reset_peak_rss` (``reset_ok`` its result)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    if not reset_ok:  # the process high-water mark: an upper bound for this case
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return float("nan")  # pragma: no cover

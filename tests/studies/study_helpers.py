"""Computations and a tiny study shared by the study tests (importable by subprocesses and Dask workers)."""

import os
import signal
import time
from pathlib import Path

from studies.computations import register_computation


def count(ctx, *, log: str):
    """Append the case index to ``log`` (one line per execution) and return nothing."""
    with open(log, "a") as fh:
        fh.write(f"{ctx.case.index}\n")
    return {}


def hang(ctx, *, marker_dir: str, index: int = 2):
    """Case ``index`` waits (for SIGKILL) while ``marker_dir/hang`` exists, after touching ``started``."""
    d = Path(marker_dir)
    if ctx.case.index == index and (d / "hang").exists():
        (d / "started").touch()
        time.sleep(120)
    return {}


def flaky(ctx, *, marker: str):
    """Fails until the file ``marker`` exists."""
    if not Path(marker).exists():
        raise RuntimeError(f"marker {marker} missing")
    return {"flaky_ok": True}


def fail_case(ctx, *, index: int = 1):
    """Case ``index`` fails as a generator does that cannot reach a valid target."""
    if ctx.case.index == index:
        raise ValueError(f"case {index} cannot be generated (test)")
    return {}


def unstorable(ctx, *, index: int = 0, kind: str = "dict"):
    """Case ``index`` returns a value the store refuses (``kind``: dict, list, complex, object)."""
    bad = {"dict": {"a": 1}, "list": [1, 2], "complex": 1 + 2j, "object": __import__("numpy").array([None])}[kind]
    return {"bad_value": bad} if ctx.case.index == index else {"bad_value": 1.0}


def crash_once(ctx, *, marker_dir: str, index: int = 1):
    """Kills its own process the first time case ``index`` runs (a worker that dies)."""
    d = Path(marker_dir)
    if ctx.case.index == index and not (d / f"crashed{index}").exists():
        (d / f"crashed{index}").touch()
        os._exit(1)
    return {}


def sigkill_when(proc, marker: Path, what: str, timeout: float = 120) -> None:
    """SIGKILL the subprocess ``proc`` once ``marker`` exists (``what`` names the awaited step in
    the assertion messages); ``proc`` must still run then and the marker appear within ``timeout`` s."""
    t0 = time.time()
    try:
        while not Path(marker).exists():
            assert proc.poll() is None, f"the process ended before {what}"
            assert time.time() - t0 < timeout, f"{what} never started"
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()


for _f in (count, hang, flaky, fail_case, unstorable, crash_once):
    register_computation(_f.__name__, _f, replace=True)


def tiny_study(compute=("KG", "bounds"), phis=(0.1, 0.2), seeds=(0,), cells=(4,), extra=None, name="tiny"):
    """Sphere composite (8 spheres) at a few cells: each case takes a fraction of a second."""
    comp = {c: {} for c in compute} if not isinstance(compute, dict) else compute
    d = {
        "compute": comp,
        "study": {"name": name},
        "materials": {"matrix": {"type": "isotropic", "E": 70e9, "nu": 0.3},
                      "sphere": {"type": "isotropic", "E": 450e9, "nu": 0.17}},
        "scene": {"type": "spheres", "volume_fraction": 0.2, "n": 8, "matrix": "matrix", "inclusion": "sphere",
                  "mc_sweeps": 50},
        "lattice": {"structure": "bcc"},
        "axes": {"grid": {"scene.volume_fraction": list(phis)}, "seeds": list(seeds), "resolutions": list(cells)},
    }
    if extra:
        d.update(extra)
    return d

import os

import numpy as np
import pytest

from rve import Isotropic, material


def pytest_configure(config):
    """Under pytest-xdist (``-n``) each worker runs numba's kernels on one thread: the workers
    already share the cores, and two numba threads per worker on busy cores make small kernels
    many times slower (BENCHMARKS.md, explicit dynamics on one or two threads). Tests that compare
    thread counts set them explicitly."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        import numba

        numba.set_num_threads(1)
    elif (_workers(config) >= 2 and os.environ.get("VCPM_TEST_WARMUP", "1") != "0"
          and not _cache_is_warm(config.rootpath)):
        _warm_up(config)


def _workers(config) -> int:
    n = getattr(config.option, "numprocesses", None)
    return n if isinstance(n, int) else 0


_WARMUP = pytest.StashKey[str]()
#: Seconds a warm-up part may take (48 s cold on the idle 2-core machine, about 5 minutes at load 10).
WARMUP_TIMEOUT = 900

#: (source, kernel) of the kernels that take longest to compile: the warm-up runs unless each has a
#: numba cache index newer than its source (a warm cache costs the warm-up's 10-15 CPU-s for nothing)
_SLOW_TO_COMPILE = (("solvers/_kernels_dynamics.py", "verlet_steps"), ("solvers/_kernels.py", "pair_block_counts"),
                    ("rve/_ellipsoid_kernels.py", "mc_sweep"), ("rve/_hardsphere_kernels.py", "fire_relax"))


def _cache_is_warm(root) -> bool:
    from pathlib import Path

    cache = os.environ.get("NUMBA_CACHE_DIR")
    for source, kernel in _SLOW_TO_COMPILE:
        src = Path(root) / source
        if not src.exists():
            return False
        name = f"{src.stem}.{kernel}-*.nbi"
        where = Path(cache).glob(f"{src.parent.name}_*/{name}") if cache else (src.parent / "__pycache__").glob(name)
        found = list(where)
        if not any(f.stat().st_mtime >= src.stat().st_mtime for f in found):
            return False
    return True


def _warm_up(config) -> None:
    """Compile the numba kernels once, in two processes, before the xdist workers start
    (``tests/_warmup.py``): on a cold cache both workers would otherwise compile most kernels at
    the same time. ``VCPM_TEST_WARMUP=0`` skips it; a failed part only costs its time."""
    import subprocess
    import sys
    import time

    t0 = time.monotonic()
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    procs = [subprocess.Popen([sys.executable, "-m", "tests._warmup", str(k)], cwd=config.rootpath, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) for k in (0, 1)]
    notes = []
    for p in procs:
        try:
            notes.append(p.communicate(timeout=WARMUP_TIMEOUT)[1].strip())
        except subprocess.TimeoutExpired:  # never hold the suite: the tests compile what is left
            p.kill()
            notes.append(f"part stopped after {WARMUP_TIMEOUT} s")
    config.stash[_WARMUP] = f"numba warm-up: {time.monotonic() - t0:.0f} s" + "".join(f"; {n}" for n in notes if n)


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    if _WARMUP in config.stash:
        terminalreporter.write_line(config.stash[_WARMUP])


def pytest_collection_modifyitems(config, items):
    """Files with slow tests first (a stable sort; each file's tests stay together for its module
    fixtures): pytest-xdist hands out tests in this order, so the long physics runs start early on
    both workers and the many short tests fill the end, instead of one long test running alone at
    the end of the suite."""
    slow_files = {item.path for item in items if item.get_closest_marker("slow") is not None}
    items.sort(key=lambda item: item.path not in slow_files)


# Single-crystal constants [Pa] of the dissertation's Table 3.5.3 crystals (rve.library, sources there).
METALS = {name: material(name) for name in ("Al", "Cu", "W", "Fe")}

PLY = material("carbon_epoxy_ply")

POISSON = (-0.5, 0.0, 0.2, 0.3, 0.45, 0.49, 0.4999)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture
def steel():
    return Isotropic(E=210e9, nu=0.3)


def rel_err(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.abs(a - b).max() / np.abs(b).max())


def two_phase_labels(shape, seed=0, fraction=0.3):
    """A smooth random two-phase image (thresholded Gaussian-filtered noise), periodic."""
    from scipy.ndimage import gaussian_filter

    r = np.random.default_rng(seed)
    f = gaussian_filter(r.standard_normal(shape), sigma=max(1.0, shape[0] / 8), mode="wrap")
    return (f > np.quantile(f, 1 - fraction)).astype(np.int64)


def discretize_rotated(scene, *args, boundaries=None, **kw):
    """A polycrystal on one rotated lattice per grain (``lattice.grains``), whatever the default.

    Tests of the rotated-lattice machinery (overlaps, seams, balances) call this; since issue 18
    ``lattice.discretize`` puts 3D cubic polycrystals on the global lattice and one grain on its
    crystal's own lattice, so a one-grain scene goes to ``discretize_grains`` directly (its seam).
    """
    import dataclasses

    from lattice import discretize
    from lattice.build import discretize_grains
    from lattice.options import as_grain_boundaries

    opts = dataclasses.replace(as_grain_boundaries(boundaries), lattice="rotated")
    if scene.n_grains == 1:
        for name in ("max_memory", "check_stability", "shells"):
            kw.setdefault(name, None if name != "check_stability" else True)
        return discretize_grains(scene, *args, boundaries=opts, **kw)
    return discretize(scene, *args, boundaries=opts, **kw)

"""Benchmark: particle-steps per second of solvers.dynamics (bond breaking on) against solvers.explicit.verlet.

Run ``python benchmarks/bench_dynamics.py [--sizes 1e4 1e5 5e5] [--threads 1 2]``.

Each case is a homogeneous specimen (``lattice.specimen``: free surfaces; isotropic E = 70 GPa,
nu = 0.3, rho = 2700) of about the requested number of particles on the 2D hexagonal lattice (1
shell) and the 3D bcc lattice (2 shells), with random initial velocities, undamped, at 0.5 x the
stable time step, a critical stretch on every bond (checked every step; a few bonds break). The
step loop is timed after a warm-up (the first call compiles): ``dynamics`` runs ``--steps`` steps
in one call; ``solvers.explicit.verlet`` (the periodic-RVE driver, no breaking) one Python call per
step. Printed per case and thread count: particles, bonds, seconds per step, particle-steps per
second, ns per particle-step, and two memory-bandwidth figures over the copy bandwidth of numpy
measured at the start (``2 x bytes / time`` of a 256 MB array copy): ``floor``, the bond data
(ends, directions, k, tau, w, threshold, state) read once and the particle state (u, v, a, mass)
read and written once per step; and ``stream``, what the four
passes of ``solvers._kernels_dynamics`` touch (every array each pass reads or writes, gathers
included, counted once per pass: an upper figure, since gathers hit cache). ``floor`` keeps the
per-bond constants as the model stores them (the figure of the first version of this table); the
kernels read them from tables of a few rows per bond type instead, so ``stream`` can fall below it.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

import rve
from lattice import CriticalStretch, FailureCriteria
from lattice.specimen import specimen
from lattice.structures import get_structure
from solvers.dynamics import dynamics, specimen_masses
from solvers.explicit import stable_time_step, verlet

MAT = rve.Isotropic(E=70e9, nu=0.3, density=2700.0)
CASES = {"hex": 1, "bcc": 2}


def copy_bandwidth(nbytes: int = 256 * 2**20, repeat: int = 5) -> float:
    """Bytes per second of a numpy array copy (read + write), best of ``repeat``."""
    a = np.ones(nbytes // 8)
    b = np.empty_like(a)
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        np.copyto(b, a)
        best = min(best, time.perf_counter() - t0)
    return 2.0 * nbytes / best


def floor_bytes(model) -> int:
    """The least bytes a step moves: bond data once (ends 16, direction 8d, k 8, tau 16, w 16,
    threshold 8, state 8) and particle state read and written (u, v, a: 2 x 3 x 8d; mass 8)."""
    n, m, d = model.n_particles, model.n_bonds, model.dim
    return int(m * (16 + 8 * d + 8 + 16 + 16 + 8 + 8) + n * (48 * d + 8))


def step_bytes(model) -> int:
    """Bytes the four passes of one dynamics step stream (solvers._kernels_dynamics: constants by
    type in small tables, uint32 indices, uint16 types, the kick fused with the next drift)."""
    n, m, d = model.n_particles, model.n_bonds, model.dim
    G = model.n_vcells
    elong = m * (8 + 2 + 8 + 8) + 2 * m * d * 8  # bonds, btype, broken_at, dl; u[i], u[j]
    cells = 2 * m * (4 + 2 + 8) + n * G * (8 + 16)  # inc_bond, inc_type, dl gathers; cell_ptr, S, P
    grad = m * (8 + 2 + 1 + 8 + 8 + 8) + 2 * m * 16  # bonds, btype, vcell, dl, broken_at, g; S, P gathers
    kick = 2 * m * (4 + 2 + 8) + n * (8 + 8 + d * 8 * 7)  # incidence, g gathers; inc_ptr, minv, u/v r/w, a, f, dof_bc
    return int(elong + cells + grad + kick)


def plate(structure: str, n_target: float):
    st = get_structure(structure, CASES[structure])
    a = 1e-3
    per_cell = st.n_basis
    cells = max(4, int(round((n_target / per_cell) ** (1.0 / st.dim))))
    edge = np.diag(st.cell) * a
    if st.dim == 2:  # a square plate
        nx = int(round(np.sqrt(n_target / per_cell * edge[1] / edge[0])))
        size = (nx * edge[0], max(2, int(round(n_target / per_cell / nx))) * edge[1])
    else:
        size = tuple(cells * edge)
    return specimen(MAT, structure, size, a, shells=CASES[structure])


def time_dynamics(sp, steps: int, threads: int) -> float:
    m = specimen_masses(sp)
    dt = 0.5 * stable_time_step(sp.model, m)
    init, step = dynamics(sp.model, m, dt, criteria=FailureCriteria(CriticalStretch(2e-3)), threads=threads)
    rng = np.random.default_rng(0)
    s = step(init(v=rng.standard_normal((sp.model.n_particles, sp.model.dim))), 2)  # warm-up
    t0 = time.perf_counter()
    s = step(s, steps)
    return (time.perf_counter() - t0) / steps


def time_verlet(sp, steps: int, threads: int) -> float:
    m = specimen_masses(sp)
    init, step = verlet(sp.model, m, 0.5 * stable_time_step(sp.model, m), threads=threads)
    rng = np.random.default_rng(0)
    s = step(init(v=rng.standard_normal((sp.model.n_particles, sp.model.dim))))  # warm-up
    t0 = time.perf_counter()
    for _ in range(steps):
        s = step(s)
    return (time.perf_counter() - t0) / steps


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=float, nargs="+", default=[1e4, 1e5, 5e5])
    ap.add_argument("--structures", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--work", type=float, default=2e7, help="particle-steps per timing (sets the steps)")
    args = ap.parse_args(argv)
    bw = copy_bandwidth()
    print(f"numpy copy bandwidth {bw / 1e9:.2f} GB/s; numba threads available {numba.config.NUMBA_NUM_THREADS}")
    print(f"{'lattice':>7} {'particles':>9} {'bonds':>9} {'thr':>3} {'driver':>8} {'s/step':>9} {'p-steps/s':>10} "
          f"{'ns/p-step':>9} {'floor ns':>8} {'stream ns':>9}")
    for structure in args.structures:
        for n in args.sizes:
            sp = plate(structure, n)
            model = sp.model
            floor = floor_bytes(model) / bw / model.n_particles * 1e9
            stream = step_bytes(model) / bw / model.n_particles * 1e9
            steps = max(5, int(args.work / model.n_particles))
            for threads in args.threads:
                for driver, fn, k in (("dynamics", time_dynamics, steps), ("verlet", time_verlet, max(3, steps // 5))):
                    t = fn(sp, k, threads)
                    print(f"{structure:>7} {model.n_particles:9d} {model.n_bonds:9d} {threads:3d} {driver:>8} "
                          f"{t:9.4f} {model.n_particles / t:10.3g} {t / model.n_particles * 1e9:9.1f} {floor:8.1f} "
                          f"{stream:9.1f}",
                          flush=True)


if __name__ == "__main__":
    main()

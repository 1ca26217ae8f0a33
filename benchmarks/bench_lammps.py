"""Benchmark: particle-steps per second of LAMMPS peri/pmb and of vcpm's solvers.dynamics on the same block.

Run ``python benchmarks/bench_lammps.py [--cells 40] [--steps 200] [--threads 1 2]``. LAMMPS is not
a vcpm dependency: ``pip install lammps`` (its PERI and OPENMP packages), which needs Debian's
MPICH runtime (``apt-get install libmpich12``) under the name ``libmpi.so.12``: a symlink to
``libmpich.so.12`` in a directory on ``LD_LIBRARY_PATH``. Without an importable lammps the script
says so in one line and exits with status 1.

The block: ``cells``^3 particles on a simple cubic lattice of spacing a = 0.5 mm (40^3 = 64,000),
free surfaces; bonds to the 6 + 12 nearest neighbours (LAMMPS: horizon 1.5 a; vcpm: 'sc', 2
shells), a critical stretch of 5e-4 (bonds break during the run), random initial velocities
(1 m/s rms per component, seeded), velocity Verlet at a step of 1e-8 s (LAMMPS ``fix nve``; vcpm
``solvers.dynamics`` at the same step, at most its stable step). Each code runs a warm-up, then
``--steps`` steps are timed (LAMMPS ``run N pre no post no``; vcpm one ``step(state, N)``).
Threads: LAMMPS ``-sf omp -pk omp N`` (OPENMP package), vcpm numba threads.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

A = 0.5e-3
RHO, E, NU = 2200.0, 14.9e9, 0.25  # the LAMMPS peri example's density; E of its c (below)
S00 = 5e-4
DT = 1e-8


def lammps_or_exit():
    try:
        from lammps import lammps
    except Exception as exc:  # ImportError, or OSError from a missing MPI runtime
        print(f"bench_lammps: lammps is not importable ({type(exc).__name__}: {exc}); "
              "pip install lammps, apt-get install libmpich12, libmpi.so.12 on LD_LIBRARY_PATH.")
        sys.exit(1)
    try:
        lammps(cmdargs=["-log", "none", "-screen", "none"]).close()
    except Exception as exc:
        print(f"bench_lammps: lammps does not start ({type(exc).__name__}: {exc}); "
              "it loads the MPICH runtime as libmpi.so.12 (apt-get install libmpich12; a symlink on LD_LIBRARY_PATH).")
        sys.exit(1)
    return lammps


def run_lammps(lammps, cells: int, steps: int, threads: int) -> tuple[float, int]:
    """(seconds per step, particles) of peri/pmb on the block (18 bonds per interior particle)."""
    delta = 1.5 * A
    c = 18.0 * (E / (3.0 * (1.0 - 2.0 * NU))) / (np.pi * delta**4)  # PMB micromodulus from the bulk modulus
    hi = cells - 0.5  # lattice units: cells^3 points
    L = lammps(cmdargs=["-log", "none", "-screen", "none", "-sf", "omp", "-pk", "omp", str(threads)])
    for cmd in ("units si", "boundary s s s", "atom_style peri", "atom_modify map array",
                f"neighbor {0.2 * A} bin", f"lattice sc {A}", f"region box block -0.5 {hi} -0.5 {hi} -0.5 {hi}",
                "create_box 1 box", "create_atoms 1 region box", "pair_style peri/pmb",
                f"pair_coeff * * {c:.6e} {delta} {S00} 0.25", f"set group all density {RHO}",
                f"set group all volume {A**3}",
                "variable vx atom 1.0*normal(0,1,4711)", "variable vy atom 1.0*normal(0,1,4712)",
                "variable vz atom 1.0*normal(0,1,4713)", "velocity all set v_vx v_vy v_vz",
                "fix F1 all nve", f"timestep {DT}", "thermo 0", "run 10"):
        L.command(cmd)
    n = L.get_natoms()
    t0 = time.perf_counter()
    L.command(f"run {steps} pre no post no")
    t = (time.perf_counter() - t0) / steps
    L.close()
    return t, n


def run_vcpm(cells: int, steps: int, threads: int) -> tuple[float, int, float, int]:
    """(seconds per step, particles, bonds per particle, bonds broken) of solvers.dynamics on the block."""
    import rve
    from lattice import CriticalStretch, FailureCriteria
    from lattice.specimen import specimen
    from solvers.dynamics import dynamics, specimen_masses
    from solvers.explicit import stable_time_step

    sp = specimen(rve.Isotropic(E=E, nu=NU, density=RHO), "sc", (cells * A,) * 3, A, shells=2)
    model = sp.model
    m = specimen_masses(sp)
    dt = min(DT, 0.9 * stable_time_step(model, m))
    init, step = dynamics(model, m, dt, criteria=FailureCriteria(CriticalStretch(S00)), threads=threads)
    v0 = 1.0 * np.random.default_rng(0).standard_normal((model.n_particles, 3))
    s = step(init(v=v0), 10)
    t0 = time.perf_counter()
    s = step(s, steps)
    t = (time.perf_counter() - t0) / steps
    return t, model.n_particles, 2.0 * model.n_bonds / model.n_particles, s.n_broken


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=40)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args(argv)
    lammps = lammps_or_exit()
    print(f"{'code':>16} {'thr':>3} {'particles':>9} {'bonds/p':>7} {'s/step':>9} {'p-steps/s':>10} {'ns/p-step':>9}")
    for threads in args.threads:
        t, n = run_lammps(lammps, args.cells, args.steps, threads)
        bp = 18.0
        print(f"{'lammps peri/pmb':>16} {threads:3d} {n:9d} {bp:7.1f} {t:9.5f} {n / t:10.3g} {t / n * 1e9:9.1f}",
              flush=True)
        t, n, bp, broken = run_vcpm(args.cells, args.steps, threads)
        print(f"{'vcpm dynamics':>16} {threads:3d} {n:9d} {bp:7.1f} {t:9.5f} {n / t:10.3g} {t / n * 1e9:9.1f}"
              f"  ({broken} bonds broken)", flush=True)


if __name__ == "__main__":
    main()

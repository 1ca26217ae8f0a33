"""Compile (and cache) the numba kernels once, in two processes, before the test workers start.

``python -m tests._warmup PART`` runs tiny models through the public API so that numba compiles the
kernels the suite uses and writes them to its cache (``cache=True``). Without it, on a cold cache,
both pytest-xdist workers compile most kernels themselves, at the same time: the compiling is done
twice (measured on the fast tier: verlet_steps, the grain-AMG block kernels, the packing kernels
each compiled by both workers). ``tests/conftest.py`` starts the two parts side by side under
``-n`` and waits for them; a failure here only costs the time (the tests compile what they need).

The parts are balanced by measured compile time: part 0 the dynamics and the lattice kernels,
part 1 the packing, the preconditioner and the fracture kernels.
"""

from __future__ import annotations

import sys
import warnings

import numpy as np

STEEL = dict(E=200e9, nu=0.3, density=7800.0)


def _dynamics() -> None:
    import rve
    from lattice import CriticalStretch, FailureCriteria
    from lattice.specimen import specimen
    from solvers.dynamics import Load, dynamics, specimen_masses
    from solvers.explicit import stable_time_step

    mat = rve.Isotropic(**STEEL)
    for structure, size in (("hex", (6e-3, 5e-3)), ("bcc", (3e-3, 3e-3, 3e-3))):
        sp = specimen(mat, structure, size, 1e-3)
        m = specimen_masses(sp)
        dt = 0.5 * stable_time_step(sp.model, m)
        init, step = dynamics(sp.model, m, dt)
        step(init(), 2)
        loads = (Load("pull", np.arange(2), "velocity", 0, 1.0), Load("push", np.arange(2, 4), "force", 0, 1.0))
        init, step = dynamics(sp.model, m, dt, criteria=FailureCriteria((CriticalStretch(1e-3),)), loads=loads,
                              damping=1e3)
        step(init(), 2)


def _lattice() -> None:
    import lattice
    import rve
    import solvers

    cu = rve.material("Cu")
    for dim, structure in ((2, "hex"), (3, "bcc")):
        s = rve.spheres(0.1, n=8, matrix=rve.Isotropic(70e9, 0.3), inclusion=rve.Isotropic(400e9, 0.2), dim=dim,
                        seed=0)
        m = lattice.discretize(s, structure, cells=6)
        solvers.homogenize(m, method="cg", only="KG")
        solvers.homogenize(m, method="direct", only="KG")
    poly = rve.polycrystal(3, cu, seed=0)
    for lat in ("global", "rotated"):
        solvers.homogenize(lattice.discretize(poly, "bcc", cells=6, boundaries={"lattice": lat}), only="KG")
    labels = np.zeros((4, 4, 4), dtype=np.int64)
    labels[2:] = 1
    lattice.discretize(rve.voxels(labels, [rve.Isotropic(70e9, 0.3), rve.Isotropic(400e9, 0.2)]), "sc", cells=4)


def _packing() -> None:
    import rve

    rve.ellipsoids(0.05, 16, 3.0, matrix=rve.Isotropic(70e9, 0.3), inclusion=rve.Isotropic(400e9, 0.2), seed=0)
    rve.polycrystal(4, rve.material("Cu"), seed=0, hard_core=0.3)
    rve.spheres(0.3, n=6, matrix=rve.Isotropic(70e9, 0.3), inclusion=rve.Isotropic(400e9, 0.2), seed=0)


def _fracture() -> None:
    import lattice
    import rve
    from lattice import CriticalStretch, FailureCriteria
    from solvers import fracture, uniaxial_stress

    for dim, structure in ((2, "hex"), (3, "bcc")):
        s = rve.spheres(0.1, n=8, matrix=rve.Isotropic(70e9, 0.3), inclusion=rve.Isotropic(400e9, 0.2), dim=dim,
                        seed=0)
        m = lattice.discretize(s, structure, cells=6)
        crit = FailureCriteria((CriticalStretch(4e-4), CriticalStretch(8e-4)))
        for method in ("cg", "direct") if dim == 2 else ("cg",):
            fracture.run(m, crit, uniaxial_stress([1, 0, 0][:dim], dim),
                         settings=fracture.FractureSettings(method=method, max_events=3))


PARTS = {0: (_dynamics, _lattice), 1: (_packing, _fracture)}


def main(part: int) -> int:
    warnings.simplefilter("ignore")
    failed = 0
    for job in PARTS[part]:
        try:
            job()
        except Exception as exc:  # a warm-up never fails the suite: the tests compile what is left
            print(f"warm-up {job.__name__} skipped: {type(exc).__name__}: {exc}", file=sys.stderr)
            failed += 1
    return failed


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1])))

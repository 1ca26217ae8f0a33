"""Break sequences of small 2D / 3D fracture cases, saved and compared between two versions of the solver.

``python benchmarks/fracture_sequences.py save DIR [CASE ...]`` runs the cases (each to failure or
80 events) and writes ``DIR/CASE.npz`` (every broken bond with its event, the curve, the status);
``python benchmarks/fracture_sequences.py compare DIR_A DIR_B`` prints per case whether the break
sequences and statuses are the same and the largest curve-stress difference relative to the peak.
Used for benchmarks/results/strength_perf.md (before / after of the one-right-hand-side solves).
"""

import glob
import os
import sys
import time
import warnings

import numpy as np


def _cases():
    import lattice
    import rve
    from lattice.failure import CriticalStretch, FailureCriteria, Weibull
    from rve.composite import spheres
    from solvers import fracture, loading

    warnings.simplefilter("ignore")
    AL = rve.Isotropic(E=70e9, nu=0.3)
    INCL = rve.Isotropic(E=450e9, nu=0.17)
    s2 = spheres(0.3, n=5, matrix=AL, inclusion=INCL, seed=3, dim=2, box=1e-3)
    m2 = lattice.discretize(s2, "hex", cells=16)
    s3 = spheres(0.3, n=8, matrix=AL, inclusion=INCL, seed=1, box=1e-3)
    m3 = lattice.discretize(s3, "bcc", cells=6)
    critW = FailureCriteria((CriticalStretch(4e-4), CriticalStretch(8e-4)), disorder=Weibull(6.0, seed=1))
    crit = FailureCriteria((CriticalStretch(4e-4), CriticalStretch(8e-4)), interface="arithmetic")
    F = fracture.FractureSettings
    return {
        "2d_ux_direct": (m2, critW, loading.uniaxial_stress([1, 0], 2), F(method="direct")),
        "2d_ux_cg": (m2, critW, loading.uniaxial_stress([1, 0], 2), F(method="cg")),
        "2d_uxy_cg": (m2, crit, loading.uniaxial_stress([1, 1], 2), F(method="cg")),
        "2d_stress_cg": (m2, critW, loading.stress_path([1, 0.5, 0], 2), F(method="cg")),
        "2d_mixedq_cg": (m2, critW, loading.mixed({0: 1.0}, {1: 2e10, 2: 0.0}, 2), F(method="cg")),
        "3d_ux_cg": (m3, crit, loading.uniaxial_stress([1, 0, 0]), F()),
        "3d_u122_cg": (m3, critW, loading.uniaxial_stress([1, 2, 2]), F(max_events=80)),
        "3d_stress_cg": (m3, crit, loading.stress_path([1, 1, 0, 0, 0, 0]), F(max_events=80)),
           "3d_mixedq_cg": (m3, critW, loading.mixed({0: 1.0}, {1: 2e10, 2: 0.0, 3: 0.0, 4: 0.0, 5: 1e10}),
                         F(max_events=80)),
        "3d_strain_cg": (m3, crit, loading.strain_path([1, -0.3, -0.3, 0, 0, 0]), F(max_events=80)),
        "3d_ux_fft": (m3, crit, loading.uniaxial_stress([1, 0, 0]),
                      F(method="cg", preconditioner="fft", max_events=80)),
    }


def save(out, only=()):
    from solvers import fracture

    os.makedirs(out, exist_ok=True)
    for name, (m, c, p, st) in _cases().items():
        if only and name not in only:
            continue
        t = time.perf_counter()
        r = fracture.run(m, c, p, settings=st)
        wall = time.perf_counter() - t
        np.savez(f"{out}/{name}.npz", sequence=r.broken[["bond", "event"]].to_numpy(),
                 stress=r.curve.stress.to_numpy(), strain=r.curve.strain.to_numpy(), status=np.array(r.status))
        print(f"{name}: {r.status} events {r.info['events']} solves {r.info['solves']} it {r.info['iterations']} "
              f"broken {len(r.broken)} strength {r.strength:.6e} wall {wall:.2f}s load {os.getloadavg()[0]:.2f}",
              flush=True)


def compare(a, b):
    for f in sorted(glob.glob(f"{a}/*.npz")):
        n = os.path.basename(f)
        g = f"{b}/{n}"
        if not os.path.exists(g):
            print(n, "missing")
            continue
        x, y = np.load(f), np.load(g)
        same = x["sequence"].shape == y["sequence"].shape and np.array_equal(x["sequence"], y["sequence"])
        if x["stress"].shape == y["stress"].shape:
            ds = np.abs(x["stress"] - y["stress"]).max() / np.abs(x["stress"]).max()
        else:
            ds = float("nan")
        print(f"{n}: same sequence {same} ({len(x['sequence'])} / {len(y['sequence'])} bonds), "
              f"status {x['status']} / {y['status']}, max |d stress|/peak {ds:.2e}")


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[1] == "save":
        save(sys.argv[2], sys.argv[3:])
    elif len(sys.argv) == 4 and sys.argv[1] == "compare":
        compare(sys.argv[2], sys.argv[3])
    else:
        sys.exit(__doc__)

"""C, K, G of one small model of every scene type and solver path, saved and compared between two
versions (a refactor must leave them unchanged to round-off).

``python benchmarks/solver_identity.py save DIR`` writes ``DIR/CASE.npz``;
``python benchmarks/solver_identity.py compare DIR_A DIR_B`` prints the largest relative
difference of C (or K, G) per case.
"""

import glob
import os
import sys
import warnings

import numpy as np


def _cases():
    import lattice
    import rve

    al = rve.Isotropic(E=70e9, nu=0.3)
    sic = rve.Isotropic(E=450e9, nu=0.17)
    cu = rve.Cubic(168.4e9, 121.4e9, 75.4e9)
    sph2 = rve.spheres(0.3, n=5, matrix=al, inclusion=sic, seed=3, dim=2, box=1e-3)
    sph3 = rve.spheres(0.2, n=4, matrix=al, inclusion=sic, seed=1, box=1e-3)
    lam = rve.laminate([(al, 0.4, 0.0), (sic, 0.6, 30.0)], "z")
    poly = rve.polycrystal(8, cu, seed=2)
    labels = np.zeros((6, 6, 6), dtype=int)
    labels[:3] = 1
    vox = rve.voxels(labels, [al, sic])
    hom = rve.homogeneous(al)
    d = lattice.discretize
    return {
        "hom_bcc_cg": (d(hom, "bcc", cells=4), {}),
        "hom_hex_direct": (d(rve.homogeneous(al, dim=2), "hex", cells=8), {"method": "direct"}),
        "lam_sc": (d(lam, "sc", cells=6), {}),
        "vox_bcc_kubc": (d(vox, "bcc", cells=6), {"bc": "kubc"}),
        "sph2_hex": (d(sph2, "hex", cells=16), {}),
        "sph3_bcc_amg": (d(sph3, "bcc", cells=6), {"method": "cg", "preconditioner": "amg"}),
        "sph3_bcc_kg": (d(sph3, "bcc", cells=6), {"only": "KG"}),
        "poly_global": (d(poly, "bcc", cells=8), {}),
        "poly_global_fft": (d(poly, "bcc", cells=8), {"method": "cg", "preconditioner": "fft"}),
    }


def save(out):
    from solvers import homogenize

    warnings.simplefilter("ignore")
    os.makedirs(out, exist_ok=True)
    for name, (m, kw) in _cases().items():
        h = homogenize(m, **kw)
        C = np.full((1, 1), np.nan) if h.C is None else h.C
        np.savez(f"{out}/{name}.npz", C=C, KG=np.array([h.K, h.G]), energies=h.energies)
        print(f"{name}: K {h.K:.6e} G {h.G:.6e}", flush=True)


def compare(a, b):
    for f in sorted(glob.glob(f"{a}/*.npz")):
        n = os.path.basename(f)
        if not os.path.exists(f"{b}/{n}"):
            print(n, "missing")
            continue
        x, y = np.load(f), np.load(f"{b}/{n}")
        rel = {k: float(np.nanmax(np.abs(x[k] - y[k])) / np.nanmax(np.abs(x[k]))) for k in ("C", "KG", "energies")
               if np.any(np.isfinite(x[k]))}
        print(n, " ".join(f"{k} {v:.1e}" for k, v in rel.items()))


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "save":
        save(sys.argv[2])
    elif len(sys.argv) == 4 and sys.argv[1] == "compare":
        compare(sys.argv[2], sys.argv[3])
    else:
        sys.exit(__doc__)

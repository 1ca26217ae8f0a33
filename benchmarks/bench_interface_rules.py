"""Which interface rule converges best? Laminates against their exact stiffness.

For each two-phase laminate (ply fractions 0.5/0.5 unless stated) and lattice, prints the maximum
relative error of the diagonal of C against ``rve.bounds(scene)["C_exact"]`` as ``cells`` doubles,
for the three interface rules of ``lattice.discretize``. The index of the worst component is given
in brackets (Voigt 0..5).

Usage: ``python benchmarks/bench_interface_rules.py [--cells 4 8 16 32]``
"""

import argparse

import numpy as np

import lattice
import lattice.options
import rve
import solvers

PLY = rve.material("carbon_epoxy_ply")
MATRIX = rve.material("composite_matrix")  # Table 4.5.1
SPHERE = rve.material("composite_particle")
SOFT = rve.Isotropic(E=70e6, nu=0.3)
INCOMPRESSIBLE = rve.Isotropic(E=1e9, nu=0.4999)
COMPRESSIBLE = rve.Isotropic(E=1e9, nu=0.3)

CASES = [
    ("0/90 carbon-epoxy ply", [(PLY, 0.5, 0), (PLY, 0.5, 90)], "sc"),
    ("70/450 GPa (contrast 6.4)", [(MATRIX, 0.5, 0), (SPHERE, 0.5, 0)], "bcc"),
    ("70/450 GPa, fractions 0.3/0.7", [(MATRIX, 0.3, 0), (SPHERE, 0.7, 0)], "fcc"),
    ("contrast 1e3", [(MATRIX, 0.5, 0), (SOFT, 0.5, 0)], "bcc"),
    ("nu 0.4999 / 0.3", [(INCOMPRESSIBLE, 0.5, 0), (COMPRESSIBLE, 0.5, 0)], "sc"),
]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, nargs="+", default=[4, 8, 16, 32])
    ap.add_argument("--rules", nargs="+", default=list(lattice.options.INTERFACE_RULES))
    args = ap.parse_args()
    print(f"{'laminate':32} {'lattice':7} {'rule':11} " + " ".join(f"{'cells=' + str(c):>13}" for c in args.cells))
    for title, plies, struct in CASES:
        scene = rve.laminate(plies)
        C_exact = rve.bounds(scene)["C_exact"]
        for rule in args.rules:
            cols = []
            for c in args.cells:
                h = solvers.homogenize(lattice.discretize(scene, struct, cells=c, interface=rule))
                d = np.abs(np.diag(h.C) - np.diag(C_exact)) / np.diag(C_exact)
                cols.append(f"{d.max():9.2e}({d.argmax()})")
            print(f"{title:32} {struct:7} {rule:11} " + " ".join(f"{s:>13}" for s in cols))


if __name__ == "__main__":
    main()

"""The first-order limit of two resolutions for aligned fibres, against Mori-Tanaka and the HS-Willis bounds.

Run ``python benchmarks/bench_fibre_extrapolation.py`` (``--cells 12 16 24``, ``--seeds 0 1 2``,
``--pairs 12:16 16:24`` the pairs to print (default: all of ``--cells``), ``--save runs.npz`` keeps
every run's C for later pairs). Aligned prolate spheroids of aspect 5
(``composite_matrix`` / ``composite_particle``) at phi = 0.05 (20 fibres) and 0.2 (100 fibres),
bcc, default 'series' interface rule, full C; every resolution of ``--cells`` once per seed, then
every pair of them through ``solvers.extrapolate`` with the finer model (so the limit gets the
bound check that ``solvers.homogenize_extrapolated`` runs). Reported per run and per pair: % from
MT (the HS-Willis lower bound of ``rve.bounds``, which is MT for aligned spheroids) of the five
transversely isotropic constants at the scene's phi; ``qf_lo`` / ``qf_up``: how far C - C_lower /
C_upper - C fail to be positive semi-definite (Mandel form, relative to the bound's spectral norm,
``lattice.references.quadratic_form_excess``; 0 when inside, in %); the TI residual about the fibre
axis (``transversely_isotropic_constants``: Frobenius norm of C minus its average over rotations
about z, over |C|), and about x for comparison (the anisotropy a TI test must detect); the bound
check's verdict of the limit (``Extrapolation.bounds``); CPU seconds (process time, the runs of a
pair summed).
"""

from __future__ import annotations

import argparse
import itertools
import time
import warnings

import numpy as np

import lattice
import rve
import solvers
from lattice.references import quadratic_form_excess
from rve.estimates import transversely_isotropic_constants as ti
from solvers.extrapolate import extrapolate

MATRIX = rve.material("composite_matrix")
FIBRE = rve.material("composite_particle")
KEYS = ("C11", "C12", "C13", "C33", "C44")
CASES = ((0.05, 20), (0.2, 100))


def scene(phi: float, n: int, seed: int):
    """The aligned aspect-5 spheroid composite of the benchmark (fibres along z)."""
    return rve.ellipsoids(phi, n, 5.0, matrix=MATRIX, inclusion=FIBRE, orientation="aligned", seed=seed)


def _run(s, cells: int) -> tuple:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c0 = time.process_time()
        m = lattice.discretize(s, "bcc", cells=cells)
        h = solvers.homogenize(m)
    return m, h, time.process_time() - c0


def _row(label: str, C, lo, up, cpu: float, verdict: str = "") -> str:
    d, r = ti(C), ti(lo)
    return (f"{label:>12}" + "".join(f"{100 * (d[k] / r[k] - 1):>8.2f}" for k in KEYS)
            + "".join(f"{100 * max(quadratic_form_excess(a, b), 0):>8.3f}" for a, b in ((C, lo), (-C, -up)))
            + f"{d['residual']:>8.4f}{ti(C, axis=0)['residual']:>8.4f}{cpu:>7.1f}  {verdict}")


def bench(phi: float, n: int, cells_list, seeds, saved: dict, pairs=None) -> None:
    print(f"\nAligned spheroids, aspect 5, phi = {phi}, {n} fibres, bcc, series rule: % from MT (= HS-Willis lower) "
          "at phi; qf_lo / qf_up % of the bound; TI residual about z (fibres) and x; CPU s")
    print(f"{'seed cells':>12}" + "".join(f"{k:>8}" for k in KEYS) + f"{'qf_lo':>8}{'qf_up':>8}{'TI z':>8}"
          f"{'TI x':>8}{'CPU':>7}  limit's bound check")
    for seed in seeds:
        s = scene(phi, n, seed)
        b = rve.bounds(s)
        lo, up = b["C_hs_lower"], b["C_hs_upper"]
        runs = {c: _run(s, c) for c in cells_list}
        for c, (_m, h, cpu) in runs.items():
            saved[f"C_{phi}_{seed}_{c}"], saved[f"cpu_{phi}_{seed}_{c}"] = h.C, cpu
            print(_row(f"{seed} {c}", h.C, lo, up, cpu))
        for c1, c2 in pairs or itertools.combinations(sorted(cells_list), 2):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                x = extrapolate(runs[c1][1], runs[c2][1], c1, c2, model=runs[c2][0])
            verdict = "inside" if x.bounds.inside else x.bounds.text()
            print(_row(f"{seed} {c1}>{c2}", x.C, lo, up, runs[c1][2] + runs[c2][2], verdict))
        saved[f"lo_{phi}_{seed}"], saved[f"up_{phi}_{seed}"] = lo, up


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[12, 16, 24])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--phi", type=float, nargs="+", default=[phi for phi, _ in CASES],
                    help="fractions among 0.05 (20 fibres) and 0.2 (100 fibres)")
    ap.add_argument("--pairs", nargs="+", metavar="COARSE:FINE", help="pairs of --cells to extrapolate")
    ap.add_argument("--save", help="write every run's C and CPU time to this .npz")
    args = ap.parse_args()
    pairs = [tuple(int(c) for c in p.split(":")) for p in args.pairs] if args.pairs else None
    if pairs and any(c1 >= c2 or {c1, c2} - set(args.cells) for c1, c2 in pairs):
        ap.error(f"each of --pairs must be COARSE:FINE, both in --cells, COARSE < FINE; got {args.pairs}")
    saved: dict = {}
    for phi, n in CASES:
        if any(abs(phi - p) < 1e-12 for p in args.phi):
            bench(phi, n, args.cells, args.seeds, saved, pairs)
    if args.save:
        np.savez(args.save, **saved)


if __name__ == "__main__":
    main()

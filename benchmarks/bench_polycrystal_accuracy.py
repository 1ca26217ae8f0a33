"""Benchmark: lattice K and G of a polycrystal against the continuum limit of the SAME grains.

Run ``python benchmarks/bench_polycrystal_accuracy.py`` (options ``--crystals Cu Fe``,
``--seeds 0``, ``--cells 16 24 32``, ``--spectral-res 64 96``; ``--quick`` for a smoke run;
``--convergence 16 24 32 48 64 96`` prints instead the continuum K, G of the first crystal and
seed at these resolutions for both discretizations of ``solvers.spectral``).

For every crystal (``rve.material``: Cu, Fe, W, Al) and seed the scene is
``rve.polycrystal(40, crystal, seed=s, hard_core=0.3)`` (random texture; the settings of the
polycrystal validation table in BENCHMARKS.md: bcc lattice, 2 shells, default
grain-boundary treatment, CG with ``solvers.grain_preconditioner.GrainAMGPreconditioner``), but with the full C
(6 load cases) instead of ``only="KG"``: a 40-grain aggregate is not isotropic, so which G is
compared matters (see below).

* **Lattice**: ``lattice.discretize(scene, "bcc", cells, boundaries={"lattice": "rotated"})`` and
  ``solvers.homogenize`` (full C) at each ``--cells``; build (discretize) and solve (AMG setup + CG)
  wall times, CG iterations, grain-boundary particle fraction.
* **Continuum**: ``solvers.spectral_homogenize_scene`` (FFT-Galerkin, rotated Willot scheme) on
  the grain label image (voxel centre -> nearest seed under the periodic minimum image) at the
  ``--spectral-res`` resolutions. The continuum limit is the first-order Richardson
  extrapolation of the two finest resolutions (voxel staircase and discretization errors are
  O(h)); its error estimate is ``|limit - finest|``.
* Both sides give, from the same full C, ``K`` and ``G`` = the Voigt isotropic projection
  (``rve.tensors.bulk_shear_from_stiffness``; the main figure, compared with HS), and
  ``G_4.5.4 = (9 e2.C.e2 - e1.C.e1) / 48`` with ``e1 = (1, 1, 1, 0, 0, 0)``,
  ``e2 = (-1, 1, 1, 0, 0, 0)``, the G of the two loadings of eq. 4.5.4 (``only="KG"``), which
  probes one deviatoric mode of this finite, anisotropic sample (for cubic grains
  ``K = e1.C.e1 / 9`` equals the projection's K).

Reported per lattice run: ``dK`` and ``dG`` in % against the continuum limit (``dG`` of what
``solvers.homogenize`` returns: with the boundary correction on a global lattice; ``dG uncorrected``
of ``C_lattice``, the lattice's own energy; the "limit" row extrapolates the uncorrected values), and whether G
lies inside the Hashin-Shtrikman bounds of a random cubic aggregate (``rve.bounds``; relative
slack ``HS_SLACK = 1e-6``, W's bounds being 5e-8 apart). A final
table states the accuracy targets (G within 0.5 % of the continuum at 32 cells, G never outside
HS from 16 cells, K within 0.2 %) per crystal. The machine may be shared: the load average
(``os.getloadavg``) is printed beside the times.
"""

from __future__ import annotations

import argparse
import json
import os
import time
import warnings

import numpy as np

import lattice
import rve
import solvers
import solvers.spectral
from rve.polycrystal import polycrystal
from solvers.convergence import richardson
from solvers.grain_preconditioner import GrainAMGPreconditioner

E1 = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
E2 = np.array([-1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
GRAINS = 40
HARD_CORE = 0.3
TARGET_G_PCT, TARGET_K_PCT, TARGET_CELLS = 0.5, 0.2, 32
#: Relative slack of the "inside HS" test: W's HS bounds are 5e-8 apart (Zener ratio 1.01), so a
#: continuum G correct to 1e-7 would otherwise read as outside. The continuum uses its own error
#: estimate when that is larger.
HS_SLACK = 1e-6


def inside_hs(G: float, lo: float, hi: float, slack: float = 0.0) -> bool:
    tol = max(slack, HS_SLACK * G)
    return lo - tol <= G <= hi + tol


def load() -> str:
    return f"load {os.getloadavg()[0]:.2f}"


def kg_loadings(C) -> tuple[float, float]:
    """K and G of the two loadings of eq. 4.5.4 from a full Voigt C (Pa)."""
    u1, u2 = E1 @ C @ E1, E2 @ C @ E2
    return float(u1 / 9.0), float((9.0 * u2 - u1) / 48.0)


def continuum(scene, resolutions, rtol, discretization) -> dict:
    rows = []
    for n in resolutions:
        t0 = time.perf_counter()
        r = solvers.spectral_homogenize_scene(scene, n, rtol=rtol, discretization=discretization)
        rows.append({"n": n, "K": r.K, "G": r.G, "G454": kg_loadings(r.C)[1], "time": time.perf_counter() - t0,
                     "iters": sum(r.n_iter), "residual": r.residual})
    a, b = rows[-2], rows[-1]
    G_lim, G_err = richardson(a["G"], b["G"], a["n"], b["n"])
    K_lim, K_err = richardson(a["K"], b["K"], a["n"], b["n"])
    G4_lim, G4_err = richardson(a["G454"], b["G454"], a["n"], b["n"])
    return {"rows": rows, "G_lim": float(G_lim), "G_err": float(G_err), "K_lim": float(K_lim), "K_err": float(K_err),
            "G454_lim": float(G4_lim), "G454_err": float(G4_err)}


def convergence(name: str, seed: int, resolutions, rtol: float) -> None:
    """Continuum G against the voxel resolution for both discretizations (no lattice runs)."""
    scene = polycrystal(GRAINS, rve.material(name), seed=seed, hard_core=HARD_CORE)
    b = rve.bounds(scene)
    print(f"# spectral convergence: {name}, seed {seed}, {GRAINS} grains; G HS bounds [{b['G_hs_lower'] / 1e9:.3f}, "
          f"{b['G_hs_upper'] / 1e9:.3f}] GPa; {os.cpu_count()} cores, {load()}")
    print()
    print("| voxels | discretization | K GPa | G GPa (isotropic part) | G_4.5.4 GPa | CG iters (6 loads) "
          "| time s | load |")
    print("|---:|---|---:|---:|---:|---:|---:|---:|")
    for n in sorted(set(resolutions)):
        for disc in solvers.spectral.SPECTRAL_DISCRETIZATIONS:
            t0 = time.perf_counter()
            r = solvers.spectral_homogenize_scene(scene, n, rtol=rtol, discretization=disc)
            print(f"| {n}^3 | {disc} | {r.K / 1e9:.3f} | {r.G / 1e9:.4f} | {kg_loadings(r.C)[1] / 1e9:.4f} | "
                  f"{sum(r.n_iter)} | "
                  f"{time.perf_counter() - t0:.1f} | {load()} |", flush=True)


def lattice_run(scene, cells: int, rtol: float, grain_lattice: str = "rotated", structure: str = "bcc") -> dict:
    """One lattice run: 'rotated' (bcc, 2 shells, CG + grain-AMG) or 'global' (``structure`` bcc
    with 4 shells or fcc with 3, ``boundaries={"lattice": "global"}``, CG with the default
    preconditioner)."""
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        if grain_lattice == "global":
            model = lattice.discretize(scene, structure, cells, boundaries={"lattice": "global"})
        else:
            model = lattice.discretize(scene, "bcc", cells, boundaries={"lattice": "rotated"})
    t1 = time.perf_counter()
    if grain_lattice == "global":
        h = solvers.homogenize(model, method="cg", rtol=rtol)
    else:
        h = solvers.homogenize(model, method="cg", preconditioner=GrainAMGPreconditioner(model), rtol=rtol)
    t2 = time.perf_counter()
    return {"cells": cells, "particles": model.n_particles, "gb_fraction": model.info["gb_fraction"],
            "build": t1 - t0, "solve": t2 - t1, "iters": h.solve_info.n_iter, "K": h.K, "G": h.G,
            "G454": kg_loadings(h.C)[1], "load": load(),
            "K_lattice": h.info.get("K_lattice", h.K), "G_lattice": h.info.get("G_lattice", h.G)}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--crystals", nargs="+", default=["Cu", "Fe", "W", "Al"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--cells", type=int, nargs="+", default=[16, 24, 32, 48])
    ap.add_argument("--spectral-res", type=int, nargs="+", default=[64, 96],
                    help="voxel resolutions of the continuum reference (two or more; the two finest extrapolate)")
    ap.add_argument("--discretization", default="rotated", choices=list(solvers.spectral.SPECTRAL_DISCRETIZATIONS))
    ap.add_argument("--rtol", type=float, default=1e-6, help="lattice CG tolerance")
    ap.add_argument("--spectral-rtol", type=float, default=1e-8)
    ap.add_argument("--convergence", type=int, nargs="+", default=None, metavar="N",
                    help="only the continuum: first crystal and seed at these voxel resolutions, both discretizations")
    ap.add_argument("--lattice", default="rotated", choices=["rotated", "global"],
                    help="grain lattices: one rotated lattice per grain (bcc, 2 shells) "
                         "or one global lattice (bcc, 4 shells)")
    ap.add_argument("--structure", default="bcc", choices=["bcc", "fcc"],
                    help="lattice of --lattice global: bcc (4 shells, 2 particles per cell) "
                         "or fcc (3 shells, 4 per cell)")
    ap.add_argument("--continuum-limits", default=None, metavar="JSON",
                    help="read the continuum limits (GPa, keys 'crystal/seed') instead of computing them, e.g. "
                         "benchmarks/results/polycrystal_continuum.json")
    ap.add_argument("--quick", action="store_true", help="Cu, seed 0, cells 12 16, spectral 24 32 (smoke test)")
    args = ap.parse_args(argv)
    if args.quick:
        args.crystals, args.seeds, args.cells, args.spectral_res = ["Cu"], [0], [12, 16], [24, 32]
    if args.convergence:
        convergence(args.crystals[0], args.seeds[0], args.convergence, args.spectral_rtol)
        return
    res = sorted(set(args.spectral_res))
    if len(res) < 2:
        ap.error("--spectral-res needs at least two resolutions")
    cells = sorted(set(args.cells))
    if args.structure != "bcc" and args.lattice != "global":
        ap.error("--structure applies to --lattice global")
    lattice_run(polycrystal(4, rve.material("Cu"), seed=0), 8, args.rtol, args.lattice, args.structure)  # JIT
    known = None
    if args.continuum_limits:
        with open(args.continuum_limits) as f:
            known = json.load(f)["limits"]
    where = f"read from {args.continuum_limits}" if known else (
        f"{args.discretization} FFT-Galerkin at {res} voxels, Richardson from {res[-2]} and {res[-1]}")
    lat = (f"{args.structure} {4 if args.structure == 'bcc' else 3} shells, global lattice" if args.lattice == "global"
           else "bcc 2 shells, rotated grain lattices")
    print(f"# {GRAINS} grains, hard_core {HARD_CORE}, {lat}, full C; continuum: {where}; {os.cpu_count()} cores, "
          f"{load()}")
    print()
    summary = []
    for name in args.crystals:
        crystal = rve.material(name)
        for seed in args.seeds:
            scene = polycrystal(GRAINS, crystal, seed=seed, hard_core=HARD_CORE)
            b = rve.bounds(scene)
            lo, hi, K0 = b["G_hs_lower"], b["G_hs_upper"], b["K_exact_cubic"]
            ref = (continuum(scene, res, args.spectral_rtol, args.discretization) if known is None
                   else {"rows": [], **{key: 1e9 * known[f"{name}/{seed}"][q] for key, q in
                                        (("G_lim", "G"), ("G_err", "G_err"), ("K_lim", "K"), ("G454_lim", "G454"),
                                         ("G454_err", "G454_err"))}})
            c_rows = ref["rows"]
            Gc, Kc = ref["G_lim"], ref["K_lim"]
            print(f"## {name}, seed {seed}: G HS bounds [{lo / 1e9:.3f}, {hi / 1e9:.3f}] GPa, "
                  f"K exact {K0 / 1e9:.3f} GPa")
            print()
            print("| continuum voxels | K GPa | G GPa (isotropic part) | G_4.5.4 GPa | CG iters (6 loads) | time s |")
            print("|---:|---:|---:|---:|---:|---:|")
            for r in c_rows:
                print(f"| {r['n']}^3 | {r['K'] / 1e9:.3f} | {r['G'] / 1e9:.4f} | {r['G454'] / 1e9:.4f} | "
                      f"{r['iters']} | {r['time']:.1f} |")
            print(f"| limit | {Kc / 1e9:.3f} | **{Gc / 1e9:.4f}** ± {ref['G_err'] / 1e9:.4f} "
                  f"({100 * ref['G_err'] / Gc:.3f} %) | {ref['G454_lim'] / 1e9:.4f} ± {ref['G454_err'] / 1e9:.4f} | | "
                  f"{load()} |")
            inside_c = inside_hs(Gc, lo, hi, ref["G_err"])
            print()
            change = (f"change {res[-2]}->{res[-1]} voxels: {100 * (c_rows[-1]['G'] / c_rows[-2]['G'] - 1):+.3f} %; "
                      if c_rows else "")
            print(f"continuum G {'inside' if inside_c else 'OUTSIDE'} HS; "
                  f"{change}K - K_exact: {100 * (Kc / K0 - 1):+.2e} %")
            print()
            print("| cells | particles | GB frac | build s | solve s | CG iters | K GPa | dK % | G GPa | dG % "
                  "| G in HS | dG_4.5.4 % | dG uncorrected % | load |")
            print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|:---:|---:|---:|---:|")
            runs = []
            for c in cells:
                r = lattice_run(scene, c, args.rtol, args.lattice, args.structure)
                runs.append(r)
                inside = inside_hs(r["G"], lo, hi)
                print(f"| {c} | {r['particles']} | {r['gb_fraction']:.3f} | {r['build']:.1f} | {r['solve']:.1f} | "
                      f"{r['iters']} | {r['K'] / 1e9:.3f} | {100 * (r['K'] / Kc - 1):+.3f} | {r['G'] / 1e9:.3f} | "
                      f"{100 * (r['G'] / Gc - 1):+.3f} | {'yes' if inside else 'NO'} | "
                      f"{100 * (r['G454'] / ref['G454_lim'] - 1):+.3f} | {100 * (r['G_lattice'] / Gc - 1):+.3f} | "
                      f"{r['load']} |", flush=True)
            if len(runs) >= 2:  # the first-order limit of the lattice's own (uncorrected) values
                a, z = runs[-2], runs[-1]
                K_l, G_l = (richardson(a[q], z[q], a["cells"], z["cells"])[0] for q in ("K_lattice", "G_lattice"))
                print(f"| {a['cells']}->{z['cells']} limit | | | | | | {K_l / 1e9:.3f} | {100 * (K_l / Kc - 1):+.3f} | "
                      f"{G_l / 1e9:.3f} | {100 * (G_l / Gc - 1):+.3f} | "
                      f"{'yes' if inside_hs(G_l, lo, hi) else 'NO'} | | | |")
            print(flush=True)
            summary.append((name, seed, runs, Gc, Kc, lo, hi, inside_c))

    print("## Accuracy targets")
    print()
    print(f"| crystal | seed | max abs dK % (all cells) | dG % at {TARGET_CELLS} cells "
          "| G inside HS at every cells >= 16 | continuum G inside HS |")
    print("|---|---:|---:|---:|:---:|:---:|")
    for name, seed, runs, Gc, Kc, lo, hi, inside_c in summary:
        dK = max(abs(100 * (r["K"] / Kc - 1)) for r in runs)
        at = [r for r in runs if r["cells"] == TARGET_CELLS]
        dG_at = 100 * (at[0]['G'] / Gc - 1) if at else None
        dG = f"{dG_at:+.3f} ({'met' if abs(dG_at) <= TARGET_G_PCT else 'NOT met'})" if at else "not run"
        hs = [inside_hs(r["G"], lo, hi) for r in runs if r["cells"] >= 16]
        print(f"| {name} | {seed} | {dK:.3f} ({'met' if dK <= TARGET_K_PCT else 'NOT met'}) | {dG} | "
              f"{'yes' if hs and all(hs) else 'NO'} | {'yes' if inside_c else 'NO'} |")
    print()
    print(f"finished, {load()}")


if __name__ == "__main__":
    main()

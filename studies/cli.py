"""Command line ``vcpm``: ``demo``, ``homogenize SCENE``, ``converge SCENE``, ``info``, ``--version``.

``vcpm demo`` homogenizes built-in scenes (a 30-sphere composite, a 0/90 cross-ply laminate and a
copper polycrystal) and prints C, K and G beside the bounds and exact values. ``vcpm homogenize``
reads a TOML/JSON scene file (``studies.scenefile``), prints the same report and writes a JSON or
CSV record; ``vcpm converge`` runs a scene at several resolutions with the Richardson limit and
writes the table as CSV.

Errors and exit codes
---------------------
Every error is one line on stderr, ``error: <message>``, and a non-zero exit code:

====  ==============================================================================================
0     success
1     the computation failed (``ConvergenceError``: a solver did not reach its tolerance; out of memory)
2     invalid input: a bad option, scene file, value or output path (``ValueError``, ``TypeError``,
      ``OSError``, argparse usage errors)
3     internal error (a bug; ``vcpm --traceback ...`` shows the traceback)
130   interrupted (Ctrl-C)
====  ==============================================================================================

Warnings are printed as one line each, ``warning: <message>``. Output files are checked before
any work and written atomically (``studies.outputs``): no partial file is ever left, and an
existing file is replaced only with ``--force``.

Output records
--------------
``vcpm homogenize -o FILE.json`` writes one JSON object (only JSON-native values; a value that is
not finite is written as ``null``). Units are in the key names: ``_Pa`` for moduli and stiffness
entries, ``_m`` for lengths, ``_s`` for times, ``_N`` for forces; keys without a suffix are
dimensionless, counts or text:

==================  ============================================================================
``vcpm_version``    version of vcpm that wrote the record
``scene``           the scene file as given on the command line
``scene_type``      homogeneous, laminate, voxels, spheres or polycrystal
``dim``             2 or 3
``structure``       lattice structure (sc, bcc, fcc, hex, square)
``cells``           lattice cells per box edge (along the normal of a laminate, along x for voxels)
``shells``          neighbour shells of the lattice
``spacing_m``       conventional lattice cell edge
``particles``       particles of the model
``bonds``           bonds of the model
``dof``             degrees of freedom (particles x dim)
``bc``              boundary condition: periodic or kubc
``only``            ``full`` (C from all load cases) or ``KG`` (two load cases)
``K_Pa``, ``G_Pa``  bulk and shear modulus (isotropic projection of C; 2D: area bulk, in-plane shear)
``E_Pa``, ``nu``    Young's modulus and Poisson's ratio from K and G
``C_Pa``            effective stiffness, Voigt order 11,22,33,23,13,12 (2D: 11,22,12), engineering
                    shear; only with ``only = full``
``bounds``          the references of ``rve.bounds`` for the scene: every modulus or stiffness key
                    (``K_*``, ``G_*``, ``E_*``, ``C_*``) gets ``_Pa`` (``K_voigt_Pa``,
                    ``G_hs_lower_Pa``, ``C_exact_Pa``, ...); dimensionless keys keep their names:
                    ``fractions`` (phase volume fractions), ``phi`` (sphere fraction),
                    ``n_grains``, ``texture_fraction``
``solver``          ``method``, ``preconditioner``, ``iterations``, ``converged``,
                    ``residual_norm_N`` (largest final residual force over the load cases),
                    ``setup_time_s``, ``solve_time_s``; with ``only = full`` also
                    ``virial_mismatch``, ``virial_asymmetry`` and ``min_eigenvalue_ratio``
                    (relative checks of C, see ``solvers.homogenize``); for a global-lattice
                    polycrystal ``boundary_correction`` (relative size of the boundary energy
                    correction included in K, G and C, see ``solvers.homogenize``)
``wall_time_s``     time of discretization and homogenization
``extrapolation``   only with ``--extrapolate``: ``cells_coarse``, ``K_coarse_Pa``, ``G_coarse_Pa``,
                    ``K_fine_Pa``, ``G_fine_Pa`` (the two runs' lattice values, without the boundary
                    correction of a global-lattice polycrystal: what is extrapolated),
                    ``K_limit_Pa``, ``G_limit_Pa`` (first-order Richardson limits of them),
                    ``K_error_estimate_Pa``, ``G_error_estimate_Pa`` (limit minus the finer run,
                    absolute), ``C_limit_Pa`` (full C only), ``wall_time_coarse_s``; JSON only
==================  ============================================================================

``-o FILE.csv`` writes one row with the same scalar keys: the scalars above (the scalar
``extrapolation`` entries as ``extrapolation_<key>``), ``Cij_Pa`` for the upper triangle of C (Voigt
indices 1-6; in 2D 1, 2, 6, so C66 is the in-plane shear as in 3D; only with ``only = full``: there
is no empty C column for ``KG``), every scalar bound under its JSON name (``K_voigt_Pa``, ``phi``,
...; the array-valued bounds ``C_voigt``, ``C_reuss``, ``C_exact`` and ``fractions`` are in the JSON
only) and the solver entries as ``solver_<key>`` (``solver_method``, ``solver_residual_norm_N``,
...).

``vcpm converge -o FILE.csv`` writes one row per resolution (moduli in Pa, the unit in the name;
the printed table shows them in GPa): ``cells``, ``structure``, ``only`` (empty for the full C, or
``KG``), ``rtol`` (CG tolerance), ``particles``, ``gb_fraction`` (fraction of particles at grain
boundaries, 0 without grains), ``gb_compensation`` (empty without grains), ``K_Pa``, ``G_Pa``,
``K_lattice_Pa``, ``G_lattice_Pa`` (without the boundary correction of a global-lattice
polycrystal; else equal), ``wall_time_s``, ``vcpm_version``, and from the second row the
first-order Richardson limits of the lattice values ``K_limit_Pa``, ``G_limit_Pa`` with
``K_err_Pa``, ``G_err_Pa`` (distance of this row from the limit), from the third
``K_limit_change_Pa``, ``G_limit_change_Pa`` and ``G_order`` (observed order); empty cells where a
value is not defined. See ``studies.polycrystal.resolution``.

Adding subcommands
------------------
Each group of subcommands is a function ``register(subparsers)`` that adds its parsers, declares
its output files with ``studies.outputs.add_output_argument`` (they are then checked before the
command runs) and sets ``func``; append it to ``REGISTRARS``. The command function returns the exit
code and raises on errors; ``main`` turns them into one line.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from ._cli_common import EXIT_FAILED, EXIT_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED, make_parser, run_main
from .cli_dynamics import register as register_dynamics
from .cli_strength import register as register_strength
from .cli_studies import register as register_studies
from .outputs import add_output_argument, atomic_output, write_text
from .provenance import vcpm_version
from .units import display_frame

__all__ = ["main", "build_parser", "register", "REGISTRARS", "run_scene", "format_report",
           "homogenization_record", "csv_row", "EXIT_FAILED", "EXIT_INPUT", "EXIT_INTERNAL", "EXIT_INTERRUPTED"]

#: Dimensionless (or count) keys of ``rve.bounds``; every other key is a modulus in Pa.
DIMENSIONLESS_BOUNDS = ("fractions", "phi", "n_grains", "texture_fraction")
VTK_SUFFIXES = (".vtp", ".vtk", ".vtu")


def _figure_suffixes() -> tuple[str, ...]:
    from matplotlib.backend_bases import FigureCanvasBase

    return tuple(f".{s}" for s in sorted(FigureCanvasBase.get_supported_filetypes()))


# ----------------------------------------------------------------------------------------------
# report and records


def _gpa(x):
    return "   n/a" if x is None else f"{x / 1e9:9.3f}"


def format_report(title: str, result, bounds: dict, exact_C=None) -> str:
    """Human-readable block: C, K, G and where they sit between the bounds."""
    lines = [f"== {title} ==", result.summary()]
    rows = [("K", result.K, "K"), ("G", result.G, "G")]
    # the isotropic HS bounds hold for statistically isotropic composites only: shown where the
    # homogenization's own bound check took them (lattice.references), n/a for laminates, aligned
    # inclusions, few or textured grains
    check = result.info.get("bounds")
    hs_hidden = check is not None and not getattr(check, "hs", "") and "K_hs_lower" in bounds
    hs = {} if hs_hidden else bounds
    lines.append(f"{'':4}{'lattice':>10}{'Reuss':>10}{'HS low':>10}{'HS up':>10}{'Voigt':>10}  [GPa]")
    for name, val, key in rows:
        lines.append(
            f"{name:4}{_gpa(val):>10}{_gpa(bounds.get(f'{key}_reuss')):>10}{_gpa(hs.get(f'{key}_hs_lower')):>10}"
            f"{_gpa(hs.get(f'{key}_hs_upper')):>10}{_gpa(bounds.get(f'{key}_voigt')):>10}"
        )
    if hs_hidden:
        lines.append("    HS n/a: the isotropic Hashin-Shtrikman bounds hold for statistically isotropic scenes only")
    extra = [k for k in ("K_mt", "G_mt", "K_sc", "G_sc", "K_exact_cubic") if k in bounds]
    if extra:
        lines.append("    estimates: " + ", ".join(f"{k} = {bounds[k] / 1e9:.3f} GPa" for k in extra))
    if exact_C is not None and result.C is not None:
        d = np.abs(np.diag(result.C) - np.diag(exact_C)) / np.diag(exact_C)
        lines.append("    exact C_ii: " + " ".join(f"{v / 1e9:.3f}" for v in np.diag(exact_C)) + " GPa")
        lines.append(f"    max relative error of C_ii against the exact solution: {d.max():.2e}")
    info = result.info
    if info.get("bounds_checked"):
        lines.append("    bounds check: "
                     + (f"OUTSIDE: {info['bounds_violation']}" if info.get("bounds_violation") else
                        f"inside ({info['bounds_checked']})"))
    if "boundary_correction" in info:
        lines.append(f"    with the boundary-line correction ({100 * info['boundary_correction']:.2f} % of C, "
                     f"{info['boundary_lines']:,} lines); the lattice energy alone gives K = "
                     f"{info['K_lattice'] / 1e9:.3f}, G = {info['G_lattice'] / 1e9:.3f} GPa")
    lines.append(
        f"    {info['particles']:,} particles, {info['dof']:,} DOF, {result.solve_info.method}"
        f"/{result.solve_info.preconditioner}, {result.solve_info.n_iter} iterations, {info['wall_time']:.2f} s"
    )
    return "\n".join(lines)


def _native(value, where: str):
    """A JSON-native copy of ``value`` (numpy scalars and arrays to Python; non-finite to None)."""
    if isinstance(value, np.ndarray):
        return _native(value.tolist(), where)
    if isinstance(value, (list, tuple)):
        return [_native(v, where) for v in value]
    if isinstance(value, dict):
        return {str(k): _native(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, str) or value is None:
        return value
    raise TypeError(f"`{where}` of type {type(value).__name__} has no JSON form (a bug: report it).")


def _bound_name(key: str) -> str:
    return key if key in DIMENSIONLESS_BOUNDS else f"{key}_Pa"


#: ``Homogenization.to_record`` keys that a ``vcpm homogenize`` record carries at its top level, in order.
_RECORD_KEYS = ("particles", "bonds", "dof", "bc", "only", "K_Pa", "G_Pa", "E_Pa", "nu", "bounds_violation",
                "bounds_excess")
#: ``to_record`` keys of the record's ``solver`` entry, by their name there.
_SOLVER_KEYS = {"solver_method": "method", "solver_preconditioner": "preconditioner", "solver_iterations": "iterations",
                "solver_converged": "converged", "solver_residual_N": "residual_norm_N",
                "setup_time_s": "setup_time_s", "solve_time_s": "solve_time_s"}
_CHECK_KEYS = ("virial_mismatch", "virial_asymmetry", "min_eigenvalue_ratio", "boundary_correction")


def homogenization_record(scene_file, scene, model, result, bounds: dict, cells: int, wall_time: float) -> dict:
    """The documented record of one ``vcpm homogenize`` run (keys and units: module docstring).

    The result's entries are those of ``result.to_record()``; the run adds the scene, the lattice,
    the bounds and ``wall_time_s`` (discretization and homogenization)."""
    rec = result.to_record()
    solver = {name: rec[key] for key, name in _SOLVER_KEYS.items()}
    solver.update({k: rec[k] for k in _CHECK_KEYS if k in rec})
    record = {
        "vcpm_version": vcpm_version(), "scene": str(scene_file), "scene_type": scene.kind, "dim": model.dim,
        "structure": model.structure, "cells": cells, "shells": model.shells, "spacing_m": model.spacing,
        **{k: rec[k] for k in _RECORD_KEYS},
    }
    if "C_Pa" in rec:
        record["C_Pa"] = rec["C_Pa"]
    record["bounds"] = {_bound_name(k): v for k, v in bounds.items()}
    record["solver"] = solver
    record["wall_time_s"] = wall_time
    return _native(record, "record")


def csv_row(record: dict) -> dict:
    """One flat CSV row of a ``homogenization_record`` (scalars only; C as ``Cij_Pa``)."""
    row = {k: v for k, v in record.items() if k not in ("C_Pa", "bounds", "solver", "wall_time_s", "extrapolation")}
    C = record.get("C_Pa")
    if C is not None:
        lab = "123456" if len(C) == 6 else "126"  # 2D Voigt 11, 22, 12: the shear index is 6 as in 3D
        for i in range(len(C)):
            for j in range(i, len(C)):
                row[f"C{lab[i]}{lab[j]}_Pa"] = C[i][j]
    row.update({k: v for k, v in record["bounds"].items() if not isinstance(v, list)})
    row.update({f"solver_{k}": v for k, v in record["solver"].items()})
    row["wall_time_s"] = record["wall_time_s"]
    row.update({f"extrapolation_{k}": v for k, v in record.get("extrapolation", {}).items() if not isinstance(v, list)})
    return row


# ----------------------------------------------------------------------------------------------
# commands


def run_scene(scene, disc: dict, solve: dict, progress: bool = False):
    """Discretize ``scene`` and homogenize it; return (model, result, bounds)."""
    import lattice
    import rve
    import solvers

    solve = dict(solve)
    progress = bool(solve.pop("progress", False)) or progress
    model = lattice.discretize(scene, **disc)
    res = solvers.homogenize(model, progress=progress, **solve)
    return model, res, rve.bounds(scene)


def _demo(args) -> int:
    import rve
    from rve import Isotropic, Orthotropic

    matrix = Isotropic(E=70e9, nu=0.3)
    sphere = Isotropic(E=450e9, nu=0.17)
    t0 = time.perf_counter()
    cells = args.cells
    print(f"vcpm demo: three built-in scenes (cells = {cells}) and a strength run; moduli in GPa\n")
    comp = rve.spheres(0.3, n=30, matrix=matrix, inclusion=sphere, seed=0)
    _, res, b = run_scene(comp, {"structure": "bcc", "cells": cells}, {}, progress=args.progress)
    print(format_report("30 spheres, phi = 0.3 (matrix 70 GPa / 0.3, spheres 450 GPa / 0.17), bcc", res, b))
    ply = Orthotropic(E1=140e9, E2=10e9, E3=10e9, nu12=0.3, nu13=0.3, nu23=0.45, G12=5e9, G13=5e9, G23=3.4e9)
    lam = rve.laminate([(ply, 0.5, 0.0), (ply, 0.5, 90.0)], normal="z")
    _, res, b = run_scene(lam, {"structure": "sc", "cells": 2 * cells}, {})
    print("\n" + format_report("0/90 cross-ply laminate (one column of sc cells)", res, b, b["C_exact"]))
    cu = rve.Cubic(C11=168.4e9, C12=121.4e9, C44=75.4e9)
    pc = rve.polycrystal(20, cu, seed=0, hard_core=0.3)
    _, res, b = run_scene(pc, {"structure": "bcc", "cells": cells}, {})
    print("\n" + format_report("copper polycrystal, 20 grains, random texture, bcc", res, b))
    err = res.K / b["K_exact_cubic"] - 1
    how = ("one global lattice with per-grain direction springs" if res.info.get("boundary_lines") is not None
           else "rotated grain lattices, G converges from below")
    print(f"    K exact for any cubic polycrystal: {b['K_exact_cubic'] / 1e9:.3f} GPa "
          f"(lattice {100 * err:+.2f} %; {how}, see README 'Polycrystals')")
    from .strength import demo as strength_demo

    head, _, body = strength_demo(cells=max(cells, 12)).partition("\n")
    print(f"\n== {head} ==\n" + "\n".join("    " + line for line in body.splitlines()))
    print(f"\ntotal {time.perf_counter() - t0:.1f} s")
    return 0


def _cells_used(disc: dict, model) -> int:
    """The resolution of the model: as asked for, else the default ``lattice.discretize`` chose."""
    return int(disc["cells"]) if disc.get("cells") is not None else int(model.info["cells"])


def _homogenize(args) -> int:
    from .scenefile import load_scene_file

    scene, disc, solve = load_scene_file(args.scene)
    for key in ("cells", "structure", "bc"):
        if getattr(args, key) is not None:
            (solve if key == "bc" else disc)[key] = getattr(args, key)
    if args.only is not None:
        solve["only"] = None if args.only == "full" else args.only
    if args.coarse is not None and not args.extrapolate:
        raise ValueError("`--coarse` sets the coarser run of `--extrapolate`; add `--extrapolate` or drop it.")
    if args.extrapolate and args.vtk:
        raise ValueError("`--vtk` writes one model; `--extrapolate` builds two. Write the model with a run "
                         "without `--extrapolate`.")
    t0 = time.perf_counter()
    model, res, b = run_scene(scene, disc, solve, progress=args.progress)
    wall = time.perf_counter() - t0
    print(format_report(f"{args.scene}", res, b, b.get("C_exact")))
    record = homogenization_record(args.scene, scene, model, res, b, _cells_used(disc, model), wall)
    if args.extrapolate:
        record["extrapolation"] = _extrapolate(scene, disc, solve, _cells_used(disc, model), args.coarse, res, wall,
                                               model)
    if args.vtk:
        from lattice.io import save_vtk

        with atomic_output(args.vtk, force=args.force, option="--vtk") as tmp:
            save_vtk(model, tmp)
        print(f"wrote {args.vtk}")
    if args.output:
        if Path(args.output).suffix.lower() == ".csv":
            import pandas as pd

            text = pd.DataFrame([csv_row(record)]).to_csv(index=False)
        else:
            text = json.dumps(record, indent=2, allow_nan=False) + "\n"
        write_text(args.output, text, force=args.force, option="-o/--output")
        print(f"wrote {args.output}")
    return 0


def _extrapolate(scene, disc: dict, solve: dict, cells: int, coarse, fine, wall_fine: float, model) -> dict:
    """``--extrapolate``: the coarser run and the first-order limit of K, G (and C) with the finer run
    (``model``), checked against the finer model's bounds."""
    import lattice
    import solvers
    from solvers.extrapolate import extrapolate, lattice_moduli

    coarse = cells // 2 if coarse is None else coarse
    if not 2 <= coarse < cells:
        raise ValueError(f"`--coarse` must be at least 2 and below the {cells} cells of the run; got {coarse}.")
    solve = {k: v for k, v in solve.items() if k != "progress"}
    t0 = time.perf_counter()
    lo = solvers.homogenize(lattice.discretize(scene, **{**disc, "cells": coarse}), **solve)
    wall = time.perf_counter() - t0
    x = extrapolate(lo, fine, coarse, cells, (wall, wall_fine), model=model)
    K, G, K_err, G_err = x.K, x.G, x.K_err, x.G_err
    _, K_lo, G_lo = lattice_moduli(lo)
    _, K_hi, G_hi = lattice_moduli(fine)
    out = {"cells_coarse": coarse, "K_coarse_Pa": K_lo, "G_coarse_Pa": G_lo, "K_fine_Pa": K_hi, "G_fine_Pa": G_hi,
           "K_limit_Pa": K, "G_limit_Pa": G, "K_error_estimate_Pa": K_err, "G_error_estimate_Pa": G_err,
           "wall_time_coarse_s": wall}
    if x.C is not None:
        out["C_limit_Pa"] = x.C
    if x.bounds is not None:
        out["limit_inside_bounds"] = bool(x.bounds.inside)
        out["limit_bounds_check"] = x.bounds.text()
    own = " (its lattice value, without the boundary correction)" if "G_lattice" in fine.info else ""
    print(f"    first-order limit from {coarse} and {cells} cells: K {K / 1e9:.3f} GPa, G {G / 1e9:.3f} GPa; "
          f"the {cells}-cell run{own} is off by about {K_err / 1e9:.3f} / {G_err / 1e9:.3f} GPa "
          f"(coarser run {wall:.1f} s, {100 * wall / max(wall_fine, 1e-9):.0f} % of the finer one)")
    return _native(out, "extrapolation")


def _converge(args) -> int:
    import rve

    from .polycrystal import resolution
    from .scenefile import load_scene_file

    if len(set(args.cells)) < 2:
        raise ValueError(f"`--cells` needs at least two distinct resolutions; got {args.cells}.")
    scene, disc, solve = load_scene_file(args.scene)
    if solve.get("bc", "periodic") == "periodic":  # what converge does anyway
        solve.pop("bc", None)
    unsupported = sorted(set(solve) - {"only", "rtol", "progress"})
    if unsupported:
        raise ValueError(f"`vcpm converge` uses periodic boundaries and the grain AMG; the [solve] keys "
                         f"{unsupported} are not supported here (use `vcpm homogenize` for them).")
    disc.pop("cells", None)
    structure = disc.pop("structure", "bcc")
    progress = args.progress or bool(solve.get("progress", False))
    df = resolution(scene, args.cells, structure=structure, only=solve.get("only"),
                    rtol=solve.get("rtol", 1e-8), progress=progress, **disc)
    b, shown = rve.bounds(scene), display_frame(df)  # the printed table and the figure in GPa, the CSV in Pa
    corrected = not np.allclose(df["G_Pa"], df["G_lattice_Pa"], rtol=1e-12, atol=0)
    cols = [c for c in ("cells", "particles", "gb_fraction", "K_GPa", "G_GPa",
                        *(("G_lattice_GPa",) if corrected else ()), "K_limit_GPa", "K_err_GPa",
                        "G_limit_GPa", "G_err_GPa", "G_limit_change_GPa", "G_order") if c in shown]
    print(f"{args.scene}: {structure}, first-order Richardson limits from successive resolutions (GPa)"
          + ("; G_GPa has the boundary correction, the limits extrapolate the lattice's own G_lattice_GPa"
             if corrected else ""))
    print(shown[cols].to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    refs = [f"{k} {b[k] / 1e9:.3f}" for k in ("K_exact_cubic", "K_hs_lower", "K_hs_upper", "G_hs_lower",
                                               "G_hs_upper", "G_sc", "G_hill") if k in b and np.ndim(b[k]) == 0]
    print("references [GPa]: " + ", ".join(refs))
    if args.figure:
        from .figures import plot_extrapolation, save

        hs = (b["G_hs_lower"] / 1e9, b["G_hs_upper"] / 1e9) if "G_hs_lower" in b else None
        ref = None
        if hs is not None and hs[1] - hs[0] < 1e-3 * hs[0]:  # bounds too close to shade: one line
            hs, ref = None, 0.5 * (hs[0] + hs[1])
        ax = plot_extrapolation(shown, "G_lattice_GPa", "G_limit_GPa", band=hs, reference=ref, ylabel="G [GPa]")
        if corrected:
            ax.plot(1.0 / shown["cells"].to_numpy(float), shown["G_GPa"], "D", label="boundary-corrected")
            ax.legend(frameon=False)
        with atomic_output(args.figure, force=args.force, option="--figure") as tmp:
            save(ax, tmp)
        print(f"wrote {args.figure}")
    if args.output:
        text = df.drop(columns=["C_Pa"], errors="ignore").to_csv(index=False)
        write_text(args.output, text, force=args.force, option="-o/--output")
        print(f"wrote {args.output}")
    return 0


def _info(args) -> int:
    import lattice.structures

    print(f"vcpm {vcpm_version()}")
    structures = lattice.structures
    print("lattices: " + ", ".join(f"{s} (default shells "
                                   f"{structures.DEFAULT_SHELLS[s]})" for s in structures.STRUCTURES))
    print("conventions: Voigt 11,22,33,23,13,12 with engineering shear; SI units; Bunge ZXZ Euler angles (rad)")
    return 0


def register(subparsers) -> None:
    """Add ``demo``, ``homogenize``, ``converge`` and ``info`` to the ``vcpm`` subparsers."""
    d = subparsers.add_parser("demo", help="homogenize built-in scenes and print C, K, G beside the bounds")
    d.add_argument("--cells", type=int, default=16, help="lattice cells per box edge (default 16)")
    d.add_argument("--progress", action="store_true", help="show solver progress")
    d.set_defaults(func=_demo)

    h = subparsers.add_parser("homogenize", help="homogenize a TOML/JSON scene file")
    h.add_argument("scene", help="scene file (.toml or .json)")
    add_output_argument(h, "-o", "--output", suffixes=(".json", ".csv"), help="write the result record to this file")
    h.add_argument("--cells", type=int, help="lattice cells per box edge (overrides [lattice] cells)")
    h.add_argument("--structure", choices=["sc", "bcc", "fcc", "hex", "square"])
    h.add_argument("--bc", choices=["periodic", "kubc"])
    h.add_argument("--only", choices=["full", "KG"])
    add_output_argument(h, "--vtk", suffixes=VTK_SUFFIXES, help="also write the particle model (pyvista)")
    h.add_argument("--extrapolate", action="store_true",
                   help="also run at --coarse cells (default half) and print the first-order Richardson limit")
    h.add_argument("--coarse", type=int, help="cells of the coarser run of --extrapolate (default cells // 2)")
    h.add_argument("--progress", action="store_true", help="show solver progress")
    h.set_defaults(func=_homogenize, inputs=("scene",))

    c = subparsers.add_parser("converge", help="homogenize a scene file at several resolutions with the Richardson "
                                               "limit")
    c.add_argument("scene", help="scene file (.toml or .json)")
    c.add_argument("--cells", type=int, nargs="+", required=True, help="two or more resolutions, e.g. 12 24")
    add_output_argument(c, "-o", "--output", suffixes=(".csv",), help="write the table to this file")
    add_output_argument(c, "--figure", suffixes=_figure_suffixes, help="also plot G against 1 / cells with the limit "
                                                                       "(.png, .pdf, ...)")
    c.add_argument("--progress", action="store_true", help="show solver progress")
    c.set_defaults(func=_converge, inputs=("scene",))

    i = subparsers.add_parser("info", help="version, lattices and conventions")
    i.set_defaults(func=_info)


#: Functions that add subcommands (``register(subparsers)``); other modules append theirs.
REGISTRARS = [register, register_studies, register_strength, register_dynamics]


# ----------------------------------------------------------------------------------------------
# entry point


def build_parser() -> argparse.ArgumentParser:
    return make_parser(REGISTRARS)


def main(argv=None) -> int:
    """Run ``vcpm`` with ``argv`` (default ``sys.argv[1:]``); return the exit code."""
    return run_main(build_parser(), argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

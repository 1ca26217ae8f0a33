"""Command line: ``vcpm demo``, ``vcpm homogenize SCENE``, ``vcpm info``.

``vcpm demo`` homogenizes built-in scenes (a 30-sphere composite, a 0/90 cross-ply laminate and a
copper polycrystal) and prints C, K and G beside the bounds and exact values. ``vcpm homogenize``
reads a TOML/JSON scene file (see ``studies.scenefile``) and writes JSON or CSV results; output
files are written to a temporary name and renamed at the end, so an existing result is never
clobbered by a failed run.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["main", "run_scene", "format_report"]


def _gpa(x):
    return "   n/a" if x is None else f"{x / 1e9:9.3f}"


def format_report(title: str, result, bounds: dict, exact_C=None) -> str:
    """Human-readable block: C, K, G and where they sit between the bounds."""
    lines = [f"== {title} ==", result.summary()]
    rows = [("K", result.K, "K"), ("G", result.G, "G")]
    lines.append(f"{'':4}{'lattice':>10}{'Reuss':>10}{'HS low':>10}{'HS up':>10}{'Voigt':>10}  [GPa]")
    for name, val, key in rows:
        lines.append(
            f"{name:4}{_gpa(val):>10}{_gpa(bounds.get(f'{key}_reuss')):>10}{_gpa(bounds.get(f'{key}_hs_lower')):>10}"
            f"{_gpa(bounds.get(f'{key}_hs_upper')):>10}{_gpa(bounds.get(f'{key}_voigt')):>10}"
        )
    extra = [k for k in ("K_mt", "G_mt", "K_sc", "G_sc", "G_hs_lower", "K_exact_cubic") if k in bounds and k not in ("G_hs_lower",)]
    if extra:
        lines.append("    estimates: " + ", ".join(f"{k} = {bounds[k] / 1e9:.3f} GPa" for k in extra))
    if exact_C is not None and result.C is not None:
        d = np.abs(np.diag(result.C) - np.diag(exact_C)) / np.diag(exact_C)
        lines.append("    exact C_ii: " + " ".join(f"{v / 1e9:.3f}" for v in np.diag(exact_C)) + " GPa")
        lines.append(f"    max relative error of C_ii against the exact solution: {d.max():.2e}")
    info = result.info
    lines.append(
        f"    {info['particles']:,} particles, {info['dof']:,} DOF, {result.solve_info.method}"
        f"/{result.solve_info.preconditioner}, {result.solve_info.n_iter} iterations, {info['wall_time']:.2f} s"
    )
    return "\n".join(lines)


def run_scene(scene, disc: dict, solve: dict, progress: bool = False):
    import lattice
    import rve
    import solvers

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
    print(f"vcpm demo: three built-in scenes (cells = {cells}); moduli in GPa\n")
    comp = rve.spheres(0.3, n=30, matrix=matrix, inclusion=sphere, seed=0)
    _, res, b = run_scene(comp, {"structure": "bcc", "cells": cells}, {}, progress=args.progress)
    print(format_report("30 spheres, phi = 0.3 (matrix 70 GPa / 0.3, spheres 450 GPa / 0.17), bcc", res, b))
    ply = Orthotropic(E1=140e9, E2=10e9, E3=10e9, nu12=0.3, nu13=0.3, nu23=0.45, G12=5e9, G13=5e9, G23=3.4e9)
    lam = rve.laminate([(ply, 0.5, 0.0), (ply, 0.5, 90.0)], normal="z")
    _, res, b = run_scene(lam, {"structure": "sc", "cells": 2 * cells}, {})
    print("\n" + format_report("0/90 cross-ply laminate (one column of sc cells)", res, b, b["C_exact"]))
    if hasattr(rve, "polycrystal"):
        cu = rve.Cubic(C11=168.4e9, C12=121.4e9, C44=75.4e9)
        pc = rve.polycrystal(20, cu, seed=0, hard_core=0.3)
        _, res, b = run_scene(pc, {"structure": "bcc", "cells": cells}, {})
        print("\n" + format_report("copper polycrystal, 20 grains, random texture, bcc", res, b))
        if "K_exact_cubic" in b:
            err = res.K / b["K_exact_cubic"] - 1
            print(f"    K exact for any cubic polycrystal: {b['K_exact_cubic'] / 1e9:.3f} GPa "
                  f"(lattice {100 * err:+.2f} %; the boundary springs are balanced for this hydrostatic "
                  "patch test, G converges from below, see README 'Known limits')")
    print(f"\ntotal {time.perf_counter() - t0:.1f} s")
    return 0


def _atomic_write(path: Path, text: str, force: bool) -> None:
    if path.exists() and not force:
        raise FileExistsError(f"{path} exists; pass --force to overwrite it.")
    fd, tmp = tempfile.mkstemp(dir=path.parent or ".", prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _refuses_to_clobber(out, force: bool) -> bool:
    """True (and says why) when ``out`` exists and ``--force`` was not given."""
    if out is not None and out.exists() and not force:
        print(f"error: {out} exists; pass --force to overwrite it.", file=sys.stderr)
        return True
    return False


def _homogenize(args) -> int:
    from .scenefile import load_scene_file

    scene, disc, solve = load_scene_file(args.scene)
    if args.cells is not None:
        disc["cells"] = args.cells
    if args.structure is not None:
        disc["structure"] = args.structure
    if args.bc is not None:
        solve["bc"] = args.bc
    if args.only is not None:
        solve["only"] = None if args.only == "full" else args.only
    out = Path(args.output) if args.output else None
    if _refuses_to_clobber(out, args.force):
        return 2
    model, res, b = run_scene(scene, disc, solve, progress=args.progress)
    print(format_report(f"{args.scene}", res, b, b.get("C_exact")))
    record = {
        "scene": str(args.scene),
        "K_Pa": res.K, "G_Pa": res.G, "E_Pa": res.E, "nu": res.nu,
        "C_Pa": None if res.C is None else res.C.tolist(),
        "bc": res.bc,
        "bounds_Pa": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in b.items()},
        "model": model.report.scalars(),
        "solver": {"method": res.solve_info.method, "preconditioner": res.solve_info.preconditioner,
                   "iterations": res.solve_info.n_iter, "wall_time_s": res.info["wall_time"]},
    }
    if args.vtk:
        from lattice.io import save_vtk

        save_vtk(model, args.vtk)
    if out is not None:
        if out.suffix.lower() == ".csv":
            import pandas as pd

            flat = {k: v for k, v in record.items() if not isinstance(v, (dict, list))}
            if res.C is not None:
                for i in range(res.C.shape[0]):
                    for j in range(i, res.C.shape[1]):
                        flat[f"C{i + 1}{j + 1}_Pa"] = res.C[i, j]
            for k, v in b.items():
                if np.ndim(v) == 0:
                    flat[f"{k}_Pa"] = v
            text = pd.DataFrame([flat]).to_csv(index=False)
        else:
            text = json.dumps(record, indent=2, default=float)
        _atomic_write(out, text, args.force)
        print(f"wrote {out}")
    return 0


def _converge(args) -> int:
    import rve

    from .polycrystal import resolution
    from .scenefile import load_scene_file

    scene, disc, solve = load_scene_file(args.scene)
    if len(set(args.cells)) < 2:
        raise ValueError(f"`--cells` needs at least two distinct resolutions; got {args.cells}.")
    unsupported = sorted(set(solve) - {"only", "rtol"})
    if unsupported:
        raise ValueError(f"`vcpm converge` uses periodic boundaries and the grain AMG; the [solve] keys "
                         f"{unsupported} are not supported here (use `vcpm homogenize` for them).")
    out = Path(args.output) if args.output else None
    if _refuses_to_clobber(out, args.force):
        return 2
    disc.pop("cells", None)
    structure = disc.pop("structure", "bcc")
    df = resolution(scene, args.cells, structure=structure, only=solve.get("only"),
                    rtol=solve.get("rtol", 1e-8), progress=args.progress, **disc)
    b = rve.bounds(scene)
    cols = [c for c in ("cells", "particles", "gb_fraction", "K_GPa", "G_GPa", "K_rich_GPa", "K_err_GPa",
                        "G_rich_GPa", "G_err_GPa", "G_rich_change_GPa", "G_order") if c in df]
    print(f"{args.scene}: {structure}, first-order Richardson limits from successive resolutions (GPa)")
    print(df[cols].to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    refs = [f"{k} {b[k] / 1e9:.3f}" for k in ("K_exact_cubic", "K_hs_lower", "K_hs_upper", "G_hs_lower",
                                               "G_hs_upper", "G_sc", "G_hill") if k in b and np.ndim(b[k]) == 0]
    print("references [GPa]: " + ", ".join(refs))
    if args.figure:
        from .figures import plot_extrapolation, save

        hs = (b["G_hs_lower"] / 1e9, b["G_hs_upper"] / 1e9) if "G_hs_lower" in b else None
        ref = None
        if hs is not None and hs[1] - hs[0] < 1e-3 * hs[0]:  # bounds too close to shade: one line
            hs, ref = None, 0.5 * (hs[0] + hs[1])
        save(plot_extrapolation(df, "G_GPa", band=hs, reference=ref, ylabel="G [GPa]"), args.figure)
        print(f"wrote {args.figure}")
    if out is not None:
        text = df.drop(columns=["C_GPa"], errors="ignore").to_csv(index=False)
        _atomic_write(out, text, args.force)
        print(f"wrote {out}")
    return 0


def _info(args) -> int:
    from importlib.metadata import version

    import lattice

    print(f"vcpm {version('vcpm')}")
    print("lattices: " + ", ".join(f"{s} (default shells {lattice.structures.DEFAULT_SHELLS[s]})" for s in lattice.STRUCTURES))
    print("conventions: Voigt 11,22,33,23,13,12 with engineering shear; SI units; Bunge ZXZ Euler angles (rad)")
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="vcpm", description="Effective elastic constants with the VCPM lattice particle model.")
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="homogenize built-in scenes and print C, K, G beside the bounds")
    d.add_argument("--cells", type=int, default=16, help="lattice cells per box edge (default 16)")
    d.add_argument("--progress", action="store_true", help="show solver progress")
    d.set_defaults(func=_demo)
    h = sub.add_parser("homogenize", help="homogenize a TOML/JSON scene file")
    h.add_argument("scene", help="scene file (.toml or .json)")
    h.add_argument("-o", "--output", help="write results to this .json or .csv file")
    h.add_argument("--cells", type=int)
    h.add_argument("--structure", choices=["sc", "bcc", "fcc", "hex", "square"])
    h.add_argument("--bc", choices=["periodic", "kubc"])
    h.add_argument("--only", choices=["full", "KG"])
    h.add_argument("--vtk", help="also write the particle model to this .vtp/.vtk file (pyvista)")
    h.add_argument("--force", action="store_true", help="overwrite an existing output file")
    h.add_argument("--progress", action="store_true")
    h.set_defaults(func=_homogenize)
    c = sub.add_parser("converge", help="homogenize a scene file at several resolutions with the Richardson limit")
    c.add_argument("scene", help="scene file (.toml or .json)")
    c.add_argument("--cells", type=int, nargs="+", required=True, help="two or more resolutions, e.g. 12 24")
    c.add_argument("-o", "--output", help="write the table to this .csv file")
    c.add_argument("--figure", help="also plot G against 1 / cells with the limit (.png, .pdf)")
    c.add_argument("--force", action="store_true", help="overwrite an existing output file")
    c.add_argument("--progress", action="store_true")
    c.set_defaults(func=_converge)
    i = sub.add_parser("info", help="version, lattices and conventions")
    i.set_defaults(func=_info)
    args = p.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, TypeError, FileExistsError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

"""``vcpm strength SCENE``: the stress-strain curve of a scene to complete failure.

::

    vcpm strength SCENE [--load uniaxial-stress] [--direction 1 0 0] [--cells N] -o curve.csv
                        [--figure curve.png] [--vtk crack.vtp] [--png crack.png] [--resume]
                        [--checkpoint FILE] [--max-events N] [--progress]

The scene file needs a ``[strength]`` section (``studies.strengthfile``); the command-line options
override its ``load``, ``direction`` and ``max_events``. The curve (one row per state, see
``solvers.fracture.FractureResult.curve``) is written to a temporary name and renamed at the end.
A checkpoint (default ``<output>.ckpt.npz``) is written every 50 events or 60 s; ``--resume``
continues from it (the model, criteria and path must be the same).

Wire it with ``register(subparsers)`` from ``studies.cli``; ``main(argv)`` runs it alone.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

__all__ = ["register", "run_strength", "main"]


def _image_suffixes() -> tuple[str, ...]:
    return (".png", ".pdf", ".svg")


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``strength`` subcommand to an ``argparse`` subparsers object; returns its parser."""
    from solvers.loading import LOADS

    from .outputs import add_output_argument

    p = subparsers.add_parser("strength", help="stress-strain curve to complete failure (bond breaking)",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("scene", help="scene file (.toml / .json) with a [strength] section")
    add_output_argument(p, "-o", "--output", suffixes=(".csv",), help="curve table")
    p.add_argument("--load", choices=LOADS, default=None, help="load path (default: the file's, else uniaxial-stress)")
    p.add_argument("--direction", type=float, nargs="+", default=None, help="loading direction, e.g. 1 0 0")
    p.add_argument("--cells", type=int, default=None, help="override [lattice] cells")
    add_output_argument(p, "--figure", suffixes=_image_suffixes, help="stress-strain figure")
    add_output_argument(p, "--vtk", suffixes=(".vtp", ".vtu", ".vtk"), help="damage and crack")
    add_output_argument(p, "--png", suffixes=(".png",), help="off-screen rendering of the crack")
    p.add_argument("--checkpoint", default=None, help="checkpoint file (default: <output>.ckpt.npz)")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint")
    p.add_argument("--max-events", type=int, default=None, help="stop after this many events")
    p.add_argument("--progress", action="store_true", help="show a progress bar")
    p.set_defaults(func=run_strength, inputs=("scene",))
    return p


def run_strength(args) -> int:
    """Handler of ``vcpm strength`` (``args`` from the parser of :func:`register`)."""
    from dataclasses import replace

    import lattice
    from solvers import fracture
    from solvers.loading import load_path

    from .outputs import atomic_output, write_text
    from .scenefile import SceneFileError, read_scene_file

    if args.output is None:
        raise SceneFileError("`vcpm strength` needs `-o curve.csv` (the stress-strain curve).")
    path = Path(args.scene)
    out = Path(args.output)
    ck = Path(args.checkpoint or f"{out}.ckpt.npz")
    if args.resume and not ck.exists():
        raise SceneFileError(f"--resume: no checkpoint {ck} (a run writes it every 50 events or 60 s).")
    if ck.exists() and not args.resume and not args.force:
        raise SceneFileError(f"{ck} holds an interrupted run; pass --resume to continue it or --force to start over.")
    if ck.exists() and args.force and not args.resume:
        ck.unlink()
    f = read_scene_file(path)
    if f.strength is None:
        raise SceneFileError(f"{path}: `vcpm strength` needs a [strength] section (see studies.strengthfile).")
    spec = f.strength
    disc = dict(f.lattice)
    if args.cells is not None:
        disc["cells"] = args.cells
    model = lattice.discretize(f.scene, **disc)
    load = args.load or spec.load
    direction = args.direction if args.direction is not None else spec.direction
    path_ = load_path(load, model.dim, direction, compression=spec.compression)
    settings = spec.settings if args.max_events is None else replace(spec.settings, max_events=args.max_events)
    res = fracture.run(model, spec.criteria_for(f.scene), path_, materials=f.scene, settings=settings,
                       checkpoint=str(ck), resume=args.resume, progress=args.progress)
    print(f"{path.name}: {model.n_particles:,} particles, {model.n_bonds:,} bonds ({model.structure})")
    print(res.summary())
    write_text(out, res.curve.to_csv(index=False), force=args.force, option="-o/--output")
    print(f"wrote {out}")
    if args.figure:
        from .strength import plot_curve

        with atomic_output(args.figure, force=args.force, option="--figure") as tmp:
            plot_curve(res, tmp)
        print(f"wrote {args.figure}")
    if args.vtk:
        from solvers.io import save_crack_vtk

        with atomic_output(args.vtk, force=args.force, option="--vtk") as tmp:
            save_crack_vtk(model, res, tmp)
        print(f"wrote {args.vtk}")
    if args.png:
        from .viz import render_crack

        with atomic_output(args.png, force=args.force, option="--png") as tmp:
            render_crack(model, res, tmp)
        print(f"wrote {args.png}")
    if ck.exists():
        ck.unlink()  # the run is complete: its outputs replace the checkpoint
    return 0


def main(argv=None) -> int:
    """Run ``strength`` alone (``python -m studies.cli_strength SCENE ...``), with the ``vcpm`` error handling."""
    from .cli import main as vcpm_main

    return vcpm_main(["strength", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

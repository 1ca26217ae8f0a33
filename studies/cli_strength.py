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


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``strength`` subcommand to an ``argparse`` subparsers object; returns its parser."""
    from solvers.loading import LOADS

    p = subparsers.add_parser("strength", help="stress-strain curve to complete failure (bond breaking)",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("scene", help="scene file (.toml / .json) with a [strength] section")
    p.add_argument("-o", "--output", required=True, help="curve table (.csv)")
    p.add_argument("--load", choices=LOADS, default=None, help="load path (default: the file's, else uniaxial-stress)")
    p.add_argument("--direction", type=float, nargs="+", default=None, help="loading direction, e.g. 1 0 0")
    p.add_argument("--cells", type=int, default=None, help="override [lattice] cells")
    p.add_argument("--figure", default=None, help="stress-strain figure (.png)")
    p.add_argument("--vtk", default=None, help="damage and crack (.vtp / .vtu / .vtk)")
    p.add_argument("--png", default=None, help="off-screen rendering of the crack (.png)")
    p.add_argument("--checkpoint", default=None, help="checkpoint file (default: <output>.ckpt.npz)")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint")
    p.add_argument("--max-events", type=int, default=None, help="stop after this many events")
    p.add_argument("--progress", action="store_true", help="show a progress bar")
    p.set_defaults(func=run_strength)
    return p


def _read(path: Path) -> dict:
    import json

    if path.suffix.lower() == ".json":
        return json.loads(path.read_text())
    import tomllib

    return tomllib.loads(path.read_text())


def run_strength(args) -> int:
    """Handler of ``vcpm strength`` (``args`` from the parser of :func:`register`)."""
    from dataclasses import replace

    import lattice
    from solvers import fracture
    from solvers.loading import load_path

    from .scenefile import SceneFileError, load_scene_file, material_from_dict
    from .strengthfile import strength_from_dict

    path = Path(args.scene)
    out = Path(args.output)
    if out.suffix.lower() != ".csv":
        raise SceneFileError(f"`--output` must end in .csv; got {out.name!r}.")
    scene, disc, _ = load_scene_file(path)
    data = _read(path)
    materials = {k: material_from_dict(k, v) for k, v in data["materials"].items()}
    spec = strength_from_dict(data, materials)
    if args.cells is not None:
        disc["cells"] = args.cells
    model = lattice.discretize(scene, **disc)
    load = args.load or spec.load
    direction = args.direction if args.direction is not None else spec.direction
    path_ = load_path(load, model.dim, direction, compression=spec.compression)
    settings = spec.settings if args.max_events is None else replace(spec.settings, max_events=args.max_events)
    ck = args.checkpoint or f"{out}.ckpt.npz"
    res = fracture.run(model, spec.criteria_for(scene), path_, materials=scene, settings=settings, checkpoint=ck,
                       resume=args.resume, progress=args.progress)
    tmp = out.with_name(out.name + ".tmp")
    res.curve.to_csv(tmp, index=False)
    os.replace(tmp, out)
    print(f"{path.name}: {model.n_particles:,} particles, {model.n_bonds:,} bonds ({model.structure})")
    print(res.summary())
    print(f"curve -> {out}")
    if args.figure:
        from .strength import plot_curve

        plot_curve(res, args.figure)
        print(f"figure -> {args.figure}")
    if args.vtk:
        from solvers.io import save_crack_vtk

        save_crack_vtk(model, res, args.vtk)
        print(f"crack -> {args.vtk}")
    if args.png:
        from .viz import render_crack

        render_crack(model, res, args.png)
        print(f"rendering -> {args.png}")
    return 0


def main(argv=None) -> int:
    """Run ``strength`` as a standalone command (``python -m studies.cli_strength SCENE ...``)."""
    from rve.errors import VcpmError

    parser = argparse.ArgumentParser(prog="vcpm")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    args = parser.parse_args(["strength", *(sys.argv[1:] if argv is None else argv)])
    try:
        return args.func(args)
    except VcpmError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

"""``vcpm strength SCENE``: the stress-strain curve of a scene to complete failure.

::

    vcpm strength SCENE -o curve.csv [--load uniaxial-stress] [--direction 1 0 0] [--plane 1 3]
                        [--cells N] [--figure curve.png] [--vtk crack.vtp] [--png crack.png]
                        [--checkpoint FILE.npz] [--resume] [--max-events N] [--progress] [--force]

The scene file needs a ``[strength]`` section (``studies.strengthfile``), which also holds the
fracture solver's options (``method``, ``preconditioner``, ``rtol``, ...): the ``[solve]`` section
of the file is for ``vcpm homogenize`` and is not used here. The command-line options
override its ``load``, ``direction``, ``plane`` and ``max_events``, under the same rules: the
uniaxial loads take ``--direction`` (one number per axis of the scene), ``shear`` takes
``--plane I J`` (the engineering shear gamma_IJ, axes from 1; default 1 2) and ``hydrostatic``
neither; an option (or a key of the file) that the load does not use is refused. The curve (one
row per state, see ``solvers.fracture.FractureResult.curve``) is written to a temporary name and
renamed at the end.

Checkpoints. The run writes a checkpoint (default ``<output>.ckpt.npz``) every 50 events or 60 s
and at the end. It is checked before any work with the other outputs (suffix ``.npz``, directory
exists and is writable, not a directory, not the scene file or another input, not one of the
other outputs). An existing file there is used (``--resume``) or replaced (``--force``) only if it
is a vcpm checkpoint; any other file is never replaced or deleted. A run that completes deletes
its checkpoint; a run stopped at a limit (``--max-events``, ``[strength] max_load``) keeps it, and
``--resume`` (with a larger limit, and ``--force`` to replace the outputs of the stopped run)
continues it. ``--resume`` needs the same model, criteria and path.

Every error is one line on stderr with exit code 2 for bad input (``studies.cli``), found before
any heavy work where the input allows it.

Wire it with ``register(subparsers)`` from ``studies.cli``; ``main(argv)`` runs it alone.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import zipfile
from pathlib import Path

__all__ = ["register", "run_strength", "main", "checkpoint_meta", "CHECKPOINT_SUFFIX"]

CHECKPOINT_SUFFIX = ".npz"
#: Arrays every checkpoint of ``solvers.fracture.save_checkpoint`` holds, and the keys of its meta entry.
_CHECKPOINT_ARRAYS = ("meta", "intact", "broken_at", "responses")
_CHECKPOINT_META = ("fingerprint", "event", "status", "rows")


def _image_suffixes() -> tuple[str, ...]:
    return (".png", ".pdf", ".svg")


# -- argparse types: each says what it expects --------------------------------------------------------

def _integer_at_least(minimum: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}; got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}; got {text!r}")
        return value

    parse.__name__ = f"integer >= {minimum}"
    return parse


def _finite_number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a finite number; got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number; got {text!r}")
    return value


def _axis(text: str) -> int:
    if text not in ("1", "2", "3"):
        raise argparse.ArgumentTypeError(f"must be an axis 1, 2 or 3; got {text!r}")
    return int(text)


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``strength`` subcommand to an ``argparse`` subparsers object; returns its parser."""
    from solvers.loading import LOADS

    from .outputs import add_output_argument

    p = subparsers.add_parser("strength", help="stress-strain curve to complete failure (bond breaking)",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("scene", help="scene file (.toml / .json) with a [strength] section")
    add_output_argument(p, "-o", "--output", suffixes=(".csv",), help="curve table")
    p.add_argument("--load", choices=LOADS, default=None,
                   help="load path (default: the file's, else uniaxial-stress)")
    p.add_argument("--direction", type=_finite_number, nargs="+", default=None, metavar="X",
                   help="loading direction of the uniaxial loads, one number per axis, e.g. 1 0 0 "
                        "(not for shear or hydrostatic)")
    p.add_argument("--plane", type=_axis, nargs=2, default=None, metavar=("I", "J"),
                   help="shear plane of --load shear: the engineering shear gamma_IJ, axes 1-3, e.g. 1 3 "
                        "(default: the file's plane, else 1 2; 2D: only 1 2)")
    p.add_argument("--cells", type=_integer_at_least(1), default=None, help="override [lattice] cells")
    add_output_argument(p, "--figure", suffixes=_image_suffixes, help="stress-strain figure")
    add_output_argument(p, "--vtk", suffixes=(".vtp", ".vtu", ".vtk"), help="damage and crack")
    add_output_argument(p, "--png", suffixes=(".png",), help="off-screen rendering of the crack")
    p.add_argument("--checkpoint", default=None, metavar="FILE",
                   help="checkpoint file (.npz; default: <output>.ckpt.npz); only a vcpm checkpoint is ever replaced")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint (also a run stopped at a limit)")
    p.add_argument("--max-events", type=_integer_at_least(1), default=None,
                   help="stop after this many events (the checkpoint is kept for --resume)")
    p.add_argument("--progress", action="store_true", help="show a progress bar")
    p.set_defaults(func=run_strength, inputs=("scene",))
    return p


# -- checkpoints ----------------------------------------------------------------------------------------

def checkpoint_meta(path) -> dict | None:
    """The meta entry of the vcpm checkpoint ``path`` (``solvers.fracture.save_checkpoint``), or
    None when ``path`` is not one (not an ``.npz`` archive, or without the checkpoint's arrays and
    meta keys). Raises ``OSError`` when the file cannot be read."""
    import numpy as np

    try:
        z = np.load(path, allow_pickle=False)  # an archive, or one array (a .npy file under another name)
    except (ValueError, EOFError, zipfile.BadZipFile):
        return None
    if not hasattr(z, "files"):
        return None
    try:
        if any(k not in z.files for k in _CHECKPOINT_ARRAYS):
            return None
        meta = json.loads(bytes(z["meta"]).decode())
    except (ValueError, EOFError, zipfile.BadZipFile, UnicodeDecodeError, KeyError, TypeError):
        return None  # json.JSONDecodeError is a ValueError
    finally:
        z.close()
    if not isinstance(meta, dict) or any(k not in meta for k in _CHECKPOINT_META):
        return None
    return meta


def _describe(meta: dict) -> str:
    status, event = meta.get("status"), meta.get("event")
    if status == "loading":
        return f"an interrupted run (event {event})"
    if status == "limit":
        return f"a run stopped at its limit (event {event}; continue it with a larger --max-events)"
    return f"a finished run (event {event}, status {status!r}) whose outputs may not have been written"


def _check_checkpoint(args, out: Path, inputs: tuple) -> tuple[Path, dict | None]:
    """The checkpoint path, checked with the outputs and inputs, and the meta of the file there (or None)."""
    from .outputs import OutputError, check_location, claimed_files, file_key

    ck = Path(args.checkpoint) if args.checkpoint is not None else Path(f"{out}.ckpt{CHECKPOINT_SUFFIX}")
    option = "--checkpoint" if args.checkpoint is not None else "--checkpoint` (default `<output>.ckpt.npz)"
    clash = claimed_files(args, inputs).get(file_key(ck))
    if clash is not None:
        raise OutputError(f"`{option}` {str(ck)!r} is also {clash}; give distinct files.")
    if ck.suffix.lower() != CHECKPOINT_SUFFIX:
        raise OutputError(f"`{option}` must be a file name ending in {CHECKPOINT_SUFFIX}; got "
                          f"{args.checkpoint if args.checkpoint is not None else str(ck)!r}.")
    check_location(ck, option=option)
    if not ck.exists():
        if args.resume:
            raise OutputError(f"--resume: there is no checkpoint {str(ck)!r} (a run writes it every 50 events or 60 s "
                              "and keeps it when stopped at a limit); drop --resume or give its `--checkpoint`.")
        return ck, None
    if not ck.is_file():  # a FIFO, a device: reading it could block, replacing it would lose it
        raise OutputError(f"`{option}` {str(ck)!r} exists and is not a regular file; give another file.")
    try:
        meta = checkpoint_meta(ck)
    except OSError as exc:
        raise OutputError(f"`{option}` {str(ck)!r} cannot be read ({exc.strerror}), so it is not used or "
                          "replaced; give another file.") from None
    if meta is None:
        raise OutputError(f"`{option}` {str(ck)!r} exists and is not a vcpm checkpoint; it is never replaced or "
                          "deleted (not even with --force): give another file.")
    if not args.resume and not args.force:
        raise OutputError(f"`{option}` {str(ck)!r} holds {_describe(meta)}; pass --resume to continue it or --force "
                          "to start over (the new run replaces it).")
    return ck, meta


def _check_inputs_against_outputs(args, inputs: tuple) -> None:
    """No declared output may be an input (the label image of a voxels scene too)."""
    from .outputs import OutputError, claimed_files, file_key

    claimed = claimed_files(args)
    for path in inputs:
        clash = claimed.get(file_key(path))
        if clash is not None:
            raise OutputError(f"{clash} {str(path)!r} is also an input of the scene; give distinct files.")


# -- the command ----------------------------------------------------------------------------------------

def _write_extras(args, model, res) -> None:
    """The optional outputs of ``vcpm strength``: ``--figure`` (curve), ``--vtk`` and ``--png`` (crack)."""
    from .outputs import atomic_output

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


def run_strength(args) -> int:
    """Handler of ``vcpm strength`` (``args`` from the parser of :func:`register`)."""
    import lattice
    from lattice.structures import strength_shells
    from rve.polycrystal import Polycrystal
    from solvers import fracture

    from .outputs import OutputError, write_text
    from .scenefile import SceneFileError, input_files, read_scene_file

    if args.output is None:
        raise OutputError("`vcpm strength` needs `-o curve.csv` (the stress-strain curve).")
    path = Path(args.scene)
    out = Path(args.output)
    # every check before any work: outputs, the checkpoint, the scene file and the options against it
    inputs = (path, *input_files(path))
    _check_inputs_against_outputs(args, inputs[1:])
    ck, _ = _check_checkpoint(args, out, inputs)
    f = read_scene_file(path)
    if f.strength is None:
        raise SceneFileError(f"{path}: `vcpm strength` needs a [strength] section (see studies.strengthfile).")
    try:
        spec = f.strength.override(load=args.load, direction=args.direction, plane=args.plane,
                                   max_events=args.max_events)
        path_ = spec.path(f.scene.dim)
        criteria = spec.criteria_for(f.scene)
    except ValueError as exc:
        raise SceneFileError(f"{path}: {exc}") from None
    disc = dict(f.lattice)
    if args.cells is not None:
        disc["cells"] = args.cells
    shells = strength_shells(disc.get("structure", "bcc"), disc.get("shells"), dim=f.scene.dim,
                             polycrystal=isinstance(f.scene, Polycrystal))
    if shells is not None:
        disc["shells"] = shells  # the least direction-biased affordable lattice (lattice.structures)
    model = lattice.discretize(f.scene, **disc)
    res = fracture.run(model, criteria, path_, materials=f.scene, settings=spec.settings,
                       checkpoint=str(ck), resume=args.resume, progress=args.progress)
    print(f"{path.name}: {model.n_particles:,} particles, {model.n_bonds:,} bonds ({model.structure}, "
          f"{model.shells} shells)")
    print(res.summary())
    write_text(out, res.curve.to_csv(index=False), force=args.force, option="-o/--output")
    print(f"wrote {out}")
    _write_extras(args, model, res)
    if res.status == "limit":
        n = int(res.info["events"])
        print(f"stopped at a limit after {n} event{'' if n == 1 else 's'}; the checkpoint {ck} is kept: continue with "
              "--resume and a larger --max-events (or [strength] max_load), with --force to replace these outputs")
    else:
        from ._cli_common import remove_checkpoint

        remove_checkpoint(ck, checkpoint_meta)  # the run is complete: its outputs replace the checkpoint
    return 0


def main(argv=None) -> int:
    """Run ``strength`` alone (``python -m studies.cli_strength SCENE ...``), with the ``vcpm`` error handling."""
    from ._cli_common import make_parser, run_main

    return run_main(make_parser([register]), ["strength", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

"""Bitwise identity of built models across two trees (a refactoring check).

    python benchmarks/model_identity.py save DIR       # one npz per scene, built by the tree on PYTHONPATH
    python benchmarks/model_identity.py compare A B    # exit 0 when every array of every scene is identical

Every scene type is discretized at a small size: homogeneous 2D hex and 3D bcc, a laminate, a voxel
image, sphere composites in 2D and 3D under each interface rule, polycrystals on rotated lattices
(3D and 2D) and on the global lattice (the 3D cubic bcc default), and a one-grain polycrystal. Each
npz holds every array of the model (``model.*``: positions, bonds, shifts, springs, volumetric
parameters, phases (= grains), kinds, groups, embedding, boundary lines) and every entry of the
flat report ``model.info`` (``info.*``; nested mappings and ``BondParameters`` flattened).

``compare`` reports, per scene, arrays whose dtype, shape or bytes differ (a failure) and keys
present on one side only. Report keys that one side does not have are listed and count as a
failure unless named with ``--allow-missing KEY[,KEY...]`` (a report that dropped a field on
purpose).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import warnings
from pathlib import Path

import numpy as np

import lattice
import rve
from lattice.options import INTERFACE_RULES

ISO = rve.Isotropic(E=70e9, nu=0.3)
STIFF = rve.Isotropic(E=450e9, nu=0.17)
CU = rve.Cubic(C11=168.4e9, C12=121.4e9, C44=75.4e9)


def _labels(shape):
    idx = np.indices(shape).sum(axis=0)
    return (idx % 2).astype(np.int64)


def scenes() -> dict:
    """name -> (scene, discretize keyword arguments)."""
    out = {
        "homogeneous_hex_2d": (rve.homogeneous(ISO, dim=2), dict(structure="hex", cells=4)),
        "homogeneous_bcc_3d": (rve.homogeneous(CU, orientation=(0.3, 0.0, 0.0)), dict(structure="bcc", cells=3)),
        "laminate_bcc": (rve.laminate([(ISO, 0.5, 0), (STIFF, 0.5, 0)], normal="z"), dict(structure="bcc", cells=8)),
        "voxels_bcc": (rve.voxels(_labels((4, 4, 4)), [ISO, STIFF]), dict(structure="bcc", cells=4)),
        "voxels_square": (rve.voxels(_labels((4, 4)), [ISO, STIFF]), dict(structure="square", cells=8)),
    }
    sph3 = rve.spheres(0.2, n=4, matrix=ISO, inclusion=STIFF, seed=0, mc_sweeps=20)
    sph2 = rve.spheres(0.3, n=5, matrix=ISO, inclusion=STIFF, seed=0, dim=2, mc_sweeps=20)
    for rule in INTERFACE_RULES:
        out[f"spheres_3d_{rule}"] = (sph3, dict(structure="bcc", cells=10, interface=rule))
        out[f"spheres_2d_{rule}"] = (sph2, dict(structure="hex", cells=16, interface=rule))
    poly3 = rve.polycrystal(4, CU, seed=0, hard_core=0.3)
    poly2 = rve.polycrystal(5, rve.Isotropic(E=70e9, nu=0.3), dim=2, seed=1)
    out.update({
        "poly_rotated_3d": (poly3, dict(structure="bcc", cells=8, boundaries={"lattice": "rotated"})),
        "poly_rotated_3d_energy": (poly3, dict(structure="bcc", cells=8,
                                               boundaries={"lattice": "rotated", "compensation": "energy"})),
        "poly_rotated_3d_min_fill": (poly3, dict(structure="bcc", cells=8,
                                                 boundaries={"rule": "min", "fill_gaps": True})),
        "poly_rotated_2d": (poly2, dict(structure="hex", cells=16)),
        "poly_global_3d": (poly3, dict(structure="bcc", cells=8)),
        "poly_global_3d_none": (poly3, dict(structure="bcc", cells=8, boundaries={"compensation": "none"})),
        "poly_one_grain": (rve.polycrystal(1, CU, seed=0), dict(structure="bcc", cells=4,
                                                                boundaries={"lattice": "rotated"})),
        "poly_one_grain_global": (rve.polycrystal(1, CU, seed=0), dict(structure="bcc", cells=6,
                                                                       boundaries={"lattice": "global"})),
        # the seam of one rotated lattice against its own image (discretize builds the crystal's lattice)
        "poly_one_grain_seam": (rve.polycrystal(1, CU, seed=0), dict(structure="bcc", cells=4,
                                                                     boundaries={"lattice": "rotated"},
                                                                     build="discretize_grains")),
    })
    return out


def _flatten(prefix: str, value, out: dict) -> None:
    """Arrays of ``value`` under dotted keys (dataclasses and mappings walked, None skipped)."""
    if value is None:
        return
    if isinstance(value, np.ndarray):
        out[prefix] = value
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        for f in dataclasses.fields(value):
            _flatten(f"{prefix}.{f.name}", getattr(value, f.name), out)
    elif hasattr(value, "items"):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}", v, out)
    elif isinstance(value, (tuple, list)) and value and not all(isinstance(x, (int, float, str, np.generic))
                                                                 for x in value):
        for n, v in enumerate(value):
            _flatten(f"{prefix}.{n}", v, out)
    else:
        out[prefix] = np.asarray(value)


def model_arrays(model) -> dict:
    out: dict = {}
    for f in dataclasses.fields(model):
        if f.name == "report":  # its flat mapping, model.info, follows
            continue
        _flatten(f"model.{f.name}", getattr(model, f.name), out)
    for k, v in model.info.items():
        _flatten(f"info.{k}", v, out)
    return out


def _builder(name):
    """``lattice.discretize``, or a named build of ``lattice.build`` (package level in trees before
    issue 19, so that ``save`` runs on both sides of a comparison)."""
    if name is None:
        return lattice.discretize
    from lattice import build

    return getattr(build, name, None) or getattr(lattice, name)


def save(directory: Path) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    for name, (scene, kw) in scenes().items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            kw = dict(kw)
            model = _builder(kw.pop("build", None))(scene, **kw)
        arrays = model_arrays(model)
        np.savez(directory / f"{name}.npz", **arrays)
        print(f"{name}: {model.n_particles} particles, {model.n_bonds} bonds, {len(arrays)} arrays")


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def compare(a: Path, b: Path, allow_missing: set) -> int:
    names = sorted({p.stem for p in a.glob("*.npz")} | {p.stem for p in b.glob("*.npz")})
    failures = 0
    for name in names:
        pa, pb = a / f"{name}.npz", b / f"{name}.npz"
        if not (pa.exists() and pb.exists()):
            print(f"{name}: only in {'A' if pa.exists() else 'B'}")
            failures += 1
            continue
        with np.load(pa) as za, np.load(pb) as zb:
            ka, kb = set(za.files), set(zb.files)
            diff = [k for k in sorted(ka & kb) if not _same(za[k], zb[k])]
            missing = sorted(ka ^ kb)
            bad_missing = [k for k in missing if k.split(".", 1)[-1].split(".")[0] not in allow_missing]
            status = "identical" if not diff and not bad_missing else "DIFFERS"
            print(f"{name}: {status} ({len(ka & kb)} common arrays)")
            for k in diff:
                print(f"    differs: {k}")
            for k in missing:
                side = "A" if k in ka else "B"
                print(f"    only in {side}: {k}" + ("" if k in bad_missing else " (allowed)"))
            failures += bool(diff or bad_missing)
    print(f"{len(names) - failures} of {len(names)} scenes identical")
    return 1 if failures else 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("save")
    s.add_argument("dir", type=Path)
    c = sub.add_parser("compare")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    c.add_argument("--allow-missing", default="", help="report keys (top level of info) allowed on one side only")
    args = p.parse_args(argv)
    if args.cmd == "save":
        save(args.dir)
        return 0
    return compare(args.a, args.b, {k for k in args.allow_missing.split(",") if k})


if __name__ == "__main__":
    sys.exit(main())

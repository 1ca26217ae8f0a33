"""Cheap checks of the ``[scene]`` values of a study case: types and ranges, no geometry generated.

A study checks every case before the first one runs (``studies.spec.Study.cases``). The scene
constructors of ``rve`` validate their arguments and then generate the geometry; for a laminate
or a homogeneous block that is instant, so those scenes are built through
``studies.scenefile.read_scene_data`` (the very validation of a single scene file). Packing
spheres or ellipsoids and tessellating a polycrystal take from milliseconds to minutes per case,
so for them, and for label images (which may be large files), the arguments are checked here with
the validators and limits of ``rve`` itself (``rve._validation``, ``rve.packing.MAX_VOLUME_FRACTION``,
``MAX_SPHERES``, ``rve.polycrystal.MAX_GRAINS``, ``rve.voronoi.DENSEST_PACKING``, and for
ellipsoids the shape, size and orientation checks of ``rve.ellipsoids``), without generating
anything. What only generation can tell (a jammed packing, an unreachable hard-core
fraction) still fails the case when it runs, and is recorded in the store.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from lattice.structures import STRUCTURES
from rve._validation import as_box, as_dim, as_int, as_real, as_real_array
from rve.ellipsoids import MAX_VOLUME_FRACTION as ELLIPSOID_MAX_FRACTION
from rve.ellipsoids import SHAPES as ELLIPSOID_SHAPES
from rve.ellipsoids import _check_tensor, _unit_axes, check_packing
from rve.packing import MAX_SPHERES, MAX_VOLUME_FRACTION
from rve.polycrystal import MAX_GRAINS
from rve.voronoi import DENSEST_PACKING

from .scenefile import LABEL_SUFFIXES, SceneFileError, read_scene_data

__all__ = ["check_scene_values"]

#: Scene types whose constructor is cheap: built in full (the scene file's own validation).
_BUILT = ("homogeneous", "laminate")


def _real(name, v, *, above=None, at_least=None) -> None:
    x = as_real(v, name)
    if above is not None and not x > above:
        raise ValueError(f"`{name}` must be > {above}; got {x}.")
    if at_least is not None and not x >= at_least:
        raise ValueError(f"`{name}` must be >= {at_least}; got {x}.")


def _real_below(name, v, limit) -> None:
    if not as_real(v, name) < limit:
        raise ValueError(f"`{name}` must be < {limit}; got {v}.")


def _int(name, v, minimum: int, maximum: int | None = None) -> None:
    x = as_int(v, name, minimum)
    if maximum is not None and x > maximum:
        raise ValueError(f"`{name}` must be <= {maximum}; got {x}.")


def _choice(name, v, options) -> None:
    if not isinstance(v, str) or v not in options:
        raise ValueError(f"`{name}` must be one of {', '.join(map(repr, options))}; got {v!r}.")


def _bool(name, v) -> None:
    if not isinstance(v, bool):
        raise TypeError(f"`{name}` must be true or false; got {type(v).__name__} {v!r}.")


def _positive_array(name, v) -> None:
    a = as_real_array(v, name)
    if (a <= 0).any():
        raise ValueError(f"`{name}` must be > 0; got {a.tolist()}.")


def _seed(name, v) -> None:
    if isinstance(v, bool) or not isinstance(v, int):
        raise TypeError(f"`{name}` must be an integer (explicit seeds only); got {type(v).__name__} {v!r}.")
    if v < 0:
        raise ValueError(f"`{name}` must be >= 0; got {v}.")


def _fraction(name, v, dim) -> None:
    _real(name, v, above=0)
    if not v < MAX_VOLUME_FRACTION[dim]:
        raise ValueError(f"`{name}` must be < {MAX_VOLUME_FRACTION[dim]} (random close packing, dim={dim}); got {v}.")


def _polydispersity(name, v, dim) -> None:
    if isinstance(v, list):
        _positive_array(name, v)
    else:
        _real(name, v, at_least=0)
        if v > 1:
            raise ValueError(f"`{name}` (relative std of the radii) must be in [0, 1]; got {v}.")


def _hard_core(name, v, dim) -> None:
    _real(name, v, at_least=0)
    if not v < DENSEST_PACKING[dim]:
        raise ValueError(f"`{name}` must be < {DENSEST_PACKING[dim]:.4f} (the densest packing in {dim}D); got {v}.")


def _resolution(name, v) -> None:
    for x in v if isinstance(v, list) else [v]:
        _int(name, x, 1)


def _labels(name, v, base: Path) -> None:
    if not isinstance(v, str) or not v:
        raise TypeError(f"`{name}` must be the path of a label image ({', '.join(LABEL_SUFFIXES)}); got {v!r}.")
    path = (base / v).resolve()
    if path.suffix.lower() not in LABEL_SUFFIXES:
        raise ValueError(f"`{name}` must end in {', '.join(LABEL_SUFFIXES)}; got {v!r}.")
    if not path.is_file():
        raise ValueError(f"`{name}` file {str(path)!r} does not exist (relative paths start at the study file).")


def _ellipsoid_orientation(name, v) -> None:
    if isinstance(v, str):
        if v not in ("random", "aligned"):
            raise ValueError(f"`{name}` must be 'random', 'aligned', a direction (3,) or an orientation tensor "
                             f"(3, 3); got {v!r}.")
        return
    o = as_real_array(v, name)
    if o.shape == (3,):
        if not float(np.linalg.norm(o)) > 0:
            raise ValueError(f"an `{name}` direction must be a nonzero vector (3,); got zeros.")
    elif o.shape == (3, 3):
        _check_tensor(o)
    else:
        raise ValueError(f"`{name}` must be 'random', 'aligned', a direction (3,) or an orientation tensor (3, 3); "
                         f"got an array of shape {o.shape}.")


def _ellipsoid_shape(spec: dict) -> None:
    """The coupled arguments (``shape``, ``aspect_ratio``, ``semi_axes``, sizes, and whether the largest
    inclusion fits the box): ``rve.ellipsoids.check_packing``, which ``pack_ellipsoids`` runs first
    (O(n); no inclusion is placed)."""
    shape = spec.get("shape", "ellipsoid")
    _choice("shape", shape, ELLIPSOID_SHAPES)
    if spec.get("n") is None or spec.get("volume_fraction") is None:
        _unit_axes(shape, spec.get("aspect_ratio"), spec.get("semi_axes"))
        return  # the scene file's own check names what is missing
    check_packing(spec["volume_fraction"], spec["n"], spec.get("aspect_ratio"), shape=shape,
                  semi_axes=spec.get("semi_axes"), polydispersity=spec.get("polydispersity"),
                  box=spec.get("box", 1.0), min_gap=spec.get("min_gap", 0.0), seed=spec.get("seed", 0))


def _with_dim(check):
    return lambda name, v, ctx: check(name, v, ctx["dim"])


def _plain(check):
    return lambda name, v, ctx: check(name, v)


def _box(name, v, ctx) -> None:
    as_box(v, ctx["dim"], name)


_PLANE = _plain(lambda n, v: _choice(n, v, ("strain", "stress")))
_DIM = _plain(lambda n, v: as_dim(v))

#: Per scene type, a check ``(name, value, ctx)`` for each argument a study may vary; ``ctx`` holds
#: ``dim`` and ``base`` (the study's directory). Arguments without an entry (explicit centres,
#: orientations, textures) are checked by the constructor when the case runs.
_CHECKS: dict[str, dict[str, Callable]] = {
    "spheres": {
        "volume_fraction": _with_dim(_fraction),
        "n": _plain(lambda n, v: _int(n, v, 1, MAX_SPHERES)),
        "radius": _plain(lambda n, v: _real(n, v, above=0)),
        "seed": _plain(_seed),
        "box": _box,
        "dim": _DIM,
        "polydispersity": _with_dim(_polydispersity),
        "min_gap": _plain(lambda n, v: _real(n, v, at_least=0)),
        "min_gap_spacings": _plain(lambda n, v: _real(n, v, at_least=0)),
        "cells": _plain(lambda n, v: _int(n, v, 1)),
        "structure": _plain(lambda n, v: _choice(n, v, STRUCTURES)),
        "mc_sweeps": _plain(lambda n, v: _int(n, v, 0)),
        "plane": _PLANE,
    },
    "ellipsoids": {
        "volume_fraction": _plain(lambda n, v: (_real(n, v, above=0), _real_below(n, v, ELLIPSOID_MAX_FRACTION))),
        "n": _plain(lambda n, v: _int(n, v, 1)),
        "orientation": _plain(_ellipsoid_orientation),
        "seed": _plain(_seed),
        "box": _box,
        "min_gap": _plain(lambda n, v: _real(n, v, at_least=0)),
        "mc_sweeps": _plain(lambda n, v: _int(n, v, 0)),
    },
    "polycrystal": {
        "n_grains": _plain(lambda n, v: _int(n, v, 1, MAX_GRAINS)),
        "seed": _plain(_seed),
        "dim": _DIM,
        "hard_core": _with_dim(_hard_core),
        "box": _box,
        "plane": _PLANE,
        "diameters": _plain(_positive_array),
        "laguerre": _plain(_bool),
        "resolution": _plain(_resolution),
    },
    "voxels": {
        "labels": lambda name, v, ctx: _labels(name, v, ctx["base"]),
        "voxel_size": _plain(_positive_array),  # a scalar or one edge per axis of the image
        "plane": _PLANE,
    },
}


def check_scene_values(data: dict, base_dir=".") -> None:
    """Check the values of the ``[scene]`` table of ``data`` (``materials`` and ``scene``, keys
    already checked by ``studies.scenefile.check_scene_data``) without generating a geometry.

    Raises
    ------
    SceneFileError
        ``[scene] (<type>): `<key>` must ...; got ...``.
    """
    spec = data["scene"]
    kind = spec["type"]
    if kind in _BUILT:
        read_scene_data({k: data[k] for k in ("materials", "scene")}, base_dir)
        return
    checks = _CHECKS.get(kind, {})
    args = {k: v for k, v in spec.items() if k != "type"}
    ctx = {"dim": 3, "base": Path(base_dir)}
    ordered = sorted(args, key=lambda k: k != "dim")  # the other checks need a valid `dim`
    for key in ordered:
        if key not in checks:
            continue
        try:
            checks[key](key, args[key], ctx)
        except (TypeError, ValueError) as exc:
            raise SceneFileError(f"[scene] ({kind}): {exc}") from None
        if key == "dim":
            ctx["dim"] = int(args[key])
    if kind == "ellipsoids":
        try:
            _ellipsoid_shape(args)
        except (TypeError, ValueError) as exc:
            raise SceneFileError(f"[scene] ({kind}): {exc}") from None

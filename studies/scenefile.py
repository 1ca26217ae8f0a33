"""Scene files (TOML or JSON) -> scene, discretization options and solver options.

Format (TOML shown; JSON has the same structure)::

    [materials]
    matrix = { type = "isotropic", E = 70e9, nu = 0.3 }
    sphere = { type = "isotropic", E = 450e9, nu = 0.17 }
    # also: { type = "cubic", C11 =, C12 =, C44 = }, { type = "orthotropic", E1 = ..., G23 = },
    #       { type = "anisotropic", C = [[...6 rows...]] }

    [scene]
    type = "spheres"            # homogeneous | laminate | voxels | spheres | polycrystal
    volume_fraction = 0.3
    n = 30
    matrix = "matrix"
    inclusion = "sphere"
    seed = 0

    [lattice]                   # arguments of lattice.discretize
    structure = "bcc"
    cells = 24

    [solve]                     # arguments of solvers.homogenize
    bc = "periodic"
    only = "full"               # or "KG"

Scene keys per type: homogeneous (material, orientation, dim, plane); laminate (plies =
[[material, fraction, angle_deg], ...], normal); voxels (labels = path to .npy / .tif, materials =
[names or "void"], voxel_size, plane); spheres (arguments of ``rve.spheres``, materials by name);
polycrystal (arguments of ``rve.polycrystal``, crystal by name). Relative paths are relative to
the scene file.
"""

from __future__ import annotations

import inspect
import json
from pathlib import Path

import numpy as np

import rve
from rve.errors import InputError

__all__ = ["load_scene_file", "scene_from_data", "check_scene_data", "material_from_dict", "SceneFileError", "SECTIONS"]


class SceneFileError(InputError):
    """The scene file is malformed; the message names the key."""


_MATERIALS = {
    "isotropic": (rve.Isotropic, ("E", "nu")),
    "cubic": (rve.Cubic, ("C11", "C12", "C44")),
    "orthotropic": (rve.Orthotropic, ("E1", "E2", "E3", "nu12", "nu13", "nu23", "G12", "G13", "G23")),
    "anisotropic": (rve.Anisotropic, ("C",)),
}


def material_from_dict(name: str, spec: dict):
    if not isinstance(spec, dict) or "type" not in spec:
        raise SceneFileError(f"material `{name}` must be a table with a `type` key; got {spec!r}.")
    kind = spec["type"]
    if kind not in _MATERIALS:
        raise SceneFileError(f"material `{name}`: `type` must be one of {', '.join(_MATERIALS)}; got {kind!r}.")
    cls, keys = _MATERIALS[kind]
    missing = [k for k in keys if k not in spec]
    extra = [k for k in spec if k not in keys and k != "type"]
    if missing or extra:
        raise SceneFileError(
            f"material `{name}` ({kind}) needs keys {list(keys)}; missing {missing}, unknown {extra}."
        )
    args = {k: (np.asarray(spec[k], float) if k == "C" else spec[k]) for k in keys}
    return cls(**args)


def _read(path: Path) -> dict:
    text = path.read_text()
    if path.suffix.lower() == ".json":
        return json.loads(text)
    if path.suffix.lower() == ".toml":
        import tomllib

        return tomllib.loads(text)
    raise SceneFileError(f"scene file must end in .toml or .json; got {path.name!r}.")


def _mat(materials: dict, name, key: str):
    if name in (None, "void"):
        return None
    if name not in materials:
        raise SceneFileError(f"`{key}` names material {name!r}, which is not in [materials] ({', '.join(materials)}).")
    return materials[name]


_SCENE_BUILDERS = {
    "homogeneous": rve.homogeneous,
    "laminate": rve.laminate,
    "voxels": rve.voxels,
    "spheres": rve.spheres,
    "polycrystal": rve.polycrystal,
}
#: Top-level sections of a scene file.
SECTIONS = ("materials", "scene", "lattice", "solve")


def _check_keys(spec: dict, valid, where: str) -> None:
    unknown = sorted(set(spec) - set(valid))
    if unknown:
        raise SceneFileError(f"{where} has unknown keys {unknown}; valid keys are {sorted(valid)}.")


def check_scene_data(data: dict) -> dict:
    """Check the sections, scene keys and materials of scene-file data without building the scene.

    Returns the materials by name. Raises :class:`SceneFileError` naming the bad key (and the
    valid ones).
    """
    if not isinstance(data, dict):
        raise SceneFileError(f"scene data must be a table of sections; got {type(data).__name__}.")
    _check_keys(data, SECTIONS, "scene file")
    for section in ("materials", "scene"):
        if section not in data:
            raise SceneFileError(f"scene file needs a [{section}] section.")
    if not isinstance(data["materials"], dict) or not isinstance(data["scene"], dict):
        raise SceneFileError("[materials] and [scene] must be tables.")
    materials = {k: material_from_dict(k, v) for k, v in data["materials"].items()}
    spec = dict(data["scene"])
    kind = spec.pop("type", None)
    if kind not in _SCENE_BUILDERS:
        raise SceneFileError(
            "[scene] `type` must be one of 'homogeneous', 'laminate', 'voxels', 'spheres', 'polycrystal'; "
            f"got {kind!r}."
        )
    _check_keys(spec, inspect.signature(_SCENE_BUILDERS[kind]).parameters, f"[scene] of type {kind!r}")
    return materials


def load_scene_file(path) -> tuple[object, dict, dict]:
    """Read a scene file; return (scene, discretize_kwargs, homogenize_kwargs)."""
    path = Path(path)
    if not path.exists():
        raise SceneFileError(f"scene file {str(path)!r} does not exist.")
    return scene_from_data(_read(path), path.parent)


def scene_from_data(data: dict, base_dir=".") -> tuple[object, dict, dict]:
    """Build a scene from the parsed content of a scene file (the same dict TOML/JSON give).

    Parameters
    ----------
    data : dict
        Sections ``materials``, ``scene`` and optionally ``lattice``, ``solve`` (module docstring).
    base_dir : path-like
        Directory that relative paths (voxel labels) are relative to.

    Returns
    -------
    scene, discretize_kwargs, homogenize_kwargs

    Raises
    ------
    SceneFileError
        A missing section, an unknown section or scene key (the valid ones are listed), a
        material name that is not defined.
    """
    base_dir = Path(base_dir)
    materials = check_scene_data(data)
    spec = dict(data["scene"])
    kind = spec.pop("type")
    if kind == "homogeneous":
        scene = rve.homogeneous(_mat(materials, spec.pop("material", None), "material"), **spec)
    elif kind == "laminate":
        plies = [(_mat(materials, p[0], "plies"), *p[1:]) for p in spec.pop("plies")]
        scene = rve.laminate(plies, **spec)
    elif kind == "voxels":
        lab_path = (base_dir / spec.pop("labels")).resolve()
        if lab_path.suffix == ".npy":
            labels = np.load(lab_path)
        else:
            from skimage import io as skio

            labels = skio.imread(str(lab_path))
        mats = [_mat(materials, m, "materials") for m in spec.pop("materials")]
        scene = rve.voxels(labels, mats, **spec)
    elif kind == "spheres":
        spec["matrix"] = _mat(materials, spec.get("matrix"), "matrix")
        inc = spec.get("inclusion")
        spec["inclusion"] = [_mat(materials, i, "inclusion") for i in inc] if isinstance(inc, list) else _mat(materials, inc, "inclusion")
        scene = rve.spheres(**spec)
    else:
        spec["crystal"] = _mat(materials, spec.get("crystal"), "crystal")
        scene = rve.polycrystal(**spec)
    disc = dict(data.get("lattice", {}))
    solve = dict(data.get("solve", {}))
    if solve.get("only") == "full":
        solve["only"] = None
    return scene, disc, solve

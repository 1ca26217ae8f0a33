"""Scene files (TOML or JSON) -> scene, discretization options and solver options.

Format (TOML shown; JSON has the same structure)::

    [materials]
    matrix = { type = "isotropic", E = 70e9, nu = 0.3 }
    sphere = { type = "isotropic", E = 450e9, nu = 0.17 }
    # also: { type = "cubic", C11 =, C12 =, C44 = }, { type = "orthotropic", E1 = ..., G23 = },
    #       { type = "anisotropic", C = [[...6 rows...]] }

    [scene]
    type = "spheres"            # homogeneous | laminate | voxels | spheres | polycrystal | file | ellipsoids
    volume_fraction = 0.3
    n = 30
    matrix = "matrix"
    inclusion = "sphere"        # "void" for pores
    seed = 0

    [lattice]                   # keyword arguments of lattice.discretize
    structure = "bcc"
    cells = 24

    [solve]                     # keyword arguments of solvers.homogenize
    bc = "periodic"
    only = "full"               # or "KG"

Sections: ``[materials]`` and ``[scene]`` are required, ``[lattice]`` and ``[solve]`` optional;
nothing else is allowed. Keys are checked against the functions they are passed to, so a
misspelled key is refused (with the valid keys and a "did you mean") instead of silently falling
back to a default:

* ``[materials]``: every entry is a table with ``type`` (isotropic | cubic | orthotropic |
  anisotropic) and the constructor arguments of that class of ``rve`` (E, nu | C11, C12,
  C44 | E1, E2, E3, nu12, nu13, nu23, G12, G13, G23 | C, in Pa; optional ``density`` in kg/m^3),
  or the name of a material of ``rve.library`` (``cu = "Cu"``). The name ``void`` is reserved.
* ``[scene]``: ``type`` plus the arguments of the ``rve`` constructor of that name
  (``rve.homogeneous``, ``rve.laminate``, ``rve.voxels``, ``rve.spheres``, ``rve.polycrystal``);
  the arguments without a default are required. Materials are given by name: homogeneous
  ``material``; laminate ``plies = [[material, fraction, angle_deg], ...]``; voxels ``materials =
  [names or "void"]`` indexed by label and ``labels`` = path to a ``.npy``, ``.tif``/``.tiff`` or
  ``.png`` label image (relative to the scene file); spheres ``matrix`` and ``inclusion`` (a name,
  a list of names, or ``"void"`` for pores: ``inclusion`` is required, so a forgotten key never
  turns a composite porous); polycrystal ``crystal``. ``type = "file"`` reads a microstructure
  file (``rve.read_microstructure``): ``path`` (relative to the scene file), optional ``format``
  (``FILE_FORMATS``; default by the suffix), ``crystal`` (a material name, or a table of one per
  phase id) and the keyword options of the format's reader (:func:`file_scene_keys`); a study keys
  its cases by the SHA-256 of the files it reads (:func:`input_digests`). Ellipsoids: ``matrix``
  and ``inclusion`` (one name or ``"void"``), with ``aspect_ratio``, ``shape`` and
  ``orientation`` ("random", "aligned", a direction ``[x, y, z]`` or an orientation tensor
  ``[[...], [...], [...]]``) among its keys.
* ``[lattice]``: the keyword arguments of ``lattice.discretize`` (structure, cells, shells,
  interface, max_memory, check_stability, and for polycrystals the table ``boundaries`` with the
  fields of ``lattice.GrainBoundaries``: threshold, rule, compensation, fill_gaps, lattice).
* ``[solve]``: the keyword arguments of ``solvers.homogenize`` (bc, only, method, preconditioner,
  rtol, maxiter, strain, progress); ``only = "full"`` means the full C (``only=None``).

Values of ``[lattice]`` and ``[solve]`` are type-checked against the annotations of those
functions (an integer where a float is expected is fine; a bool is never a number); their ranges
and choices are checked by the functions themselves, before any heavy work. JSON ``null`` is
refused everywhere: leave the key out to get the default (TOML has no null either). Every problem
raises one ``SceneFileError`` (a ``ValueError``) whose message names the file, section and key.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import hashlib
import inspect
import json
import os
import typing
from dataclasses import dataclass
from pathlib import Path
from types import NoneType, UnionType

import numpy as np

import rve
from rve.errors import GenerationError, InputError

__all__ = ["load_scene_file", "read_scene_file", "read_scene_data", "SceneFile", "scene_from_data", "check_scene_data",
           "material_from_dict", "SceneFileError", "SECTIONS", "SCENE_TYPES", "MATERIAL_TYPES", "LABEL_SUFFIXES",
           "scene_keys", "lattice_keys", "solve_keys", "input_files", "FILE_SCENE", "FILE_FORMATS", "file_scene_keys",
           "input_digests", "rebase_inputs"]


class SceneFileError(InputError):
    """The scene file is malformed; the message names the file, section and key."""


SECTIONS = ("materials", "scene", "lattice", "solve", "strength")
#: [scene] types and the rve constructor each one calls.
SCENE_TYPES = {"homogeneous": rve.homogeneous, "laminate": rve.laminate, "voxels": rve.voxels,
               "spheres": rve.spheres, "polycrystal": rve.polycrystal, "ellipsoids": rve.ellipsoids}
MATERIAL_TYPES = {"isotropic": rve.Isotropic, "cubic": rve.Cubic, "orthotropic": rve.Orthotropic,
                  "anisotropic": rve.Anisotropic}
LABEL_SUFFIXES = (".npy", ".tif", ".tiff", ".png")
VOID = "void"


# ----------------------------------------------------------------------------------------------
# the valid keys come from the functions the values are passed to


def _keywords(func, exclude: tuple[str, ...]) -> dict[str, inspect.Parameter]:
    return {n: p for n, p in inspect.signature(func).parameters.items()
            if n not in exclude and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)}


def scene_keys(kind: str) -> dict[str, inspect.Parameter]:
    """Arguments of the rve constructor of scene type ``kind`` (the valid [scene] keys besides ``type``)."""
    return _keywords(SCENE_TYPES[kind], ())


def lattice_keys() -> dict[str, inspect.Parameter]:
    """Keyword arguments of ``lattice.discretize`` (the valid [lattice] keys)."""
    import lattice

    return _keywords(lattice.discretize, ("scene",))


def solve_keys() -> dict[str, inspect.Parameter]:
    """Keyword arguments of ``solvers.homogenize`` (the valid [solve] keys)."""
    import solvers

    return _keywords(solvers.homogenize, ("model",))


def _unknown(where: str, keys, valid, what: str = "key") -> None:
    valid = [str(v) for v in valid]
    bad = [k for k in keys if k not in valid]
    if not bad:
        return
    k = str(bad[0])
    close = difflib.get_close_matches(k, valid, n=1, cutoff=0.6)
    if what == "section":
        hint = f" Did you mean [{close[0]}]?" if close else ""
        raise SceneFileError(f"unknown section [{k}].{hint} Valid sections: {', '.join(f'[{v}]' for v in valid)}.")
    hint = f" Did you mean `{close[0]}`?" if close else ""
    raise SceneFileError(f"{where}: unknown key `{k}`.{hint} Valid keys: {', '.join(valid)}.")


def _no_nulls(where: str, table: dict) -> None:
    for k, v in table.items():
        if v is None:
            raise SceneFileError(f"{where}: `{k}` is null; leave the key out to use its default.")


def _accepts(value, hint) -> bool:
    """Does ``value`` (from TOML/JSON) fit the annotation ``hint``? Unknown hints accept anything."""
    union = isinstance(hint, UnionType) or typing.get_origin(hint) is typing.Union
    options = typing.get_args(hint) if union else (hint,)
    for t in options:
        if t is NoneType:
            continue
        if t is bool:
            if isinstance(value, bool):
                return True
        elif t is int:
            if isinstance(value, int) and not isinstance(value, bool):
                return True
        elif t is float:
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                return True
        elif t is str:
            if isinstance(value, str):
                return True
        elif isinstance(t, type):  # an object (e.g. BondState) that a TOML/JSON value never is
            if isinstance(value, t):
                return True
        else:
            return True
    return False


def _type_name(hint) -> str:
    args = [a for a in (typing.get_args(hint) or (hint,)) if a is not NoneType]
    return " or ".join(getattr(a, "__name__", str(a)) for a in args)


def _options(where: str, table, func, valid: dict) -> dict:
    """Check a [lattice] / [solve] table against the signature and annotations of ``func``."""
    if not isinstance(table, dict):
        raise SceneFileError(f"{where} must be a table of options; got {type(table).__name__} {table!r}.")
    _unknown(where, table, valid)
    _no_nulls(where, table)
    hints = typing.get_type_hints(func)
    for k, v in table.items():
        if k in hints and not _accepts(v, hints[k]):
            raise SceneFileError(f"{where}: `{k}` must be {_type_name(hints[k])}; got {type(v).__name__} {v!r}.")
    return dict(table)


# ----------------------------------------------------------------------------------------------
# materials


def material_from_dict(name: str, spec: dict):
    """A material from its scene-file table ``{type = ..., <constructor arguments>}``."""
    where = f"[materials] `{name}`"
    if isinstance(spec, str):  # a named material of rve.library
        try:
            return rve.material(spec)
        except ValueError as exc:
            raise SceneFileError(f"{where}: {exc}") from exc
    if not isinstance(spec, dict):
        raise SceneFileError(f"{where} must be a table with a `type` key or the name of a library material "
                             f"(rve.library); got {type(spec).__name__} {spec!r}.")
    kind = spec.get("type")
    if not isinstance(kind, str) or kind not in MATERIAL_TYPES:
        close = difflib.get_close_matches(str(kind), list(MATERIAL_TYPES), n=1) if isinstance(kind, str) else []
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise SceneFileError(f"{where}: `type` must be one of {', '.join(map(repr, MATERIAL_TYPES))}; got "
                             f"{kind!r}.{hint}")
    cls = MATERIAL_TYPES[kind]
    keys = [f.name for f in dataclasses.fields(cls) if f.init]
    _unknown(f"{where} ({kind})", [k for k in spec if k != "type"], keys)
    _no_nulls(where, spec)
    required = [f.name for f in dataclasses.fields(cls)
                if f.init and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    missing = [k for k in required if k not in spec]
    if missing:
        raise SceneFileError(f"{where} ({kind}) needs the keys {required}; missing {missing}.")
    try:
        return cls(**{k: spec[k] for k in keys if k in spec})
    except (ValueError, TypeError) as exc:
        raise SceneFileError(f"{where} ({kind}): {exc}") from exc


def _materials(section) -> dict:
    if not isinstance(section, dict):
        raise SceneFileError(f"[materials] must be a table of named materials; got {type(section).__name__} "
                             f"{section!r}.")
    if not section:
        raise SceneFileError("[materials] is empty; define at least one material.")
    if VOID in section:
        raise SceneFileError(f"[materials]: the name {VOID!r} is reserved for voids; rename that material.")
    return {name: material_from_dict(name, spec) for name, spec in section.items()}


def _material(materials: dict, name, key: str):
    """The material called ``name`` (``"void"`` -> None) for the [scene] key ``key``."""
    if not isinstance(name, str):
        raise SceneFileError(
            f"[scene]: `{key}` must name a material of [materials] ({', '.join(materials)}) or {VOID!r}; got "
            f"{type(name).__name__} {name!r}."
        )
    if name == VOID:
        return None
    if name not in materials:
        close = difflib.get_close_matches(name, list(materials), n=1)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise SceneFileError(
            f"[scene]: `{key}` names material {name!r}, which is not in [materials] ({', '.join(materials)}).{hint}"
        )
    return materials[name]


def _material_list(materials: dict, value, key: str) -> list:
    if not isinstance(value, list) or not value:
        raise SceneFileError(f"[scene]: `{key}` must be a non-empty list of material names; got {value!r}.")
    return [_material(materials, m, f"{key}[{i}]") for i, m in enumerate(value)]


# ----------------------------------------------------------------------------------------------
# scene types with keys that need more than a material lookup


def _plies(materials: dict, value) -> list:
    if not isinstance(value, list) or not value:
        raise SceneFileError(
            f"[scene]: `plies` must be a non-empty list of [material, fraction, angle_deg]; got {value!r}."
        )
    plies = []
    for i, ply in enumerate(value):
        if not isinstance(ply, list) or len(ply) not in (2, 3):
            raise SceneFileError(
                f"[scene]: `plies[{i}]` must be [material, thickness_fraction] or [material, thickness_fraction, "
                f"angle_deg]; got {ply!r}."
            )
        plies.append((_material(materials, ply[0], f"plies[{i}]"), *ply[1:]))
    return plies


def _labels(base: Path, value) -> np.ndarray:
    if not isinstance(value, str) or not value:
        raise SceneFileError(f"[scene]: `labels` must be the path of a label image ({', '.join(LABEL_SUFFIXES)}); got "
                             f"{value!r}.")
    path = (base / value).resolve()
    if path.suffix.lower() not in LABEL_SUFFIXES:
        raise SceneFileError(f"[scene]: `labels` must end in {', '.join(LABEL_SUFFIXES)}; got {value!r}.")
    if not path.exists():
        raise SceneFileError(f"[scene]: `labels` file {str(path)!r} does not exist (relative paths start at the scene "
                             "file).")
    if path.is_dir():
        raise SceneFileError(f"[scene]: `labels` {str(path)!r} is a directory, not a label image.")
    try:
        if path.suffix.lower() == ".npy":
            return np.load(path, allow_pickle=False)
        from skimage import io as skio

        return skio.imread(str(path))
    except (OSError, ValueError, TypeError) as exc:
        raise SceneFileError(f"[scene]: `labels` file {str(path)!r} cannot be read as an image: {exc}") from None


def _scene_spec(spec) -> tuple[str, dict]:
    """The scene type and its arguments, checked (type, unknown, null and missing keys)."""
    if not isinstance(spec, dict):
        raise SceneFileError(f"[scene] must be a table; got {type(spec).__name__} {spec!r}.")
    kind = spec.get("type")
    if kind == FILE_SCENE:
        return kind, _file_spec(spec)
    if not isinstance(kind, str) or kind not in SCENE_TYPES:
        types = [*SCENE_TYPES, FILE_SCENE]
        close = difflib.get_close_matches(kind, types, n=1) if isinstance(kind, str) else []
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise SceneFileError(f"[scene]: `type` must be one of {', '.join(map(repr, types))}; got {kind!r}.{hint}")
    params = scene_keys(kind)
    args = {k: v for k, v in spec.items() if k != "type"}
    _unknown(f"[scene] ({kind})", args, params)
    _no_nulls(f"[scene] ({kind})", args)
    missing = [n for n, p in params.items() if p.default is p.empty and n not in args]
    if missing:
        hint = f' (use inclusion = "{VOID}" for pores)' if "inclusion" in missing else ""
        raise SceneFileError(f"[scene] ({kind}) needs the key(s) {', '.join(f'`{m}`' for m in missing)}{hint}.")
    return kind, args


def _scene(spec, materials: dict, base: Path):
    kind, args = _scene_spec(spec)
    if kind == FILE_SCENE:
        return _file_scene(args, materials, base)
    if kind == "homogeneous":
        args["material"] = _material(materials, args["material"], "material")
    elif kind == "laminate":
        args["plies"] = _plies(materials, args["plies"])
    elif kind == "voxels":
        args["labels"] = _labels(base, args["labels"])
        args["materials"] = _material_list(materials, args["materials"], "materials")
    elif kind == "ellipsoids":
        args["matrix"] = _material(materials, args["matrix"], "matrix")
        args["inclusion"] = _material(materials, args["inclusion"], "inclusion")
    elif kind == "spheres":
        args["matrix"] = _material(materials, args["matrix"], "matrix")
        inc = args["inclusion"]
        args["inclusion"] = (_material_list(materials, inc, "inclusion") if isinstance(inc, list)
                             else _material(materials, inc, "inclusion"))
    else:
        args["crystal"] = _material(materials, args["crystal"], "crystal")
    try:
        return SCENE_TYPES[kind](**args)
    except GenerationError:
        raise  # a valid request that cannot be generated; its message names what to change
    except (ValueError, TypeError) as exc:
        raise SceneFileError(f"[scene] ({kind}): {exc}") from exc


# ----------------------------------------------------------------------------------------------
# microstructure files: [scene] type = "file" (rve.read_microstructure)

#: The [scene] type of a microstructure file another tool wrote (DREAM.3D, DAMASK, EBSD map, Neper).
FILE_SCENE = "file"
#: [scene] `format` of a file scene -> its reader in ``rve.io`` (default: by the suffix of `path`).
FILE_FORMATS = {"dream3d": "read_dream3d", "damask": "read_damask", "ebsd": "read_ebsd", "neper": "read_neper"}
#: Keys of every file scene; the rest are the keyword options of the format's reader.
_FILE_KEYS = ("path", "format", "crystal")


def _file_format(spec: dict) -> str:
    """The format of a file scene: `format`, or the one of the suffix of `path` (``rve.io.READERS``)."""
    import rve.io

    path = spec.get("path")
    if "path" not in spec:
        raise SceneFileError(f"[scene] ({FILE_SCENE}) needs the key `path` (the microstructure file, relative to the "
                             "scene file).")
    if not isinstance(path, str) or not path:
        raise SceneFileError(f"[scene] ({FILE_SCENE}): `path` must be the path of a microstructure file; got {path!r}.")
    fmt = spec.get("format")
    if fmt is None:
        reader = rve.io.READERS.get(Path(path).suffix.lower())
        names = {v: k for k, v in FILE_FORMATS.items()}
        if reader is None:
            raise SceneFileError(f"[scene] ({FILE_SCENE}): the suffix of `path` {path!r} names no format; give "
                                 f"`format` ({', '.join(map(repr, FILE_FORMATS))}).")
        return names[reader.__name__]
    if not isinstance(fmt, str) or fmt not in FILE_FORMATS:
        close = difflib.get_close_matches(fmt, list(FILE_FORMATS), n=1) if isinstance(fmt, str) else []
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise SceneFileError(f"[scene] ({FILE_SCENE}): `format` must be one of {', '.join(map(repr, FILE_FORMATS))}; "
                             f"got {fmt!r}.{hint}")
    return fmt


def file_scene_keys(fmt: str) -> list[str]:
    """The valid keys of a file scene of format ``fmt`` besides ``type``: path, format, crystal and the
    keyword options of its reader (e.g. ``dim``, ``length_scale``, ``disconnected``)."""
    import rve.io

    reader = getattr(rve.io, FILE_FORMATS[fmt])
    return [*_FILE_KEYS, *(k for k in _keywords(reader, ("path", "crystal")))]


def _positive(name, v) -> None:
    from rve._validation import as_real

    if not as_real(v, name) > 0:
        raise ValueError(f"`{name}` must be > 0; got {v!r}.")


def _one_of(options):
    def check(name, v) -> None:
        if not isinstance(v, str) or v not in options:
            raise ValueError(f"`{name}` must be one of {', '.join(map(repr, options))}; got {v!r}.")
    return check


def _file_option_checks() -> dict:
    """Cheap checks of the reader options a study may sweep, run on every case before any file is read."""
    from rve._validation import as_dim, as_int
    from rve.labels import DISCONNECTED

    return {"dim": lambda n, v: as_dim(v), "length_scale": _positive, "max_memory": _positive,
            "layers": lambda n, v: as_int(v, n, 1), "disconnected": _one_of(DISCONNECTED),
            "angle_unit": _one_of(("rad", "deg"))}


def _file_spec(spec: dict) -> dict:
    """The arguments of a file scene, its keys and cheap option values checked (no file is opened)."""
    fmt = _file_format(spec)
    args = {k: v for k, v in spec.items() if k != "type"}
    where = f"[scene] ({FILE_SCENE}, {fmt})"
    _unknown(where, args, file_scene_keys(fmt))
    _no_nulls(where, args)
    if "crystal" not in args and fmt != "damask":
        raise SceneFileError(f"{where} needs the key `crystal`: a material of [materials], or a table of one per "
                             "phase id (DAMASK files carry their own cubic constants).")
    checks = _file_option_checks()
    for key in (k for k in args if k in checks):
        try:
            checks[key](key, args[key])
        except (TypeError, ValueError) as exc:
            raise SceneFileError(f"{where}: {exc}") from None
    return {**args, "format": fmt}


def _file_inputs(spec: dict, base: Path) -> list[tuple[str, Path, str]]:
    """(name as written, path, what it is) of every file a file scene reads: `path`, and the material
    configuration of a DAMASK geometry (`material`, default material.yaml beside it)."""
    path = spec.get("path")
    if not isinstance(path, str) or not path:
        return []
    out = [(path, base / path, "`path`")]
    material = spec.get("material")
    is_damask = spec.get("format", "damask" if Path(path).suffix.lower() == ".vti" else None) == "damask"
    if isinstance(material, str) and material:
        out.append((material, base / material, "`material`"))
    elif is_damask and material is None:
        out.append((str(Path(path).with_name("material.yaml")), (base / path).with_name("material.yaml"),
                    "the DAMASK material configuration (`material`, default: material.yaml beside `path`)"))
    return out


def _existing(path: Path, what: str) -> Path:
    path = path.resolve()
    if not path.is_file():
        state = "is a directory" if path.is_dir() else "does not exist"
        raise SceneFileError(f"[scene] ({FILE_SCENE}): {what} file {str(path)!r} {state} (relative paths start at "
                             "the scene file).")
    return path


def _file_crystal(materials: dict, value, fmt: str):
    """A material, or {phase id: material} (integer ids for DREAM.3D and EBSD maps, names for DAMASK)."""
    if value is None:
        return None
    if not isinstance(value, dict):
        return _material(materials, value, "crystal")
    out = {}
    for k, name in value.items():
        key = k
        if fmt != "damask":
            try:
                key = int(k)
            except ValueError:
                raise SceneFileError(f"[scene] ({FILE_SCENE}): `crystal` keys are the file's integer phase ids; got "
                                     f"{k!r}.") from None
        out[key] = _material(materials, name, f"crystal.{k}")
    return out


def _file_scene(args: dict, materials: dict, base: Path):
    """The polycrystal of a file scene (``rve.io`` reader of its format), every input checked to exist first."""
    import rve.io

    fmt = args["format"]
    found = [_existing(p, what) for _, p, what in _file_inputs(args, base)]
    options = {k: v for k, v in args.items() if k not in _FILE_KEYS}
    if "material" in options:
        options["material"] = found[1]
    crystal = _file_crystal(materials, args.get("crystal"), fmt)
    try:
        return getattr(rve.io, FILE_FORMATS[fmt])(found[0], crystal, **options)
    except (ValueError, TypeError) as exc:
        raise SceneFileError(f"[scene] ({FILE_SCENE}, {fmt}): {exc}") from None


def _sha256(path: Path) -> str:
    st = path.stat()
    return _sha256_of(str(path), st.st_size, st.st_mtime_ns)


@functools.lru_cache(maxsize=32)
def _sha256_of(path: str, size: int, mtime_ns: int) -> str:
    """The digest of a file, once per (size, modification time): every case of a study hashes the same file."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def input_digests(spec, base_dir=".") -> dict:
    """{name as written: SHA-256 of its content} of the files a file scene reads (empty for other scenes).

    A study puts them into the case key, so an edited microstructure file is never served from a
    stored result of the old one.

    Raises
    ------
    SceneFileError
        A file that does not exist (one line naming it).
    """
    if not isinstance(spec, dict) or spec.get("type") != FILE_SCENE:
        return {}
    return {name: _sha256(_existing(p, what)) for name, p, what in _file_inputs(spec, Path(base_dir))}


def rebase_inputs(data: dict, from_dir, to_dir) -> dict:
    """``data`` with the relative input paths of a file scene read from ``from_dir`` rewritten relative to
    ``to_dir`` (a study reading its template from a scene file elsewhere resolves them at the study)."""
    spec = data.get("scene")
    if not isinstance(spec, dict) or spec.get("type") != FILE_SCENE:
        return data
    spec = dict(spec)
    for key in ("path", "material"):
        v = spec.get(key)
        if isinstance(v, str) and v and not Path(v).is_absolute():
            spec[key] = os.path.relpath(Path(from_dir).resolve() / v, Path(to_dir).resolve())
    return {**data, "scene": spec}


# ----------------------------------------------------------------------------------------------
# the file


def input_files(path) -> tuple:
    """The files a scene file reads besides itself (the label image of a voxels scene), which no
    output may replace; empty when the file cannot be read (reading it later reports that)."""
    path = Path(path)
    try:
        data = _read(path) if path.is_file() else {}
    except SceneFileError:
        return ()
    spec = data.get("scene")
    if isinstance(spec, dict) and spec.get("type") == "voxels" and isinstance(spec.get("labels"), str):
        return (path.parent / spec["labels"],)
    if isinstance(spec, dict) and spec.get("type") == FILE_SCENE:
        return tuple(p for _, p, _ in _file_inputs(spec, path.parent))
    return ()


def _read(path: Path) -> dict:
    suffix = path.suffix.lower()
    if suffix not in (".toml", ".json"):
        raise SceneFileError(f"scene file must end in .toml or .json; got {path.name!r}.")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise SceneFileError(f"is not UTF-8 text ({exc.reason} at byte {exc.start}).") from None
    try:
        if suffix == ".json":
            data = json.loads(text)
        else:
            import tomllib

            data = tomllib.loads(text)
    except ValueError as exc:  # json.JSONDecodeError and tomllib.TOMLDecodeError
        raise SceneFileError(f"is not valid {suffix[1:].upper()}: {exc}") from None
    if not isinstance(data, dict):
        raise SceneFileError(f"must hold a table of sections {SECTIONS}; got a {type(data).__name__}.")
    return data


def _sections(data) -> None:
    if not isinstance(data, dict):
        raise SceneFileError(f"scene data must be a table of sections; got {type(data).__name__}.")
    if "compute" in data or "axes" in data or "study" in data:
        raise SceneFileError("is a study file (it has `compute`, [study] or [axes]), not a scene file; run it with "
                             "`vcpm sweep FILE --store DIR`.")
    if "specimen" in data or "loads" in data:
        raise SceneFileError("is a dynamics file (it has [specimen] or [[loads]]), not a scene file; run it with "
                             "`vcpm dynamics FILE -o OUT.csv`.")
    for k, v in data.items():
        if k not in SECTIONS and not isinstance(v, dict):
            home = [f"[{n}]" for n, keys in (("lattice", lattice_keys()), ("solve", solve_keys())) if k in keys]
            where = f"it is a {home[0]} key" if home else "keys belong in a section"
            raise SceneFileError(f"top-level key `{k}` is outside any section; {where} "
                                 f"({', '.join(f'[{n}]' for n in SECTIONS)}).")
    _unknown("top level", data, SECTIONS, "section")
    for section in ("materials", "scene"):
        if section not in data:
            raise SceneFileError(f"needs a [{section}] section.")


def check_scene_data(data: dict) -> dict:
    """Check the sections, the materials and the scene keys of scene-file data without building
    the scene (no packing, no image read). Returns the materials by name.

    Raises
    ------
    SceneFileError
        The problem, naming the section and key (and the valid ones).
    """
    _sections(data)
    materials = _materials(data["materials"])
    _scene_spec(data["scene"])
    return materials


@dataclass(frozen=True, eq=False)
class SceneFile:
    """Everything a scene file describes: the scene, the options of ``lattice.discretize`` and
    ``solvers.homogenize``, the materials by name (the very objects the scene's phases hold), and
    the parsed ``[strength]`` section (``studies.strengthfile.StrengthSpec``) or None."""

    scene: object
    lattice: dict
    solve: dict
    materials: dict
    strength: object = None


def read_scene_data(data: dict, base_dir=".") -> SceneFile:
    """Build a :class:`SceneFile` from the parsed content of a scene file (the dict TOML or JSON
    give); relative label-image paths are relative to ``base_dir``.

    Raises
    ------
    SceneFileError, GenerationError
        As :func:`load_scene_file` (without the file name).
    """
    import lattice
    import solvers

    _sections(data)
    disc = _options("[lattice]", data.get("lattice", {}), lattice.discretize, lattice_keys())
    solve = _options("[solve]", data.get("solve", {}), solvers.homogenize, solve_keys())
    if solve.get("only") == "full":
        solve["only"] = None
    materials = _materials(data["materials"])
    strength = None
    if "strength" in data:
        from .strengthfile import strength_from_dict

        try:
            strength = strength_from_dict(data, materials)
        except ValueError as exc:
            raise SceneFileError(str(exc)) from exc
    scene = _scene(data["scene"], materials, Path(base_dir))
    return SceneFile(scene, disc, solve, materials, strength)


def scene_from_data(data: dict, base_dir=".") -> tuple[object, dict, dict]:
    """``(scene, discretize_kwargs, homogenize_kwargs)`` of :func:`read_scene_data`."""
    f = read_scene_data(data, base_dir)
    return f.scene, f.lattice, f.solve


def read_scene_file(path) -> SceneFile:
    """Read a scene file into a :class:`SceneFile` (see :func:`load_scene_file` for the errors)."""
    path = Path(path)
    if not path.exists():
        raise SceneFileError(f"scene file {str(path)!r} does not exist.")
    if path.is_dir():
        raise SceneFileError(f"scene file {str(path)!r} is a directory; give a .toml or .json file.")
    try:
        return read_scene_data(_read(path), path.parent)
    except SceneFileError as exc:
        raise SceneFileError(f"{path}: {exc}") from exc.__cause__


def load_scene_file(path) -> tuple[object, dict, dict]:
    """Read a scene file; return (scene, discretize_kwargs, homogenize_kwargs).

    Raises
    ------
    SceneFileError
        Anything wrong with the file: missing or unknown sections and keys, wrong types, missing
        label images, or a value the scene constructor refuses (its message is kept).
    GenerationError
        A valid request that cannot be generated (e.g. an unreachable packing fraction).
    OSError
        The file exists but cannot be read (permissions).
    """
    f = read_scene_file(path)
    return f.scene, f.lattice, f.solve

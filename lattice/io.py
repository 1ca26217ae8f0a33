"""I/O at the edge: VTK (pyvista) export and lossless HDF5 (h5py) storage of particle models.

pyvista and h5py are imported inside the functions, so the physics modules never load them.

HDF5 layout (``save_h5`` / ``load_h5``, format version ``H5_FORMAT_VERSION``; no pickles)::

    /                 attrs: vcpm_format = "vcpm.ParticleModel", vcpm_format_version, vcpm_version
    /model            the ParticleModel, written by walking ``dataclasses.fields`` recursively:
                        numpy arrays      -> datasets (dtype and shape kept; str arrays as UTF-8)
                        bool, int, float, str -> attributes of the enclosing group
                        dataclasses       -> groups, attrs __vcpm_type__ = "dataclass" and
                                             __vcpm_class__ = "module:QualName" (vcpm modules only)
                        dict, MappingProxyType -> groups (__vcpm_type__ = "dict" / "mappingproxy",
                                             key order kept)
                        list, tuple       -> groups (items "0", "1", ...)
                        None              -> an empty group (__vcpm_type__ = "none")
    /extra            user arrays given as ``save_h5(..., extra={name: array})``

Nested dataclasses (the ``reference`` BondParameters and its Structure, info entries) are
rebuilt by calling their constructors, so their validation runs again on load. A value of any
other type is refused when writing (TypeError), never stringified.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
from pathlib import Path
from types import MappingProxyType

import numpy as np

from rve.errors import InputError

from .model import ParticleModel

__all__ = ["to_pyvista", "save_vtk", "save_h5", "load_h5", "load_h5_extra", "load_h5_arrays", "ModelFileError", "vcpm_version",
           "H5_FORMAT", "H5_FORMAT_VERSION"]

#: Value of the root attribute ``vcpm_format`` of files written by ``save_h5``.
H5_FORMAT = "vcpm.ParticleModel"
#: Layout version; ``load_h5`` refuses any other. Raise it when the layout (not the model) changes.
H5_FORMAT_VERSION = 1

_TYPE = "__vcpm_type__"
_CLASS = "__vcpm_class__"
_KEYS = "__vcpm_keys__"
_TRUSTED_PACKAGES = ("rve", "lattice", "solvers", "studies")


class ModelFileError(InputError):
    """An HDF5 file is not a particle model this version of vcpm can read."""


def to_pyvista(model: ParticleModel, point_data: dict | None = None, bonds: bool = False):
    """A ``pyvista.PolyData`` of the particles (3D coordinates; 2D models get z = 0).

    Point arrays: ``phase``, ``component`` and anything in ``point_data`` ((n,) or (n, d)).
    With ``bonds=True`` the intra-box bonds are added as lines (periodic bonds are skipped).
    """
    import pyvista as pv

    x = model.positions
    if model.dim == 2:
        x = np.column_stack([x, np.zeros(len(x))])
    cloud = pv.PolyData(np.ascontiguousarray(x))
    if bonds:
        inside = ~np.any(model.shifts != 0, axis=1)
        b = model.bonds[inside]
        cloud.lines = np.column_stack([np.full(len(b), 2), b]).ravel()
    cloud.point_data["phase"] = model.phase
    cloud.point_data["component"] = model.component
    for k, v in (point_data or {}).items():
        v = np.asarray(v)
        if v.ndim == 2 and v.shape[1] == 2:
            v = np.column_stack([v, np.zeros(len(v))])
        cloud.point_data[k] = v
    return cloud


def save_vtk(model: ParticleModel, path, point_data: dict | None = None, bonds: bool = False) -> Path:
    """Write the particles (and optional point data) to ``path`` (.vtp, .vtk or .vtu)."""
    path = Path(path)
    mesh = to_pyvista(model, point_data, bonds)
    if path.suffix.lower() == ".vtu":
        mesh = mesh.cast_to_unstructured_grid()
    mesh.save(str(path))
    return path


def vcpm_version() -> str:
    """The installed version of vcpm ("unknown" in a source checkout that was never installed)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("vcpm")
    except PackageNotFoundError:  # a source checkout that was never installed
        return "unknown"


def _check_name(name, where: str) -> str:
    if not isinstance(name, str) or not name or "/" in name or name == "." or name.startswith("__vcpm"):
        raise TypeError(f"{where}: key {name!r} cannot be stored in HDF5 (a non-empty str without '/').")
    return name


def _put(group, name: str, value, where: str) -> None:
    """Store ``value`` under ``name`` in ``group`` (attribute, dataset or subgroup)."""
    import h5py

    where = f"{where}.{name}" if where else name
    if value is None:
        group.create_group(name).attrs[_TYPE] = "none"
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        cls = type(value)
        g = group.create_group(name)
        g.attrs[_TYPE] = "dataclass"
        g.attrs[_CLASS] = f"{cls.__module__}:{cls.__qualname__}"
        names = [f.name for f in dataclasses.fields(value) if f.init]
        g.attrs.create(_KEYS, names, dtype=h5py.string_dtype())
        for n in names:
            _put(g, n, getattr(value, n), where)
    elif isinstance(value, (dict, MappingProxyType)):
        g = group.create_group(name)
        g.attrs[_TYPE] = "dict" if isinstance(value, dict) else "mappingproxy"
        keys = [_check_name(k, where) for k in value]
        g.attrs.create(_KEYS, keys, dtype=h5py.string_dtype())
        for k in keys:
            _put(g, k, value[k], where)
    elif isinstance(value, (list, tuple)):
        g = group.create_group(name)
        g.attrs[_TYPE] = type(value).__name__
        g.attrs["__vcpm_len__"] = len(value)
        for i, v in enumerate(value):
            _put(g, str(i), v, where)
    elif isinstance(value, np.ndarray):
        if value.dtype.kind == "U":
            ds = group.create_dataset(name, data=value.astype(object), dtype=h5py.string_dtype())
            ds.attrs[_TYPE] = "str_array"
        elif value.dtype.kind in "biuf":
            group.create_dataset(name, data=value)
        else:
            raise TypeError(f"`{where}`: arrays of dtype {value.dtype} cannot be stored (numbers, bools and str only).")
    elif isinstance(value, (bool, np.bool_)):
        group.attrs[name] = np.bool_(value)
    elif isinstance(value, (int, np.integer)):
        if not -(2**63) <= int(value) < 2**63:
            raise ValueError(f"`{where}`: the integer {value} does not fit in int64.")
        group.attrs[name] = np.int64(value)
    elif isinstance(value, (float, np.floating)):
        group.attrs[name] = np.float64(value)
    elif isinstance(value, str):
        group.attrs[name] = value
    else:
        raise TypeError(
            f"`{where}` of type {type(value).__name__} cannot be stored in HDF5 (arrays, numbers, str, "
            "None, dicts, lists and vcpm dataclasses only)."
        )


def _scalar(v):
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return float(v)
    if isinstance(v, bytes):
        return v.decode()
    return v


def _class(path: str, where: str):
    module, _, qualname = path.partition(":")
    if module.split(".")[0] not in _TRUSTED_PACKAGES:
        raise ModelFileError(f"`{where}` names class {path!r} outside vcpm; refusing to build it.")
    try:
        obj = importlib.import_module(module)
        for part in qualname.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError):
        raise ModelFileError(f"`{where}` names class {path!r}, which this version of vcpm does not have.") from None
    if not (isinstance(obj, type) and dataclasses.is_dataclass(obj)):
        raise ModelFileError(f"`{where}` names {path!r}, which is not a dataclass.")
    return obj


def _get(group, name: str, where: str):
    """Inverse of ``_put``."""
    import h5py

    where = f"{where}.{name}" if where else name
    if name not in group:
        if name not in group.attrs:
            raise ModelFileError(f"`{where}` is missing from the file (a damaged or edited file).")
        return _scalar(group.attrs[name])
    node = group[name]
    if isinstance(node, h5py.Dataset):
        if node.attrs.get(_TYPE) == "str_array":
            return np.asarray(node.asstr()[()], dtype=str)
        return np.asarray(node[()])
    kind = node.attrs[_TYPE]
    if kind == "none":
        return None
    if kind in ("list", "tuple"):
        items = [_get(node, str(i), where) for i in range(int(node.attrs["__vcpm_len__"]))]
        return items if kind == "list" else tuple(items)
    keys = [str(k) for k in node.attrs[_KEYS]]
    values = {k: _get(node, k, where) for k in keys}
    if kind == "dict":
        return values
    if kind == "mappingproxy":
        return MappingProxyType(values)
    cls = _class(str(node.attrs[_CLASS]), where)
    wanted = {f.name for f in dataclasses.fields(cls) if f.init}
    required = {f.name for f in dataclasses.fields(cls) if f.init and f.default is dataclasses.MISSING
                and f.default_factory is dataclasses.MISSING}
    unknown, missing = sorted(set(keys) - wanted), sorted(required - set(keys))
    if unknown or missing:
        raise ModelFileError(
            f"`{where}` stores a {cls.__name__} with fields that this version of vcpm does not have "
            f"(unknown {unknown}, missing {missing}); re-create the file with this version's save_h5."
        )
    return cls(**values)


def save_h5(model: ParticleModel, path, extra: dict | None = None) -> Path:
    """Store ``model`` losslessly in an HDF5 file (layout in the module docstring; no pickles).

    Parameters
    ----------
    model : ParticleModel
    path : str or Path
        Output file; written to a temporary name in the same directory and renamed, so a failed
        write leaves no partial file (and an existing file intact).
    extra : dict of str -> array_like, optional
        Additional arrays (e.g. displacements) stored under ``/extra``; read them back with
        :func:`load_h5_extra`.

    Returns
    -------
    Path

    Raises
    ------
    TypeError
        ``model`` is not a ParticleModel, or it (its ``info``) holds a value that has no lossless
        HDF5 form (the message names it).
    """
    import h5py

    if not isinstance(model, ParticleModel):
        raise TypeError(f"`model` must be a lattice.ParticleModel; got {type(model).__name__}.")
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with h5py.File(tmp, "w", track_order=True) as f:
            f.attrs["vcpm_format"] = H5_FORMAT
            f.attrs["vcpm_format_version"] = H5_FORMAT_VERSION
            f.attrs["vcpm_version"] = vcpm_version()
            _put(f, "model", model, "")
            g = f.create_group("extra")
            for k, v in (extra or {}).items():
                g.create_dataset(_check_name(k, "extra"), data=np.asarray(v))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _open_checked(path):
    """Open ``path`` and check that it is a particle-model file of this format version."""
    import h5py

    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"`path` {str(path)!r} is not a file.")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise ModelFileError(f"`path` {str(path)!r} is not an HDF5 file ({exc}).") from None
    fmt = f.attrs.get("vcpm_format")
    version = f.attrs.get("vcpm_format_version")
    if fmt != H5_FORMAT or version != H5_FORMAT_VERSION:
        f.close()
        if fmt is None:
            raise ModelFileError(
                f"{str(path)!r} has no vcpm format attribute: it was written by an older save_h5 (arrays "
                "only, not lossless) or by another program. Read its arrays with load_h5_arrays, or "
                "re-create it with this version's save_h5."
            )
        raise ModelFileError(
            f"{str(path)!r} has format {fmt!r} version {version}; this vcpm reads {H5_FORMAT!r} version "
            f"{H5_FORMAT_VERSION}. Re-create the file with this version's save_h5."
        )
    return f


def load_h5(path) -> ParticleModel:
    """Rebuild the ParticleModel that :func:`save_h5` wrote (every field, ``info`` included).

    Raises
    ------
    ModelFileError
        Not a file of format ``H5_FORMAT`` version ``H5_FORMAT_VERSION``, or a stored class or field
        that this version of vcpm does not have.
    """
    with _open_checked(path) as f:
        model = _get(f, "model", "")
    if not isinstance(model, ParticleModel):
        raise ModelFileError(f"{str(path)!r} holds a {type(model).__name__}, not a ParticleModel.")
    return model


def load_h5_extra(path) -> dict:
    """The ``extra`` arrays stored with ``save_h5(model, path, extra=...)``, by name."""
    with _open_checked(path) as f:
        return {k: np.asarray(v[()]) for k, v in f["extra"].items()}


def load_h5_arrays(path) -> dict:
    """Deprecated: the arrays and scalar fields of the stored model, ``info`` and ``extra`` as a dict.

    Use :func:`load_h5` (a ParticleModel) and :func:`load_h5_extra` instead. Files of the old
    arrays-only layout (no format attribute) are still read as they were written.
    """
    import warnings

    import h5py

    warnings.warn("load_h5_arrays is deprecated; use load_h5 (a ParticleModel) and load_h5_extra.",
                  DeprecationWarning, stacklevel=2)
    with h5py.File(path, "r") as f:
        legacy = "vcpm_format" not in f.attrs
        if legacy:
            import json

            out = {k: v[()] for k, v in f.items() if isinstance(v, h5py.Dataset)}
            out.update({k: (json.loads(v) if k == "info" else v) for k, v in f.attrs.items()})
            if "extra" in f:
                out["extra"] = {k: v[()] for k, v in f["extra"].items()}
            return out
    model = load_h5(path)
    out = {f.name: getattr(model, f.name) for f in dataclasses.fields(model)
           if isinstance(getattr(model, f.name), (np.ndarray, int, float, str))}
    out["info"] = model.info
    out["extra"] = load_h5_extra(path)
    return out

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
import secrets
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType

import numpy as np

from rve.errors import InputError

from .model import ParticleModel
from .options import check_flag
from .report import BuildReport
from .structures import get_structure

__all__ = ["to_pyvista", "save_vtk", "save_h5", "load_h5", "load_h5_extra", "load_h5_arrays", "ModelFileError",
           "vcpm_version", "H5_FORMAT", "H5_FORMAT_VERSION"]

#: Value of the root attribute ``vcpm_format`` of files written by ``save_h5``.
H5_FORMAT = "vcpm.ParticleModel"
#: Layout version; ``load_h5`` refuses any other. Raise it when the layout (not the model) changes.
H5_FORMAT_VERSION = 2  # 2: one report type per build method (lattice.report)

_TYPE = "__vcpm_type__"
_CLASS = "__vcpm_class__"
_KEYS = "__vcpm_keys__"
_LEN = "__vcpm_len__"
_DTYPE = "__vcpm_dtype__"
_TRUSTED_PACKAGES = ("rve", "lattice", "solvers", "studies")


class ModelFileError(InputError):
    """An HDF5 file is not a particle model this version of vcpm can read."""


def to_pyvista(model: ParticleModel, point_data: dict | None = None, bonds: bool = False):
    """A ``pyvista.PolyData`` of the particles (3D coordinates; 2D models get z = 0).

    Point arrays: ``phase``, ``component`` and anything in ``point_data`` ((n,) or (n, d)).
    With ``bonds=True`` the intra-box bonds are added as lines (periodic bonds are skipped).
    """
    import pyvista as pv


    if not isinstance(model, ParticleModel):
        raise TypeError(f"`model` must be a lattice.model.ParticleModel; got {type(model).__name__}.")
    check_flag(bonds, "bonds")
    if point_data is not None and not isinstance(point_data, Mapping):
        raise TypeError("`point_data` must be a dict of name -> (n,) or (n, d) array; got "
                        f"{type(point_data).__name__}.")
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
        if not isinstance(k, str) or v.dtype.kind not in "biuf" or v.ndim not in (1, 2) or len(v) != model.n_particles:
            raise ValueError(f"`point_data[{k!r}]` must be a numeric (n,) or (n, d) array with n = {model.n_particles} "
                             f"(one row per particle); got dtype {v.dtype}, shape {v.shape}.")
        if v.ndim == 2 and v.shape[1] == 2:
            v = np.column_stack([v, np.zeros(len(v))])
        cloud.point_data[k] = v
    return cloud


def save_vtk(model: ParticleModel, path, point_data: dict | None = None, bonds: bool = False) -> Path:
    """Write the particles (and optional point data) to ``path`` (.vtp, .vtk or .vtu), atomically
    (temporary file and rename, as ``save_h5``); the directory must exist."""
    path = _check_directory(path)
    if path.suffix.lower() not in (".vtp", ".vtk", ".vtu"):
        raise InputError(f"`path` must end in .vtp, .vtk or .vtu; got {path.name!r}.")
    mesh = to_pyvista(model, point_data, bonds)
    if path.suffix.lower() == ".vtu":
        mesh = mesh.cast_to_unstructured_grid()
    return _write_atomically(path, lambda tmp: mesh.save(str(tmp)))


def _write_atomically(path: Path, write) -> Path:
    """``write(tmp)`` to a new temporary file beside ``path`` (same suffix), flush it to disk and
    rename it onto ``path``: a failure leaves no partial file and an existing ``path`` intact."""
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.{secrets.token_hex(4)}.tmp{path.suffix}")
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def vcpm_version() -> str:
    """The installed version of vcpm ("unknown" in a source checkout that was never installed)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("vcpm")
    except PackageNotFoundError:  # a source checkout that was never installed
        return "unknown"


def _scalar(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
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


def _check_name(name, where: str) -> str:
    """A key that HDF5 stores as given: a non-empty str without '/' or NUL, valid Unicode, not '.'."""
    if not isinstance(name, str):
        raise TypeError(f"`{where}` keys must be str; got {type(name).__name__} {name!r}.")
    if not name or "/" in name or "\x00" in name or name == "." or name.startswith("__vcpm"):
        raise ValueError(f"`{where}` key {name!r} cannot be stored in HDF5: use a non-empty name without '/' or "
                         "NUL, not '.', not starting with '__vcpm'.")
    _check_unicode(name, f"`{where}` key {name!r}")
    return name


def _check_unicode(text: str, what: str) -> None:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise ValueError(f"{what} is not valid Unicode (a lone surrogate) and has no UTF-8 form; fix the "
                         "text.") from None


def _check_str_array(value: np.ndarray, where: str) -> None:
    for text in value.ravel().tolist():
        if "\x00" in text:
            raise ValueError(f"`{where}` holds a string with a NUL character, which HDF5 strings cannot keep.")
        _check_unicode(text, f"`{where}`")


def _put_array(group, name: str, value: np.ndarray, where: str) -> None:
    """An array as a dataset: numbers and bools as they are, str arrays as UTF-8 (their numpy
    dtype in an attribute, so that the width comes back). Non-empty numeric arrays carry a
    Fletcher-32 checksum, so flipped bits in their data are refused on reading, not returned."""
    import h5py

    opts = {"fletcher32": True, "chunks": True} if value.size and value.ndim else {}
    if value.dtype.kind == "U":  # variable-length strings take no filters (their object header has a checksum)
        _check_str_array(value, where)
        ds = group.create_dataset(name, data=value.astype(object), dtype=h5py.string_dtype())
        ds.attrs[_TYPE] = "str_array"
        ds.attrs[_DTYPE] = value.dtype.str
    elif value.dtype.kind in "biufc":
        group.create_dataset(name, data=value, **opts)
    else:
        raise TypeError(f"`{where}`: arrays of dtype {value.dtype} cannot be stored (numbers, bools and str only).")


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
        g.attrs[_LEN] = len(value)
        for i, v in enumerate(value):
            _put(g, str(i), v, where)
    elif isinstance(value, np.ndarray):
        if value.dtype.kind == "c":
            raise TypeError(f"`{where}`: arrays of dtype {value.dtype} cannot be stored (numbers, bools and str only).")
        _put_array(group, name, value, where)
    elif isinstance(value, (bool, np.bool_)):
        group.attrs[name] = np.bool_(value)
    elif isinstance(value, (int, np.integer)):
        if not -(2**63) <= int(value) < 2**63:
            raise ValueError(f"`{where}`: the integer {value} does not fit in int64.")
        group.attrs[name] = np.int64(value)
    elif isinstance(value, (float, np.floating)):
        group.attrs[name] = np.float64(value)
    elif isinstance(value, str):
        if "\x00" in value:
            raise ValueError(f"`{where}` holds a NUL character, which HDF5 strings cannot keep.")
        _check_unicode(value, f"`{where}`")
        group.attrs[name] = value
    else:
        raise TypeError(
            f"`{where}` of type {type(value).__name__} cannot be stored in HDF5 (arrays, numbers, str, "
            "None, dicts, lists and vcpm dataclasses only)."
        )


# -- reading: every node is checked against the layout the writer produces ----------------------


def _attr(group, name: str, kinds: str, where: str):
    """A scalar attribute as a Python value of one of ``kinds`` ('b' bool, 'i' int, 'f' float,
    'U' str); anything else (arrays, another type) is a damaged file."""
    if name not in group.attrs:
        raise ModelFileError(f"`{where}` is missing from the file.")
    v = group.attrs[name]
    if isinstance(v, bytes):
        try:
            v = v.decode("utf-8")
        except UnicodeDecodeError:
            raise ModelFileError(f"`{where}` is not valid UTF-8 text.") from None
    if isinstance(v, str):
        kind = "U"
    elif isinstance(v, np.generic) and v.dtype.kind in "biuf":
        kind = "i" if v.dtype.kind == "u" else v.dtype.kind
        v = v.item()
    else:
        kind = None
    if kind not in kinds:
        names = {"b": "a bool", "i": "an integer", "f": "a float", "U": "a str"}
        raise ModelFileError(f"`{where}` must be {' or '.join(names[k] for k in kinds)}; the file stores "
                             f"{type(v).__name__} {v!r}.")
    return v


def _keys(node, where: str) -> list[str]:
    if _KEYS not in node.attrs:
        raise ModelFileError(f"`{where}` has no key list ({_KEYS}).")
    keys = node.attrs[_KEYS]
    if not isinstance(keys, np.ndarray) or keys.ndim != 1 or not all(isinstance(k, str) for k in keys.tolist()):
        raise ModelFileError(f"`{where}`: the key list {_KEYS} must be an array of str; got {keys!r}.")
    keys = keys.tolist()
    if len(set(keys)) != len(keys):
        raise ModelFileError(f"`{where}` lists a key twice: {keys}.")
    return keys


def _check_members(node, expected: list[str], where: str) -> None:
    """The group holds exactly ``expected`` (as attributes or members) and nothing else."""
    present = set(node.keys()) | {a for a in node.attrs if not a.startswith("__vcpm")}
    extra, missing = sorted(present - set(expected)), [k for k in expected if k not in present]
    if missing:
        raise ModelFileError(f"`{where}.{missing[0]}` is missing from the file (a damaged or edited file).")
    if extra:
        raise ModelFileError(f"`{where}` holds entries the writer never writes: {extra}.")


def _read_dataset(node, where: str, file_size: int | None) -> np.ndarray:
    import h5py

    kind = _attr(node, _TYPE, "U", f"{where}.{_TYPE}") if _TYPE in node.attrs else None
    is_str = h5py.check_string_dtype(node.dtype) is not None
    if is_str != (kind == "str_array") or (kind is not None and kind != "str_array"):
        raise ModelFileError(f"`{where}` is a dataset of dtype {node.dtype} with marker {kind!r}: not what the "
                             "writer stores (numbers, bools, or str arrays marked 'str_array').")
    if not is_str and node.dtype.kind not in "biufc":
        raise ModelFileError(f"`{where}` has dtype {node.dtype}; the writer stores numbers, bools and str only.")
    # uncompressed data cannot exceed the file: a larger claim is a damaged header (no huge allocation)
    if not is_str and file_size is not None and node.size * node.dtype.itemsize > file_size:
        raise ModelFileError(f"`{where}` claims shape {node.shape} ({node.size * node.dtype.itemsize} bytes), more "
                             f"than the file's {file_size} bytes.")
    try:
        if is_str:
            dtype = _attr(node, _DTYPE, "U", f"{where}.{_DTYPE}")
            try:
                dt = np.dtype(dtype)
            except TypeError:
                raise ModelFileError(f"`{where}`: {dtype!r} is not a numpy dtype.") from None
            if dt.kind != "U":
                raise ModelFileError(f"`{where}`: a str array must record a str dtype; got {dtype!r}.")
            return np.asarray(node.asstr()[()], dtype=dt)
        return np.asarray(node[()], dtype=node.dtype)  # a 0-d read comes back in native byte order
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        if isinstance(exc, ModelFileError):
            raise
        raise ModelFileError(f"`{where}` cannot be read ({type(exc).__name__}: {exc}); the file is damaged.") from None


_SIMPLE_TYPES = {"int": (int,), "float": (int, float), "str": (str,), "bool": (bool,), "tuple": (tuple,),
                 "np.ndarray": (np.ndarray,), "None": (type(None),)}


def _check_field_types(cls, values: dict, where: str) -> None:
    """Values of fields annotated with plain types (``int``, ``float | None``, ``np.ndarray`` ...)
    must have those types; fields with other annotations are checked by their class."""
    for f in dataclasses.fields(cls):
        if f.name not in values or not isinstance(f.type, str):
            continue
        parts = [p.strip() for p in f.type.split("|")]
        if not all(p in _SIMPLE_TYPES for p in parts):
            continue
        v = values[f.name]
        ok = any(isinstance(v, _SIMPLE_TYPES[p]) for p in parts)
        if ok and isinstance(v, bool) and "bool" not in parts:
            ok = False
        if not ok:
            raise ModelFileError(f"`{where}.{f.name}` must be {f.type}; the file stores {type(v).__name__} {v!r}.")


def _check_canonical_structure(obj, where: str):
    """A stored ``Structure`` must be the built-in one of its name and shells (returned instead)."""
    try:
        ref = get_structure(obj.name, obj.n_shells)
    except (TypeError, ValueError) as exc:
        raise ModelFileError(f"`{where}` is not a built-in lattice structure: {exc}") from None
    for f in dataclasses.fields(ref):
        a, b = getattr(obj, f.name), getattr(ref, f.name)
        same = (isinstance(a, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)) \
            if isinstance(b, np.ndarray) else (type(a) is type(b) and a == b)
        if not same:
            raise ModelFileError(f"`{where}.{f.name}` differs from the built-in {ref.name!r} structure with "
                                 f"{ref.n_shells} shell(s).")
    return ref


def _get(group, name: str, where: str, file_size: int | None = None):
    """Inverse of ``_put``; every departure from the writer's layout raises ``ModelFileError``."""
    import h5py

    where = f"{where}.{name}" if where else name
    if name not in group:
        return _scalar(_attr(group, name, "biufU", where))
    node = group[name]
    if isinstance(node, h5py.Dataset):
        return _read_dataset(node, where, file_size)
    if not isinstance(node, h5py.Group):
        raise ModelFileError(f"`{where}` is neither a group nor a dataset.")
    kind = _attr(node, _TYPE, "U", f"{where}.{_TYPE}")
    if kind == "none":
        _check_members(node, [], where)
        return None
    if kind in ("list", "tuple"):
        n = _attr(node, _LEN, "i", f"{where}.{_LEN}")
        if not 0 <= n <= 10**7:
            raise ModelFileError(f"`{where}` claims {n} items.")
        _check_members(node, [str(i) for i in range(n)], where)
        items = [_get(node, str(i), where, file_size) for i in range(n)]
        return items if kind == "list" else tuple(items)
    if kind not in ("dict", "mappingproxy", "dataclass"):
        raise ModelFileError(f"`{where}` has the unknown node type {kind!r}.")
    keys = _keys(node, where)
    _check_members(node, keys, where)
    values = {k: _get(node, k, where, file_size) for k in keys}
    if kind == "dict":
        return values
    if kind == "mappingproxy":
        return MappingProxyType(values)
    cls = _class(_attr(node, _CLASS, "U", f"{where}.{_CLASS}"), where)
    wanted = {f.name for f in dataclasses.fields(cls) if f.init}
    required = {f.name for f in dataclasses.fields(cls) if f.init and f.default is dataclasses.MISSING
                and f.default_factory is dataclasses.MISSING}
    unknown, missing = sorted(set(keys) - wanted), sorted(required - set(keys))
    if unknown or missing:
        raise ModelFileError(
            f"`{where}` stores a {cls.__name__} with fields that this version of vcpm does not have "
            f"(unknown {unknown}, missing {missing}); re-create the file with this version's save_h5."
        )
    _check_field_types(cls, values, where)
    try:
        obj = cls(**values)
    except (TypeError, ValueError) as exc:
        raise ModelFileError(f"`{where}` does not hold a valid {cls.__name__}: {exc}") from None
    for k, v in values.items():  # the constructor may convert; the file must already hold the dtype it keeps
        kept = getattr(obj, k, None)
        if isinstance(v, np.ndarray) and isinstance(kept, np.ndarray) and v.dtype != kept.dtype:
            raise ModelFileError(f"`{where}.{k}` is stored as {v.dtype}; a {cls.__name__} holds {kept.dtype} there.")
    if cls.__name__ == "Structure" and cls.__module__ == "lattice.structures":
        obj = _check_canonical_structure(obj, where)
    return obj


def _check_directory(path) -> Path:
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"`path` must be a str or os.PathLike; got {type(path).__name__}.")
    path = Path(path)
    parent = path.parent
    if not parent.is_dir():
        raise InputError(f"`path` {str(path)!r}: the directory {str(parent)!r} does not exist; create it first.")
    if path.is_dir():
        raise InputError(f"`path` {str(path)!r} is a directory; give a file name (e.g. model.h5).")
    return path


def _check_extra(extra) -> dict:
    """``extra`` as a dict of checked names and arrays (numbers, bools, complex or str)."""
    if extra is None:
        return {}
    if not isinstance(extra, Mapping):
        raise TypeError(f"`extra` must be a dict of name -> array (or None); got {type(extra).__name__} {extra!r}.")
    out = {}
    for key, value in extra.items():
        _check_name(key, "extra")
        try:
            a = np.asarray(value)
        except (TypeError, ValueError):  # ragged nesting
            raise TypeError(f"`extra[{key!r}]` must be array_like (a regular array); got "
                            f"{type(value).__name__}.") from None
        if a.dtype.kind not in "biufcU":
            raise TypeError(f"`extra[{key!r}]` must be an array of numbers, bools or str; got dtype {a.dtype} "
                            f"({type(value).__name__}). Convert it (e.g. np.asarray(x, dtype=float)) first.")
        if a.dtype.kind == "U":
            _check_str_array(a, f"extra[{key!r}]")
        out[key] = a
    return out


def save_h5(model: ParticleModel, path, extra: dict | None = None) -> Path:
    """Store ``model`` losslessly in an HDF5 file (layout in the module docstring; no pickles).

    Parameters
    ----------
    model : ParticleModel
    path : str or Path
        Output file; written to a temporary name in the same directory, flushed to disk and
        renamed (``os.replace``), so a failed write leaves no partial file and an existing file
        intact. The directory must exist.
    extra : dict of str -> array_like, optional
        Additional arrays (e.g. displacements; numbers, bools, complex or str, any shape) stored
        under ``/extra``; read them back with :func:`load_h5_extra` (same dtype, shape and values).

    Returns
    -------
    Path

    Raises
    ------
    TypeError
        ``model`` is not a ParticleModel, ``extra`` is not a dict, an ``extra`` key is not a str or
        its value not an array of numbers, bools or str, or the model (its ``info``) holds a value
        that has no lossless HDF5 form (the message names it).
    ValueError (InputError)
        The directory of ``path`` does not exist or ``path`` is a directory; an ``extra`` key or
        string HDF5 cannot keep (empty, '/', NUL, lone surrogates).
    """
    import h5py

    if not isinstance(model, ParticleModel):
        raise TypeError(f"`model` must be a lattice.model.ParticleModel; got {type(model).__name__}.")
    path = _check_directory(path)
    extra = _check_extra(extra)

    def write(tmp):
        # libver v110: object headers carry checksums, so damaged metadata is refused on reading
        with h5py.File(tmp, "w-", track_order=True, libver=("v110", "latest")) as f:
            f.attrs["vcpm_format"] = H5_FORMAT
            f.attrs["vcpm_format_version"] = H5_FORMAT_VERSION
            f.attrs["vcpm_version"] = vcpm_version()
            _put(f, "model", model, "")
            g = f.create_group("extra", track_order=True)
            for k, v in extra.items():
                _put_array(g, k, v, f"extra[{k!r}]")

    return _write_atomically(path, write)


def _open_checked(path):
    """Open ``path`` and check that it is a particle-model file of this format version."""
    import h5py

    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"`path` must be a str or os.PathLike; got {type(path).__name__}.")
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"`path` {str(path)!r} is not a file.")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise ModelFileError(f"`path` {str(path)!r} is not an HDF5 file ({exc}).") from None
    try:
        fmt = f.attrs.get("vcpm_format")
        version = f.attrs.get("vcpm_format_version")
        written_by = f.attrs.get("vcpm_version")
    except (OSError, KeyError, RuntimeError) as exc:
        f.close()
        raise ModelFileError(f"{str(path)!r}: its root attributes cannot be read ({exc}); the file is "
                             "damaged.") from None
    if not (isinstance(fmt, str) and fmt == H5_FORMAT and isinstance(version, np.integer)
            and int(version) == H5_FORMAT_VERSION):
        f.close()
        if fmt is None:
            raise ModelFileError(
                f"{str(path)!r} has no vcpm format attribute: it was written by an older save_h5 (arrays "
                "only, not lossless) or by another program. Read its arrays with load_h5_arrays, or "
                "re-create it with this version's save_h5."
            )
        raise ModelFileError(
            f"{str(path)!r} has format {_scalar(fmt)!r} version {_scalar(version)!r}; this vcpm reads {H5_FORMAT!r} "
            "version "
            f"{H5_FORMAT_VERSION}. Re-create the file with this version's save_h5."
        )
    if not isinstance(written_by, str):
        f.close()
        raise ModelFileError(f"{str(path)!r}: the root attribute vcpm_version must be a str; got {written_by!r}.")
    return f


#: What h5py and HDF5 raise on a damaged file (besides OSError): a read that fails deep in the
#: library. Wrapped into ModelFileError naming the file; the nodes themselves are checked above.
_READ_ERRORS = (OSError, KeyError, RuntimeError, ValueError, TypeError)


def _read(path, what):
    """Run ``what(f, file_size)`` on the opened ``path``; every failure becomes one ModelFileError."""
    with _open_checked(path) as f:
        try:
            size = os.path.getsize(path)
            if set(f.keys()) != {"model", "extra"}:
                raise ModelFileError(f"the root must hold the groups 'model' and 'extra'; it holds {sorted(f.keys())}.")
            return what(f, size)
        except ModelFileError as exc:
            raise ModelFileError(f"{str(path)!r} is damaged or edited: {exc}") from None
        except _READ_ERRORS as exc:
            raise ModelFileError(f"{str(path)!r} is damaged: reading it failed ({type(exc).__name__}: "
                                 f"{exc}).") from None


def _check_report(model: ParticleModel) -> None:
    """The build report agrees with the model it describes (every build makes it so)."""
    r = model.report
    if not isinstance(r, BuildReport):
        return
    for key, value in (("structure", model.structure), ("shells", model.shells), ("particles", model.n_particles),
                       ("bonds", model.n_bonds)):
        if getattr(r, key) != value:
            raise ModelFileError(f"`model.report.{key}` is {getattr(r, key)!r} but the model has {value!r}.")


def _read_model(f, size) -> ParticleModel:
    model = _get(f, "model", "", size)
    if not isinstance(model, ParticleModel):
        raise ModelFileError(f"it holds a {type(model).__name__}, not a ParticleModel.")
    _check_report(model)
    return model


def load_h5(path) -> ParticleModel:
    """Rebuild the ParticleModel that :func:`save_h5` wrote (every field, ``info`` included).

    Every node is checked against the writer's layout and every dataclass is rebuilt through its
    constructor, so ``ParticleModel`` validates the arrays (dtypes, shapes, finite values, index
    ranges, bond vectors against positions). Data carry checksums: flipped bits are refused, not
    returned. Negative springs load (stable calibrations have them, e.g. fcc for some cubic
    crystals); ``solvers.fracture`` refuses them for bond breaking.

    Raises
    ------
    ModelFileError
        Not a file of format ``H5_FORMAT`` version ``H5_FORMAT_VERSION``, a damaged or edited file
        (truncated, a node missing or added, an attribute of the wrong type, an array of the wrong
        shape or dtype, values no build produces), or a stored class or field that this version of
        vcpm does not have. The message names the file and the node.
    """
    return _read(path, _read_model)


def _read_extra(f, size) -> dict:
    import h5py

    g = f["extra"]
    if not isinstance(g, h5py.Group) or len(g.attrs):
        raise ModelFileError("`extra` must be a group of datasets without attributes.")
    out = {}
    for k in g:
        if not isinstance(g[k], h5py.Dataset):
            raise ModelFileError(f"`extra[{k!r}]` must be a dataset.")
        out[k] = _read_dataset(g[k], f"extra[{k!r}]", size)
    return out


def load_h5_extra(path) -> dict:
    """The ``extra`` arrays stored with ``save_h5(model, path, extra=...)``, by name (same dtype,
    shape and values as given). Raises ModelFileError like :func:`load_h5`."""
    return _read(path, _read_extra)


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

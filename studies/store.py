"""A study store that loses nothing: one checksummed Parquet file per finished case.

Layout of a store directory::

    STORE/
      store.json                       format marker: {"format": "vcpm-study-store", "format_version": 1, ...}
      study.json                       the study last run into the store (spec, axes, case keys)
      cases/<key>.<status>.<digest>.parquet
      .lock                            held (flock) by the one driver that writes

Every finished case, successful (``ok``) or not (``failed``), is one single-row Parquet file,
written at once by the driver: serialized in memory, written to a temporary name in ``cases/``,
flushed and ``fsync``-ed, renamed into place (``os.replace`` is atomic on POSIX) and the directory
``fsync``-ed. A run killed at any point leaves either the complete file or only a temporary file,
which is ignored and removed the next time the store is opened for writing, so nothing is lost
but the case that was running and nothing is duplicated.

``<key>`` is the case key (a hash of the case's canonical parameters, the code version and the
solver options, see ``studies.spec``); ``<digest>`` is the first 16 hex digits of the SHA-256 of
the file's bytes. Reading a case recomputes the digest; a file whose bytes do not match its name
(a truncated copy, a flipped bit, an edit) raises :class:`StoreCorruptError` naming the file, and is
never read silently.

Arrays (a stiffness ``C``, an S2 curve, later strength curves) are stored in the same file as
list columns of their own element type, with their shapes (``arrays``) and numpy dtypes
(``dtypes``) in the Parquet key-value metadata: one case is one file, so one rename commits the
whole case (with a separate HDF5 file per case, a crash between two writes could leave a row
without its arrays), and the store needs only pyarrow.

What goes in comes out (:func:`check_value` says what is accepted):

* scalars: None, bool, str, int (-2**63 to 2**64 - 1), float (NaN and inf included) and numpy scalars
  of those kinds (returned as the Python scalar of the same value);
* numpy arrays of bool, (unsigned) integer, float (16, 32, 64 bit) and complex dtypes, of any
  shape including 0-d (returned as an array of the same dtype, shape and values; complex arrays
  are stored as their interleaved real and imaginary parts, losslessly).

Anything else (a dict, a list, a complex scalar, an object or string array) is refused at write
time with a ``TypeError`` naming the column and the type; the study runner records it as a failed
case. Files written before ``dtypes`` existed hold float64 arrays and are read as such.

Only Arrow-owned memory reaches Arrow, and case files are read and written synchronously in the
calling thread (``ParquetFile.read(use_threads=False)``, ``BufferOutputStream``): no Arrow worker
thread ever holds a Python object. ``pq.read_table`` on a Python ``bytes`` buffer left a pool
thread releasing that buffer after the call returned; if the interpreter was finalizing at that
moment, the thread needed the GIL, was ended by CPython and the process aborted with
"terminate called without an active exception" (exit 134) after an otherwise clean run.

A store written with another ``format_version`` is refused (:class:`StoreVersionError`).
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import hashlib
import json
import math
import os
import re
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from rve.errors import InputError

from .migrations import migrate_record
from .provenance import vcpm_version

__all__ = [
    "STORE_FORMAT_VERSION",
    "Store",
    "StoreError",
    "StoreCorruptError",
    "StoreVersionError",
    "StoreLockedError",
    "load",
    "atomic_write_bytes",
    "check_value",
]

#: Version of the on-disk layout; a store with another version is refused.
STORE_FORMAT_VERSION = 1
_FORMAT_NAME = "vcpm-study-store"
_CASE_RE = re.compile(r"^(?P<key>[0-9a-f]{8,64})\.(?P<status>ok|failed)\.(?P<digest>[0-9a-f]{16})\.parquet$")
_TMP_SUFFIX = ".tmp"
STATUSES = ("ok", "failed")


class StoreError(InputError):
    """The study store cannot be used (the message names the file and what to do)."""


class StoreCorruptError(StoreError):
    """A store file is truncated or altered: its content does not match its checksum."""


class StoreVersionError(StoreError):
    """The store was written by an incompatible version of vcpm."""


class StoreLockedError(StoreError):
    """Another process is writing to the store."""


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically: temporary file, fsync, rename, fsync of the directory.

    Readers see either the old file (or none) or the complete new one, also after a crash.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}{_TMP_SUFFIX}")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if tmp.exists():
            tmp.unlink()
        raise
    _fsync_dir(path.parent)
    return path


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


#: numpy dtype kinds an array column may have: bool, signed and unsigned integers, floats, complex.
_ARRAY_KINDS = "biufc"
_INT_RANGE = (-(2**63), 2**64 - 1)  # int64 and uint64 columns


def check_value(name: str, value) -> None:
    """Refuse a record value the store cannot give back exactly (``TypeError`` naming ``name``).

    Accepted: None, bool, str, int (-2**63 to 2**64 - 1), float, numpy scalars of those kinds, and numpy
    arrays (any shape, also 0-d) of bool, integer, float or complex dtype.
    """
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in _ARRAY_KINDS or value.dtype.names is not None:
            raise TypeError(f"store column `{name}` must be a numpy array of bool, integer, float or complex numbers; "
                            f"got an array of dtype {value.dtype}.")
        return
    if isinstance(value, np.generic):
        value = value.item()
    if value is None or isinstance(value, (bool, str, float)):
        return
    if isinstance(value, int):
        if not _INT_RANGE[0] <= value <= _INT_RANGE[1]:
            raise TypeError(f"store column `{name}` must be an int from -2**63 to 2**64 - 1; got {value}. Return "
                            "it as a float or a str.")
        return
    if isinstance(value, complex):
        raise TypeError(f"store column `{name}` must be a real scalar; got complex {value!r}. Return it as a numpy "
                        f"array (np.asarray(x), stored losslessly) or as two columns `{name}_re`, `{name}_im`.")
    raise TypeError(f"store column `{name}` must be a number, bool, str, None or a numpy array; "
                    f"got {type(value).__name__}.")


def _array_column(arr: np.ndarray):
    """(list column of one row, dtype name) of an array; complex as interleaved real/imaginary parts."""
    import pyarrow as pa

    flat = np.ascontiguousarray(arr, dtype=arr.dtype.newbyteorder("=")).reshape(-1)
    if arr.dtype.kind == "c":
        flat = flat.view(flat.real.dtype)
    values = pa.array(flat)
    return pa.ListArray.from_arrays(pa.array([0, len(values)], pa.int32()), values), arr.dtype.name


def _restore_array(values, shape, dtype_name: str) -> np.ndarray:
    dtype = np.dtype(dtype_name)
    if dtype.kind == "c":
        return np.asarray(values, dtype=np.dtype(f"f{dtype.itemsize // 2}")).view(dtype).reshape(shape)
    return np.asarray(values, dtype=dtype).reshape(shape)


class Store:
    """A study store directory (see the module docstring).

    Parameters
    ----------
    path : path-like
        Store directory.
    create : bool
        Create the directory and its ``store.json`` if missing (otherwise a missing store is an
        error).

    Raises
    ------
    StoreError
        ``path`` is not a store (and ``create`` is False) or ``store.json`` is unreadable.
    StoreVersionError
        The store has another format version.
    """

    def __init__(self, path, *, create: bool = False) -> None:
        self.path = Path(path)
        self.cases_dir = self.path / "cases"
        marker = self.path / "store.json"
        if not marker.exists():
            if not create:
                hint = ""
                if self.path.is_dir():
                    inner = sorted(q.parent.name for q in self.path.glob("*/store.json"))
                    hint = f" (stores inside it: {', '.join(inner)})" if inner else (
                        " (it is empty)" if not any(self.path.iterdir()) else "")
                raise StoreError(f"{str(self.path)!r} is not a vcpm study store: it has no store.json{hint}. "
                                 "Run `vcpm sweep STUDY.toml --store DIR` to create one.")
            if self.path.exists() and not self.path.is_dir():
                raise StoreError(f"store path {str(self.path)!r} exists and is not a directory.")
            self.cases_dir.mkdir(parents=True, exist_ok=True)
            meta = {"format": _FORMAT_NAME, "format_version": STORE_FORMAT_VERSION, "created": _now(),
                    "created_by": vcpm_version()}
            atomic_write_bytes(marker, (json.dumps(meta, indent=1) + "\n").encode())
        self.meta = self._read_marker(marker)
        self.cases_dir.mkdir(exist_ok=True)

    def _read_marker(self, marker: Path) -> dict:
        try:
            meta = json.loads(marker.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise StoreCorruptError(f"store marker {marker} is corrupt ({exc}); restore it or start a new "
                                    "store.") from None
        if not isinstance(meta, dict) or meta.get("format") != _FORMAT_NAME:
            raise StoreError(f"{marker} is not a vcpm study store marker; got {str(meta)[:80]!r}.")
        ver = meta.get("format_version")
        if ver != STORE_FORMAT_VERSION:
            raise StoreVersionError(
                f"store {str(self.path)!r} has format version {ver!r} (written by vcpm {meta.get('created_by', '?')}); "
                f"this vcpm ({vcpm_version()}) reads format version {STORE_FORMAT_VERSION}. Use the vcpm version "
                "that wrote it, or a new store directory."
            )
        return meta

    # -- locking and cleanup --------------------------------------------------------------------
    @contextmanager
    def writing(self):
        """Hold the store's write lock (one driver at a time) and remove stale temporary files.

        The lock is an ``flock`` on ``.lock``; the kernel releases it when the process dies, so a
        killed run never leaves the store locked.
        """
        fh = open(self.path / ".lock", "a+")
        try:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                fh.seek(0)
                raise StoreLockedError(f"store {str(self.path)!r} is being written by another run "
                                       f"({fh.read().strip() or 'unknown process'}); wait for it or use another "
                                       "store.") from None
            fh.seek(0)
            fh.truncate()
            fh.write(f"pid {os.getpid()} on {os.uname().nodename}\n")
            fh.flush()
            for tmp in self.cases_dir.glob(f".*{_TMP_SUFFIX}"):
                tmp.unlink()  # left by a killed writer: the case it held never finished
            yield self
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
            fh.close()

    # -- index ----------------------------------------------------------------------------------
    def _files(self) -> dict[str, list[tuple[str, Path]]]:
        out: dict[str, list[tuple[str, Path]]] = {}
        for p in self.cases_dir.iterdir():
            m = _CASE_RE.match(p.name)
            if m:
                out.setdefault(m["key"], []).append((m["status"], p))
            elif not p.name.startswith("."):
                raise StoreCorruptError(f"unexpected file {p} in the store's cases/ directory (not a case file); "
                                        "move it out of the store.")
        return out

    def status(self) -> dict[str, str]:
        """``{key: 'ok' | 'failed'}`` for every case in the store (from the file names; fast).

        A key with both an ``ok`` and a ``failed`` file (a retry killed between writing the new
        file and removing the old one) counts as ``ok``.
        """
        return {k: ("ok" if any(s == "ok" for s, _ in v) else "failed") for k, v in self._files().items()}

    def _file_of(self, key: str, files=None) -> Path:
        files = self._files() if files is None else files
        if key not in files:
            raise KeyError(f"case {key!r} is not in store {str(self.path)!r}.")
        entries = sorted(files[key], key=lambda sp: (sp[0] != "ok", sp[1].name))
        return entries[0][1]

    # -- write ----------------------------------------------------------------------------------
    def write_case(self, key: str, record: dict) -> Path:
        """Write one finished case atomically and drop any older file of the same key.

        Parameters
        ----------
        key : str
            Case key (hex).
        record : dict
            Flat dict; ``status`` must be 'ok' or 'failed'. Values as :func:`check_value`
            accepts: numpy arrays become list columns with their shape and dtype in the
            metadata, other values must be scalars.

        Raises
        ------
        TypeError
            A value the store cannot give back exactly (:func:`check_value`); nothing is written.
        """
        import pyarrow as pa
        import pyarrow.parquet as pq

        if not re.fullmatch(r"[0-9a-f]{8,64}", key):
            raise ValueError(f"`key` must be a hex string of 8-64 digits; got {key!r}.")
        status = record.get("status")
        if status not in STATUSES:
            raise ValueError(f"record `status` must be one of {STATUSES}; got {status!r}.")
        cols, shapes, dtypes = {}, {}, {}
        for name, value in record.items():
            check_value(name, value)
            if isinstance(value, np.ndarray):
                cols[name], dtypes[name] = _array_column(value)
                shapes[name] = list(value.shape)
            else:
                v = value.item() if isinstance(value, np.generic) else value
                big = isinstance(v, int) and not isinstance(v, bool) and v > 2**63 - 1
                cols[name] = pa.array([v], type=pa.uint64() if big else None)
        cols["key"] = pa.array([key])
        meta = {"vcpm_store_format": str(STORE_FORMAT_VERSION), "key": key, "arrays": json.dumps(shapes),
                "dtypes": json.dumps(dtypes)}
        table = pa.table(cols).replace_schema_metadata(meta)
        sink = pa.BufferOutputStream()  # Arrow-owned memory, written in this thread (module docstring)
        pq.write_table(table, sink, compression="zstd")
        data = sink.getvalue().to_pybytes()
        old = [p for _, p in self._files().get(key, [])]
        path = atomic_write_bytes(self.cases_dir / f"{key}.{status}.{_digest(data)}.parquet", data)
        for p in old:
            if p != path:
                p.unlink(missing_ok=True)
        return path

    # -- read -----------------------------------------------------------------------------------
    def read_case(self, key: str, _path: Path | None = None) -> dict:
        """One case as a flat dict (arrays restored to their shapes); checksum verified."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        path = _path or self._file_of(key)
        data = path.read_bytes()
        expected = _CASE_RE.match(path.name)["digest"]
        if _digest(data) != expected:
            raise StoreCorruptError(
                f"store file {path} is corrupt or truncated: the SHA-256 of its {len(data)} bytes does not match the "
                f"checksum {expected} in its name. Delete the file and rerun the study to recompute this case."
            )
        try:
            # synchronous, without Arrow's thread pools (module docstring: exit 134 otherwise)
            pf = pq.ParquetFile(pa.BufferReader(data))
            try:
                table = pf.read(use_threads=False)
            finally:
                pf.close()
        except Exception as exc:  # pragma: no cover - the checksum catches damage first
            raise StoreCorruptError(f"store file {path} cannot be read as Parquet ({exc}).") from None
        meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
        fmt = meta.get("vcpm_store_format")
        if fmt != str(STORE_FORMAT_VERSION):
            raise StoreVersionError(f"store file {path} has store format {fmt!r}; this vcpm reads "
                                    f"{STORE_FORMAT_VERSION}. Use the vcpm version that wrote it, or a new store.")
        row = table.to_pylist()[0]
        dtypes = json.loads(meta.get("dtypes", "{}"))  # absent in files of the first stores: float64
        for name, shape in json.loads(meta.get("arrays", "{}")).items():
            row[name] = _restore_array(row[name], shape, dtypes.get(name, "float64"))
        return row

    def load(self, keys=None):
        """All cases (or those in ``keys``, in that order) as a pandas DataFrame, one row per case.

        Array columns hold numpy arrays. Every file's checksum is verified; a damaged file
        raises :class:`StoreCorruptError`. Records of an earlier version of a computation are in
        its current columns (``studies.migrations.migrate_record``: SI names of old GPa columns).
        """
        import pandas as pd

        files = self._files()
        everything = keys is None
        rows = [migrate_record(self.read_case(k, self._file_of(k, files)))
                for k in (sorted(files) if everything else keys) if k in files]
        df = pd.DataFrame(rows)
        if "case_index" in df and everything:
            df = df.sort_values(["case_index", "key"], kind="stable").reset_index(drop=True)
        return df

    def verify(self) -> int:
        """Check every case file's checksum; return the number of cases (raises on damage)."""
        files = self._files()
        for k in files:
            for _, p in files[k]:
                data = p.read_bytes()
                if _digest(data) != _CASE_RE.match(p.name)["digest"]:
                    self.read_case(k, p)  # raises with the full message
        return len(files)

    # -- study metadata -------------------------------------------------------------------------
    def write_study(self, spec: dict) -> None:
        """Record the study run into this store (JSON with its own checksum)."""
        body = json.dumps(spec, sort_keys=True, default=_json_default)
        doc = {"sha256": hashlib.sha256(body.encode()).hexdigest(), "study": json.loads(body)}
        atomic_write_bytes(self.path / "study.json", (json.dumps(doc, indent=1, sort_keys=True) + "\n").encode())

    def read_study(self) -> dict | None:
        """The study last run into this store, or None; a damaged ``study.json`` raises."""
        p = self.path / "study.json"
        if not p.exists():
            return None
        try:
            doc = json.loads(p.read_text())
            body = json.dumps(doc["study"], sort_keys=True)
            ok = hashlib.sha256(body.encode()).hexdigest() == doc["sha256"]
        except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError):
            ok = False
        if not ok:
            raise StoreCorruptError(f"{p} is corrupt or truncated (its checksum does not match); "
                                    "rerun the study to rewrite it.")
        return doc["study"]


def _json_default(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, float) and not math.isfinite(v):  # pragma: no cover - json handles it
        return str(v)
    raise TypeError(f"not JSON serializable: {type(v).__name__}")


def load(store, *, study_only: bool = False):
    """The cases of a study store as a pandas DataFrame (one row per case, checksums verified).

    Parameters
    ----------
    store : path-like or Store
        Store directory.
    study_only : bool
        Only the cases of the study last run into the store (``study.json``), in case order.

    Returns
    -------
    pandas.DataFrame
        Axis columns, results (SI, the unit in the name: ``K_Pa``), ``status`` ('ok' / 'failed'), ``error_type`` and
        ``error_message`` of failed cases, and the provenance columns (``vcpm_version``,
        ``git_commit``, ``numpy_version``, ..., ``host``, ``wall_s``, ``peak_rss_MiB``,
        ``solver_*``). Array results (``C_Pa``, ``s2``, ...) are numpy arrays in object columns.
    """
    st = store if isinstance(store, Store) else Store(store)
    if study_only:
        spec = st.read_study()
        if spec is None:
            raise StoreError(f"store {str(st.path)!r} has no study.json; load it without `study_only`.")
        return st.load([c["key"] for c in spec["cases"]])
    return st.load()

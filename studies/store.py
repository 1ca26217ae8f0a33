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
solver options, see ``studies.study``); ``<digest>`` is the first 16 hex digits of the SHA-256 of
the file's bytes. Reading a case recomputes the digest; a file whose bytes do not match its name
(a truncated copy, a flipped bit, an edit) raises :class:`StoreCorruptError` naming the file, and is
never read silently.

Arrays (a stiffness ``C``, an S2 curve, later strength curves) are stored in the same file as
``list<double>`` columns with their shapes in the Parquet key-value metadata: one case is one
file, so one rename commits the whole case (with a separate HDF5 file per case, a crash between
two writes could leave a row without its arrays), and the store needs only pyarrow.

A store written with another ``format_version`` is refused (:class:`StoreVersionError`).
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import hashlib
import io
import json
import math
import os
import re
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from rve.errors import InputError

__all__ = [
    "STORE_FORMAT_VERSION",
    "Store",
    "StoreError",
    "StoreCorruptError",
    "StoreVersionError",
    "StoreLockedError",
    "load",
    "atomic_write_bytes",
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
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _is_array(value) -> bool:
    return isinstance(value, np.ndarray) and value.ndim >= 1


def _scalar(name: str, value):
    """A value a Parquet scalar column can hold (numpy scalars to Python; others refused)."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, (int, float)):
        return value
    raise TypeError(f"store column `{name}` must be a number, bool, str, None or a numpy array; "
                    f"got {type(value).__name__}.")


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
                    "created_by": _vcpm_version()}
            atomic_write_bytes(marker, (json.dumps(meta, indent=1) + "\n").encode())
        self.meta = self._read_marker(marker)
        self.cases_dir.mkdir(exist_ok=True)

    def _read_marker(self, marker: Path) -> dict:
        try:
            meta = json.loads(marker.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise StoreCorruptError(f"store marker {marker} is corrupt ({exc}); restore it or start a new store.") from None
        if not isinstance(meta, dict) or meta.get("format") != _FORMAT_NAME:
            raise StoreError(f"{marker} is not a vcpm study store marker; got {str(meta)[:80]!r}.")
        ver = meta.get("format_version")
        if ver != STORE_FORMAT_VERSION:
            raise StoreVersionError(
                f"store {str(self.path)!r} has format version {ver!r} (written by vcpm {meta.get('created_by', '?')}); "
                f"this vcpm ({_vcpm_version()}) reads format version {STORE_FORMAT_VERSION}. Use the vcpm version "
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
                                       f"({fh.read().strip() or 'unknown process'}); wait for it or use another store.") from None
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
            Flat dict; ``status`` must be 'ok' or 'failed'. numpy arrays (ndim >= 1) become
            list columns with their shape in the metadata; other values must be scalars.
        """
        import pyarrow as pa
        import pyarrow.parquet as pq

        if not re.fullmatch(r"[0-9a-f]{8,64}", key):
            raise ValueError(f"`key` must be a hex string of 8-64 digits; got {key!r}.")
        status = record.get("status")
        if status not in STATUSES:
            raise ValueError(f"record `status` must be one of {STATUSES}; got {status!r}.")
        cols, shapes = {}, {}
        for name, value in record.items():
            if _is_array(value):
                arr = np.asarray(value, dtype=np.float64)
                shapes[name] = list(arr.shape)
                cols[name] = pa.array([arr.ravel().tolist()], type=pa.list_(pa.float64()))
            else:
                cols[name] = pa.array([_scalar(name, value)])
        cols["key"] = pa.array([key])
        meta = {"vcpm_store_format": str(STORE_FORMAT_VERSION), "key": key, "arrays": json.dumps(shapes)}
        table = pa.table(cols).replace_schema_metadata(meta)
        buf = io.BytesIO()
        pq.write_table(table, buf, compression="zstd")
        data = buf.getvalue()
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
            table = pq.read_table(pa.BufferReader(data))
        except Exception as exc:  # pragma: no cover - the checksum catches damage first
            raise StoreCorruptError(f"store file {path} cannot be read as Parquet ({exc}).") from None
        meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
        fmt = meta.get("vcpm_store_format")
        if fmt != str(STORE_FORMAT_VERSION):
            raise StoreVersionError(f"store file {path} has store format {fmt!r}; this vcpm reads "
                                    f"{STORE_FORMAT_VERSION}. Use the vcpm version that wrote it, or a new store.")
        row = table.to_pylist()[0]
        for name, shape in json.loads(meta.get("arrays", "{}")).items():
            row[name] = np.asarray(row[name], dtype=np.float64).reshape(shape)
        return row

    def load(self, keys=None):
        """All cases (or those in ``keys``, in that order) as a pandas DataFrame, one row per case.

        Array columns hold numpy arrays. Every file's checksum is verified; a damaged file
        raises :class:`StoreCorruptError`.
        """
        import pandas as pd

        files = self._files()
        everything = keys is None
        rows = [self.read_case(k, self._file_of(k, files)) for k in (sorted(files) if everything else keys) if k in files]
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


def _vcpm_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("vcpm")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "unknown"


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
        Axis columns, results (moduli in GPa), ``status`` ('ok' / 'failed'), ``error_type`` and
        ``error_message`` of failed cases, and the provenance columns (``vcpm_version``,
        ``git_commit``, ``numpy_version``, ..., ``host``, ``wall_s``, ``peak_rss_MiB``,
        ``solver_*``). Array results (``C_GPa``, ``s2``, ...) are numpy arrays in object columns.
    """
    st = store if isinstance(store, Store) else Store(store)
    if study_only:
        spec = st.read_study()
        if spec is None:
            raise StoreError(f"store {str(st.path)!r} has no study.json; load it without `study_only`.")
        return st.load([c["key"] for c in spec["cases"]])
    return st.load()

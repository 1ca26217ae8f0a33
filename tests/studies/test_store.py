"""The study store: atomic, checksummed case files; damage, foreign versions and concurrent writers refused."""

import json
import multiprocessing as mp
import os

import numpy as np
import pytest

from studies.runners import run_study
from studies.store import (
    STORE_FORMAT_VERSION,
    Store,
    StoreCorruptError,
    StoreError,
    StoreLockedError,
    StoreVersionError,
    load,
)
from tests.studies import study_helpers as H

KEY = "0123456789abcdef0123"


def _record(**kw):
    return {"status": "ok", "case_index": 0, "K_GPa": 81.7, "name": "x", "flag": True, "none": None,
            "C_GPa": np.arange(36.0).reshape(6, 6), "curve": np.linspace(0, 1, 5), **kw}


def test_round_trip_of_scalars_and_arrays(tmp_path):
    st = Store(tmp_path / "s", create=True)
    st.write_case(KEY, _record(n=np.int64(3), x=np.float64(0.25)))
    row = st.read_case(KEY)
    assert row["K_GPa"] == 81.7 and row["name"] == "x" and row["flag"] is True and row["none"] is None
    assert row["n"] == 3 and row["x"] == 0.25 and row["key"] == KEY
    np.testing.assert_array_equal(row["C_GPa"], np.arange(36.0).reshape(6, 6))
    assert row["curve"].shape == (5,)
    df = load(tmp_path / "s")
    assert len(df) == 1 and df.C_GPa[0].shape == (6, 6)
    assert st.status() == {KEY: "ok"}
    with pytest.raises(TypeError, match="store column `bad` must be"):
        st.write_case(KEY, _record(bad={"a": 1}))


def test_a_retried_case_replaces_its_failure_record(tmp_path):
    st = Store(tmp_path / "s", create=True)
    st.write_case(KEY, {"status": "failed", "error_type": "RuntimeError", "error_message": "boom"})
    assert st.status() == {KEY: "failed"}
    st.write_case(KEY, _record())
    assert st.status() == {KEY: "ok"}
    assert len(list(st.cases_dir.iterdir())) == 1


@pytest.mark.parametrize("damage", ["truncate", "flip", "append"])
def test_damaged_case_files_are_detected_never_read(tmp_path, damage):
    st = Store(tmp_path / "s", create=True)
    path = st.write_case(KEY, _record())
    data = bytearray(path.read_bytes())
    if damage == "truncate":
        data = data[: len(data) // 2]
    elif damage == "flip":
        data[len(data) // 3] ^= 0x40
    else:
        data += b"\0"
    path.write_bytes(bytes(data))
    with pytest.raises(StoreCorruptError, match="is corrupt or truncated: the SHA-256 of its .* Delete the file"):
        load(tmp_path / "s")
    with pytest.raises(StoreCorruptError):
        st.verify()


def test_a_damaged_store_stops_the_sweep_with_the_file_named(tmp_path):
    run_study(H.tiny_study(phis=(0.1,)), tmp_path / "s", progress=False)
    f = next((tmp_path / "s" / "cases").glob("*.parquet"))
    f.write_bytes(f.read_bytes()[:-10])
    with pytest.raises(StoreCorruptError, match=f.name):
        run_study(H.tiny_study(phis=(0.1,)), tmp_path / "s", progress=False)
    (tmp_path / "s" / "study.json").write_text('{"sha256": "0", "study": {}}')
    with pytest.raises(StoreCorruptError, match="study.json is corrupt"):
        Store(tmp_path / "s").read_study()


def test_foreign_and_incompatible_stores_are_refused(tmp_path):
    with pytest.raises(StoreError, match="is not a vcpm study store: it has no store.json"):
        Store(tmp_path)
    st = Store(tmp_path / "s", create=True)
    meta = json.loads((st.path / "store.json").read_text())
    meta["format_version"] = STORE_FORMAT_VERSION + 1
    (st.path / "store.json").write_text(json.dumps(meta))
    with pytest.raises(StoreVersionError, match=f"has format version {STORE_FORMAT_VERSION + 1}.*reads format version"):
        Store(st.path)
    (st.path / "store.json").write_text("{not json")
    with pytest.raises(StoreCorruptError, match="store marker .* is corrupt"):
        Store(st.path)


def test_a_case_file_of_another_format_version_is_refused(tmp_path):
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    st = Store(tmp_path / "s", create=True)
    table = pa.table({"status": ["ok"]}).replace_schema_metadata({"vcpm_store_format": "99", "arrays": "{}"})
    buf = io.BytesIO()
    pq.write_table(table, buf)
    from studies.store import _digest, atomic_write_bytes

    atomic_write_bytes(st.cases_dir / f"{KEY}.ok.{_digest(buf.getvalue())}.parquet", buf.getvalue())
    with pytest.raises(StoreVersionError, match="has store format '99'"):
        st.load()


def _hold_lock(path, started, release):
    st = Store(path)
    with st.writing():
        started.set()
        release.wait(20)


def test_one_writer_at_a_time_and_stale_temporary_files_removed(tmp_path):
    st = Store(tmp_path / "s", create=True)
    stale = st.cases_dir / f".{KEY}.ok.x.parquet.999.tmp"
    stale.write_bytes(b"partial")
    ctx = mp.get_context("fork")
    started, release = ctx.Event(), ctx.Event()
    p = ctx.Process(target=_hold_lock, args=(st.path, started, release))
    p.start()
    try:
        assert started.wait(20)
        with pytest.raises(StoreLockedError, match="being written by another run"):
            with st.writing():
                pass
    finally:
        release.set()
        p.join(20)
    assert not stale.exists()  # the other writer cleaned it up when it took the lock
    with st.writing():
        pass
    assert st.load().empty
    assert os.listdir(st.cases_dir) == []


# -- exact round trip (issue 18) ---------------------------------------------------------------------

import math  # noqa: E402 - grouped with the tests that use them
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import hypothesis.extra.numpy as hnp  # noqa: E402
import hypothesis.strategies as hst  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
DTYPES = ["bool", "int8", "int16", "int32", "int64", "uint8", "uint16", "uint32", "uint64",
          "float16", "float32", "float64", "complex64", "complex128"]
SCALARS = hst.one_of(hst.none(), hst.booleans(), hst.text(max_size=8), hst.integers(-(2**63), 2**64 - 1),
                     hst.floats(allow_nan=True, allow_infinity=True))


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return (isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape
                and np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"))
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return type(a) is type(b) and a == b


@pytest.mark.slow
@settings(derandomize=True, max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(arrays=hst.lists(hst.sampled_from(DTYPES).flatmap(
           lambda dt: hnp.arrays(dt, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4))),
           max_size=4),
       scalars=hst.lists(SCALARS, max_size=4))
def test_random_arrays_and_scalars_round_trip_exactly(tmp_path, arrays, scalars):
    """What the store accepts comes back exactly: dtype, shape (0-d and empty too), values, NaN."""
    st = Store(tmp_path / "s", create=True)
    rec = {"status": "ok", **{f"a{i}": a for i, a in enumerate(arrays)}, **{f"s{i}": v for i, v in enumerate(scalars)}}
    st.write_case(KEY, rec)
    row = st.read_case(KEY)
    for k, v in rec.items():
        assert _same(v, row[k]), (k, v, row[k])


def test_numpy_scalars_come_back_as_the_python_scalar_of_the_same_value(tmp_path):
    st = Store(tmp_path / "s", create=True)
    st.write_case(KEY, {"status": "ok", "i": np.int32(-7), "u": np.uint64(2**64 - 1), "f": np.float32(0.1),
                        "b": np.bool_(True), "t": np.str_("x")})
    row = st.read_case(KEY)
    assert row["i"] == -7 and type(row["i"]) is int and row["u"] == 2**64 - 1
    assert row["f"] == float(np.float32(0.1)) and row["b"] is True and row["t"] == "x"


@pytest.mark.parametrize("value, match", [
    ({"a": 1}, "store column `v` must be a number, bool, str, None or a numpy array; got dict"),
    ([1.0, 2.0], "got list"),
    (1 + 2j, r"must be a real scalar; got complex \(1\+2j\). Return it as a numpy array"),
    (np.complex128(1j), "must be a real scalar; got complex"),
    (np.array(["a", "b"]),
     "must be a numpy array of bool, integer, float or complex numbers; got an array of dtype <U1"),
    (np.array([None]), "got an array of dtype object"),
    (2**64, r"must be an int from -2\*\*63 to 2\*\*64 - 1; got 18446744073709551616"),
    (np.datetime64("2026-01-01"), "got date"),
])
def test_unstorable_values_are_refused_at_write_time_naming_the_column(tmp_path, value, match):
    st = Store(tmp_path / "s", create=True)
    with pytest.raises(TypeError, match=match):
        st.write_case(KEY, {"status": "ok", "v": value})
    assert st.status() == {} and not any(st.cases_dir.iterdir())  # nothing written, no temporary file


def test_files_of_the_first_stores_hold_float64_arrays_and_still_read(tmp_path):
    """Before `dtypes` was in the metadata every array was float64: such a file reads as before."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from studies.store import _digest, atomic_write_bytes

    st = Store(tmp_path / "s", create=True)
    table = pa.table({"status": ["ok"], "C": pa.array([[0.0, 1.0, 2.0, 3.0]], type=pa.list_(pa.float64()))})
    table = table.replace_schema_metadata({"vcpm_store_format": str(STORE_FORMAT_VERSION), "arrays": '{"C": [2, 2]}'})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    data = sink.getvalue().to_pybytes()
    atomic_write_bytes(st.cases_dir / f"{KEY}.ok.{_digest(data)}.parquet", data)
    c = st.read_case(KEY)["C"]
    assert c.dtype == np.float64 and c.shape == (2, 2) and c[1, 1] == 3.0


_THREADS = """
import os, sys
import numpy as np, pyarrow as pa
from studies.store import Store
pa.array([1.0])  # pyarrow's own start-up threads (jemalloc) are there before the baseline
def n():
    return len(os.listdir("/proc/self/task"))
base = n()
st = Store(sys.argv[1], create=True)
st.write_case("0123456789abcdef0123", {"status": "ok", "C": np.eye(6), "x": 1.5, "s": "text"})
st.read_case("0123456789abcdef0123")
st.load()
print(base, n())
"""


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="counts threads through /proc")
def test_store_reads_and_writes_start_no_arrow_thread(tmp_path):
    """The cause of exit 134 ("terminate called without an active exception") after `vcpm sweep`:
    an Arrow pool thread of `pq.read_table` still releasing the Python buffer it read from while the
    interpreter finalized. The store reads and writes synchronously, so no Arrow thread exists
    to outlive the interpreter (a fresh process: threads of earlier tests do not hide new ones)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", _THREADS, str(tmp_path / "s")], env=env, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    before, after = map(int, proc.stdout.split())
    assert after == before, f"the store started {after - before} native threads"

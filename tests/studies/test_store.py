"""The study store: atomic, checksummed case files; damage, foreign versions and concurrent writers refused."""

import json
import multiprocessing as mp
import os

import numpy as np
import pytest

from studies.store import (
    STORE_FORMAT_VERSION,
    Store,
    StoreCorruptError,
    StoreError,
    StoreLockedError,
    StoreVersionError,
    load,
)
from studies.study import run_study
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

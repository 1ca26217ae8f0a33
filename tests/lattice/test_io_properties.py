"""The HDF5 reader and writer under random input (hypothesis, derandomized).

Valid ``extra`` dicts of any numeric, bool or str arrays round-trip exactly (dtype, shape, values,
key order). Damaged files (truncated, random bytes, a node or an attribute missing, attributes of
the wrong type, arrays of the wrong shape or dtype) raise one ``ModelFileError`` that names the
file, never another exception; random bytes may also land where nothing is read, and then the
model loads unchanged (data and headers carry checksums, so a changed value is never returned).
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
import warnings
from pathlib import Path

import h5py
import hypothesis.extra.numpy as hnp
import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

import lattice
import rve
from lattice.io import ModelFileError, load_h5, load_h5_extra, save_h5

from .test_io import _same

SETTINGS = dict(deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow])
WORK = Path(tempfile.mkdtemp(prefix="vcpm-io-"))  # hypothesis examples share it (no function-scoped tmp_path)
atexit.register(shutil.rmtree, WORK, ignore_errors=True)


def _model():
    """A tiny two-phase 2D model on one lattice: embedding, reference BondParameters, Structure, report."""
    scene = rve.spheres(0.3, n=2, matrix=rve.Isotropic(E=70e9, nu=0.3), inclusion=rve.Isotropic(E=450e9, nu=0.17),
                        seed=0, dim=2, mc_sweeps=5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # coarse on purpose
        return lattice.discretize(scene, "hex", 4)


MODEL = _model()
BASE = save_h5(MODEL, WORK / "base.h5")
BASE_BYTES = BASE.read_bytes()


def _copy(name: str) -> Path:
    path = WORK / name
    shutil.copyfile(BASE, path)
    return path


def _nodes():
    """(path, is_dataset) of every node, and (node path, attribute name, value) of every attribute."""
    nodes, attrs = [], []
    with h5py.File(BASE, "r") as f:
        attrs += [("/", a, f.attrs[a]) for a in f.attrs]

        def visit(name, obj):
            nodes.append((name, isinstance(obj, h5py.Dataset)))
            attrs.extend((name, a, obj.attrs[a]) for a in obj.attrs)

        f.visititems(visit)
    return nodes, attrs


NODES, ATTRS = _nodes()
DATASETS = [n for n, is_ds in NODES if is_ds]


def _loads_or_names_the_file(path: Path, *, may_load: bool):
    """load_h5 raises ModelFileError naming ``path``; with ``may_load``, it may instead return the
    unchanged model (bytes that nothing reads)."""
    try:
        back = load_h5(path)
    except ModelFileError as exc:
        assert str(path) in str(exc)
        return
    assert may_load, "a damaged file loaded"
    _same(MODEL, back)


# -- valid extras round-trip exactly ----------------------------------------------------------------

TEXT = st.text(st.characters(exclude_categories=("Cs",), exclude_characters="\x00"), max_size=5)
KEYS = TEXT.filter(lambda k: k and "/" not in k and k != "." and not k.startswith("__vcpm"))
DTYPES = st.one_of(hnp.boolean_dtypes(), hnp.integer_dtypes(), hnp.unsigned_integer_dtypes(), hnp.floating_dtypes(),
                   hnp.complex_number_dtypes(), hnp.unicode_string_dtypes(max_len=4))


def _array(dtype):
    elements = TEXT.map(lambda s: s[: dtype.itemsize // 4]) if dtype.kind == "U" else None
    return hnp.arrays(dtype, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=3), elements=elements)


@pytest.mark.slow
@settings(max_examples=60, **SETTINGS)
@given(extra=st.dictionaries(KEYS, DTYPES.flatmap(_array), max_size=4))
def test_valid_extra_round_trips_exactly(extra):
    path = save_h5(MODEL, WORK / "extra.h5", extra=extra)
    back = load_h5_extra(path)
    assert list(back) == list(extra)
    for k, v in extra.items():
        assert back[k].dtype == v.dtype and back[k].shape == v.shape, k
        assert np.array_equal(back[k], v, equal_nan=v.dtype.kind in "fc"), k


def test_extra_of_the_wrong_type_is_refused_before_any_file_is_written(tmp_path):
    with pytest.raises(TypeError, match="`extra` must be a dict of name -> array"):
        save_h5(MODEL, tmp_path / "m.h5", extra=[1, 2])
    with pytest.raises(TypeError, match=r"`extra\['o'\]` must be an array of numbers, bools or str; got dtype object"):
        save_h5(MODEL, tmp_path / "m.h5", extra={"u": np.ones(2), "o": [None, 1]})
    with pytest.raises(TypeError, match="`extra` keys must be str; got int 3"):
        save_h5(MODEL, tmp_path / "m.h5", extra={3: np.ones(2)})
    with pytest.raises(ValueError, match="key 'a/b' cannot be stored"):
        save_h5(MODEL, tmp_path / "m.h5", extra={"a/b": np.ones(2)})
    with pytest.raises(ValueError, match="not valid Unicode"):
        save_h5(MODEL, tmp_path / "m.h5", extra={"s": "\ud800"})
    assert list(tmp_path.iterdir()) == []


def test_strings_in_extra_are_stored_as_text():
    path = save_h5(MODEL, WORK / "s.h5", extra={"note": "relaxed at 1e-3", "names": ["a", "bc"]})
    back = load_h5_extra(path)
    assert back["note"] == np.array("relaxed at 1e-3") and back["names"].tolist() == ["a", "bc"]


def test_a_missing_directory_is_named_before_anything_is_written(tmp_path):
    with pytest.raises(ValueError, match=f"the directory '{tmp_path / 'nowhere'}' does not exist"):
        save_h5(MODEL, tmp_path / "nowhere" / "m.h5")
    with pytest.raises(ValueError, match="is a directory"):
        save_h5(MODEL, tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    import lattice.io as io

    path = save_h5(MODEL, tmp_path / "m.h5", extra={"u": np.ones(3)})
    old = path.read_bytes()

    def fail(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(io, "_put_array", fail)  # fails in the middle of the model
    with pytest.raises(OSError, match="disk full"):
        save_h5(MODEL, path)
    assert path.read_bytes() == old and [p.name for p in tmp_path.iterdir()] == ["m.h5"]
    monkeypatch.undo()
    replaced = []
    monkeypatch.setattr(io.os, "replace", lambda a, b: replaced.append((Path(a).parent, Path(b))) or os.rename(a, b))
    save_h5(MODEL, path)
    assert replaced == [(tmp_path, path)]  # written beside the target, then renamed over it


# -- damaged files ---------------------------------------------------------------------------------------


@settings(max_examples=40, **SETTINGS)
@given(fraction=st.floats(0.0, 0.999))
def test_truncated_files_are_refused(fraction):
    path = WORK / "cut.h5"
    path.write_bytes(BASE_BYTES[: int(fraction * len(BASE_BYTES))])
    _loads_or_names_the_file(path, may_load=False)


@pytest.mark.slow
@settings(max_examples=120, **SETTINGS)
@given(changes=st.lists(st.tuples(st.integers(0, len(BASE_BYTES) - 1), st.integers(0, 255)), min_size=1, max_size=4))
def test_random_bytes_are_refused_or_change_nothing(changes):
    data = bytearray(BASE_BYTES)
    for i, b in changes:
        data[i] = b
    path = WORK / "bytes.h5"
    path.write_bytes(bytes(data))
    _loads_or_names_the_file(path, may_load=True)  # loads only unchanged (checked)


@pytest.mark.slow
@settings(max_examples=60, **SETTINGS)
@given(node=st.sampled_from([n for n, _ in NODES]))
def test_a_missing_group_or_dataset_is_refused(node):
    path = _copy("del.h5")
    with h5py.File(path, "r+") as f:
        del f[node]
    _loads_or_names_the_file(path, may_load=False)


@pytest.mark.slow
@settings(max_examples=60, **SETTINGS)
@given(attr=st.sampled_from(ATTRS))
def test_a_missing_attribute_is_refused(attr):
    node, name, _ = attr
    path = _copy("delattr.h5")
    with h5py.File(path, "r+") as f:
        del f[node].attrs[name]
    _loads_or_names_the_file(path, may_load=False)


def _other_type(value):
    """Values of another type than the attribute ``value`` (a float never becomes an int: an
    integer is a valid float, so that would change the value, not the type)."""
    wrong = [st.just("1.5"), st.just(np.array([1, 2])), st.just(np.bool_(True))]
    if isinstance(value, str):
        wrong = [st.just(np.array([1, 2])), st.just(np.bool_(True)), st.just(np.int64(1)), st.just(np.float64(0.5))]
    elif isinstance(value, np.bool_):
        wrong = [st.just("1.5"), st.just(np.array([1, 2])), st.just(np.float64(0.5))]
    elif isinstance(value, np.integer):
        wrong += [st.just(np.float64(1.5))]
    elif isinstance(value, np.ndarray):  # a key list
        wrong = [st.just("x"), st.just(np.int64(1)), st.just(np.array([1, 2]))]
    return st.one_of(wrong)


#: Items of report tuples (grid, box_scale, schemes, ...) carry no declared type that the reader
#: could check, so only the attributes of declared fields and of the layout are fuzzed here.
TYPED_ATTRS = [a for a in ATTRS if not a[1].isdigit()]


@pytest.mark.slow
@settings(max_examples=120, **SETTINGS)
@given(data=st.data())
def test_attributes_of_the_wrong_type_are_refused(data):
    node, name, value = data.draw(st.sampled_from(TYPED_ATTRS))
    new = data.draw(_other_type(value))
    path = _copy("type.h5")
    with h5py.File(path, "r+") as f:
        del f[node].attrs[name]
        f[node].attrs[name] = new
    _loads_or_names_the_file(path, may_load=False)


def _reshaped(a: np.ndarray):
    out = [st.just(a[None]), st.just(a.reshape(-1)[:1].reshape(()))]
    if a.shape[0] > 1:
        out.append(st.just(a[:-1]))
    if a.ndim == 2 and a.shape[0] != a.shape[1]:
        out.append(st.just(a.T))
    return st.one_of(out)


def _cast(a: np.ndarray, dtype) -> np.ndarray:
    with np.errstate(invalid="ignore", over="ignore"):  # springs of 1e10 do not fit int8: any value will do
        return a.astype(dtype)


def _retyped(a: np.ndarray):
    others = [np.float32, np.float64, np.int32, np.int64, np.int8, np.uint8, bool, "S8"]
    return st.sampled_from([t for t in others if np.dtype(t) != a.dtype]).map(lambda t: _cast(a, t))


@pytest.mark.slow
@settings(max_examples=120, **SETTINGS)
@given(data=st.data())
def test_arrays_of_the_wrong_shape_or_dtype_are_refused(data):
    name = data.draw(st.sampled_from(DATASETS))
    with h5py.File(BASE, "r") as f:
        a = np.asarray(f[name][()])
    new = data.draw(st.one_of(_reshaped(a), _retyped(a)))
    path = _copy("array.h5")
    with h5py.File(path, "r+") as f:
        attrs = dict(f[name].attrs)
        del f[name]
        f.create_dataset(name, data=new)
        f[name].attrs.update(attrs)
    _loads_or_names_the_file(path, may_load=False)


# -- values no build produces, edited by hand ----------------------------------------------------------------


def _edited(tmp_path, name, value):
    path = save_h5(MODEL, tmp_path / "m.h5")
    with h5py.File(path, "r+") as f:
        f[f"model/{name}"][...] = value
    return path


@pytest.mark.parametrize("name, edit, match", [
    ("k", lambda a: np.where(np.arange(a.size) == 3, np.nan, a), r"`k` must be finite; got nan at index \(3,\)"),
    ("tau", lambda a: np.full_like(a, np.inf), "`tau` must be finite"),
    ("bonds", lambda a: a + MODEL.n_particles, r"`bonds` must lie in 0\.\.15 \(particle indices"),
    ("vectors", lambda a: 2 * a, "`vectors` must equal positions"),
    ("positions", lambda a: a + 0.01 * np.arange(a.size).reshape(a.shape), "`vectors` must equal positions"),
    ("kind", lambda a: a + 7, "`kind` must lie in 0..2"),
    ("group", lambda a: a + 100, "`group` must lie in 0..2"),
    ("vcell", lambda a: a - 1, "`vcell` must lie in 0..0"),
    ("component", lambda a: a + 1, "`component` must lie in 0..0"),
    ("cell", lambda a: 0 * a, "`cell` must span a positive 2D volume"),
])
def test_hand_edited_values_that_no_build_produces_are_refused(tmp_path, name, edit, match):
    with h5py.File(save_h5(MODEL, tmp_path / "m.h5"), "r") as f:
        a = f[f"model/{name}"][()]
    path = _edited(tmp_path, name, edit(a))
    with pytest.raises(ModelFileError, match=match) as err:
        load_h5(path)
    assert str(path) in str(err.value) and "model" in str(err.value)


def test_negative_springs_load_but_bond_breaking_refuses_them(tmp_path):
    """Stable calibrations have negative springs (fcc for copper), so a file with them is valid;
    bond breaking needs positive springs and says so."""
    path = _edited(tmp_path, "k", -np.abs(MODEL.k))
    model = load_h5(path)
    assert np.all(model.k < 0)
    with pytest.raises(ValueError, match="negative spring parameters .* bond-breaking criteria are meaningless"):
        lattice.failure.check_fracture_lattice(model.k)


def test_a_report_that_disagrees_with_the_model_is_refused(tmp_path):
    path = save_h5(MODEL, tmp_path / "m.h5")
    with h5py.File(path, "r+") as f:
        f["model/report"].attrs["bonds"] = np.int64(MODEL.n_bonds + 1)
    with pytest.raises(ModelFileError, match=r"`model.report.bonds` is 49 but the model has 48"):
        load_h5(path)


def test_shells_stored_as_a_float_is_a_wrong_type(tmp_path):
    path = save_h5(MODEL, tmp_path / "m.h5")
    with h5py.File(path, "r+") as f:
        f["model"].attrs["shells"] = np.float64(1.0)
    with pytest.raises(ModelFileError, match=r"`model.shells` must be int; the file stores float 1.0"):
        load_h5(path)


@pytest.mark.slow
def test_save_vtk_checks_its_arguments_and_writes_atomically(tmp_path, monkeypatch):
    import pyvista as pv

    from lattice.io import save_vtk

    with pytest.raises(TypeError, match="`bonds` must be True or False; got str 'no'"):
        save_vtk(MODEL, tmp_path / "m.vtp", bonds="no")
    with pytest.raises(ValueError, match=r"`point_data\['u'\]` must be a numeric \(n,\) or \(n, d\) array with n = 16"):
        save_vtk(MODEL, tmp_path / "m.vtp", point_data={"u": np.zeros(3)})
    with pytest.raises(ValueError, match="must end in .vtp, .vtk or .vtu"):
        save_vtk(MODEL, tmp_path / "m.txt")
    with pytest.raises(ValueError, match="does not exist"):
        save_vtk(MODEL, tmp_path / "nowhere" / "m.vtp")
    path = save_vtk(MODEL, tmp_path / "m.vtp")
    old = path.read_bytes()

    def partial(self, filename, *args, **kwargs):
        Path(filename).write_text("half a file")
        raise KeyboardInterrupt

    monkeypatch.setattr(pv.PolyData, "save", partial)
    with pytest.raises(KeyboardInterrupt):
        save_vtk(MODEL, path)
    assert path.read_bytes() == old and [p.name for p in tmp_path.iterdir()] == ["m.vtp"]

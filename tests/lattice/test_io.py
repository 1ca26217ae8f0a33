"""HDF5 storage of particle models is lossless: every field comes back and gives the same C."""

import dataclasses
import math
from types import MappingProxyType

import h5py
import numpy as np
import pytest

import lattice
import lattice.calibration
import rve
import solvers
import solvers.implicit
from lattice.io import H5_FORMAT_VERSION, ModelFileError, load_h5, load_h5_arrays, load_h5_extra, save_h5

MATRIX = rve.Isotropic(E=70e9, nu=0.3)
SPHERE = rve.Isotropic(E=450e9, nu=0.17)
W = rve.Cubic(C11=522.4e9, C12=204.4e9, C44=160.6e9)


def _same(a, b, where="model"):
    """Deep equality with types: arrays (dtype, shape, values), dataclasses, dicts in order, lists."""
    assert type(a) is type(b), f"{where}: {type(a).__name__} != {type(b).__name__}"
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, f"{where}: {a.dtype}{a.shape} != {b.dtype}{b.shape}"
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), where
    elif dataclasses.is_dataclass(a):
        for f in dataclasses.fields(a):
            if f.init:
                _same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, (dict, MappingProxyType)):
        assert list(a) == list(b), f"{where}: keys {list(a)} != {list(b)}"
        for k in a:
            _same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and math.isnan(a):
        assert math.isnan(b), where
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def _composite_bcc():
    scene = rve.spheres(0.15, n=4, matrix=MATRIX, inclusion=SPHERE, seed=2, mc_sweeps=20)
    return lattice.discretize(scene, "bcc", 11)  # 7986 DOF: CG (the direct solver is slow here)


def _polycrystal_bcc():
    return lattice.discretize(rve.polycrystal(4, W, seed=1, hard_core=0.3), "bcc", 6)


def _polycrystal_rotated_3d():
    return lattice.discretize(rve.polycrystal(4, W, seed=1, hard_core=0.3), "bcc", 6,
                              boundaries={"lattice": "rotated"})


def _composite_hex_2d():
    scene = rve.spheres(0.3, n=5, matrix=MATRIX, inclusion=SPHERE, seed=0, dim=2, mc_sweeps=20)
    return lattice.discretize(scene, "hex", 16)


@pytest.mark.parametrize("build", [pytest.param(_composite_bcc, marks=pytest.mark.slow),
                                   pytest.param(_polycrystal_bcc, marks=pytest.mark.slow),
                                   pytest.param(_polycrystal_rotated_3d, marks=pytest.mark.slow), _composite_hex_2d],
                         ids=["composite-bcc", "polycrystal-bcc", "polycrystal-rotated", "composite-hex-2d"])
def test_round_trip_is_lossless_and_gives_the_same_C(build, tmp_path):
    model = build()
    path = save_h5(model, tmp_path / "model.h5", extra={"u": np.arange(6.0).reshape(2, 3)})
    back = load_h5(path)
    _same(model, back)
    # the fields the old writer dropped are really there (one-lattice models carry the FFT reference)
    if model.on_lattice:
        assert isinstance(back.embedding.reference, lattice.calibration.BondParameters)
        assert back.embedding.rotation.shape == (model.dim,) * 2
    assert np.array_equal(back.w, model.w)
    assert type(back.report) is type(model.report) and dict(back.info).keys() == dict(model.info).keys()
    C0 = solvers.homogenize(model, rtol=1e-10).C
    C1 = solvers.homogenize(back, rtol=1e-10).C
    assert np.abs(C1 - C0).max() <= 1e-12 * np.abs(C0).max()
    assert np.array_equal(load_h5_extra(path)["u"], np.arange(6.0).reshape(2, 3))


@pytest.mark.slow
def test_report_arrays_and_nested_dataclasses_are_stored_as_groups_and_datasets(tmp_path):
    model = _polycrystal_bcc()
    gb = model.report
    assert isinstance(gb.gb_mask, np.ndarray)  # what the old writer turned into a repr
    save_h5(model, tmp_path / "m.h5")
    with h5py.File(tmp_path / "m.h5", "r") as f:
        node = f["model/report"]
        assert isinstance(node["gb_mask"], h5py.Dataset) and node["gb_mask"].dtype == bool
        assert isinstance(node["calibration/structure/vectors"], h5py.Dataset)
        assert node.attrs["__vcpm_class__"] == f"lattice.report:{type(gb).__name__}"
        assert node["balance"].attrs["__vcpm_type__"] == "mappingproxy"
        for name, obj in _walk(f):  # no opaque (pickled) blobs anywhere
            if isinstance(obj, h5py.Dataset):
                assert obj.dtype.kind in "biufO", name
    back = load_h5(tmp_path / "m.h5")
    _same(model, back)
    assert back.info["gb_fraction"] == model.info["gb_fraction"]


def test_any_nested_vcpm_dataclass_str_arrays_and_none_round_trip(tmp_path):
    """The walk is generic: a SolveInfo (solvers) in place of the report, str arrays, None, tuples."""
    model = _composite_hex_2d()
    extra = solvers.implicit.SolveInfo(True, 3, (1e-9, 2e-9), "cg", "jacobi", 0.1, 0.2)
    odd = dataclasses.replace(model, report=extra)
    save_h5(odd, tmp_path / "m.h5")
    _same(odd, load_h5(tmp_path / "m.h5"))
    from lattice.io import _get, _put

    value = {"names": np.array(["a", "bc"]), "none": None, "t": (1, 2.5, "x", True), "empty": {}, "nested": [[1], []]}
    with h5py.File(tmp_path / "v.h5", "w") as f:
        _put(f, "v", value, "")
    with h5py.File(tmp_path / "v.h5", "r") as f:
        _same(value, _get(f, "v", ""))


def _walk(f):
    out = []
    f.visititems(lambda name, obj: out.append((name, obj)))
    return out


def test_other_format_versions_and_foreign_files_are_refused(tmp_path):
    path = save_h5(_composite_hex_2d(), tmp_path / "m.h5")
    with h5py.File(path, "r+") as f:
        f.attrs["vcpm_format_version"] = H5_FORMAT_VERSION + 1
    with pytest.raises(ModelFileError, match=f"version {H5_FORMAT_VERSION + 1}; this vcpm reads"):
        load_h5(path)
    with h5py.File(tmp_path / "old.h5", "w") as f:  # the layout of the old, lossy writer
        f.create_dataset("positions", data=np.zeros((2, 3)))
    with pytest.raises(ModelFileError, match="no vcpm format attribute"):
        load_h5(tmp_path / "old.h5")
    (tmp_path / "text.h5").write_text("not hdf5")
    with pytest.raises(ModelFileError, match="not an HDF5 file"):
        load_h5(tmp_path / "text.h5")
    with pytest.raises(ModelFileError, match="is not a file"):
        load_h5(tmp_path)


def test_unstorable_values_are_refused_and_leave_no_file(tmp_path):
    model = dataclasses.replace(_composite_hex_2d(), report=print)
    with pytest.raises(TypeError, match="model.report"):
        save_h5(model, tmp_path / "m.h5")
    assert list(tmp_path.iterdir()) == []


def test_load_h5_arrays_is_deprecated_but_still_reads_arrays_and_extra(tmp_path):
    model = _composite_hex_2d()
    save_h5(model, tmp_path / "m.h5", extra={"f": np.ones(3)})
    with pytest.warns(DeprecationWarning, match="load_h5"):
        arrays = load_h5_arrays(tmp_path / "m.h5")
    assert np.array_equal(arrays["w"], model.w) and arrays["structure"] == "hex"
    assert np.array_equal(arrays["extra"]["f"], np.ones(3)) and arrays["info"] == model.info

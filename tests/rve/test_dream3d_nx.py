"""DREAM3D-NX ``.dream3d`` files (``FileVersion`` 8.0, ``/DataStructure``) read by ``rve.read_microstructure``.

The writer here follows the DREAM3D file specification of simplnx (``docs/DREAM3D_File_Spec.md``,
``ImageGeomIO.cpp``, ``DataStoreIO.hpp``): an ``ImageGeom`` group with ``_DIMENSIONS``, ``_SPACING``
(float32), ``_ORIGIN`` and ``Cell Data ID`` attributes; ``AttributeMatrix`` groups with ``TupleDims``;
``DataArray<T>`` datasets of shape (z, y, x, components). It shares nothing with ``rve.io``.
Orientations are checked through physics (a one-grain file of a rotated cubic crystal gives the
single-crystal C rotated by hand-built Bunge matrices) and by a round trip of a Voronoi polycrystal.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest

import lattice
import rve
import solvers
from rve.io import MicrostructureFileError, read_dream3d

from .test_labels import ANGLES, CU, rotated_by_hand

_TYPES = {"i4": "int32", "u4": "uint32", "f4": "float32", "f8": "float64"}


class _Ids:
    def __init__(self, fixed_strings: bool = False):
        self.next = 1
        self.fixed = fixed_strings

    def __call__(self, node, object_type: str) -> int:
        oid, self.next = self.next, self.next + 1
        node.attrs["ObjectType"] = np.bytes_(object_type) if self.fixed else object_type  # simplnx: fixed, null-terminated
        node.attrs["ObjectId"] = np.uint64(oid)
        node.attrs["Importable"] = np.uint64(1)
        return oid


def _array(group, name, data, tuple_dims, ids):
    ds = group.create_dataset(name, data=data)
    ids(ds, f"DataArray<{_TYPES[data.dtype.str[1:]]}>")
    ds.attrs["TupleDimensions"] = np.array(tuple_dims, dtype=np.uint64)
    ds.attrs["ComponentDimensions"] = np.array(data.shape[len(tuple_dims):], dtype=np.uint64)


def _matrix(parent, name, tuple_dims, ids):
    g = parent.create_group(name)
    oid = ids(g, "AttributeMatrix")
    g.attrs["TupleDims"] = np.array(tuple_dims, dtype=np.uint64)
    return g, oid


def write_nx(path, grains, angles, spacing, *, phases=None, geometry="DataContainer", cell="Cell Data",
             feature="Cell Feature Data", float_dtype=np.float64, features=True, fixed_strings=False):
    """A DREAM3D-NX image geometry: ``grains`` (nx, ny, nz) grain index 0.. (FeatureIds = grain + 1),
    ``angles`` (n, 3) Bunge radians per grain, ``phases`` (n,) DREAM.3D phase (default all 1)."""
    n = angles.shape[0]
    phases = np.ones(n, dtype=np.int32) if phases is None else np.asarray(phases, np.int32)
    zyx = np.moveaxis(grains, (0, 1, 2), (2, 1, 0)) + 1
    feat_angles = np.vstack([np.zeros((1, 3)), angles]).astype(float_dtype)
    feat_phase = np.r_[0, phases].astype(np.int32)
    ids = _Ids(fixed_strings)
    with h5py.File(path, "w") as f:
        f.attrs["FileVersion"] = "8.0"
        ds = f.create_group("DataStructure")
        geom = ds.create_group(geometry)
        ids(geom, "ImageGeom")
        geom.attrs["_DIMENSIONS"] = np.array(grains.shape, dtype=np.uint64)
        geom.attrs["_SPACING"] = np.array(spacing, dtype=np.float32)
        geom.attrs["_ORIGIN"] = np.zeros(3, dtype=np.float32)
        tdims = list(zyx.shape)
        cd, cid = _matrix(geom, cell, tdims, ids)
        geom.attrs["Cell Data ID"] = np.uint64(cid)
        _array(cd, "FeatureIds", zyx[..., None].astype(np.int32), tdims, ids)
        _array(cd, "EulerAngles", feat_angles[zyx], tdims, ids)
        _array(cd, "Phases", feat_phase[zyx][..., None], tdims, ids)
        if features:
            fd, _ = _matrix(geom, feature, [n + 1], ids)
            _array(fd, "AvgEulerAngles", feat_angles, [n + 1], ids)
            _array(fd, "Phases", feat_phase[:, None], [n + 1], ids)
        ed, _ = _matrix(geom, "Cell Ensemble Data", [2], ids)
        _array(ed, "CrystalStructures", np.array([[999], [1]], dtype=np.uint32), [2], ids)
        ds.attrs["NextObjectId"] = np.uint64(ids.next)
    return path


def test_a_one_grain_nx_file_gives_the_rotated_single_crystal(tmp_path):
    path = write_nx(tmp_path / "one.dream3d", np.zeros((3, 3, 3), dtype=int), ANGLES[None, :], [0.5] * 3)
    scene = rve.read_microstructure(path, crystal=CU)
    C = solvers.homogenize(lattice.discretize(scene, "bcc", 6)).C
    C_ref = rotated_by_hand(CU.stiffness_for(3, "strain"), ANGLES)
    assert np.abs(C - C_ref).max() <= 1e-9 * np.abs(C_ref).max()


@pytest.fixture(scope="module")
def voronoi_image():
    poly = rve.polycrystal(6, CU, seed=4)  # unit box: 16 voxels of 1/16 (exact in float32)
    return rve.polycrystal_from_labels(poly.label_image(16), poly.angles, CU, voxel_size=poly.box / 16)


@pytest.mark.parametrize("feature_data", [True, False])
def test_nx_round_trip_gives_the_same_labels_orientations_and_box(voronoi_image, tmp_path, feature_data):
    lp = voronoi_image
    path = write_nx(tmp_path / "p.dream3d", lp.labels, lp.angles, lp.voxel_size, features=feature_data)
    back = rve.read_microstructure(path, crystal=CU)
    assert np.array_equal(back.labels, lp.labels) and back.label_ids.tolist() == list(range(1, lp.n_grains + 1))
    assert np.abs(back.rotations - lp.rotations).max() <= 1e-12
    assert np.allclose(back.box, lp.box, rtol=1e-15, atol=0)


@pytest.mark.slow
def test_nx_round_trip_gives_the_same_C(tmp_path):
    img = np.zeros((6, 6, 6), dtype=int)
    img[2:4], img[4:, 3:] = 1, 2  # three grains, one of them meeting both others
    lp = rve.polycrystal_from_labels(img, np.array([[0.1, 0.2, 0.3], [1.0, 0.5, 2.0], [2.5, 1.2, 0.4]]), CU,
                                     voxel_size=0.25)  # exact in float32
    back = read_dream3d(write_nx(tmp_path / "p.dream3d", lp.labels, lp.angles, lp.voxel_size), CU)

    def C_of(scene):
        return solvers.homogenize(lattice.discretize(scene, "bcc", 5, boundaries={"lattice": "global"})).C

    ref = C_of(lp)
    assert np.abs(C_of(back) - ref).max() <= 1e-12 * np.abs(ref).max()


def test_nx_phases_map_to_crystals_and_names_are_found_by_object_id(tmp_path):
    al = rve.material("Al")
    grains = np.zeros((4, 2, 2), dtype=int)
    grains[2:] = 1
    path = write_nx(tmp_path / "two.dream3d", grains, np.array([[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]]), [1.0] * 3,
                    phases=[1, 2], geometry="Image", cell="Voxels", feature="Grains", fixed_strings=True)
    p = read_dream3d(path, {1: CU, 2: al})
    assert p.crystal is None and [ph.material for ph in p.phases] == [CU, al]
    assert p.grain_phases.tolist() == [0, 1]


def test_bad_nx_files_are_one_line_naming_the_file_and_what_is_missing(tmp_path):
    path = write_nx(tmp_path / "a.dream3d", np.zeros((2, 2, 2), dtype=int), ANGLES[None, :], [1.0] * 3)
    with h5py.File(path, "a") as f:
        del f["DataStructure/DataContainer"].attrs["_SPACING"]
    with pytest.raises(MicrostructureFileError) as exc:
        read_dream3d(path, CU)
    msg = str(exc.value)
    assert "\n" not in msg and "a.dream3d" in msg and "'_SPACING'" in msg
    path = write_nx(tmp_path / "b.dream3d", np.zeros((2, 2, 2), dtype=int), ANGLES[None, :], [1.0] * 3)
    with h5py.File(path, "a") as f:
        del f["DataStructure/DataContainer/Cell Data/FeatureIds"]
    with pytest.raises(MicrostructureFileError, match="b.dream3d: missing dataset 'DataStructure/DataContainer/"
                                                      "Cell Data/FeatureIds'"):
        read_dream3d(path, CU)
    with h5py.File(tmp_path / "c.dream3d", "w") as f:
        f.create_group("DataStructure")
    with pytest.raises(MicrostructureFileError, match="c.dream3d: 0 image geometries under 'DataStructure'"):
        read_dream3d(tmp_path / "c.dream3d", CU)
    with pytest.raises(MicrostructureFileError, match="no image geometry 'Other'"):
        read_dream3d(path, CU, data_container="Other")


def test_float32_angles_as_dream3d_nx_writes_them_round_to_about_1e_7(voronoi_image, tmp_path):
    lp = voronoi_image
    path = write_nx(tmp_path / "f.dream3d", lp.labels, lp.angles, lp.voxel_size, float_dtype=np.float32)
    back = read_dream3d(path, CU)
    err = np.abs(back.rotations - lp.rotations).max()
    assert 0 < err <= 1e-6 and np.array_equal(back.labels, lp.labels)

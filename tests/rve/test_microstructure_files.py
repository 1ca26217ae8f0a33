"""Microstructure files (``rve.io``): round trips, the orientation-convention traps, bad files.

Test files are made by small writers here (h5py, hand-written VTK XML and YAML, numpy.savez),
independent of ``rve.io``'s writers; orientations are checked through physics (a one-grain file
of a rotated cubic crystal gives the single-crystal C rotated by hand-built Bunge matrices).
"""

from __future__ import annotations

import base64
import warnings
import zipfile

import h5py
import numpy as np
import pytest
import yaml

import lattice
import rve
import solvers
from rve._memory import ImageTooLargeError
from rve.errors import InputError
from rve.io import (
    MicrostructureFileError,
    damask_quaternions,
    read_damask,
    read_dream3d,
    read_ebsd,
    rotations_from_damask_quaternions,
    write_ebsd,
    write_neper,
)

from .test_labels import ANGLES, CU, _rx, _rz, rotated_by_hand

# -- small independent writers ------------------------------------------------------------------------


def hand_quaternion(angles):
    """DAMASK's quaternion of Bunge angles written out (Rowenhorst et al. 2015, eu2qu with P = -1)."""
    p1, P, p2 = angles
    s, d = 0.5 * (p1 + p2), 0.5 * (p1 - p2)
    q = np.array([np.cos(P / 2) * np.cos(s), np.sin(P / 2) * np.cos(d), np.sin(P / 2) * np.sin(d),
                  np.cos(P / 2) * np.sin(s)])
    return q if q[0] >= 0 else -q


def write_vti_ascii(path, material, spacing):
    """A VTK image data file with the cell array 'material' in ascii (x fastest)."""
    nx, ny, nz = material.shape
    vals = " ".join(str(int(v)) for v in material.ravel(order="F"))
    path.write_text(
        '<?xml version="1.0"?>\n<VTKFile type="ImageData" version="0.1" byte_order="LittleEndian">\n'
        f'<ImageData WholeExtent="0 {nx} 0 {ny} 0 {nz}" Origin="0 0 0" Spacing="{" ".join(map(str, spacing))}">\n'
        f'<Piece Extent="0 {nx} 0 {ny} 0 {nz}"><CellData>\n'
        f'<DataArray type="Int64" Name="material" format="ascii">{vals}</DataArray>\n'
        '</CellData></Piece></ImageData></VTKFile>\n')


def write_material_yaml(path, quaternions, c=(168.4e9, 121.4e9, 75.4e9)):
    doc = {"homogenization": {"SX": {"N_constituents": 1, "mechanical": {"type": "pass"}}},
           "phase": {"Cu": {"lattice": "cF", "mechanical": {"elastic": {"type": "Hooke", "C_11": c[0], "C_12": c[1],
                                                                          "C_44": c[2]}}}},
           "material": [{"homogenization": "SX", "constituents": [{"phase": "Cu", "v": 1.0, "O": list(map(float, q))}]}
                        for q in quaternions]}
    path.write_text(yaml.safe_dump(doc))


def write_dream3d_minimal(path, feature_ids, cell_euler=None, avg_euler=None, spacing=(1.0, 1.0, 1.0),
                          dtype=np.float32):
    """The datasets a DREAM.3D image geometry holds, no SIMPL attributes; arrays (z, y, x, c)."""
    zyx = np.moveaxis(feature_ids, (0, 1, 2), (2, 1, 0))
    with h5py.File(path, "w") as f:
        dc = f.create_group("DataContainers/ImageDataContainer")
        dc["_SIMPL_GEOMETRY/DIMENSIONS"] = np.array(feature_ids.shape, dtype=np.uint64)
        dc["_SIMPL_GEOMETRY/SPACING"] = np.array(spacing, dtype=np.float32)
        dc["CellData/FeatureIds"] = zyx[..., None].astype(np.int32)
        if cell_euler is not None:
            dc["CellData/EulerAngles"] = np.asarray(cell_euler, dtype)[zyx]
        if avg_euler is not None:
            dc["CellFeatureData/AvgEulerAngles"] = np.asarray(avg_euler, dtype)


def one_grain_C(scene):
    return solvers.homogenize(lattice.discretize(scene, "bcc", 6)).C


C_REF = rotated_by_hand(CU.stiffness_for(3, "strain"), ANGLES)


def close_to_ref(C):
    return np.abs(C - C_REF).max() <= 1e-9 * np.abs(C_REF).max()


# -- round trips --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def voronoi_image():
    poly = rve.polycrystal(6, CU, seed=4)
    return poly, rve.polycrystal_from_labels(poly.label_image(12), poly.angles, CU, voxel_size=poly.box / 12)


def _write(fmt, scene, tmp_path, **kw):
    if fmt == "dream3d":
        return rve.write_dream3d(scene, tmp_path / "p.dream3d", **kw)
    if fmt == "neper":
        return write_neper(scene, tmp_path / "p.tesr", **kw)
    if fmt in ("ebsd.npz", "ebsd.h5"):
        return write_ebsd(scene, tmp_path / f"p.{fmt.split('.')[1]}", **kw)
    return rve.write_damask(scene, tmp_path, **kw)[0]


def _read_back(fmt, path, dim=3):
    if fmt == "damask":
        return read_damask(path, dim=dim)  # the crystal from material.yaml
    if fmt == "dream3d":
        return read_dream3d(path, CU, dim=dim)
    return rve.read_microstructure(path, CU)


@pytest.mark.parametrize("fmt", ["dream3d", "damask", "neper"])
def test_round_trip_gives_the_same_labels_and_orientations(fmt, voronoi_image, tmp_path):
    poly, lp = voronoi_image
    back = _read_back(fmt, _write(fmt, poly, tmp_path, resolution=12))
    assert np.array_equal(back.labels, lp.labels)
    assert np.abs(back.rotations - lp.rotations).max() <= 1e-12
    assert np.allclose(back.box, lp.box, rtol=1e-15, atol=0)
    assert back.crystal.stiffness_for(3) == pytest.approx(CU.stiffness_for(3), rel=1e-15)


@pytest.fixture(scope="module")
def voronoi_image_2d():
    poly = rve.polycrystal(5, CU, dim=2, seed=1)
    return rve.polycrystal_from_labels(poly.label_image(48), poly.angles, CU, voxel_size=poly.box / 48)


@pytest.mark.parametrize("fmt", ["ebsd.npz", "ebsd.h5", "dream3d", "damask", "neper"])
def test_2d_round_trip_gives_the_same_labels_and_orientations(fmt, voronoi_image_2d, tmp_path):
    lp = voronoi_image_2d
    back = _read_back(fmt, _write(fmt, lp, tmp_path), dim=2)
    assert back.dim == 2 and np.array_equal(back.labels, lp.labels)
    assert np.abs(back.rotations - lp.rotations).max() <= 1e-12
    assert np.allclose(back.box, lp.box, rtol=1e-15, atol=0)


@pytest.mark.slow
def test_round_trips_give_the_same_C(voronoi_image, tmp_path):
    """About 3 s per homogenization (8 cells on the global lattice; 6 cells take 20 s: CG on a
    lattice of few cells per grain)."""
    lp = voronoi_image[1]
    def C_of(scene):
        return solvers.homogenize(lattice.discretize(scene, "bcc", 8, boundaries={"lattice": "global"})).C
    ref = C_of(lp)
    for fmt in ("dream3d", "damask", "neper"):
        d = tmp_path / fmt
        d.mkdir()
        C = C_of(_read_back(fmt, _write(fmt, lp, d)))
        assert np.abs(C - ref).max() <= 1e-12 * np.abs(ref).max(), fmt


@pytest.mark.slow
def test_2d_round_trip_through_an_ebsd_map_gives_the_same_C(voronoi_image_2d, tmp_path):
    lp = voronoi_image_2d
    def C_of(scene):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # few lattice spacings per grain; the same for both
            return solvers.homogenize(lattice.discretize(scene, "square", 16)).C
    ref = C_of(lp)
    C = C_of(_read_back("ebsd.npz", _write("ebsd.npz", lp, tmp_path)))
    assert np.abs(C - ref).max() <= 1e-12 * np.abs(ref).max()


def test_writers_refuse_to_overwrite_and_need_a_resolution_for_voronoi(tmp_path, voronoi_image):
    poly, lp = voronoi_image
    rve.write_dream3d(lp, tmp_path / "x.dream3d")
    with pytest.raises(InputError, match="exists; pass overwrite=True"):
        rve.write_dream3d(lp, tmp_path / "x.dream3d")
    with pytest.raises(InputError, match="pass `resolution`"):
        rve.write_damask(poly, tmp_path / "d")
    with pytest.raises(InputError, match="come.*from the scene"):
        rve.write_damask(lp, tmp_path / "d", crystal=CU)
    with pytest.raises(InputError, match="cubic Hooke"):
        rve.write_damask(np.zeros((4, 4, 4), int), tmp_path / "d", orientations=np.zeros((1, 3)),
                         crystal=rve.Orthotropic(E1=140e9, E2=10e9, E3=10e9, nu12=0.3, nu13=0.3, nu23=0.45,
                                                 G12=5e9, G13=5e9, G23=3.4e9))


# -- the orientation-convention traps -------------------------------------------------------------------


def test_damask_quaternion_is_the_hand_computed_eu2qu():
    R = _rz(ANGLES[0]) @ _rx(ANGLES[1]) @ _rz(ANGLES[2])
    assert np.abs(damask_quaternions(R)[0] - hand_quaternion(ANGLES)).max() <= 1e-14
    # 90 deg about z: crystal x -> sample y
    R90 = rotations_from_damask_quaternions([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])[0]
    assert np.abs(R90 @ [1.0, 0.0, 0.0] - [0.0, 1.0, 0.0]).max() <= 1e-15


def _damask_one_grain(tmp_path, q, name="g"):
    d = tmp_path / name
    d.mkdir()
    write_vti_ascii(d / "geom.vti", np.zeros((4, 4, 4), dtype=int), (1e-6, 1e-6, 1e-6))
    write_material_yaml(d / "material.yaml", [q])
    return read_damask(d / "geom.vti")


def test_damask_passive_quaternion_gives_the_rotated_crystal_and_the_active_reading_does_not(tmp_path):
    q = hand_quaternion(ANGLES)
    scene = _damask_one_grain(tmp_path, q)
    assert close_to_ref(one_grain_C(scene))
    # Reading q as an active rotation of the passive matrix g would give R.T: the wrong crystal.
    wrong = rve.polycrystal_from_labels(np.zeros((4, 4, 4), int), rve.tensors.euler_from_matrix(scene.rotations[0].T)
                                        [None], CU, voxel_size=1e-6)
    assert not close_to_ref(one_grain_C(wrong))
    assert np.abs(one_grain_C(wrong) - C_REF).max() > 0.05 * np.abs(C_REF).max()


def test_damask_quaternion_sign_does_not_matter(tmp_path):
    q = hand_quaternion(ANGLES)
    a, b = _damask_one_grain(tmp_path, q, "plus"), _damask_one_grain(tmp_path, -q, "minus")
    assert np.abs(a.rotations - b.rotations).max() <= 1e-14


def test_dream3d_per_cell_euler_angles_give_the_rotated_crystal(tmp_path):
    ids = np.ones((4, 4, 4), dtype=int)
    write_dream3d_minimal(tmp_path / "one.dream3d", ids, cell_euler=[[0, 0, 0], ANGLES], dtype=np.float64)
    assert close_to_ref(one_grain_C(read_dream3d(tmp_path / "one.dream3d", CU)))


def test_dream3d_degrees_are_refused_unless_the_unit_is_explicit(tmp_path):
    ids = np.ones((4, 4, 4), dtype=int)
    deg = np.degrees(ANGLES)
    write_dream3d_minimal(tmp_path / "deg.dream3d", ids, avg_euler=[[0, 0, 0], deg], dtype=np.float64)
    with pytest.raises(MicrostructureFileError, match="probably degrees; pass angle_unit='deg'"):
        read_dream3d(tmp_path / "deg.dream3d", CU)
    scene = read_dream3d(tmp_path / "deg.dream3d", CU, angle_unit="deg")
    R = _rz(ANGLES[0]) @ _rx(ANGLES[1]) @ _rz(ANGLES[2])
    assert np.abs(scene.rotations[0] - R).max() <= 1e-12


def test_ebsd_unit_is_required_and_degrees_convert(tmp_path):
    ids = np.array([[0, 0, 1, 1]] * 4).T
    eu_deg = np.array([[10.0, 0.0, 20.0], [350.0, 0.0, 40.0]])
    np.savez(tmp_path / "deg.npz", grain_ids=ids, euler=eu_deg, unit="deg", step=1e-6)
    np.savez(tmp_path / "rad.npz", grain_ids=ids, euler=np.radians(eu_deg), unit="rad", step=1e-6)
    np.savez(tmp_path / "none.npz", grain_ids=ids, euler=eu_deg, step=1e-6)
    a, b = read_ebsd(tmp_path / "deg.npz", CU), read_ebsd(tmp_path / "rad.npz", CU)
    assert np.abs(a.rotations - b.rotations).max() <= 1e-14
    assert np.allclose(a.angles, np.radians([30.0, 30.0]), rtol=0, atol=1e-14)  # 350 + 40 = 390 = 30 deg
    with pytest.raises(MicrostructureFileError, match=r"none\.npz: missing key 'unit'"):
        read_ebsd(tmp_path / "none.npz", CU)
    with h5py.File(tmp_path / "m.h5", "w") as f:
        f["grain_ids"] = ids
        f["euler"] = eu_deg
        f.attrs["step"] = 1e-6
    with pytest.raises(MicrostructureFileError, match=r"m\.h5: missing attribute 'unit' of dataset 'euler'"):
        read_ebsd(tmp_path / "m.h5", CU)


def test_ebsd_tilted_grains_need_layers_and_extrude_to_columns(tmp_path):
    ids = np.array([[0, 0, 1, 1]] * 4).T
    eu = np.vstack([ANGLES, [0.1, 0.2, 0.3]])
    with h5py.File(tmp_path / "m.h5", "w") as f:
        f["grain_ids"] = ids
        f["euler"] = eu
        f["euler"].attrs["unit"] = "rad"
        f.attrs["step"] = [1e-6, 2e-6]
    with pytest.raises(InputError, match="rotations about z"):
        read_ebsd(tmp_path / "m.h5", CU)
    col = read_ebsd(tmp_path / "m.h5", CU, layers=4)
    assert col.labels.shape == (4, 4, 4) and col.box.tolist() == [4e-6, 8e-6, 4e-6]
    R = _rz(ANGLES[0]) @ _rx(ANGLES[1]) @ _rz(ANGLES[2])
    assert np.abs(col.rotations[0] - R).max() <= 1e-12


def test_bunge_angles_outside_their_ranges_are_wrapped_to_the_same_rotations(tmp_path):
    ids = np.ones((4, 4, 4), dtype=int)
    ids[2:] = 2
    raw = np.array([[0.0, 0.0, 0.0], [-0.7, 5.0, 8.0], [7.0, -1.2, -0.4]])
    write_dream3d_minimal(tmp_path / "w.dream3d", ids, avg_euler=raw, dtype=np.float64)
    scene = read_dream3d(tmp_path / "w.dream3d", CU, angle_unit="rad")
    assert np.all((scene.angles >= 0) & (scene.angles < 2 * np.pi)) and np.all(scene.angles[:, 1] <= np.pi)
    for g, row in enumerate(raw[1:]):
        assert np.abs(scene.rotations[g] - _rz(row[0]) @ _rx(row[1]) @ _rz(row[2])).max() <= 1e-12


# -- bad files: one line naming the file and the missing dataset or key ------------------------------------


def _one_line(exc, *parts):
    msg = str(exc.value)
    assert "\n" not in msg
    for part in parts:
        assert part in msg, msg


def test_missing_dream3d_datasets_are_named(tmp_path):
    ids = np.ones((2, 2, 2), dtype=int)
    write_dream3d_minimal(tmp_path / "a.dream3d", ids)
    with pytest.raises(MicrostructureFileError) as exc:
        read_dream3d(tmp_path / "a.dream3d", CU)
    _one_line(exc, "a.dream3d", "CellFeatureData/AvgEulerAngles")
    with h5py.File(tmp_path / "a.dream3d", "a") as f:
        del f["DataContainers/ImageDataContainer/CellData/FeatureIds"]
    with pytest.raises(MicrostructureFileError) as exc:
        read_dream3d(tmp_path / "a.dream3d", CU)
    _one_line(exc, "a.dream3d", "missing dataset 'DataContainers/ImageDataContainer/CellData/FeatureIds'")


def test_feature_zero_and_varying_cell_orientations_are_refused(tmp_path):
    ids = np.ones((2, 2, 2), dtype=int)
    ids[0, 0, 0] = 0
    write_dream3d_minimal(tmp_path / "z.dream3d", ids, avg_euler=np.zeros((2, 3)))
    with pytest.raises(MicrostructureFileError, match="feature 0"):
        read_dream3d(tmp_path / "z.dream3d", CU)
    ids[0, 0, 0] = 1
    zyx_euler = np.zeros((2, 2, 2, 3))
    zyx_euler[1, 1, 1] = 0.3
    with h5py.File(tmp_path / "v.dream3d", "w") as f:
        dc = f.create_group("DataContainers/D")
        dc["_SIMPL_GEOMETRY/DIMENSIONS"] = np.array([2, 2, 2], dtype=np.uint64)
        dc["_SIMPL_GEOMETRY/SPACING"] = np.ones(3)
        dc["CellData/FeatureIds"] = np.ones((2, 2, 2, 1), dtype=np.int32)
        dc["CellData/EulerAngles"] = zyx_euler
    with pytest.raises(MicrostructureFileError, match="varies inside feature 1"):
        read_dream3d(tmp_path / "v.dream3d", CU)


def test_missing_damask_keys_and_arrays_are_named(tmp_path):
    write_vti_ascii(tmp_path / "g.vti", np.zeros((2, 2, 2), dtype=int), (1, 1, 1))
    (tmp_path / "material.yaml").write_text(yaml.safe_dump({"material": [{"constituents": [{"phase": "Cu"}]}]}))
    with pytest.raises(MicrostructureFileError) as exc:
        read_damask(tmp_path / "g.vti", CU)
    _one_line(exc, "material.yaml", "missing key 'O'")
    write_material_yaml(tmp_path / "material.yaml", [[1.0, 0, 0, 0]])
    doc = yaml.safe_load((tmp_path / "material.yaml").read_text())
    del doc["phase"]["Cu"]["mechanical"]["elastic"]["C_44"]
    (tmp_path / "material.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(MicrostructureFileError) as exc:
        read_damask(tmp_path / "g.vti")
    _one_line(exc, "material.yaml", "missing C_44")
    assert read_damask(tmp_path / "g.vti", CU).n_grains == 1  # crystal= replaces the file's constants
    (tmp_path / "h.vti").write_text((tmp_path / "g.vti").read_text().replace('Name="material"', 'Name="phase"'))
    with pytest.raises(MicrostructureFileError) as exc:
        read_damask(tmp_path / "h.vti", CU)
    _one_line(exc, "h.vti", "missing cell array 'material'")
    write_material_yaml(tmp_path / "material.yaml", [[0.9, 0, 0, 0]])
    with pytest.raises(MicrostructureFileError, match="not of unit length"):
        read_damask(tmp_path / "g.vti", CU)


def test_unknown_suffix_and_missing_file(tmp_path):
    with pytest.raises(MicrostructureFileError, match=r"unknown microstructure suffix '\.tiff'"):
        rve.read_microstructure(tmp_path / "a.tiff", CU)
    with pytest.raises(MicrostructureFileError, match="no such file"):
        rve.read_microstructure(tmp_path / "a.dream3d", CU)
    with pytest.raises(TypeError, match="path"):
        rve.read_microstructure(3, CU)


# -- the memory guard comes before any array is read --------------------------------------------------------


def test_huge_dream3d_image_is_refused_from_its_header(tmp_path):
    with h5py.File(tmp_path / "big.dream3d", "w") as f:  # chunked and never written: a tiny file
        dc = f.create_group("DataContainers/D")
        dc["_SIMPL_GEOMETRY/DIMENSIONS"] = np.array([4000, 4000, 4000], dtype=np.uint64)
        dc["_SIMPL_GEOMETRY/SPACING"] = np.ones(3)
        dc.create_dataset("CellData/FeatureIds", shape=(4000, 4000, 4000, 1), dtype=np.int32, chunks=(1, 64, 64, 1))
    with pytest.raises(ImageTooLargeError, match=r"big\.dream3d: 'DataContainers/D/CellData/FeatureIds' has "
                                                 r"64,000,000,000 voxels"):
        read_dream3d(tmp_path / "big.dream3d", CU)


def test_huge_vti_extent_is_refused_before_decoding(tmp_path):
    write_vti_ascii(tmp_path / "g.vti", np.zeros((2, 2, 2), dtype=int), (1, 1, 1))
    text = (tmp_path / "g.vti").read_text().replace("0 2 0 2 0 2", "0 5000 0 5000 0 5000")
    (tmp_path / "g.vti").write_text(text)  # 8 values for 1.25e11 cells: decoding would fail differently
    write_material_yaml(tmp_path / "material.yaml", [[1.0, 0, 0, 0]])
    with pytest.raises(ImageTooLargeError, match="cell array 'material'"):
        read_damask(tmp_path / "g.vti")


def test_huge_npz_map_is_refused_from_its_header(tmp_path):
    path = tmp_path / "big.npz"
    with zipfile.ZipFile(path, "w") as z:
        with z.open("grain_ids.npy", "w") as fh:  # a header promising 1e12 pixels, and no data
            np.lib.format.write_array_header_1_0(fh, {"descr": "<i8", "fortran_order": False,
                                                      "shape": (1_000_000, 1_000_000)})
    with pytest.raises(ImageTooLargeError, match="grain_ids"):
        read_ebsd(path, CU)


def test_max_memory_is_checked_by_the_readers(tmp_path, voronoi_image):
    rve.write_dream3d(voronoi_image[1], tmp_path / "p.dream3d")
    with pytest.raises(ImageTooLargeError, match="raise `max_memory`"):
        rve.read_microstructure(tmp_path / "p.dream3d", CU, max_memory=1000)


def test_vti_base64_written_here_is_read(tmp_path):
    mat = np.arange(24).reshape(2, 3, 4) % 3
    body = mat.ravel(order="F").astype("<i4").tobytes()
    text = base64.b64encode(np.array([len(body)], "<u4").tobytes()).decode() + base64.b64encode(body).decode()
    (tmp_path / "b.vti").write_text(
        '<VTKFile type="ImageData" byte_order="LittleEndian" header_type="UInt32">'
        '<ImageData WholeExtent="0 2 0 3 0 4" Spacing="1 1 1"><Piece Extent="0 2 0 3 0 4"><CellData>'
        f'<DataArray type="Int32" Name="material" format="binary">{text}</DataArray>'
        '</CellData></Piece></ImageData></VTKFile>')
    write_material_yaml(tmp_path / "material.yaml", [[1.0, 0, 0, 0]] * 3)
    scene = read_damask(tmp_path / "b.vti", disconnected="keep")
    assert np.array_equal(scene.labels, mat)


def test_dream3d_phases_map_to_crystals(tmp_path):
    ids = np.ones((4, 4, 4), dtype=int)
    ids[2:] = 2
    write_dream3d_minimal(tmp_path / "p.dream3d", ids, avg_euler=np.zeros((3, 3)))
    with h5py.File(tmp_path / "p.dream3d", "a") as f:
        f["DataContainers/ImageDataContainer/CellFeatureData/Phases"] = np.array([[0], [1], [2]], dtype=np.int32)
    al = rve.material("Al")
    scene = read_dream3d(tmp_path / "p.dream3d", {1: CU, 2: CU})
    assert scene.grain_phases.tolist() == [0, 1] and scene.crystal is CU
    two = read_dream3d(tmp_path / "p.dream3d", {1: CU, 2: al})
    assert two.crystal is None and [ph.material for ph in two.phases] == [CU, al]
    with pytest.raises(InputError, match="no entry for phase 2"):
        read_dream3d(tmp_path / "p.dream3d", {1: CU})


def test_written_dream3d_carries_the_simpl_attributes(tmp_path, voronoi_image):
    path = rve.write_dream3d(voronoi_image[1], tmp_path / "s.dream3d", float_dtype="float32")
    with h5py.File(path, "r") as f:
        dc = f["DataContainers/DataContainer"]
        assert dc["_SIMPL_GEOMETRY"].attrs["GeometryType"][0] == 0  # image geometry
        assert dc["CellData"].attrs["AttributeMatrixType"][0] == 3
        assert dc["CellData/FeatureIds"].attrs["ObjectType"] == b"DataArray<int32_t>"
        assert dc["CellData/EulerAngles"].dtype == np.float32
        assert list(dc["_SIMPL_GEOMETRY/DIMENSIONS"][()]) == [12, 12, 12]
    back = read_dream3d(path, CU)  # float32 angles: the rotations agree to single precision only
    assert np.abs(back.rotations - voronoi_image[1].rotations).max() < 1e-6


def test_damask_numbers_written_as_yaml_strings_are_read(tmp_path):
    write_vti_ascii(tmp_path / "g.vti", np.zeros((2, 2, 2), dtype=int), (1, 1, 1))
    (tmp_path / "material.yaml").write_text(
        "phase:\n  Cu:\n    lattice: cF\n    mechanical:\n      elastic: {type: Hooke, C_11: 168.4e9, C_12: 121.4e9, "
        "C_44: 75.4e9}\nmaterial:\n  - constituents:\n      - {phase: Cu, v: 1.0, O: [1, 0, 0, 0]}\n")
    scene = read_damask(tmp_path / "g.vti")  # YAML 1.1 reads 168.4e9 as a string
    assert scene.crystal.stiffness_for(3) == pytest.approx(CU.stiffness_for(3), rel=1e-15)
    (tmp_path / "material.yaml").write_text((tmp_path / "material.yaml").read_text().replace("[1, 0, 0, 0]",
                                                                                              "[1, 0, true, 0]"))
    with pytest.raises(MicrostructureFileError, match=r"constituents\[0\]\.O must be 4 numbers"):
        read_damask(tmp_path / "g.vti")


def test_several_crystals_round_trip_through_dream3d_damask_and_ebsd(tmp_path):
    al = rve.material("Al")
    ang = np.array([[0.3, 0.5, 0.2], [1.1, 0.4, 2.0]])
    lam = rve.polycrystal_from_labels(np.array([0, 1]).reshape(1, 1, 2), ang, [CU, al], phases=[0, 1],
                                      voxel_size=[5.0, 5.0, 8.0])
    backs = [read_dream3d(rve.write_dream3d(lam, tmp_path / "l.dream3d"), {1: CU, 2: al}),
             read_damask(rve.write_damask(lam, tmp_path / "d")[0])]
    for back in backs:
        assert back.crystal is None and np.array_equal(back.labels, lam.labels)
        assert np.abs(back.rotations - lam.rotations).max() <= 1e-12
        for a, b in zip(back.phases, lam.phases):
            assert a.material.stiffness_for(3) == pytest.approx(b.material.stiffness_for(3), rel=1e-15)
    flat = rve.polycrystal_from_labels(np.array([[0, 1]]).repeat(4, 0).repeat(2, 1), [0.2, 0.7], [CU, al],
                                       phases=[0, 1], voxel_size=1e-6)
    back = read_ebsd(write_ebsd(flat, tmp_path / "m.npz"), {0: CU, 1: al})
    assert [p.material for p in back.phases] == [CU, al] and np.abs(back.rotations - flat.rotations).max() <= 1e-12
    with pytest.raises(InputError, match="a .tesr carries no phases"):
        write_neper(lam, tmp_path / "l.tesr")

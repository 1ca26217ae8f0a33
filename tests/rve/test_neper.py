"""``rve.io.read_neper``: Neper raster tessellations (.tesr) written by a small writer here.

The orientation conventions follow Neper's reader (``rve._neper``): a one-cell file of a rotated
cubic crystal gives the hand-rotated single-crystal C for the passive Bunge angles, and every
other descriptor of the same orientation (active Euler angles of the inverse, quaternion,
rotation matrix g, Rodrigues vector, axis-angle) gives the same rotation.
"""

from __future__ import annotations

import numpy as np
import pytest

import rve
from rve._memory import ImageTooLargeError
from rve.errors import InputError
from rve.io import MicrostructureFileError, damask_quaternions, read_neper

from .test_labels import ANGLES, CU, _rx, _rz
from .test_microstructure_files import close_to_ref, one_grain_C

R_REF = _rz(ANGLES[0]) @ _rx(ANGLES[1]) @ _rz(ANGLES[2])


def write_tesr(path, cells, ori_des, ori_rows, voxel=(1.0, 1.0, 1.0), version="2.2", data_format="ascii"):
    """A Neper .tesr (x fastest) with one *ori row per cell; binary data go to a *file."""
    dim = cells.ndim
    head = ["***tesr", " **format", f"   {version}" + (f" {data_format}" if version == "2.0" else ""),
            " **general", f"   {dim}", "   " + " ".join(map(str, cells.shape)),
            "   " + " ".join(map(str, voxel[:dim])), "  *origin", "   " + " ".join(["0"] * dim),
            " **cell", f"   {len(ori_rows)}", "  *id", "   " + " ".join(str(i + 1) for i in range(len(ori_rows))),
            "  *ori", f"   {ori_des}"]
    head += ["   " + " ".join(repr(float(v)) for v in row) for row in ori_rows]
    head += ["  *crysym", "   cubic", " **data"] + ([f"   {data_format}"] if version != "2.0" else [])
    flat = cells.ravel(order="F")
    if data_format == "ascii":
        body = ["   " + " ".join(map(str, flat))]
    else:
        dtype = {"binary8": "u1", "binary16": "<i2", "binary32_big": ">i4"}[data_format]
        (path.parent / "cells.raw").write_bytes(flat.astype(dtype).tobytes())
        body = ["  *file cells.raw"]
    path.write_text("\n".join(head + body + ["***end", ""]))
    return path


def _one_cell(tmp_path, des, row, **kw):
    return read_neper(write_tesr(tmp_path / "a.tesr", np.ones((4, 4, 4), int), des, [row], **kw), CU)


def test_passive_bunge_degrees_give_the_rotated_crystal(tmp_path):
    scene = _one_cell(tmp_path, "euler-bunge:passive", np.degrees(ANGLES))
    assert np.abs(scene.rotations[0] - R_REF).max() <= 1e-12
    assert close_to_ref(one_grain_C(scene))


def _inverse_bunge_degrees():
    return np.degrees(rve.tensors.euler_from_matrix(R_REF.T))


@pytest.mark.parametrize("des,row,version", [
    ("euler-bunge", np.degrees(ANGLES), "2.2"),                     # no convention: passive
    ("e", np.degrees(ANGLES), "2.2"),
    ("euler-bunge:active", _inverse_bunge_degrees(), "2.2"),        # active: the inverse rotation
    ("euler-bunge:active", np.degrees(ANGLES), "2.1"),              # 2.1 named them the other way round
    ("euler-bunge:passive", _inverse_bunge_degrees(), "2.1"),
    ("euler-bunge", np.degrees(ANGLES), "2.0"),
    ("quaternion", damask_quaternions(R_REF)[0], "2.2"),
    ("quaternion:passive", -damask_quaternions(R_REF)[0], "2.2"),   # q and -q
    ("rotmat", R_REF.T.ravel(), "2.2"),                             # g = R.T, rows
    ("rotmat:active", R_REF.ravel(), "2.2"),
    ("rodrigues", damask_quaternions(R_REF)[0][1:] / damask_quaternions(R_REF)[0][0], "2.2"),
])
def test_every_descriptor_gives_the_same_rotation(des, row, version, tmp_path):
    scene = _one_cell(tmp_path, des, row, version=version)
    assert np.abs(scene.rotations[0] - R_REF).max() <= 1e-12


def test_axis_angle_degrees(tmp_path):
    from scipy.spatial.transform import Rotation

    rv = Rotation.from_matrix(R_REF).as_rotvec()
    theta = np.linalg.norm(rv)
    scene = _one_cell(tmp_path, "axis-angle", np.r_[rv / theta, np.degrees(theta)])
    assert np.abs(scene.rotations[0] - R_REF).max() <= 1e-12


@pytest.mark.parametrize("fmt", ["ascii", "binary8", "binary16", "binary32_big"])
def test_cells_and_voxel_sizes_are_read_x_fastest(fmt, tmp_path):
    cells = np.arange(1, 25).reshape(2, 3, 4) % 5 + 1
    rows = np.zeros((5, 3))
    scene = read_neper(write_tesr(tmp_path / "c.tesr", cells, "euler-bunge", rows, voxel=(0.5, 1.0, 2.0),
                                  data_format=fmt), CU, length_scale=1e-6, disconnected="keep")
    assert np.array_equal(scene.label_ids[scene.labels], cells)
    assert np.allclose(scene.box, [1e-6, 3e-6, 8e-6], rtol=1e-15, atol=0)


def test_2d_tesr_is_a_2d_scene(tmp_path):
    cells = np.array([[1, 1, 2, 2]] * 4)
    scene = read_neper(write_tesr(tmp_path / "m.tesr", cells, "euler-bunge", [[10.0, 0, 20.0], [30.0, 0, 5.0]]), CU)
    assert scene.dim == 2 and np.allclose(scene.angles, np.radians([30.0, 35.0]), rtol=0, atol=1e-14)
    with pytest.raises(InputError, match="rotations about z"):
        read_neper(write_tesr(tmp_path / "t.tesr", cells, "euler-bunge", [[10.0, 5.0, 20.0], [0, 0, 0]]), CU)


def test_bad_tesr_files_give_one_line(tmp_path):
    cells = np.ones((2, 2, 2), int)
    cases = {
        "noori.tesr": write_tesr(tmp_path / "noori.tesr", cells, "x", []).read_text().replace("  *ori\n   x\n", ""),
        "kocks.tesr": write_tesr(tmp_path / "kocks.tesr", cells, "euler-kocks", [[0, 0, 0]]).read_text(),
        "short.tesr": write_tesr(tmp_path / "short.tesr", cells, "e", [[0, 0, 0]]).read_text().replace(
            "   1 1 1 1 1 1 1 1", "   1 1 1"),
        "void.tesr": write_tesr(tmp_path / "void.tesr", cells * 0, "e", [[0, 0, 0]]).read_text(),
        "notesr.tesr": "hello",
    }
    messages = {"noori.tesr": "missing field '**cell *ori'", "kocks.tesr": "'euler-kocks' is not supported",
                "short.tesr": "fewer than the 8 voxel values", "void.tesr": "no void voxel 0",
                "notesr.tesr": "not a Neper raster tessellation"}
    for name, text in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(MicrostructureFileError) as exc:
            rve.read_microstructure(tmp_path / name, CU)
        assert messages[name] in str(exc.value) and name in str(exc.value) and "\n" not in str(exc.value)


def test_huge_tesr_is_refused_before_its_data(tmp_path):
    text = write_tesr(tmp_path / "b.tesr", np.ones((2, 2, 2), int), "e", [[0, 0, 0]]).read_text()
    (tmp_path / "b.tesr").write_text(text.replace("   2 2 2\n", "   5000 5000 5000\n", 1))
    with pytest.raises(ImageTooLargeError, match="\\*\\*data"):
        read_neper(tmp_path / "b.tesr", CU)

"""``rve._vti``: VTK image data read without VTK, checked against files VTK itself writes."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from rve._vti import MicrostructureFileError, read_vti, write_vti

vtk = pytest.importorskip("vtk")
pv = pytest.importorskip("pyvista")

RNG = np.random.default_rng(0)
MATERIAL = RNG.integers(0, 50, (5, 4, 3)).astype(np.int32)
EULER = RNG.random((5, 4, 3, 3))


def _vtk_write(path, mode, encode, compressor, header):
    grid = pv.ImageData(dimensions=(6, 5, 4), spacing=(0.5, 0.25, 2.0))
    grid.cell_data["material"] = MATERIAL.ravel(order="F")  # VTK cells: x fastest
    grid.cell_data["euler"] = EULER.reshape(-1, 3, order="F")
    w = vtk.vtkXMLImageDataWriter()
    w.SetInputData(grid)
    w.SetFileName(str(path))
    getattr(w, f"SetDataModeTo{mode}")()
    w.SetEncodeAppendedData(encode)
    getattr(w, f"SetCompressorTypeTo{compressor}")()
    getattr(w, f"SetHeaderTypeToUInt{header}")()
    w.Write()


CASES = list(itertools.product(("Ascii", "Binary", "Appended"), (0, 1), ("None", "ZLib", "LZMA"), (32, 64)))


@pytest.mark.parametrize("mode,encode,compressor,header", CASES)
def test_every_vtk_encoding_is_read(mode, encode, compressor, header, tmp_path):
    _vtk_write(tmp_path / "a.vti", mode, encode, compressor, header)
    img = read_vti(tmp_path / "a.vti")
    assert img.cells == (5, 4, 3) and np.allclose(img.spacing, [0.5, 0.25, 2.0], rtol=0, atol=0)
    assert np.array_equal(img.read("material"), MATERIAL)
    assert np.array_equal(img.read("euler"), EULER)


def test_written_file_is_read_by_vtk(tmp_path):
    write_vti(tmp_path / "b.vti", {"material": MATERIAL, "euler": EULER}, spacing=(0.5, 0.25, 2.0))
    grid = pv.read(tmp_path / "b.vti")
    assert grid.dimensions == (6, 5, 4) and grid.spacing == (0.5, 0.25, 2.0)
    assert np.array_equal(np.asarray(grid.cell_data["material"]), MATERIAL.ravel(order="F"))
    assert np.array_equal(np.asarray(grid.cell_data["euler"]), EULER.reshape(-1, 3, order="F"))


@pytest.mark.parametrize("text,match", [
    ("not xml at all", "not a readable VTK XML file"),
    ('<VTKFile type="PolyData"></VTKFile>', "of type 'ImageData' is expected"),
    ('<VTKFile type="ImageData"><ImageData WholeExtent="0 1 0 1" /></VTKFile>', "WholeExtent"),
    ('<VTKFile type="ImageData"><ImageData WholeExtent="0 1 0 1 0 1"><Piece><CellData>'
     '<DataArray type="Int32" Name="material" format="ascii">1 2</DataArray></CellData></Piece></ImageData>'
     '</VTKFile>', "holds 2 values"),
])
def test_bad_vti_files_give_one_line(text, match, tmp_path):
    (tmp_path / "c.vti").write_text(text)
    with pytest.raises(MicrostructureFileError, match=match) as exc:
        read_vti(tmp_path / "c.vti").read("material")
    assert "\n" not in str(exc.value) and "c.vti" in str(exc.value)

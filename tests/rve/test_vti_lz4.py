"""LZ4-compressed DAMASK geometries (``compressor="vtkLZ4DataCompressor"``) read by ``rve.io.read_damask``.

The writer here builds VTK's compressed block layout by hand (``[n_blocks, block_size,
last_block_size, compressed sizes...]`` then the raw LZ4 blocks, ``lz4.block.compress(...,
store_size=False)`` as VTK's ``vtkLZ4DataCompressor`` writes them), with small blocks so that a
file has several blocks and a short last one, in the raw appended and the inline base64 encodings.
"""

from __future__ import annotations

import base64
import sys

import numpy as np
import pytest

import rve
from rve.io import MicrostructureFileError, read_damask

lz4_block = pytest.importorskip("lz4.block")

CU = rve.material("Cu")


def _compressed(body: bytes, header: str, block: int) -> tuple[bytes, bytes]:
    chunks = [body[i:i + block] for i in range(0, len(body), block)]
    comp = [lz4_block.compress(c, store_size=False) for c in chunks]
    last = len(chunks[-1]) if len(chunks[-1]) < block else 0
    head = np.array([len(chunks), block, last] + [len(c) for c in comp], dtype=header).tobytes()
    return head, b"".join(comp)


def write_lz4_vti(path, material, spacing, *, encoding="raw", header="<u4", block=100):
    """A VTK image data file with the int32 cell array 'material' (x fastest), LZ4 compressed."""
    nx, ny, nz = material.shape
    body = np.ascontiguousarray(np.moveaxis(material, (0, 1, 2), (2, 1, 0))).astype("<i4").tobytes()
    head, data = _compressed(body, header, block)
    htype = "UInt32" if header == "<u4" else "UInt64"
    ext = f"0 {nx} 0 {ny} 0 {nz}"
    sp = " ".join(repr(float(v)) for v in spacing)
    top = (f'<?xml version="1.0"?>\n<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian" '
           f'header_type="{htype}" compressor="vtkLZ4DataCompressor">\n'
           f'<ImageData WholeExtent="{ext}" Origin="0 0 0" Spacing="{sp}">\n<Piece Extent="{ext}"><CellData>\n')
    if encoding == "base64":
        text = base64.b64encode(head).decode() + base64.b64encode(data).decode()
        xml = top + f'<DataArray type="Int32" Name="material" format="binary">{text}</DataArray>\n' \
                    '</CellData></Piece></ImageData></VTKFile>\n'
        path.write_text(xml)
        return path
    xml = top + '<DataArray type="Int32" Name="material" format="appended" offset="0"/>\n' \
                '</CellData></Piece></ImageData>\n<AppendedData encoding="raw">\n_'
    path.write_bytes(xml.encode() + head + data + b"\n</AppendedData>\n</VTKFile>\n")
    return path


@pytest.fixture(scope="module")
def label_scene():
    poly = rve.polycrystal(5, CU, seed=3)
    return rve.polycrystal_from_labels(poly.label_image(9), poly.angles, CU, voxel_size=poly.box / 9)


@pytest.mark.parametrize(("encoding", "header"), [("raw", "<u4"), ("raw", "<u8"), ("base64", "<u4"),
                                                  ("base64", "<u8")])
def test_lz4_geometry_round_trip_gives_the_same_labels_and_orientations(label_scene, tmp_path, encoding, header):
    geom, _ = rve.write_damask(label_scene, tmp_path)  # material.yaml and a zlib-free geometry
    write_lz4_vti(geom, label_scene.labels, label_scene.voxel_size, encoding=encoding, header=header)
    assert b"vtkLZ4DataCompressor" in geom.read_bytes()
    back = read_damask(geom)
    assert np.array_equal(back.labels, label_scene.labels)
    assert np.abs(back.rotations - label_scene.rotations).max() <= 1e-12
    assert np.allclose(back.box, label_scene.box, rtol=1e-15, atol=0)


def test_a_full_last_block_and_one_block_are_read(label_scene, tmp_path):
    geom, _ = rve.write_damask(label_scene, tmp_path)
    n = label_scene.labels.size * 4
    for block in (n, n // 9, 2 * n):  # one full block; 9 full blocks (last_block_size 0); one short block
        write_lz4_vti(geom, label_scene.labels, label_scene.voxel_size, block=block)
        assert np.array_equal(read_damask(geom).labels, label_scene.labels), block


def test_corrupt_lz4_block_and_missing_package_are_one_line_naming_the_file(label_scene, tmp_path, monkeypatch):
    geom, _ = rve.write_damask(label_scene, tmp_path)
    write_lz4_vti(geom, label_scene.labels, label_scene.voxel_size)
    raw = bytearray(geom.read_bytes())
    start = raw.index(b"_", raw.index(b"<AppendedData")) + 1
    raw[start + 60:start + 90] = b"\xff" * 30  # inside the first LZ4 block
    bad = tmp_path / "bad.vti"
    bad.write_bytes(bytes(raw))
    with pytest.raises(MicrostructureFileError, match="bad.vti: a vtkLZ4DataCompressor block does not decompress") \
            as exc:
        read_damask(bad, material=tmp_path / "material.yaml")
    assert "\n" not in str(exc.value)
    monkeypatch.setitem(sys.modules, "lz4", None)  # `import lz4.block` now raises ImportError
    monkeypatch.setitem(sys.modules, "lz4.block", None)
    with pytest.raises(MicrostructureFileError, match=r"geometry.vti: compressor 'vtkLZ4DataCompressor' needs the "
                                                      r"Python package 'lz4' \(pip install lz4\)"):
        read_damask(geom)

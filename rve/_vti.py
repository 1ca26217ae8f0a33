"""VTK XML image data (``.vti``) cell arrays, read and written without VTK.

Supported as VTK writes them: ``format="ascii"``, ``"binary"`` (inline base64) and ``"appended"``
(``encoding="raw"`` or ``"base64"``), uncompressed or with ``compressor="vtkZLibDataCompressor"``,
``"vtkLZMADataCompressor"`` or ``"vtkLZ4DataCompressor"`` (raw LZ4 blocks, through the ``lz4``
package, a dependency of vcpm), ``header_type`` UInt32 or UInt64, either byte order. Base64 blocks
are decoded as VTK encodes them: the header and the data as two base64 streams (one stream for
uncompressed inline data is accepted too).

A binary block is ``[header][data]``: uncompressed, the header is one integer (the byte count);
compressed, it is ``[n_blocks, block_size, last_block_size, compressed sizes...]`` followed by the
zlib (xz, LZ4) streams of the blocks; each block holds ``block_size`` bytes uncompressed, the last
``last_block_size`` (0: a full block), which LZ4's raw blocks need to be decoded. Cells are
ordered x fastest (VTK order): cell ``(i, j, k)`` is number ``i + nx (j + ny k)``;
``VtiImage.read`` returns arrays indexed ``[i, j, k]``.
"""

from __future__ import annotations

import base64
import lzma
import math
import re
import xml.etree.ElementTree as ET
import zlib

import numpy as np

from .errors import InputError

__all__ = ["MicrostructureFileError", "VtiImage", "read_vti", "write_vti"]

_TYPES = {"Int8": "i1", "UInt8": "u1", "Int16": "i2", "UInt16": "u2", "Int32": "i4", "UInt32": "u4",
          "Int64": "i8", "UInt64": "u8", "Float32": "f4", "Float64": "f8"}
_NAMES = {np.dtype(v).str[1:]: k for k, v in _TYPES.items()}


class MicrostructureFileError(InputError):
    """A microstructure file is missing a dataset or key, or holds values of the wrong kind (the
    message, one line, names the file and what is wrong). Raised by every reader of ``rve.io``."""



class VtiImage:
    """Header and lazy cell arrays of a ``.vti`` file (``cells``, ``spacing``, ``origin``, ``names``)."""

    def __init__(self, path, root, data: bytes | None, encoding: str | None):
        self.path = str(path)
        self._root, self._data, self._encoding = root, data, encoding
        self.byte_order = "<" if root.get("byte_order", "LittleEndian") == "LittleEndian" else ">"
        self.header = np.dtype(self.byte_order + ("u8" if root.get("header_type") == "UInt64" else "u4"))
        self.compressor = root.get("compressor")
        img = root.find("ImageData")
        if img is None:
            raise MicrostructureFileError(f"{self.path}: no <ImageData> element (is it a VTK image data file?).")
        ext = _floats(img.get("WholeExtent"), 6, self.path, "WholeExtent")
        self.cells = tuple(int(ext[2 * a + 1] - ext[2 * a]) for a in range(3))
        self.spacing = _floats(img.get("Spacing", "1 1 1"), 3, self.path, "Spacing")
        self.origin = _floats(img.get("Origin", "0 0 0"), 3, self.path, "Origin")
        cd = img.find("Piece/CellData")
        self._arrays = {} if cd is None else {a.get("Name"): a for a in cd.findall("DataArray")}

    @property
    def names(self) -> list:
        return sorted(k for k in self._arrays if k is not None)

    def element(self, name: str):
        if name not in self._arrays:
            raise MicrostructureFileError(f"{self.path}: missing cell array '{name}' (cell arrays: {self.names}).")
        return self._arrays[name]

    def read(self, name: str) -> np.ndarray:
        """Cell array ``name`` as an array indexed ``[i, j, k]`` (a trailing axis for several components)."""
        el = self.element(name)
        typ = el.get("type")
        if typ not in _TYPES:
            raise MicrostructureFileError(f"{self.path}: cell array '{name}' has type {typ!r}; expected one of "
                                          f"{sorted(_TYPES)}.")
        dtype = np.dtype(self.byte_order + _TYPES[typ])
        ncomp = int(el.get("NumberOfComponents", "1"))
        n = math.prod(self.cells) * ncomp
        fmt = el.get("format", "ascii")
        if fmt == "ascii":
            flat = np.array((el.text or "").split(), dtype=dtype)
        elif fmt == "binary":
            flat = self._decode(_b64_block((el.text or "").strip(), self.header, self.compressor), dtype)
        elif fmt == "appended":
            flat = self._decode(self._appended(int(el.get("offset", "0"))), dtype)
        else:
            raise MicrostructureFileError(f"{self.path}: cell array '{name}' has format {fmt!r}; expected ascii, "
                                          "binary or appended.")
        if flat.size != n:
            raise MicrostructureFileError(f"{self.path}: cell array '{name}' holds {flat.size} values; the extent "
                           f"{self.cells} with {ncomp} component(s) needs {n}.")
        shape = self.cells[::-1] + ((ncomp,) if ncomp > 1 else ())
        out = flat.reshape(shape)
        return np.ascontiguousarray(np.moveaxis(out, (0, 1, 2), (2, 1, 0)))

    def _decode(self, raw: bytes, dtype) -> np.ndarray:
        flat = np.frombuffer(_inflate(raw, self.header, self.compressor, self.path), dtype=dtype)
        return flat.astype(dtype.newbyteorder("="))

    def _appended(self, offset: int) -> bytes:
        if self._data is None:
            raise MicrostructureFileError(f"{self.path}: an appended cell array but no <AppendedData> section.")
        if self._encoding == "raw":
            return _raw_block(self._data, offset, self.header, self.compressor, self.path)
        return _b64_block(self._data[offset:].decode("ascii").split("<")[0].strip(), self.header, self.compressor)


def _floats(text, n: int, path: str, what: str) -> np.ndarray:
    try:
        v = np.array(str(text).split(), dtype=float)
    except ValueError:
        v = np.zeros(0)
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise MicrostructureFileError(f"{path}: attribute {what}={text!r} must be {n} finite numbers.")
    return v


def _raw_block(data: bytes, offset: int, header: np.dtype, compressor, path: str) -> bytes:
    hs = header.itemsize
    first = np.frombuffer(data[offset:offset + hs], dtype=header)
    if first.size != 1:
        raise MicrostructureFileError(f"{path}: appended data ends before the block at offset {offset}.")
    if compressor is None:
        return data[offset:offset + hs + int(first[0])]
    nb = int(first[0])
    head = np.frombuffer(data[offset:offset + (3 + nb) * hs], dtype=header)
    return data[offset:offset + (3 + nb) * hs + int(head[3:].sum())]


def _b64_block(text: str, header: np.dtype, compressor) -> bytes:
    """[header][data] bytes of a base64 block (header and data encoded as two streams, as VTK does)."""
    hs = header.itemsize
    if compressor is None:
        cut = 4 * math.ceil(hs / 3)
        if len(text) > cut and text[cut - 1] == "=":  # the header is its own stream
            return base64.b64decode(text[:cut]) + base64.b64decode(text[cut:])
        return base64.b64decode(text)
    nb = int(np.frombuffer(base64.b64decode(text[:4 * math.ceil(hs / 3)])[:hs], dtype=header)[0])
    cut = 4 * math.ceil((3 + nb) * hs / 3)
    return base64.b64decode(text[:cut]) + base64.b64decode(text[cut:])


def _lz4_block(path: str):
    """``decompress(block, n)`` of raw LZ4 blocks (the ``lz4`` package, a dependency of vcpm), or a one-line
    error naming it when it is not installed."""
    try:
        import lz4.block
    except ImportError:
        raise MicrostructureFileError(f"{path}: compressor 'vtkLZ4DataCompressor' needs the Python package 'lz4' "
                                      "(pip install lz4), or re-save the file with zlib compression or none.") from None

    def decompress(block: bytes, n: int) -> bytes:
        try:
            return lz4.block.decompress(block, uncompressed_size=n)
        except lz4.block.LZ4BlockError as exc:
            raise ValueError(str(exc)) from None

    return decompress


def _codec(compressor, path: str):
    """``decompress(block, uncompressed_size)`` of a VTK compressor."""
    if compressor == "vtkZLibDataCompressor":
        return lambda b, n: zlib.decompress(b)
    if compressor == "vtkLZMADataCompressor":
        return lambda b, n: lzma.decompress(b)
    if compressor == "vtkLZ4DataCompressor":  # raw LZ4 blocks (no frame): their sizes come from the header
        return _lz4_block(path)
    raise MicrostructureFileError(f"{path}: compressor {compressor!r} is not supported (zlib, LZMA and LZ4 are); "
                                  "re-save the file with zlib compression or none.")


def _inflate(raw: bytes, header: np.dtype, compressor, path: str) -> bytes:
    hs = header.itemsize
    if compressor is None:
        n = int(np.frombuffer(raw[:hs], dtype=header)[0])
        return raw[hs:hs + n]
    decompress = _codec(compressor, path)
    nb, block, last = (int(v) for v in np.frombuffer(raw[:3 * hs], dtype=header))
    sizes = np.frombuffer(raw[3 * hs:(3 + nb) * hs], dtype=header).astype(np.int64)
    full = [block] * nb
    if nb and last:  # a last block of 0 bytes means a full one
        full[-1] = last
    pos = (3 + nb) * hs
    out = []
    for s, n in zip(sizes, full):
        try:
            out.append(decompress(raw[pos:pos + int(s)], n))
        except (zlib.error, lzma.LZMAError, ValueError) as exc:
            raise MicrostructureFileError(f"{path}: a {compressor} block does not decompress ({exc}).") from None
        pos += int(s)
    return b"".join(out)


def read_vti(path) -> VtiImage:
    """Parse the header of ``path``; cell arrays are decoded by ``VtiImage.read(name)`` on demand."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise MicrostructureFileError(f"{path}: cannot be read ({exc.strerror}).") from None
    data = encoding = None
    cut = raw.find(b"<AppendedData")
    xml = raw
    if cut >= 0:
        tag_end = raw.find(b">", cut)
        m = re.search(rb'encoding\s*=\s*"(\w+)"', raw[cut:tag_end])
        encoding = m.group(1).decode() if m else "raw"
        start = raw.find(b"_", tag_end) + 1
        data = raw[start:]
        xml = raw[:cut] + b"</VTKFile>"
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise MicrostructureFileError(f"{path}: not a readable VTK XML file ({exc}).") from None
    if root.tag != "VTKFile" or root.get("type") != "ImageData":
        raise MicrostructureFileError(f"{path}: a VTKFile of type 'ImageData' is expected; got <{root.tag} "
                       f"type={root.get('type')!r}>.")
    return VtiImage(path, root, data, encoding)


def write_vti(path, arrays: dict, spacing, origin=(0.0, 0.0, 0.0)) -> None:
    """Write 3D cell ``arrays`` (name -> array indexed ``[i, j, k]``) as inline base64 binary, UInt64 headers."""
    shape = next(iter(arrays.values())).shape[:3]
    parts = []
    for name, a in arrays.items():
        a = np.asarray(a)
        if a.shape[:3] != shape:
            raise InputError(f"cell array {name!r} has shape {a.shape}; expected {shape}.")
        ncomp = 1 if a.ndim == 3 else a.shape[3]
        flat = np.ascontiguousarray(np.moveaxis(a, (0, 1, 2), (2, 1, 0))).astype(a.dtype.newbyteorder("<"))
        body = flat.tobytes()
        text = base64.b64encode(np.array([len(body)], "<u8").tobytes()).decode() + base64.b64encode(body).decode()
        parts.append(f'        <DataArray type="{_NAMES[a.dtype.str[1:]]}" Name="{name}" NumberOfComponents="{ncomp}" '
                     f'format="binary">\n          {text}\n        </DataArray>')
    ext = " ".join(f"0 {int(n)}" for n in shape)
    sp = " ".join(repr(float(s)) for s in spacing)
    og = " ".join(repr(float(s)) for s in origin)
    body = "\n".join(parts)
    text = (
        '<?xml version="1.0"?>\n'
        '<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian" header_type="UInt64">\n'
        f'  <ImageData WholeExtent="{ext}" Origin="{og}" Spacing="{sp}" Direction="1 0 0 0 1 0 0 0 1">\n'
        f'    <Piece Extent="{ext}">\n      <PointData>\n      </PointData>\n      <CellData>\n{body}\n'
        '      </CellData>\n    </Piece>\n  </ImageData>\n</VTKFile>\n'
    )
    with open(path, "w") as fh:
        fh.write(text)

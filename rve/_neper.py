"""Neper raster tessellations (``.tesr``, format 2.0-2.2): the voxel cells and the cell orientations.

Read as Neper (``neut_tesr_fscanf``, checked against the Neper source of 2026-05) reads them:

* ``**general``: dimension, voxel counts, voxel sizes; ``**cell``: cell count, ``*id``, ``*ori``
  (``*seed``, ``*crysym``, ... are skipped); ``**data``: one cell number per voxel, x fastest
  (then y, then z), numbered 1..n (0 is a void), as ``ascii``, ``binary8``, ``binary16[_big]`` or
  ``binary32[_big]``, in the file or in a ``*file <name>`` beside it.
* Orientations (``*ori``): the descriptor and one row per cell. ``euler-bunge`` (degrees),
  ``euler-kocks``/``euler-roe`` are refused (not needed here), ``quaternion``, ``rotmat``,
  ``rodrigues`` and ``axis-angle`` (angle in degrees). A descriptor without a convention is
  ``passive`` (Neper 4); files of format 2.0 and 2.1 had the two conventions named the other way
  round, so an explicit ``active``/``passive`` in them is swapped (as Neper's
  ``neut_ori_des_fixconvention`` does).
* Neper's passive quaternion is DAMASK's (``q = (q0, q1, q2, q3)``, Neper's ``ol_e_q`` is
  Rowenhorst's eu2qu with P = -1) and its passive ``rotmat`` is the Bunge matrix ``g``; so, with
  vcpm's crystal -> sample ``R``: passive Bunge angles are vcpm's angles, ``R = g.T`` and
  ``R = Rotation.from_quat(q, scalar_first=True)``. An ``active`` descriptor gives the inverse.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ._memory import check_image_memory
from ._vti import MicrostructureFileError

__all__ = ["read_tesr"]

_BINARY = {"binary8": "u1", "binary16": "<i2", "binary16_big": ">i2", "binary32": "<i4", "binary32_big": ">i4"}
_ORI_SIZE = {"euler-bunge": 3, "quaternion": 4, "rotmat": 9, "rodrigues": 3, "axis-angle": 4}
_SHORT = {"e": "euler-bunge", "q": "quaternion", "g": "rotmat", "R": "rodrigues", "rtheta": "axis-angle"}


class _Tokens:
    def __init__(self, text: str, path: str):
        self.t, self.i, self.path = text.split(), 0, path

    def next(self, what: str) -> str:
        if self.i >= len(self.t):
            raise MicrostructureFileError(f"{self.path}: ends before {what}.")
        self.i += 1
        return self.t[self.i - 1]

    def numbers(self, n: int, what: str, kind=float) -> list:
        try:
            return [kind(self.next(what)) for _ in range(n)]
        except ValueError:
            raise MicrostructureFileError(f"{self.path}: {what} must be {n} numbers.") from None

    def peek(self) -> str:
        return self.t[self.i] if self.i < len(self.t) else ""


def _rotations(des: str, rows: np.ndarray, version: str, path: str) -> np.ndarray:
    """Crystal -> sample matrices (n, 3, 3) of the ``*ori`` rows (module docstring)."""
    name, _, conv = des.partition(":")
    name = _SHORT.get(name, name)
    if conv and version in ("2.0", "2.1"):
        conv = {"active": "passive", "passive": "active"}.get(conv, conv)
    conv = conv or "passive"
    if name == "euler-bunge":
        R = Rotation.from_euler("ZXZ", np.radians(rows)).as_matrix()
    elif name == "quaternion":
        norm = np.linalg.norm(rows, axis=1)
        if np.any(np.abs(norm - 1.0) > 1e-6):
            raise MicrostructureFileError(f"{path}: *ori quaternions must have unit length.")
        R = Rotation.from_quat(rows / norm[:, None], scalar_first=True).as_matrix()
    elif name == "rotmat":
        g = rows.reshape(-1, 3, 3)
        if np.abs(g @ np.swapaxes(g, 1, 2) - np.eye(3)).max() > 1e-6 or np.any(np.linalg.det(g) < 0):
            raise MicrostructureFileError(f"{path}: *ori rotmat rows must be proper rotation matrices.")
        R = np.swapaxes(g, 1, 2)
    elif name == "rodrigues":
        R = Rotation.from_quat(np.column_stack([np.ones(len(rows)), rows]), scalar_first=True).as_matrix()
    else:  # axis-angle, angle in degrees
        axis = rows[:, :3] / np.linalg.norm(rows[:, :3], axis=1)[:, None]
        R = Rotation.from_rotvec(axis * np.radians(rows[:, 3:4])).as_matrix()
    return np.swapaxes(R, 1, 2) if conv == "active" else R


def _cell_section(tok: _Tokens, version: str, path: str):
    """(cell count, rotations (n, 3, 3) or None) of ``**cell``; stops at the next ``**`` field."""
    n = int(tok.numbers(1, "the cell count", int)[0]) if not tok.peek().startswith("*") else None
    R = None
    while tok.peek() and not tok.peek().startswith("**"):
        key = tok.next("a cell field")
        if key == "*ori":
            des = tok.next("the orientation descriptor")
            name = _SHORT.get(des.partition(":")[0], des.partition(":")[0])
            if name not in _ORI_SIZE or des.partition(":")[2] not in ("", "active", "passive"):
                raise MicrostructureFileError(f"{path}: orientation descriptor {des!r} is not supported; vcpm reads "
                                              f"{sorted(_ORI_SIZE)} (with :active or :passive).")
            if n is None:
                raise MicrostructureFileError(f"{path}: *ori needs the cell count of **cell.")
            rows = np.array(tok.numbers(n * _ORI_SIZE[name], "the *ori rows"), dtype=float).reshape(n, -1)
            if not np.all(np.isfinite(rows)):
                raise MicrostructureFileError(f"{path}: *ori rows must be finite numbers.")
            if name == "axis-angle" and np.any(np.linalg.norm(rows[:, :3], axis=1) == 0):
                raise MicrostructureFileError(f"{path}: *ori axis-angle rows need a non-zero axis.")
            R = _rotations(des, rows, version, path)
        elif key == "*crysym":
            tok.next("the crystal symmetry")
        elif key.startswith("*"):
            while tok.peek() and not tok.peek().startswith("*"):
                tok.next(key)
        else:
            raise MicrostructureFileError(f"{path}: unexpected {key!r} in **cell.")
    return n, R


def _voxels(raw: bytes, start: int, fmt: str, size: tuple, p: Path, max_memory) -> np.ndarray:
    """Cell numbers of the voxels (x fastest), from the file after ``**data <format>`` or a ``*file``."""
    n = check_image_memory(size, f"{p}: **data", max_memory)
    rest = raw[start:]
    m = re.match(rb"\s*\*file\s+(\S+)", rest)
    if m:
        src = p.parent / m.group(1).decode()
        if not src.is_file():
            raise MicrostructureFileError(f"{p}: missing data file {src.name!r} (**data *file).")
        rest = src.read_bytes()
    elif fmt != "ascii":
        rest = rest[1:] if rest[:1] in (b"\n", b" ") else rest
    if fmt == "ascii":
        text = rest.decode("ascii", "replace").split("**oridata")[0].split("***end")[0].split()
        vals = np.array(text[:n], dtype=np.int64) if len(text) >= n and all(v.lstrip("-").isdigit()
                                                                           for v in text[:n]) else None
    elif fmt in _BINARY:
        width = np.dtype(_BINARY[fmt]).itemsize
        vals = np.frombuffer(rest[:n * width], dtype=_BINARY[fmt]).astype(np.int64) if len(rest) >= n * width else None
    else:
        raise MicrostructureFileError(f"{p}: **data format {fmt!r} is not one of ascii, {', '.join(_BINARY)}.")
    if vals is None or vals.size != n:
        raise MicrostructureFileError(f"{p}: **data holds fewer than the {n} voxel values of the size {list(size)}.")
    return vals.reshape(tuple(reversed(size))).transpose()


def read_tesr(path: Path, max_memory) -> tuple:
    """(cell number image [i, j(, k)] with cells 1..n, rotations (n, 3, 3), voxel sizes) of a ``.tesr``."""
    raw = path.read_bytes()
    cut = raw.find(b"**data")
    if not raw.lstrip().startswith(b"***tesr") or cut < 0:
        raise MicrostructureFileError(f"{path}: not a Neper raster tessellation (***tesr ... **data).")
    tok = _Tokens(raw[:cut].decode("ascii", "replace"), str(path))
    tok.next("***tesr")
    if tok.next("**format") != "**format":
        raise MicrostructureFileError(f"{path}: missing field '**format'.")
    version = tok.next("the format version")
    fmt = tok.next("the data format") if version == "2.0" else None
    if tok.next("**general") != "**general":
        raise MicrostructureFileError(f"{path}: missing field '**general'.")
    dim = int(tok.numbers(1, "the dimension", int)[0])
    if dim not in (2, 3):
        raise MicrostructureFileError(f"{path}: dimension {dim} is not 2 or 3.")
    size = tuple(tok.numbers(dim, "the voxel counts", int))
    vsize = np.array(tok.numbers(dim, "the voxel sizes"), dtype=float)
    n_cells, R = None, None
    while tok.peek():
        key = tok.next("a field")
        if key == "**cell":
            n_cells, R = _cell_section(tok, version, str(path))
        elif key not in ("*origin", "*hasvoid") and not _is_number(key):
            raise MicrostructureFileError(f"{path}: unexpected {key!r} before **data.")
    if R is None:
        raise MicrostructureFileError(f"{path}: missing field '**cell *ori' (the cell orientations).")
    after = raw[cut + len(b"**data"):]
    if fmt is None:
        m = re.match(rb"\s*(\S+)", after)
        fmt = m.group(1).decode() if m else ""
        after_start = cut + len(b"**data") + (m.end() if m else 0)
    else:
        after_start = cut + len(b"**data")
    if min(size) < 1:
        raise MicrostructureFileError(f"{path}: voxel counts {list(size)} must be >= 1.")
    cells = _voxels(raw, after_start, fmt, size, path, max_memory)
    return cells, R, n_cells, vsize


def _is_number(s: str) -> bool:
    try:
        return math.isfinite(float(s))
    except ValueError:
        return False

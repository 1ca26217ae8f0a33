"""Distinct rows of per-bond data: the type tables the kernels read instead of per-bond copies.

A lattice has few distinct bond directions and parameter sets (bcc with 3 shells: 13 directions,
9 parameter sets), so a kernel that reads ``table[type[b]]`` instead of ``data[b]`` streams 2 bytes
per bond instead of 8 per value, the same values bit for bit (``solvers.dynamics``, the Hessian
product of ``lattice.energy``, the fine AMG level of ``solvers.grain_preconditioner``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["distinct_rows", "index_dtype"]


def index_dtype(count: int):
    """The smallest unsigned type that numbers ``count`` things (uint16 or uint32)."""
    return np.uint16 if count < 2**16 else np.uint32


def distinct_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(type, table)``: the distinct rows of ``rows`` (k, c) bit for bit, numbered by first use, so
    that ``table[type]`` equals ``rows`` bit for bit; ``type`` is uint16 below 65,536 rows, else uint32."""
    rows = np.ascontiguousarray(rows, dtype=np.float64)
    if not rows.size:
        return np.zeros(rows.shape[0], dtype=np.uint16), np.zeros((1, rows.shape[1]))
    bits = rows.view(np.uint64)
    h = np.zeros(rows.shape[0], dtype=np.uint64)
    with np.errstate(over="ignore"):
        for col in bits.T:  # a hash of the bits, checked below
            h = (h ^ col) * np.uint64(0x100000001B3) + (h >> np.uint64(29))
    _, first, back = np.unique(h, return_index=True, return_inverse=True)
    back = back.ravel()
    if not np.array_equal(bits, bits[first[back]]):  # a collision: sort the rows themselves
        key = rows.view(np.dtype((np.void, 8 * rows.shape[1]))).ravel()
        _, first, back = np.unique(key, return_index=True, return_inverse=True)
        back = back.ravel()
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    return rank[back].astype(index_dtype(order.size)), rows[first[order]]

"""The memory guard of the image constructors and the file readers: estimate, then refuse before reading.

``rve`` is the bottom layer, so the guard of the lattice builds (``lattice.memory``) cannot be
imported here; this module holds the part both need (the available memory) and the image check.
Sizes are computed with Python integers, so absurd dimensions (``10**9`` voxels per axis) cannot
overflow.
"""

from __future__ import annotations

import math
import numbers
import os

from .errors import InputError

__all__ = ["ImageTooLargeError", "available_memory", "check_image_memory", "BYTES_PER_VOXEL"]

#: Peak bytes per voxel of ``polycrystal_from_labels``: the int64 labels and their copies, the voxel
#: centres of the grain seeds (3 float64) and the voxel graph of the connectivity check (three
#: int32 face pairs and their sparse matrix).
BYTES_PER_VOXEL = 160


class ImageTooLargeError(InputError):
    """A voxel image (or the file holding it) would not fit in memory."""


def available_memory() -> int:
    """Available memory in bytes (``MemAvailable`` of ``/proc/meminfo``; physical memory elsewhere)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:  # pragma: no cover - non-Linux
        pass
    return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))  # pragma: no cover


def _limit(max_memory) -> float:
    if max_memory is None:
        return float(available_memory())
    if isinstance(max_memory, bool) or not isinstance(max_memory, numbers.Real) or not math.isfinite(max_memory) \
            or max_memory <= 0:
        raise InputError(f"`max_memory` must be None (the available memory) or a positive number of bytes; "
                         f"got {max_memory!r}.")
    return float(max_memory)


def check_image_memory(shape, what: str, max_memory=None, bytes_per_voxel: int = BYTES_PER_VOXEL) -> int:
    """Refuse an image of ``shape`` voxels whose processing needs more than ``max_memory`` bytes.

    Returns the number of voxels. ``what`` names the image in the message (e.g. the file and
    dataset).
    """
    n = math.prod(int(s) for s in shape)
    need = n * int(bytes_per_voxel)
    limit = _limit(max_memory)
    if need > limit:
        raise ImageTooLargeError(
            f"{what} has {n:,} voxels {tuple(int(s) for s in shape)} and needs about {need / 2**30:,.2f} GiB, more "
            f"than the {limit / 2**30:.2f} GiB available; crop or coarsen the image, or raise `max_memory`."
        )
    return n

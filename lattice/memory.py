"""The memory guard of every build: estimate first, refuse before any heavy work.

Estimates are computed with Python integers (no int64 overflow for absurd resolutions such as
``cells = 10**9``) and compared with the available memory (``/proc/meminfo``) or a limit.
"""

from __future__ import annotations

import math
import numbers

from rve._memory import available_memory  # the one probe of the available memory (rve's image guard uses it too)
from rve.errors import InputError

from .structures import get_structure

__all__ = ["ModelTooLargeError", "estimate_memory", "estimate_grain_memory", "check_memory"]


class ModelTooLargeError(InputError):
    """The requested model would not fit in memory."""


def _limit(max_memory) -> int | float:
    if max_memory is None:
        return available_memory()
    if isinstance(max_memory, bool) or not isinstance(max_memory, numbers.Real) or not math.isfinite(max_memory) \
            or max_memory <= 0:
        raise InputError(f"`max_memory` must be None (the available memory) or a positive number of bytes; "
                         f"got {max_memory!r}.")
    return float(max_memory)


def check_memory(est: dict, max_memory, what: str) -> None:
    """Refuse a model whose estimate ``est`` (from ``estimate_memory``) exceeds the limit."""
    limit = _limit(max_memory)
    if est["bytes"] > limit:
        raise ModelTooLargeError(
            f"{what} has about {est['particles']:,} particles and {est['bonds']:,} bonds and needs about "
            f"{est['bytes'] / 2**30:,.2f} GiB, more than the {limit / 2**30:.2f} GiB available; lower `cells` "
            "or raise `max_memory`."
        )


def estimate_memory(structure: str, grid, shells: int | None = None, n_rhs: int = 6) -> dict:
    """Estimated peak bytes of building and homogenizing a full lattice on ``grid`` cells.

    Counted: site arrays and bond arrays with their build temporaries, CG work vectors for
    ``n_rhs`` load cases and the FFT preconditioner blocks. Measured against the benchmark to be
    within about 30 % (it undercounts the peak by about 25 %, BENCHMARKS.md).
    """
    st = get_structure(structure, shells)
    cells = math.prod(int(g) for g in grid)
    n = cells * st.n_basis
    m = n * st.n_groups
    d = st.dim
    G = st.n_vcells
    build = n * (8 * d * 4 + 64) + m * (8 * (2 + 2 * d + 5) * 2)
    solve = n * d * 8 * n_rhs * 7 + n * G * 8 * 2 * n_rhs + m * 8 * 2 * n_rhs
    fft = cells * (d * st.n_basis) ** 2 * 16
    return {"particles": n, "bonds": m, "bytes": build + solve + fft}


def estimate_grain_memory(structure: str, box, spacing: float, shells: int | None = None, n_rhs: int = 6) -> dict:
    """Estimated peak bytes of building and homogenizing a per-grain model (no assembled matrix).

    Counted: candidate sites of the fill (about 3 per particle, positions and labels), bond
    arrays with their search temporaries (about 1.2 times the perfect lattice's bonds), the
    incidence lists of the evaluator, and the CG work vectors for ``n_rhs`` load cases.
    """
    st = get_structure(structure, shells)
    d = st.dim
    vol = math.prod(float(b) for b in box)
    n = int(vol / (st.particle_volume * spacing**d))
    m = int(1.2 * n * st.n_groups)
    G = st.n_vcells
    build = 3 * n * (8 * d + 16) + n * 64 + m * (8 * (2 + 2 * d + 6) + 48)
    solve = n * d * 8 * n_rhs * 8 + n * G * 8 * 2 * n_rhs + m * 8 * 4
    return {"particles": n, "bonds": m, "bytes": build + solve}

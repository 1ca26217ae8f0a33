"""Shared pieces of the closed-form estimates: input checks, constraint moduli, isotropic parts.

Hill's constraint moduli of a ball (3D) or disc (2D) in an isotropic reference (K0, G0),

    3D:  K*(G0) = 4 G0 / 3,   zeta(K0, G0) = G0 (9 K0 + 8 G0) / (6 (K0 + 2 G0))
    2D:  K*(G0) = G0,         zeta(K0, G0) = K0 G0 / (K0 + 2 G0),

and the Hashin-Shtrikman-Walpole functional ``[sum_r f_r / (x_r + ref)]^-1 - ref`` are the
building blocks of every family (see ``rve.estimates``). The isotropic parts of one stiffness are
its Voigt projection (the rotation average of ``C``) and its Reuss projection (that of ``S = C^-1``).
"""

from __future__ import annotations

import numbers

import numpy as np

from .. import tensors
from ..errors import ConvergenceError

_FRACTION_ATOL = 1e-9
_SYMMETRY_RTOL = 1e-10


class SelfConsistentError(ConvergenceError):
    """A self-consistent estimate did not converge."""


def _check_dim(dim) -> int:
    if isinstance(dim, bool) or not isinstance(dim, numbers.Integral) or int(dim) not in (2, 3):
        raise ValueError(f"`dim` must be 2 or 3; got {dim!r}.")
    return int(dim)


def _as_stiffness(C, name: str, *, allow_void: bool = False) -> np.ndarray:
    """Coerce a (6, 6) or (3, 3) Voigt stiffness; check finite, symmetric, positive definite.

    With ``allow_void`` the all-zero matrix (a void) is accepted as well.
    """
    try:
        C = np.array(C, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"`{name}` must be a real (6, 6) or (3, 3) Voigt matrix.") from exc
    if C.shape not in ((6, 6), (3, 3)):
        hint = " Use `rve.tensors.voigt_from_tensor()` for full-index input." if C.ndim == 4 else ""
        raise ValueError(f"`{name}` must be a (6, 6) or (3, 3) Voigt matrix; got shape {C.shape}.{hint}")
    if not np.all(np.isfinite(C)):
        raise ValueError(f"`{name}` must contain only finite numbers.")
    scale = np.abs(C).max()
    if scale == 0.0:
        if allow_void:
            return C
        raise ValueError(f"`{name}` must be positive definite; got the zero matrix (a void).")
    asym = np.abs(C - C.T).max()
    if asym > _SYMMETRY_RTOL * scale:
        raise ValueError(f"`{name}` must be symmetric (major symmetry); max |C - C.T| = {asym:.4g} Pa.")
    C = 0.5 * (C + C.T)
    w = np.linalg.eigvalsh(C)
    if w.min() <= 1e-12 * w.max():
        void = " or the zero matrix for a void" if allow_void else ""
        raise ValueError(
            f"`{name}` must be positive definite{void}; its smallest eigenvalue is {w.min():.4g} Pa "
            f"(largest {w.max():.4g} Pa)."
        )
    return C


def _as_stiffness_list(stiffnesses, name: str, *, allow_void: bool = False) -> np.ndarray:
    if isinstance(stiffnesses, np.ndarray) and stiffnesses.ndim == 3:
        items = list(stiffnesses)
    elif isinstance(stiffnesses, (list, tuple)):
        items = list(stiffnesses)
    else:
        raise TypeError(
            f"`{name}` must be a list of Voigt matrices or an (n, 6, 6) / (n, 3, 3) array; "
            f"got {type(stiffnesses).__name__}."
        )
    if not items:
        raise ValueError(f"`{name}` must contain at least one stiffness; got none.")
    Cs = [_as_stiffness(C, f"{name}[{i}]", allow_void=allow_void) for i, C in enumerate(items)]
    shapes = {C.shape for C in Cs}
    if len(shapes) > 1:
        raise ValueError(f"`{name}` must be all (6, 6) or all (3, 3); got shapes {sorted(shapes)}.")
    return np.array(Cs)


def _as_fractions(fractions, n: int, name: str = "fractions") -> np.ndarray:
    """1D non-negative volume fractions of length ``n`` summing to 1 within 1e-9."""
    try:
        f = np.array(fractions, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"`{name}` must be a sequence of real numbers.") from exc
    if f.ndim != 1:
        raise ValueError(f"`{name}` must be one-dimensional; got shape {f.shape}.")
    if f.shape[0] != n:
        raise ValueError(f"`{name}` must have one entry per phase ({n}); got {f.shape[0]}.")
    if not np.all(np.isfinite(f)):
        raise ValueError(f"`{name}` must be finite; got {f.tolist()}.")
    if np.any(f < 0):
        raise ValueError(f"`{name}` must be non-negative; got {f.tolist()}.")
    total = float(f.sum())
    if abs(total - 1.0) > _FRACTION_ATOL:
        raise ValueError(f"`{name}` must sum to 1; got {total:.12g}.")
    return f


def _as_moduli(values, name: str) -> np.ndarray:
    """1D finite non-negative moduli."""
    try:
        x = np.array(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"`{name}` must be a sequence of real numbers (Pa).") from exc
    if x.ndim != 1 or x.shape[0] == 0:
        raise ValueError(f"`{name}` must be a non-empty one-dimensional sequence; got shape {x.shape}.")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"`{name}` must be finite (use a large value for a rigid phase); got {x.tolist()}.")
    if np.any(x < 0):
        raise ValueError(f"`{name}` must be non-negative (Pa); got {x.tolist()}.")
    return x


def _as_phases(K, G, fractions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Phase moduli ``K``, ``G`` (equal lengths) and their volume fractions."""
    K = _as_moduli(K, "K")
    G = _as_moduli(G, "G")
    if G.shape != K.shape:
        raise ValueError(f"`K` and `G` must have the same length; got {K.shape[0]} and {G.shape[0]}.")
    return K, G, _as_fractions(fractions, K.shape[0])


def _as_modulus(value, name: str, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (numbers.Real, np.floating, np.integer)):
        raise TypeError(f"`{name}` must be a real number (Pa); got {type(value).__name__} {value!r}.")
    v = float(value)
    if not np.isfinite(v):
        raise ValueError(f"`{name}` must be finite; got {v}.")
    if positive and v <= 0:
        raise ValueError(f"`{name}` must be > 0 Pa; got {v}.")
    if v < 0:
        raise ValueError(f"`{name}` must be non-negative (Pa); got {v}.")
    return v


def _as_fraction(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (numbers.Real, np.floating, np.integer)):
        raise TypeError(f"`{name}` must be a real number; got {type(value).__name__} {value!r}.")
    v = float(value)
    if not (0.0 <= v <= 1.0):
        raise ValueError(f"`{name}` must lie in [0, 1]; got {v}.")
    return v


def _bulk_constraint(G0, dim: int):
    """Hill's bulk constraint modulus K* of a ball (3D: 4 G0 / 3; 2D: G0)."""
    return 4.0 * G0 / 3.0 if dim == 3 else 1.0 * G0


def _shear_constraint(K0, G0, dim: int):
    """Hill's shear constraint modulus zeta of a ball; 0 when G0 = 0 (the K0, G0 -> 0 limit)."""
    K0 = np.asarray(K0, dtype=float)
    G0 = np.asarray(G0, dtype=float)
    den = K0 + 2.0 * G0
    safe = np.where(den > 0, den, 1.0)
    if dim == 3:
        z = G0 * (9.0 * K0 + 8.0 * G0) / (6.0 * safe)
    else:
        z = K0 * G0 / safe
    z = np.where(den > 0, z, 0.0)
    return float(z) if z.ndim == 0 else z


def _hs_form(x: np.ndarray, f: np.ndarray, ref: float) -> float:
    """``[sum f / (x + ref)]^-1 - ref``, with the limit 0 when a present phase has x + ref = 0."""
    present = f > 0
    den = x[present] + ref
    if np.any(den <= 0):
        return 0.0  # only possible for ref = 0 and a phase with x = 0: a void / zero modulus
    return float(1.0 / np.sum(f[present] / den) - ref)


def stiffness_from_bulk_shear(K: float, G: float, dim: int = 3) -> np.ndarray:
    """Voigt stiffness of an isotropic solid from bulk and shear moduli.

    Parameters
    ----------
    K, G : float
        Bulk and shear modulus [Pa], non-negative (``K = G = 0`` gives the zero matrix of a void).
        In 2D ``K`` is the area bulk modulus ``K2`` (see the module docstring).
    dim : {3, 2}
        3 returns (6, 6), 2 returns the (3, 3) in-plane stiffness.

    Returns
    -------
    C : (6, 6) or (3, 3) float64 ndarray
        ``3D: C = 3K J + 2G (I - J)``, i.e. ``C11 = K + 4G/3``, ``C12 = K - 2G/3``, ``C44 = G``;
        ``2D: C11 = K + G``, ``C12 = K - G``, ``C66 = G``.

    Examples
    --------
    >>> stiffness_from_bulk_shear(2.0, 1.0, dim=2)
    array([[3., 1., 0.],
           [1., 3., 0.],
           [0., 0., 1.]])
    """
    dim = _check_dim(dim)
    K = _as_modulus(K, "K")
    G = _as_modulus(G, "G")
    if dim == 2:
        return np.array([[K + G, K - G, 0.0], [K - G, K + G, 0.0], [0.0, 0.0, G]])
    C = np.zeros((6, 6))
    C[:3, :3] = K - 2.0 * G / 3.0
    C[[0, 1, 2], [0, 1, 2]] = K + 4.0 * G / 3.0
    C[[3, 4, 5], [3, 4, 5]] = G
    return C


def _voigt_moduli(C) -> tuple[float, float]:
    """``rve.tensors.bulk_shear_from_stiffness`` of a validated (and so exactly symmetric) stiffness."""
    return tensors.bulk_shear_from_stiffness(_as_stiffness(C, "C", allow_void=True))


def isotropic_moduli_reuss(C) -> tuple[float, float]:
    """Reuss isotropic projection (K_R, G_R) of one stiffness, from its compliance ``S = C^-1``.

    Parameters
    ----------
    C : (6, 6) or (3, 3) array_like
        Voigt stiffness [Pa], symmetric positive definite, or the zero matrix (void, gives 0, 0).

    Returns
    -------
    K_R, G_R : float
        Bulk and shear modulus [Pa] (2D: ``K2`` and ``G2``).

    Notes
    -----
    Projecting the compliance tensor onto the isotropic tensors, with the Voigt compliance
    ``S = C^-1`` (engineering shear: ``S44 = 4 S_2323``):

        3D:  1 / K_R = S11 + S22 + S33 + 2 (S12 + S13 + S23)
             15 / G_R = 4 (S11 + S22 + S33) - 4 (S12 + S13 + S23) + 3 (S44 + S55 + S66)
        2D:  1 / K2_R = S11 + S22 + 2 S12
             2 / G2_R = S11 + S22 - 2 S12 + S66.

    The 2D pair follows from ``S_iso = J / (2 K2) + K / (2 G2)``: ``S_iijj = 1 / K2`` and
    ``S_ijij - S_iijj / 2 = 1 / G2`` with ``S_ijij = S11 + S22 + S66 / 2``.

    Examples
    --------
    >>> K, G = isotropic_moduli_reuss(stiffness_from_bulk_shear(5.0, 2.0, dim=2))
    >>> round(K, 12), round(G, 12)
    (5.0, 2.0)
    """
    C = _as_stiffness(C, "C", allow_void=True)
    if not np.any(C):
        return 0.0, 0.0
    S = np.linalg.inv(C)
    if C.shape == (3, 3):
        K = 1.0 / (S[0, 0] + S[1, 1] + 2.0 * S[0, 1])
        G = 2.0 / (S[0, 0] + S[1, 1] - 2.0 * S[0, 1] + S[2, 2])
        return float(K), float(G)
    d = S[0, 0] + S[1, 1] + S[2, 2]
    o = S[0, 1] + S[0, 2] + S[1, 2]
    s = S[3, 3] + S[4, 4] + S[5, 5]
    return float(1.0 / (d + 2.0 * o)), float(15.0 / (4.0 * d - 4.0 * o + 3.0 * s))

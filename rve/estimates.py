"""Closed-form bounds and estimates of effective elastic moduli.

Pure functions on numpy arrays that give the reference values a lattice homogenisation is judged
against: Voigt / Reuss / Hill averages (phases and polycrystals), Hashin-Shtrikman bounds in
Walpole's multiphase form (isotropic phases, random cubic polycrystals), the Hershey-Kroner
self-consistent estimate of cubic polycrystals, the exact stiffness of a periodic laminate, and the
dilute, Mori-Tanaka and self-consistent estimates of spherical (3D) or circular-fibre (2D)
inclusion composites.

Conventions follow ``rve.tensors``: Voigt order 11, 22, 33, 23, 13, 12 (2D: 11, 22, 12) with
engineering shear, moduli in Pa (every formula is homogeneous of degree one in the moduli, so any
consistent unit works).

Isotropic moduli in 2D
----------------------
A 2D (in-plane) isotropic stiffness is described by the area bulk modulus ``K2`` and the in-plane
shear modulus ``G2``,

    sigma = K2 tr(eps) I + 2 G2 dev(eps),    C11 = C22 = K2 + G2,  C12 = K2 - G2,  C66 = G2,

so that an equibiaxial strain ``eps11 = eps22 = e`` gives ``sigma11 = sigma22 = 2 K2 e``. For a 3D
isotropic solid (E, nu) in plane strain ``K2 = E / (2 (1 + nu)(1 - 2 nu)) = K + G/3``; in plane
stress ``K2 = E / (2 (1 - nu))``; in both ``G2 = G``. This is the same ``K`` as the energy of
Chen (2015), eq. (3.3.7), and as ``Material.bulk_modulus`` for a (3, 3) stiffness. Every 2D formula
below is written in (K2, G2) only, so it holds for plane strain and plane stress alike.

Hashin-Shtrikman-type formulas
------------------------------
All isotropic inclusion formulas here share Hill's constraint moduli of an isotropic reference
medium (K0, G0) for a spherical (3D) or circular (2D) inclusion, the bulk and shear parts of
``L* = C0 (S^-1 - I)`` with ``S`` the Eshelby tensor:

    3D:  K*(G0) = 4 G0 / 3,   zeta(K0, G0) = G0 (9 K0 + 8 G0) / (6 (K0 + 2 G0))
    2D:  K*(G0) = G0,         zeta(K0, G0) = K0 G0 / (K0 + 2 G0)

(2D: the Eshelby tensor of a circle has bulk part ``K0 / (K0 + G0)`` and shear part
``(K0 + 2 G0) / (2 (K0 + G0))``; with plane-strain ``K0 = G0 / (1 - 2 nu)`` these are the familiar
``1 / (2 (1 - nu))`` and ``(3 - 4 nu) / (4 (1 - nu))``.) The dilute strain concentration of phase r
in the reference is ``(K0 + K*) / (K_r + K*)`` for the bulk part and ``(G0 + zeta) / (G_r + zeta)``
for the shear part, and the Hashin-Shtrikman-Walpole functional is

    K_HS(G0)     = [ sum_r f_r / (K_r + K*(G0)) ]^-1 - K*(G0)
    G_HS(K0, G0) = [ sum_r f_r / (G_r + zeta(K0, G0)) ]^-1 - zeta(K0, G0).

References
----------
Hill, R. (1952). The elastic behaviour of a crystalline aggregate. Proc. Phys. Soc. A 65, 349.
Hashin, Z., Shtrikman, S. (1962). A variational approach to the theory of the elastic behaviour of
polycrystals. J. Mech. Phys. Solids 10, 343-352.
Hashin, Z., Shtrikman, S. (1963). A variational approach to the theory of the elastic behaviour of
multiphase materials. J. Mech. Phys. Solids 11, 127-140.
Walpole, L. J. (1966). On bounds for the overall elastic moduli of inhomogeneous systems I.
J. Mech. Phys. Solids 14, 151-162.
Hashin, Z. (1965). On elastic behaviour of fibre reinforced materials of arbitrary transverse
phase geometry. J. Mech. Phys. Solids 13, 119-134 (the 2D / transverse bounds).
Kroner, E. (1958). Berechnung der elastischen Konstanten des Vielkristalls aus den Konstanten des
Einkristalls. Z. Phys. 151, 504-518.
Mori, T., Tanaka, K. (1973). Acta Metall. 21, 571-574; Benveniste, Y. (1987). Mech. Mater. 6,
147-157 (the Mori-Tanaka estimate as used here).
Chen, H. (2015). Lattice particle method (dissertation), sections 3.3 and 4.5.

Examples
--------
>>> from rve.estimates import hashin_shtrikman_cubic_polycrystal
>>> hs = hashin_shtrikman_cubic_polycrystal(168.4e9, 121.4e9, 75.4e9)  # copper
>>> round(hs["G_hs_lower"] / 1e9, 2), round(hs["G_hs_upper"] / 1e9, 2)
(45.96, 49.45)
"""

from __future__ import annotations

import numbers

import numpy as np
from scipy.optimize import brentq

from . import tensors
from .errors import ConvergenceError
from .materials import MaterialError

__all__ = [
    "SelfConsistentError",
    "stiffness_from_bulk_shear",
    "isotropic_moduli_voigt",
    "isotropic_moduli_reuss",
    "voigt_reuss_hill",
    "polycrystal_voigt_reuss_hill",
    "hashin_shtrikman_isotropic",
    "hashin_shtrikman_cubic_polycrystal",
    "self_consistent_cubic_polycrystal",
    "laminate_exact",
    "dilute_spheres",
    "mori_tanaka_spheres",
    "self_consistent_spheres",
]

_FRACTION_ATOL = 1e-9
_SYMMETRY_RTOL = 1e-10


class SelfConsistentError(ConvergenceError):
    """A self-consistent estimate did not converge."""


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# isotropic building blocks
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# Voigt / Reuss / Hill
# --------------------------------------------------------------------------------------------


def isotropic_moduli_voigt(C) -> tuple[float, float]:
    """Voigt isotropic projection (K_V, G_V) of one stiffness.

    Parameters
    ----------
    C : (6, 6) or (3, 3) array_like
        Voigt stiffness [Pa], symmetric positive definite, or the zero matrix (void).

    Returns
    -------
    K_V, G_V : float
        Bulk and shear modulus [Pa] (2D: area bulk modulus ``K2`` and in-plane shear ``G2``).

    Notes
    -----
    The isotropic projection ``C_iso = 3K J + 2G K`` (3D, ``J = I(x)I / 3``, ``K = I - J``) of a
    fourth-order tensor is its average over all rotations, ``K_V = C_iijj / 9``,
    ``G_V = (C_ijij - C_iijj / 3) / 10``; in Voigt components

        K_V = (C11 + C22 + C33 + 2 (C12 + C13 + C23)) / 9
        G_V = (C11 + C22 + C33 - (C12 + C13 + C23) + 3 (C44 + C55 + C66)) / 15.

    In 2D ``C_iso = 2 K2 J + 2 G2 K`` with ``J = I(x)I / 2`` (trace 1) and ``K = I - J`` (trace 2),
    so ``K2 = C_iijj / 4`` and ``G2 = (C_ijij - C_iijj / 2) / 4`` with ``C_ijij = C11 + C22 + 2 C66``:

        K2_V = (C11 + C22 + 2 C12) / 4
        G2_V = (C11 + C22 - 2 C12 + 4 C66) / 8,

    which return (K2, G2) for ``C11 = C22 = K2 + G2``, ``C12 = K2 - G2``, ``C66 = G2`` and equal
    the average over in-plane rotations of any 2D stiffness.

    Examples
    --------
    >>> isotropic_moduli_voigt(stiffness_from_bulk_shear(5.0, 2.0))
    (5.0, 2.0)
    """
    C = _as_stiffness(C, "C", allow_void=True)
    if C.shape == (3, 3):
        K = (C[0, 0] + C[1, 1] + 2.0 * C[0, 1]) / 4.0
        G = (C[0, 0] + C[1, 1] - 2.0 * C[0, 1] + 4.0 * C[2, 2]) / 8.0
        return float(K), float(G)
    d = C[0, 0] + C[1, 1] + C[2, 2]
    o = C[0, 1] + C[0, 2] + C[1, 2]
    s = C[3, 3] + C[4, 4] + C[5, 5]
    return float((d + 2.0 * o) / 9.0), float((d - o + 3.0 * s) / 15.0)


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


def _vrh_from_stacks(Cs: np.ndarray, f: np.ndarray) -> dict:
    C_voigt = np.einsum("n,nij->ij", f, Cs)
    present = f > 0
    void = np.array([not np.any(C) for C in Cs])
    if np.any(void & present):
        C_reuss = np.zeros_like(C_voigt)  # a void's compliance is unbounded: Reuss gives zero
    else:
        S = np.linalg.inv(Cs[present])
        C_reuss = np.linalg.inv(np.einsum("n,nij->ij", f[present], S))
        C_reuss = 0.5 * (C_reuss + C_reuss.T)
    K_v, G_v = isotropic_moduli_voigt(C_voigt)
    K_r, G_r = isotropic_moduli_reuss(C_reuss)
    return {
        "C_voigt": C_voigt,
        "C_reuss": C_reuss,
        "K_voigt": K_v,
        "K_reuss": K_r,
        "K_hill": 0.5 * (K_v + K_r),
        "G_voigt": G_v,
        "G_reuss": G_r,
        "G_hill": 0.5 * (G_v + G_r),
    }


def voigt_reuss_hill(stiffnesses, fractions) -> dict:
    """Voigt, Reuss and Hill averages of phases given in the sample frame.

    Parameters
    ----------
    stiffnesses : sequence of (6, 6) or (3, 3) array_like
        Voigt stiffness of each phase [Pa], all the same size, already in the sample frame. A zero
        matrix is a void (it makes the Reuss average zero).
    fractions : (n,) array_like
        Volume fractions, non-negative, summing to 1 within 1e-9.

    Returns
    -------
    dict
        ``C_voigt``, ``C_reuss`` (matrices, Pa) and the isotropic moduli ``K_voigt``, ``K_reuss``,
        ``K_hill``, ``G_voigt``, ``G_reuss``, ``G_hill`` (Pa; 2D: ``K2`` and ``G2``).

    Raises
    ------
    ValueError
        Bad shapes, non-symmetric or indefinite stiffness, bad fractions.

    Notes
    -----
    ``C_voigt = sum f_r C_r`` (uniform strain), ``C_reuss = (sum f_r C_r^-1)^-1`` (uniform stress).
    ``K_voigt, G_voigt`` are the Voigt projection (``isotropic_moduli_voigt``) of ``C_voigt`` and
    ``K_reuss, G_reuss`` the Reuss projection of ``C_reuss``; both projections are linear (in C,
    respectively S), so they equal ``sum f_r K_V,r`` and ``(sum f_r / K_R,r)^-1``. Hill's value is
    the arithmetic mean. For any microstructure ``C_reuss <= C_eff <= C_voigt`` in the Loewner order.

    Examples
    --------
    >>> C1, C2 = stiffness_from_bulk_shear(1.0, 1.0), stiffness_from_bulk_shear(3.0, 3.0)
    >>> r = voigt_reuss_hill([C1, C2], [0.5, 0.5])
    >>> r["K_voigt"], round(r["K_reuss"], 12), round(r["K_hill"], 12)
    (2.0, 1.5, 1.75)
    """
    Cs = _as_stiffness_list(stiffnesses, "stiffnesses", allow_void=True)
    f = _as_fractions(fractions, Cs.shape[0])
    return _vrh_from_stacks(Cs, f)


def polycrystal_voigt_reuss_hill(C_crystal, rotations, weights=None) -> dict:
    """Voigt, Reuss and Hill averages of one crystal stiffness over a set of orientations.

    Parameters
    ----------
    C_crystal : (6, 6) or (3, 3) array_like
        Crystal-frame Voigt stiffness [Pa], symmetric positive definite.
    rotations : (n, 3, 3) or (n, 2, 2) array_like
        Orthogonal crystal -> sample matrices (``rve.tensors.rotation_matrix(angles)`` or
        ``rotation_matrix_2d``), (n, 3, 3) for a (6, 6) stiffness and (n, 2, 2) for (3, 3). A
        single (3, 3) / (2, 2) matrix is taken as ``n = 1``.
    weights : (n,) array_like, optional
        Volume fraction of each orientation (non-negative, summing to 1); equal by default.

    Returns
    -------
    dict
        As ``voigt_reuss_hill`` for the rotated stiffnesses ``rotate_stiffness(C_crystal, R_g)``.

    Notes
    -----
    The isotropic projections are rotation invariants, so ``K_voigt``, ``G_voigt``, ``K_reuss``,
    ``G_reuss`` equal the projections of ``C_crystal`` whatever the orientations; the matrices
    ``C_voigt`` and ``C_reuss`` carry the texture. For cubic crystals
    ``G_V = (C11 - C12 + 3 C44) / 5`` and ``G_R = 5 (C11 - C12) C44 / (4 C44 + 3 (C11 - C12))``.

    Examples
    --------
    >>> from rve.tensors import rotation_matrix
    >>> C = stiffness_from_bulk_shear(2.0, 1.0)
    >>> r = polycrystal_voigt_reuss_hill(C, rotation_matrix([[0.0, 0.0, 0.0], [0.3, 0.2, 0.1]]))
    >>> round(r["G_hill"], 12)
    1.0
    """
    C = _as_stiffness(C_crystal, "C_crystal")
    d = 3 if C.shape == (6, 6) else 2
    try:
        R = np.array(rotations, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError("`rotations` must be an array of rotation matrices.") from exc
    if R.shape == (d, d):
        R = R[None]
    if R.ndim != 3 or R.shape[1:] != (d, d) or R.shape[0] == 0:
        raise ValueError(
            f"`rotations` must have shape (n, {d}, {d}) for a {C.shape} `C_crystal`; got {R.shape}."
        )
    if not np.all(np.isfinite(R)):
        raise ValueError("`rotations` must contain only finite numbers.")
    err = np.abs(np.einsum("nij,nkj->nik", R, R) - np.eye(d)).max()
    if err > 1e-8:
        raise ValueError(
            f"`rotations` must be orthogonal matrices; max |R R^T - I| = {err:.3g}. "
            "Use `rve.tensors.rotation_matrix(angles)` to build them from Bunge angles."
        )
    n = R.shape[0]
    f = np.full(n, 1.0 / n) if weights is None else _as_fractions(weights, n, name="weights")
    Cs = np.array([tensors.rotate_stiffness(C, Rg) for Rg in R])
    Cs = 0.5 * (Cs + np.swapaxes(Cs, 1, 2))
    return _vrh_from_stacks(Cs, f)


# --------------------------------------------------------------------------------------------
# Hashin-Shtrikman bounds
# --------------------------------------------------------------------------------------------


def hashin_shtrikman_isotropic(K, G, fractions, dim: int = 3) -> dict:
    """Multiphase Hashin-Shtrikman bounds of isotropic phases (Walpole's form).

    Parameters
    ----------
    K, G : (n,) array_like
        Bulk and shear modulus of each phase [Pa], finite and non-negative (``K = G = 0`` is a
        void; use large finite values for nearly rigid phases). In 2D, ``K`` is the area bulk
        modulus ``K2``.
    fractions : (n,) array_like
        Volume (2D: area) fractions, non-negative, summing to 1 within 1e-9.
    dim : {3, 2}
        3: statistically isotropic 3D composite; 2: statistically isotropic planar composite
        (transverse moduli of a fibre composite, or any 2D isotropic phases).

    Returns
    -------
    dict
        ``K_hs_lower``, ``K_hs_upper``, ``G_hs_lower``, ``G_hs_upper`` [Pa].

    Notes
    -----
    With the Hashin-Shtrikman-Walpole functional of the module docstring,

        K_hs_lower = K_HS(G_min),               K_hs_upper = K_HS(G_max)
        G_hs_lower = G_HS(K_min, G_min),        G_hs_upper = G_HS(K_max, G_max)

        3D:  K_HS(G0) = [sum f_r / (K_r + 4 G0 / 3)]^-1 - 4 G0 / 3
             G_HS     = [sum f_r / (G_r + zeta)]^-1 - zeta,  zeta = G0 (9 K0 + 8 G0) / (6 (K0 + 2 G0))
        2D:  K_HS(G0) = [sum f_r / (K_r + G0)]^-1 - G0
             G_HS     = [sum f_r / (G_r + zeta)]^-1 - zeta,  zeta = K0 G0 / (K0 + 2 G0)

    where min / max run over the phases present (``f_r > 0``). Walpole (1966) showed these are
    bounds also when the stiffest phase in K is not the stiffest in G (not well ordered); they then
    use the extreme moduli of different phases. The 2D bounds are Hashin's (1965) transverse bounds:
    ``K*`` and ``zeta`` are the constraint moduli of a circle in a 2D isotropic reference.

    A void (``K = G = 0``) makes ``K_min = G_min = 0``: the reference constraint vanishes and both
    lower bounds reduce to the harmonic mean, i.e. 0. The functional is increasing in the
    reference moduli, which orders ``Reuss <= lower <= upper <= Voigt``.

    Examples
    --------
    >>> b = hashin_shtrikman_isotropic([10.0, 10.0], [5.0, 5.0], [0.3, 0.7])
    >>> round(b["K_hs_lower"], 12), round(b["G_hs_upper"], 12)
    (10.0, 5.0)
    """
    dim = _check_dim(dim)
    K = _as_moduli(K, "K")
    G = _as_moduli(G, "G")
    if G.shape != K.shape:
        raise ValueError(f"`K` and `G` must have the same length; got {K.shape[0]} and {G.shape[0]}.")
    f = _as_fractions(fractions, K.shape[0])
    present = f > 0
    Kmin, Kmax = K[present].min(), K[present].max()
    Gmin, Gmax = G[present].min(), G[present].max()
    return {
        "K_hs_lower": _hs_form(K, f, _bulk_constraint(Gmin, dim)),
        "K_hs_upper": _hs_form(K, f, _bulk_constraint(Gmax, dim)),
        "G_hs_lower": _hs_form(G, f, _shear_constraint(Kmin, Gmin, dim)),
        "G_hs_upper": _hs_form(G, f, _shear_constraint(Kmax, Gmax, dim)),
    }


def _cubic_moduli(C11, C12, C44, dim: int) -> tuple[float, float, float]:
    """Validate cubic (3D) / square (2D) constants -> (K, G1 = (C11 - C12) / 2, G2 = C44)."""
    dim = _check_dim(dim)
    vals = {}
    for n, v in (("C11", C11), ("C12", C12), ("C44", C44)):
        if isinstance(v, bool) or not isinstance(v, (numbers.Real, np.floating, np.integer)):
            raise TypeError(f"`{n}` must be a real number (Pa); got {type(v).__name__} {v!r}.")
        if not np.isfinite(float(v)):
            raise ValueError(f"`{n}` must be finite; got {float(v)}.")
        vals[n] = float(v)
    c11, c12, c44 = vals["C11"], vals["C12"], vals["C44"]
    K = (c11 + 2.0 * c12) / 3.0 if dim == 3 else (c11 + c12) / 2.0
    problems = []
    if c11 - c12 <= 0:
        problems.append(f"C11 - C12 = {c11 - c12:.4g} must be > 0")
    if K <= 0:
        name, n = ("C11 + 2 C12", 3) if dim == 3 else ("C11 + C12", 2)
        problems.append(f"{name} = {n * K:.4g} must be > 0")
    if c44 <= 0:
        problems.append(f"C44 = {c44:.4g} must be > 0")
    if problems:
        kind = "Cubic" if dim == 3 else "Square-symmetric 2D"
        raise MaterialError(
            f"{kind} constants violate the stability conditions: " + "; ".join(problems) + "."
        )
    return K, 0.5 * (c11 - c12), c44


def _polycrystal_weights(dim: int) -> tuple[float, float]:
    # Share of the deviatoric space taken by the (C11 - C12)/2 and the C44 eigenspaces: 2 and 3 of 5
    # dimensions in 3D, 1 and 1 of 2 in 2D; a uniform orientation average spreads each evenly.
    return (0.4, 0.6) if dim == 3 else (0.5, 0.5)


def hashin_shtrikman_cubic_polycrystal(C11: float, C12: float, C44: float, dim: int = 3) -> dict:
    """Hashin-Shtrikman (1962) bounds of a random, untextured polycrystal of cubic crystals.

    Parameters
    ----------
    C11, C12, C44 : float
        Crystal constants [Pa] satisfying the Born conditions. With ``dim=2`` they are the
        constants ``C11 = C22``, ``C12``, ``C66`` (pass ``C66`` as ``C44``) of a square-symmetric
        in-plane stiffness, e.g. a (001) section of a cubic crystal, and the aggregate is a 2D
        polycrystal with uniformly random in-plane rotations.
    dim : {3, 2}

    Returns
    -------
    dict
        ``K`` (exact: ``(C11 + 2 C12) / 3``; 2D ``(C11 + C12) / 2``), ``G_hs_lower``, ``G_hs_upper``.

    Raises
    ------
    rve.materials.MaterialError
        (a ValueError) when the constants are not stable.

    Notes
    -----
    A cubic stiffness has three eigenspaces: hydrostatic (modulus 3K), the 2-dim "tetragonal"
    deviatoric shears (modulus 2 G1, ``G1 = (C11 - C12) / 2``) and the 3-dim off-diagonal shears
    (modulus 2 G2, ``G2 = C44``): ``C = 3K J + 2 G1 E_a + 2 G2 E_b``. Take an isotropic comparison
    medium ``C0`` with the crystal's bulk modulus K and shear modulus G0, and its constraint
    tensor ``L* = 3 K* J + 2 zeta (E_a + E_b)`` for spherical grains (``K* = 4 G0 / 3``,
    ``zeta = G0 (9K + 8 G0) / (6 (K + 2 G0))``). The HS estimate of a statistically isotropic
    aggregate is ``C_HS = <(C + L*)^-1>^-1 - L*``. Because ``L*`` is isotropic it shares the
    crystal's eigenspaces in every grain, so

        (C + L*)^-1 = J / (3 (K + K*)) + E_a / (2 (G1 + zeta)) + E_b / (2 (G2 + zeta)),

    and the uniform orientation average is ``<E_a> = (2/5)(I - J)``, ``<E_b> = (3/5)(I - J)``
    (ratio of the dimensions). Hence ``K_HS = K`` exactly and

        G_HS(G0) = [ (2/5) / (G1 + zeta) + (3/5) / (G2 + zeta) ]^-1 - zeta.

    The HS variational principle makes this a lower bound when ``C - C0`` is positive
    semi-definite, i.e. ``G0 = min(G1, G2)``, and an upper bound for ``G0 = max(G1, G2)``. With
    ``G0 = G1 < G2`` this is Hashin & Shtrikman's ``G1 + 3 [5 / (G2 - G1) - 4 beta1]^-1``,
    ``beta1 = -3 (K + 2 G1) / (5 G1 (3K + 4 G1))``, and with ``G0 = G2`` their
    ``G2 + 2 [5 / (G1 - G2) - 6 beta2]^-1``.

    In 2D (in-plane rotations of a square-symmetric crystal) the two shear eigenspaces have one
    dimension each, the weights are 1/2 and 1/2 and ``zeta = K G0 / (K + 2 G0)`` (circular
    grains), ``K = (C11 + C12) / 2`` being exact.

    Examples
    --------
    >>> b = hashin_shtrikman_cubic_polycrystal(108.24e9, 62.16e9, 28.41e9)  # aluminium
    >>> round(b["K"] / 1e9, 2), round(b["G_hs_lower"] / 1e9, 2), round(b["G_hs_upper"] / 1e9, 2)
    (77.52, 26.13, 26.14)
    """
    dim = _check_dim(dim)
    K, G1, G2 = _cubic_moduli(C11, C12, C44, dim)
    w1, w2 = _polycrystal_weights(dim)
    G = np.array([G1, G2])
    f = np.array([w1, w2])
    lo, hi = min(G1, G2), max(G1, G2)
    return {
        "K": K,
        "G_hs_lower": _hs_form(G, f, _shear_constraint(K, lo, dim)),
        "G_hs_upper": _hs_form(G, f, _shear_constraint(K, hi, dim)),
    }


def self_consistent_cubic_polycrystal(C11: float, C12: float, C44: float, dim: int = 3) -> float:
    """Hershey-Kroner self-consistent shear modulus of a random cubic polycrystal.

    Parameters
    ----------
    C11, C12, C44 : float
        Crystal constants [Pa]; with ``dim=2`` the constants of a square-symmetric in-plane
        stiffness (``C44`` meaning ``C66``), as in ``hashin_shtrikman_cubic_polycrystal``.
    dim : {3, 2}

    Returns
    -------
    G : float
        Self-consistent shear modulus [Pa]; the bulk modulus is the exact ``K`` of the crystal.

    Raises
    ------
    rve.materials.MaterialError
        (a ValueError) when the constants are not stable.
    SelfConsistentError
        If the polynomial root does not lie between the Hashin-Shtrikman bounds (cannot happen for
        valid input; it guards against round-off in degenerate cases).

    Notes
    -----
    The self-consistent scheme takes the comparison medium of
    ``hashin_shtrikman_cubic_polycrystal`` equal to the unknown effective medium, ``G0 = G``:
    ``<(C + L*)^-1> = (C_eff + L*)^-1``, i.e. ``(2/5)(G - G1)/(G1 + zeta) + (3/5)(G - G2)/(G2 + zeta) = 0``
    with ``zeta = zeta(K, G)``. Clearing the denominators gives Hershey's cubic

        8 G^3 + (5 C11 + 4 C12) G^2 - C44 (7 C11 - 4 C12) G - C44 (C11 - C12)(C11 + 2 C12) = 0.

    Its coefficients change sign once, so (Descartes) it has exactly one positive root, the
    physical one; it lies between the HS bounds because the HS functional increases with ``G0``.
    The root from ``numpy.roots`` is polished by Newton steps. In 2D (weights 1/2,
    ``zeta = K G / (K + 2 G)``) the equation is the quadratic
    ``(K + G1 + G2) G^2 - 2 G1 G2 G - K G1 G2 = 0`` with the positive root
    ``G = (G1 G2 + sqrt(G1^2 G2^2 + K G1 G2 (K + G1 + G2))) / (K + G1 + G2)``.

    Examples
    --------
    >>> round(self_consistent_cubic_polycrystal(168.4e9, 121.4e9, 75.4e9) / 1e9, 2)  # copper
    48.17
    """
    dim = _check_dim(dim)
    K, G1, G2 = _cubic_moduli(C11, C12, C44, dim)
    if dim == 2:
        a = K + G1 + G2
        G = (G1 * G2 + np.sqrt((G1 * G2) ** 2 + K * G1 * G2 * a)) / a
    else:
        c11, c12, c44 = float(C11), float(C12), float(C44)
        coeffs = np.array([
            8.0,
            5.0 * c11 + 4.0 * c12,
            -c44 * (7.0 * c11 - 4.0 * c12),
            -c44 * (c11 - c12) * (c11 + 2.0 * c12),
        ])
        # scale to O(1) so that np.roots does not lose precision on Pa-sized coefficients
        s = max(G1, G2)
        scaled = coeffs / s ** np.arange(4)  # polynomial in x = G / s
        roots = np.roots(scaled)
        real = roots[np.abs(roots.imag) <= 1e-9 * np.abs(roots).max()].real
        pos = real[real > 0]
        if pos.size != 1:
            raise SelfConsistentError(f"expected one positive root of Hershey's cubic; got {roots * s}.")
        x = pos[0]
        p = np.polynomial.Polynomial(scaled[::-1])
        dp = p.deriv()
        for _ in range(3):
            x -= p(x) / dp(x)
        G = x * s
    G = float(G)
    hs = hashin_shtrikman_cubic_polycrystal(C11, C12, C44, dim=dim)
    tol = 1e-10 * max(G1, G2)
    if not (hs["G_hs_lower"] - tol <= G <= hs["G_hs_upper"] + tol):
        raise SelfConsistentError(
            f"self-consistent G = {G:.6g} Pa lies outside the HS bounds "
            f"[{hs['G_hs_lower']:.6g}, {hs['G_hs_upper']:.6g}] Pa."
        )
    return G


# --------------------------------------------------------------------------------------------
# laminate
# --------------------------------------------------------------------------------------------


def laminate_exact(stiffnesses, fractions, normal: int = 2) -> np.ndarray:
    """Exact effective stiffness of a perfectly bonded periodic laminate.

    Parameters
    ----------
    stiffnesses : sequence of (6, 6) or (3, 3) array_like
        Voigt stiffness of each layer [Pa] in the sample frame (rotate plies first with
        ``rve.tensors.rotate_stiffness``); symmetric positive definite, all the same size.
    fractions : (n,) array_like
        Thickness (volume) fraction of each layer, non-negative, summing to 1.
    normal : int
        Axis normal to the layers: 0, 1 or 2 in 3D; 0 or 1 in 2D.

    Returns
    -------
    C : (6, 6) or (3, 3) float64 ndarray
        Effective Voigt stiffness [Pa], symmetric.

    Notes
    -----
    Split the Voigt components into the "normal" set N (pairs containing the ``normal`` index:
    for ``normal=2`` in 3D eps33, gamma23, gamma13 and sigma33, sigma23, sigma13) and the in-plane
    set P (eps11, eps22, gamma12). Displacement continuity across the interfaces makes the
    in-plane strains uniform, ``eps_P^(r) = E_P``; equilibrium makes the tractions on the layer
    planes uniform, ``sigma_N^(r) = Sigma_N``. In each layer

        eps_N^(r) = C_NN^-1 (Sigma_N - C_NP E_P)
        sigma_P^(r) = (C_PP - C_PN C_NN^-1 C_NP) E_P + C_PN C_NN^-1 Sigma_N.

    Averaging ``E_N = <eps_N>`` with ``A = <C_NN^-1>`` and ``B = <C_NN^-1 C_NP>`` gives
    ``Sigma_N = A^-1 (E_N + B E_P)`` and ``Sigma_P = <sigma_P>``, i.e.

        C_NN* = A^-1,    C_NP* = A^-1 B,    C_PN* = B^T A^-1,
        C_PP* = <C_PP - C_PN C_NN^-1 C_NP> + B^T A^-1 B,

    which is symmetric and reduces to the series (Reuss) rule for the normal components and the
    parallel (Voigt) rule for the in-plane ones when the layers do not couple them.

    Examples
    --------
    >>> C1, C2 = stiffness_from_bulk_shear(1.0, 1.0), stiffness_from_bulk_shear(2.0, 2.0)
    >>> round(float(laminate_exact([C1, C2], [0.5, 0.5], normal=2)[3, 3]), 12)  # series G13
    1.333333333333
    """
    Cs = _as_stiffness_list(stiffnesses, "stiffnesses")
    f = _as_fractions(fractions, Cs.shape[0])
    dim = 3 if Cs.shape[1] == 6 else 2
    if isinstance(normal, bool) or not isinstance(normal, numbers.Integral):
        raise TypeError(f"`normal` must be an integer axis index; got {type(normal).__name__} {normal!r}.")
    normal = int(normal)
    if not 0 <= normal < dim:
        raise ValueError(f"`normal` must be one of {tuple(range(dim))} for {dim}D stiffnesses; got {normal}.")
    pairs = tensors.voigt_pairs(dim)
    N = [a for a, (i, j) in enumerate(pairs) if normal in (i, j)]
    P = [a for a in range(len(pairs)) if a not in N]
    CNN = Cs[:, N][:, :, N]
    CNP = Cs[:, N][:, :, P]
    CPP = Cs[:, P][:, :, P]
    inv_NN = np.linalg.inv(CNN)
    X = inv_NN @ CNP  # C_NN^-1 C_NP per layer
    A = np.einsum("r,rij->ij", f, inv_NN)
    B = np.einsum("r,rij->ij", f, X)
    A_inv = np.linalg.inv(A)
    schur = np.einsum("r,rij->ij", f, CPP - np.swapaxes(CNP, 1, 2) @ X)
    C = np.zeros_like(Cs[0])
    C[np.ix_(N, N)] = A_inv
    C[np.ix_(N, P)] = A_inv @ B
    C[np.ix_(P, N)] = B.T @ A_inv
    C[np.ix_(P, P)] = schur + B.T @ A_inv @ B
    return 0.5 * (C + C.T)


# --------------------------------------------------------------------------------------------
# spherical / circular inclusions
# --------------------------------------------------------------------------------------------


def dilute_spheres(Km: float, Gm: float, Ki: float, Gi: float, phi: float, dim: int = 3) -> dict:
    """Eshelby dilute estimate (first order in ``phi``) for spheres (3D) or circular fibres (2D).

    Parameters
    ----------
    Km, Gm : float
        Matrix bulk and shear modulus [Pa], > 0 (2D: area bulk modulus ``K2``).
    Ki, Gi : float
        Inclusion moduli [Pa], >= 0 (``Ki = Gi = 0`` is a void).
    phi : float
        Inclusion volume (2D: area) fraction in [0, 1].
    dim : {3, 2}

    Returns
    -------
    dict
        ``K`` and ``G`` [Pa].

    Notes
    -----
    Each inclusion sees the remote strain of the unperturbed matrix, with the Eshelby
    concentration factors, so

        K = Km + phi (Ki - Km) (Km + K*) / (Ki + K*),        K* = K*(Gm)
        G = Gm + phi (Gi - Gm) (Gm + zeta) / (Gi + zeta),    zeta = zeta(Km, Gm)

    (3D: ``K* = 4 Gm / 3``, ``zeta = Gm (9 Km + 8 Gm) / (6 (Km + 2 Gm))``; 2D: ``K* = Gm``,
    ``zeta = Km Gm / (Km + 2 Gm)``). Being a first-order expansion it is only meant for small
    ``phi``; for voids it turns negative at ``phi > K* / (Km + K*)`` and is not clipped.

    Examples
    --------
    >>> r = dilute_spheres(1.0, 1.0, 0.0, 0.0, 0.1)  # voids in a nu = 1/8 matrix
    >>> round(r["K"], 12), round(r["G"], 12)
    (0.825, 0.794117647059)
    """
    dim = _check_dim(dim)
    Km = _as_modulus(Km, "Km", positive=True)
    Gm = _as_modulus(Gm, "Gm", positive=True)
    Ki = _as_modulus(Ki, "Ki")
    Gi = _as_modulus(Gi, "Gi")
    phi = _as_fraction(phi, "phi")
    ks = _bulk_constraint(Gm, dim)
    z = _shear_constraint(Km, Gm, dim)
    return {
        "K": Km + phi * (Ki - Km) * (Km + ks) / (Ki + ks),
        "G": Gm + phi * (Gi - Gm) * (Gm + z) / (Gi + z),
    }


def _as_inclusions(inclusions) -> np.ndarray:
    if not isinstance(inclusions, (list, tuple, np.ndarray)):
        raise TypeError(
            f"`inclusions` must be a sequence of (Ki, Gi, phi_i) triples; got {type(inclusions).__name__}."
        )
    try:
        inc = np.array(inclusions, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            "`inclusions` must be a sequence of (Ki, Gi, phi_i) triples of real numbers."
        ) from exc
    if inc.ndim != 2 or inc.shape[1] != 3 or inc.shape[0] == 0:
        raise ValueError(f"`inclusions` must have shape (n, 3): (Ki, Gi, phi_i) per phase; got {inc.shape}.")
    _as_moduli(inc[:, 0], "inclusions Ki")
    _as_moduli(inc[:, 1], "inclusions Gi")
    phis = inc[:, 2]
    if not np.all(np.isfinite(phis)) or np.any(phis < 0):
        raise ValueError(f"inclusion fractions `phi_i` must be non-negative; got {phis.tolist()}.")
    total = float(phis.sum())
    if total > 1.0 + _FRACTION_ATOL:
        raise ValueError(f"inclusion fractions `phi_i` must sum to at most 1; got {total:.12g}.")
    return inc


def mori_tanaka_spheres(Km: float, Gm: float, inclusions, dim: int = 3) -> dict:
    """Mori-Tanaka estimate for spherical (3D) or circular-fibre (2D) inclusions in a matrix.

    Parameters
    ----------
    Km, Gm : float
        Matrix bulk and shear modulus [Pa], > 0 (2D: ``K2``).
    inclusions : sequence of (Ki, Gi, phi_i)
        Moduli [Pa] (>= 0; ``0, 0`` is a void) and volume fraction of each inclusion phase; the
        matrix fraction is ``1 - sum phi_i`` (>= 0).
    dim : {3, 2}

    Returns
    -------
    dict
        ``K`` and ``G`` [Pa].

    Notes
    -----
    Each inclusion phase is strained as a single inclusion in the matrix loaded by the average
    matrix strain (Benveniste's reading of Mori-Tanaka). With the dilute concentrations
    ``a_r = (Km + K*) / (K_r + K*)`` and ``b_r = (Gm + zeta) / (G_r + zeta)`` (``K* = K*(Gm)``,
    ``zeta = zeta(Km, Gm)``, ``a = b = 1`` for the matrix) the strain average gives

        K = sum_r f_r K_r a_r / sum_r f_r a_r,    G = sum_r f_r G_r b_r / sum_r f_r b_r,

    the sums running over matrix and inclusions. Algebraically this equals the HS-Walpole functional
    with the matrix as comparison medium, hence it is the HS lower bound when the matrix is the
    softest phase in both K and G, and the upper bound when it is the stiffest.

    Examples
    --------
    >>> r = mori_tanaka_spheres(1.0, 1.0, [(3.0, 1.0, 0.5)])  # equal G: Hill's exact K
    >>> round(r["K"], 12), round(r["G"], 12)
    (1.7, 1.0)
    """
    dim = _check_dim(dim)
    Km = _as_modulus(Km, "Km", positive=True)
    Gm = _as_modulus(Gm, "Gm", positive=True)
    inc = _as_inclusions(inclusions)
    Kr = np.concatenate([[Km], inc[:, 0]])
    Gr = np.concatenate([[Gm], inc[:, 1]])
    fr = np.concatenate([[max(0.0, 1.0 - inc[:, 2].sum())], inc[:, 2]])
    ks = _bulk_constraint(Gm, dim)
    z = _shear_constraint(Km, Gm, dim)
    a = (Km + ks) / (Kr + ks)
    b = (Gm + z) / (Gr + z)
    return {
        "K": float(np.sum(fr * Kr * a) / np.sum(fr * a)),
        "G": float(np.sum(fr * Gr * b) / np.sum(fr * b)),
    }


def _sc_bulk(K: np.ndarray, f: np.ndarray, G: float, dim: int) -> float:
    """Solution K of the self-consistent bulk equation for a given effective G (explicit in K)."""
    ks = _bulk_constraint(G, dim)
    if ks == 0.0:
        return 0.0 if np.any(K == 0) else float(1.0 / np.sum(f / K))  # limit G -> 0
    w = f / (K + ks)
    return float(np.sum(w * K) / np.sum(w))


def self_consistent_spheres(
    K, G, fractions, dim: int = 3, *, rtol: float = 1e-12, maxiter: int = 500
) -> dict:
    """Self-consistent estimate of a composite of spherical (3D) or circular (2D) phases.

    Parameters
    ----------
    K, G : (n,) array_like
        Phase bulk and shear moduli [Pa], finite and non-negative (``0, 0`` is a void; 2D: ``K2``).
    fractions : (n,) array_like
        Volume fractions, non-negative, summing to 1.
    dim : {3, 2}
    rtol : float
        Relative tolerance on the root ``G`` (default 1e-12).
    maxiter : int
        Iteration limit of the root finder.

    Returns
    -------
    dict
        ``K`` and ``G`` [Pa].

    Raises
    ------
    SelfConsistentError
        (a RuntimeError) if the root finder does not converge.

    Notes
    -----
    Every phase is a ball embedded in the unknown effective medium (K, G); requiring the average
    dilute strain to equal the applied strain gives

        sum_r f_r (K_r - K) / (K_r + K*(G)) = 0,     sum_r f_r (G_r - G) / (G_r + zeta(K, G)) = 0.

    The first equation is linear in K for a given G, ``K(G) = sum w_r K_r / sum w_r`` with
    ``w_r = f_r / (K_r + K*(G))``. Substituting it leaves one scalar equation ``F(G) = 0`` that is
    solved by Brent's method on ``(1e-14 G_max, G_max]`` (``F(G_max) <= 0``), to ``rtol`` relative.

    Voids (and fluids, ``G_r = 0``) at high fraction: the self-consistent scheme predicts loss of
    rigidity at a finite concentration (for voids in 3D at porosity 1/2, in 2D at 1/3, whatever
    the solid's Poisson ratio). Beyond it there is no positive root and the only solution is the
    degenerate ``G = 0``; the function then returns ``G = 0`` and ``K = K(0)`` (0 with voids,
    the Reuss value otherwise) instead of raising. The same answer is given when the root lies
    below ``1e-14 G_max``.

    Examples
    --------
    >>> r = self_consistent_spheres([1.0, 0.0], [1.0, 0.0], [0.4, 0.6])  # 60 % voids in 3D
    >>> r["K"], r["G"]
    (0.0, 0.0)
    """
    dim = _check_dim(dim)
    K = _as_moduli(K, "K")
    G = _as_moduli(G, "G")
    if G.shape != K.shape:
        raise ValueError(f"`K` and `G` must have the same length; got {K.shape[0]} and {G.shape[0]}.")
    f = _as_fractions(fractions, K.shape[0])
    if not (isinstance(rtol, (numbers.Real, np.floating)) and 4 * np.finfo(float).eps <= rtol < 1):
        raise ValueError(f"`rtol` must be a real number in [{4 * np.finfo(float).eps:.3g}, 1); got {rtol!r}.")
    present = f > 0
    K, G, f = K[present], G[present], f[present]
    Gmax = float(G.max())
    if Gmax == 0.0:
        return {"K": _sc_bulk(K, f, 0.0, dim), "G": 0.0}

    def residual(g: float) -> float:
        k = _sc_bulk(K, f, g, dim)
        z = _shear_constraint(k, g, dim)
        return float(np.sum(f * (G - g) / (G + z)))

    g_lo = 1e-14 * Gmax
    if residual(Gmax) >= 0.0:  # all G_r equal: the root is G_max itself
        g = Gmax
    elif residual(g_lo) <= 0.0:
        return {"K": _sc_bulk(K, f, 0.0, dim), "G": 0.0}
    else:
        g, info = brentq(residual, g_lo, Gmax, xtol=rtol * g_lo, rtol=rtol, maxiter=maxiter,
                         full_output=True, disp=False)
        if not info.converged:
            raise SelfConsistentError(
                f"self-consistent estimate did not converge in {maxiter} iterations "
                f"(last G = {g:.6g} Pa, flag {info.flag!r}); raise `maxiter` or loosen `rtol`."
            )
    return {"K": _sc_bulk(K, f, g, dim), "G": float(g)}

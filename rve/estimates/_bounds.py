"""Voigt / Reuss / Hill averages and Hashin-Shtrikman bounds of isotropic phases.

    C_voigt = sum_r f_r C_r,          C_reuss = (sum_r f_r C_r^-1)^-1,     Hill = (V + R) / 2,
    K_HS(G0) = [sum_r f_r / (K_r + K*(G0))]^-1 - K*(G0),
    G_HS(K0, G0) = [sum_r f_r / (G_r + zeta(K0, G0))]^-1 - zeta(K0, G0),

with the lower (upper) HS bounds at the smallest (largest) phase moduli (Walpole 1966); see
``rve.estimates`` for the constraint moduli ``K*`` and ``zeta``.
"""

from __future__ import annotations

import numpy as np

from .. import tensors
from ._common import (
    _as_fractions,
    _as_phases,
    _as_stiffness,
    _as_stiffness_list,
    _bulk_constraint,
    _check_dim,
    _hs_form,
    _shear_constraint,
    _voigt_moduli,
    isotropic_moduli_reuss,
)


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
    K_v, G_v = _voigt_moduli(C_voigt)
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
    ``K_voigt, G_voigt`` are the Voigt projection (``rve.tensors.bulk_shear_from_stiffness``) of ``C_voigt`` and
    ``K_reuss, G_reuss`` the Reuss projection of ``C_reuss``; both projections are linear (in C,
    respectively S), so they equal ``sum f_r K_V,r`` and ``(sum f_r / K_R,r)^-1``. Hill's value is
    the arithmetic mean. For any microstructure ``C_reuss <= C_eff <= C_voigt`` in the Loewner order.

    Examples
    --------
    >>> from rve.estimates import stiffness_from_bulk_shear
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
    >>> from rve.estimates import stiffness_from_bulk_shear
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
    K, G, f = _as_phases(K, G, fractions)
    present = f > 0
    Kmin, Kmax = K[present].min(), K[present].max()
    Gmin, Gmax = G[present].min(), G[present].max()
    return {
        "K_hs_lower": _hs_form(K, f, _bulk_constraint(Gmin, dim)),
        "K_hs_upper": _hs_form(K, f, _bulk_constraint(Gmax, dim)),
        "G_hs_lower": _hs_form(G, f, _shear_constraint(Kmin, Gmin, dim)),
        "G_hs_upper": _hs_form(G, f, _shear_constraint(Kmax, Gmax, dim)),
    }

"""Dilute, Mori-Tanaka and self-consistent estimates of spherical (3D) or circular (2D) inclusions.

With the dilute concentrations ``a_r = (Km + K*) / (K_r + K*)``, ``b_r = (Gm + zeta) / (G_r + zeta)``
in the matrix (Km, Gm):

    dilute:        K = Km + phi (Ki - Km) a_i,             G = Gm + phi (Gi - Gm) b_i
    Mori-Tanaka:   K = sum f_r K_r a_r / sum f_r a_r,      G = sum f_r G_r b_r / sum f_r b_r
    self-consistent (reference = effective medium):
                   sum f_r (K_r - K) / (K_r + K*(G)) = 0,  sum f_r (G_r - G) / (G_r + zeta(K, G)) = 0.
"""

from __future__ import annotations

import numbers

import numpy as np
from scipy.optimize import brentq

from ._common import (
    _FRACTION_ATOL,
    SelfConsistentError,
    _as_fraction,
    _as_moduli,
    _as_modulus,
    _as_phases,
    _bulk_constraint,
    _check_dim,
    _shear_constraint,
)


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
        Spheres (3) or circular fibres (2).

    Returns
    -------
    dict
        ``{"K": ..., "G": ...}``, the dilute estimate [Pa].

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
        Spatial dimension.

    Returns
    -------
    dict
        ``{"K": ..., "G": ...}``, the effective moduli [Pa].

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
    K, G, f = _as_phases(K, G, fractions)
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

"""Random polycrystals of cubic (3D) or square-symmetric (2D) crystals: HS bounds and self-consistent G.

With ``K`` the crystal's exact bulk modulus, ``G1 = (C11 - C12) / 2`` and ``G2 = C44``, the HS
estimate over a uniform orientation distribution is

    G_HS(G0) = [w1 / (G1 + zeta(K, G0)) + w2 / (G2 + zeta(K, G0))]^-1 - zeta(K, G0),

``w = (2/5, 3/5)`` in 3D and ``(1/2, 1/2)`` in 2D; ``G0 = min(G1, G2)`` gives the lower and
``max(G1, G2)`` the upper bound (Hashin & Shtrikman 1962), ``G0 = G`` the Hershey-Kroner
self-consistent estimate.
"""

from __future__ import annotations

import numbers

import numpy as np

from ..materials import MaterialError
from ._common import SelfConsistentError, _check_dim, _hs_form, _shear_constraint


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
    >>> from rve import material
    >>> al = material("Al")
    >>> b = hashin_shtrikman_cubic_polycrystal(al.C11, al.C12, al.C44)
    >>> round(b["K"] / 1e9, 2), round(b["G_hs_lower"] / 1e9, 2), round(b["G_hs_upper"] / 1e9, 2)
    (76.93, 26.37, 26.37)
    >>> C = material("Al_2D").stiffness  # the in-plane aluminium of eq. 3.3.14
    >>> b = hashin_shtrikman_cubic_polycrystal(C[0, 0], C[0, 1], C[2, 2], dim=2)
    >>> round(b["K"] / 1e9, 2), round(b["G_hs_lower"] / 1e9, 2), round(b["G_hs_upper"] / 1e9, 2)
    (85.2, 25.55, 25.56)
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
    >>> from rve import material
    >>> cu = material("Cu")
    >>> round(self_consistent_cubic_polycrystal(cu.C11, cu.C12, cu.C44) / 1e9, 2)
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

"""Eshelby tensors of spheroids and ellipsoids, and the Mori-Tanaka estimate of ellipsoidal inclusions.

Conventions
-----------
Fourth-order tensors are returned as full ``(3, 3, 3, 3)`` arrays (the Eshelby tensor maps an
eigenstrain to a strain, so neither Voigt factor convention is natural for it); stiffnesses are
Voigt ``(6, 6)`` matrices as everywhere in ``rve`` (order 11, 22, 33, 23, 13, 12, engineering
shear). Internally every product is taken in Mandel's orthonormal notation (shear rows and columns
times ``sqrt(2)``), where tensor contraction is plain matrix multiplication.

An inclusion's *frame* has its semi-axes ``a1, a2, a3`` along its local x, y, z; a rotation ``R``
(columns = the inclusion axes in the sample frame) takes it to the sample. A spheroid has
``a1 = a2 = a`` and symmetry axis local z with ``a3 = c``; its aspect ratio is ``alpha = c / a``
(``alpha > 1`` prolate: fibres; ``alpha < 1`` oblate: platelets).

Eshelby tensor (closed form, spheroid, isotropic matrix of Poisson ratio nu)
----------------------------------------------------------------------------
Eshelby's tensor of an ellipsoid in an isotropic matrix depends on the depolarisation integrals
``I_i = 2 pi a1 a2 a3 int_0^inf du / ((a_i^2 + u) Delta(u))`` and
``I_ij = 2 pi a1 a2 a3 int_0^inf du / ((a_i^2 + u)(a_j^2 + u) Delta(u))``,
``Delta = sqrt((a1^2 + u)(a2^2 + u)(a3^2 + u))`` (Mura 1987, section 11):

    S_iiii = 3 a_i^2 I_ii / (8 pi (1 - nu)) + (1 - 2 nu) I_i / (8 pi (1 - nu))
    S_iijj = a_j^2 I_ij / (8 pi (1 - nu)) - (1 - 2 nu) I_i / (8 pi (1 - nu))          (i != j)
    S_ijij = (a_i^2 + a_j^2) I_ij / (16 pi (1 - nu)) + (1 - 2 nu)(I_i + I_j) / (16 pi (1 - nu))

(and the minor-symmetric partners; all other components vanish). For a spheroid the integral of
``I_1`` is elementary. With ``u = a^2 t`` it is ``I_1 = 2 pi alpha int_0^inf dt / ((1 + t)^2
sqrt(alpha^2 + t))``; substituting ``s = sqrt(alpha^2 + t)``:

    prolate (alpha > 1):  I_1 = 2 pi alpha / (alpha^2 - 1)^(3/2) [alpha sqrt(alpha^2 - 1) - acosh(alpha)]
    oblate  (alpha < 1):  I_1 = 2 pi alpha / (1 - alpha^2)^(3/2) [acos(alpha) - alpha sqrt(1 - alpha^2)]

and the rest follows from the identities ``I_1 + I_2 + I_3 = 4 pi``, ``I_12 = I_11`` (equal axes),
``I_13 = (I_3 - I_1) / (a^2 - c^2)``, ``3 I_11 + I_12 + I_13 = 4 pi / a^2`` and
``3 I_33 + 2 I_13 = 4 pi / c^2`` (the last two from integrating ``d/du`` of ``1 / Delta``). Near
``alpha = 1`` these differences cancel (at ``|alpha - 1| = 1e-4`` only five digits are left), so
for ``|alpha - 1| < 0.01`` the four integrals ``I_1, I_13, I_11, I_33`` are taken by adaptive
1D quadrature (``scipy.integrate.quad``) of their definitions instead, which is well conditioned
there (the two agree to 1e-11 at ``|alpha - 1| = 0.01``).

Hill's polarisation tensor (numerical, any ellipsoid, any matrix)
-----------------------------------------------------------------
The independent route is the surface integral over unit wave vectors ``xi``
(Willis 1977, Mura eq. 11.39 in Fourier form):

    P_ijkl = a1 a2 a3 / (4 pi) int_{|xi| = 1} [ N_ik(xi) xi_j xi_l ]_sym / |diag(a) xi|^3 dS,
    N = (C0_ijkl xi_j xi_l)^-1   (inverse acoustic tensor),      S = P : C0,

evaluated after the substitution ``xi = normalize(diag(a)^-1 eta)`` (which absorbs the weight,
:func:`polarization_tensor`) with Gauss-Legendre points in ``cos(theta)`` and the trapezoid rule
in ``phi`` over ``eta`` (both converge exponentially for a smooth integrand).

Mori-Tanaka (Benveniste 1987)
-----------------------------
With the dilute strain concentration of inclusion family r in the matrix,
``A_r = [I + S_r C_m^-1 (C_r - C_m)]^-1`` in its frame, rotated to the sample by its orientation,

    C_MT = (f_m C_m + sum_r f_r <C_r A_r>) (f_m I + sum_r f_r <A_r>)^-1

where ``< >`` averages over the family's orientations: a given list of rotations (equal weights),
or the exact average over all rotations, which for any fourth-order tensor with minor symmetries is
its isotropic projection ``<T> = (J :: T) J + (K :: T) / 5 K`` (``J = I (x) I / 3``,
``K = II - J``). For aligned identical inclusions ``C_MT`` equals the Hashin-Shtrikman-Willis
estimate with the matrix as comparison medium (:func:`hashin_shtrikman_spheroids`): a rigorous
lower bound when the matrix is the softest phase and the centres have the inclusions' ellipsoidal
symmetry (Ponte Castaneda and Willis 1995); with the stiffest phase as comparison medium the same
formula gives the upper bound.

References
----------
Eshelby, J. D. (1957). Proc. R. Soc. A 241, 376-396.
Mura, T. (1987). Micromechanics of Defects in Solids, 2nd ed., Nijhoff (section 11).
Benveniste, Y. (1987). Mech. Mater. 6, 147-157.
Willis, J. R. (1977). J. Mech. Phys. Solids 25, 185-202.
Ponte Castaneda, P., Willis, J. R. (1995). J. Mech. Phys. Solids 43, 1919-1951.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from .. import tensors
from ..errors import InputError
from ._common import _as_stiffness

__all__ = [
    "EstimateError",
    "eshelby_spheroid",
    "eshelby_ellipsoid",
    "mori_tanaka",
    "hashin_shtrikman_spheroids",
    "transversely_isotropic_constants",
    "anisotropy_index",
    "polarization_tensor",
    "rotation_to_axis",
]

_SQ2 = math.sqrt(2.0)
_PAIRS = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))
_W = np.array([1.0, 1.0, 1.0, _SQ2, _SQ2, _SQ2])
_J = np.zeros((6, 6))
_J[:3, :3] = 1.0 / 3.0
_I6 = np.eye(6)
_K = _I6 - _J
_SPHERE_TOL = 1e-2
_ISO_RTOL = 1e-8


class EstimateError(InputError):
    """The arguments of an ellipsoidal-inclusion estimate are not valid."""


# -- notation ------------------------------------------------------------------------------------


def _mandel_from_voigt(C: np.ndarray) -> np.ndarray:
    return C * np.outer(_W, _W)


def _voigt_from_mandel(M: np.ndarray) -> np.ndarray:
    return M / np.outer(_W, _W)


def _mandel_from_tensor(T: np.ndarray) -> np.ndarray:
    return np.array([[T[i, j, k, l] for (k, l) in _PAIRS] for (i, j) in _PAIRS]) * np.outer(_W, _W)


def _tensor_from_mandel(M: np.ndarray) -> np.ndarray:
    T = np.zeros((3, 3, 3, 3))
    V = M / np.outer(_W, _W)
    for a, (i, j) in enumerate(_PAIRS):
        for b, (k, l) in enumerate(_PAIRS):
            for p, q in {(i, j), (j, i)}:
                for r, s in {(k, l), (l, k)}:
                    T[p, q, r, s] = V[a, b]
    return T


def _rotation_mandel(R: np.ndarray) -> np.ndarray:
    """(..., 6, 6) Mandel matrices Q of rotations R (..., 3, 3): ``T' = Q T Q^T`` rotates a tensor."""
    R = np.asarray(R, dtype=float)
    Q = np.empty(R.shape[:-2] + (6, 6))
    for a, (i, j) in enumerate(_PAIRS):
        for b, (k, l) in enumerate(_PAIRS):
            v = R[..., i, k] * R[..., j, l]
            if k != l:
                v = v + R[..., i, l] * R[..., j, k]
            Q[..., a, b] = v * _W[a] * _W[b] / (2.0 if k != l else 1.0)
    return Q


# -- Eshelby tensors -----------------------------------------------------------------------------


def _check_nu(nu) -> float:
    if isinstance(nu, bool) or not isinstance(nu, numbers.Real) or not (-1.0 < float(nu) < 0.5):
        raise EstimateError(f"`nu` (matrix Poisson ratio) must be a real number in (-1, 0.5); got {nu!r}. "
                            "Give an isotropic matrix's Poisson ratio.")
    return float(nu)


def _check_aspect(alpha, name: str = "aspect_ratio") -> float:
    if isinstance(alpha, bool) or not isinstance(alpha, numbers.Real) or not (
            math.isfinite(alpha) and alpha > 0):
        raise EstimateError(f"`{name}` must be a finite number > 0 (c / a: > 1 prolate, < 1 oblate); "
                            f"got {alpha!r}.")
    return float(alpha)


def _spheroid_integrals(alpha: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Semi-axes (1, 1, alpha), I_i (3,) and I_ij (3, 3) of a spheroid (module docstring)."""
    a, c = 1.0, alpha
    if abs(alpha - 1.0) < _SPHERE_TOL:
        return _spheroid_integrals_quad(alpha)
    if alpha > 1.0:
        e = alpha * alpha - 1.0
        I1 = 2 * math.pi * alpha / e**1.5 * (alpha * math.sqrt(e) - math.acosh(alpha))
    else:
        e = 1.0 - alpha * alpha
        I1 = 2 * math.pi * alpha / e**1.5 * (math.acos(alpha) - alpha * math.sqrt(e))
    I3 = 4 * math.pi - 2 * I1
    I13 = (I3 - I1) / (a * a - c * c)
    I11 = (4 * math.pi / (a * a) - I13) / 4.0
    I33 = (4 * math.pi / (c * c) - 2 * I13) / 3.0
    Ii = np.array([I1, I1, I3])
    Iij = np.array([[I11, I11, I13], [I11, I11, I13], [I13, I13, I33]])
    return np.array([a, a, c]), Ii, Iij


def _spheroid_integrals_quad(alpha: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The integrals of :func:`_spheroid_integrals` by quadrature of their definitions (a = 1, u = t)."""
    from scipy.integrate import quad

    c2 = alpha * alpha

    def integral(p1: int, p3: int) -> float:  # 2 pi alpha int dt / ((1 + t)^p1 (c^2 + t)^p3 sqrt(c^2 + t))
        def f(t):
            return 1.0 / ((1.0 + t) ** p1 * (c2 + t) ** (p3 + 0.5))
        return 2 * math.pi * alpha * quad(f, 0.0, np.inf, epsabs=0.0, epsrel=1e-13, limit=200)[0]

    I1, I13, I11, I33 = integral(2, 0), integral(2, 1), integral(3, 0), integral(1, 2)
    Ii = np.array([I1, I1, 4 * math.pi - 2 * I1])
    Iij = np.array([[I11, I11, I13], [I11, I11, I13], [I13, I13, I33]])
    return np.array([1.0, 1.0, alpha]), Ii, Iij


def _eshelby_from_integrals(ax: np.ndarray, Ii: np.ndarray, Iij: np.ndarray, nu: float) -> np.ndarray:
    S = np.zeros((3, 3, 3, 3))
    q = 1.0 / (8 * math.pi * (1 - nu))
    r = (1 - 2 * nu) * q
    for i in range(3):
        S[i, i, i, i] = 3 * q * ax[i] ** 2 * Iij[i, i] + r * Ii[i]
        for j in range(3):
            if i == j:
                continue
            S[i, i, j, j] = q * ax[j] ** 2 * Iij[i, j] - r * Ii[i]
            v = 0.5 * q * (ax[i] ** 2 + ax[j] ** 2) * Iij[i, j] + 0.5 * r * (Ii[i] + Ii[j])
            S[i, j, i, j] = S[i, j, j, i] = S[j, i, i, j] = S[j, i, j, i] = v
    return S


def eshelby_spheroid(nu: float, aspect_ratio: float) -> np.ndarray:
    """Eshelby tensor of a spheroid (symmetry axis z, ``aspect_ratio = c / a``) in an isotropic matrix.

    Parameters
    ----------
    nu : float
        Matrix Poisson ratio in (-1, 0.5).
    aspect_ratio : float
        ``c / a`` > 0: 1 sphere, > 1 prolate (fibre), < 1 oblate (platelet).

    Returns
    -------
    (3, 3, 3, 3) float64 ndarray
        ``S_ijkl`` in the spheroid's frame (closed form, module docstring).

    Examples
    --------
    >>> S = eshelby_spheroid(0.3, 1.0)
    >>> round(float(S[0, 0, 0, 0]), 6), round((7 - 5 * 0.3) / (15 * 0.7), 6)
    (0.52381, 0.52381)
    """
    nu = _check_nu(nu)
    ax, Ii, Iij = _spheroid_integrals(_check_aspect(aspect_ratio))
    return _eshelby_from_integrals(ax, Ii, Iij, nu)


def _check_axes(semi_axes) -> np.ndarray:
    try:
        ax = np.asarray(semi_axes, dtype=float)
    except (TypeError, ValueError):
        ax = np.zeros(0)
    if ax.shape != (3,) or not np.all(np.isfinite(ax)) or np.any(ax <= 0):
        raise EstimateError(f"`semi_axes` must be three finite positive lengths (a1, a2, a3); got {semi_axes!r}.")
    return ax / ax.max()


def _sphere_quadrature(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors (m, 3) and weights (m,) integrating over the unit sphere (sum of weights 4 pi)."""
    x, wx = np.polynomial.legendre.leggauss(n)
    phi = np.arange(2 * n) * (math.pi / n)
    st = np.sqrt(1.0 - x * x)
    xi = np.stack([np.outer(st, np.cos(phi)), np.outer(st, np.sin(phi)), np.outer(x, np.ones_like(phi))], -1)
    w = np.outer(wx, np.full(2 * n, math.pi / n))
    return xi.reshape(-1, 3), w.ravel()


def polarization_tensor(C0, semi_axes, n: int = 64) -> np.ndarray:
    """Hill's polarisation tensor P (3, 3, 3, 3) of an ellipsoid in a matrix C0 (Voigt), numerically.

    The quadrature runs over ``eta`` on the unit sphere with ``xi = normalize(diag(a)^-1 eta)``,
    the substitution that turns the weight ``a1 a2 a3 / |diag(a) xi|^3 dS(xi)`` into ``dS(eta)``
    (the Jacobian of that radial projection is ``det(a^-1) / |a^-1 eta|^3``), so that the points
    gather where the integrand of a slender or flat body peaks.
    """
    T0 = tensors.tensor_from_voigt(_as_stiffness(C0, "C0"))
    ax = _check_axes(semi_axes)
    eta, w = _sphere_quadrature(int(n))
    xi = eta / ax
    xi /= np.linalg.norm(xi, axis=1)[:, None]
    N = np.linalg.inv(np.einsum("ijkl,mj,ml->mik", T0, xi, xi))
    P = np.einsum("m,mik,mj,ml->ijkl", w / (4 * math.pi), N, xi, xi)
    P = 0.5 * (P + P.transpose(1, 0, 2, 3))
    return 0.5 * (P + P.transpose(0, 1, 3, 2))


def eshelby_ellipsoid(C0, semi_axes, n: int = 64) -> np.ndarray:
    """Eshelby tensor ``S = P : C0`` of an ellipsoid with any three semi-axes, by numerical quadrature.

    Parameters
    ----------
    C0 : (6, 6) array_like
        Matrix stiffness (Voigt, Pa), in the ellipsoid's frame; any anisotropy.
    semi_axes : (3,) array_like
        Semi-axes along the frame's x, y, z (only their ratios matter).
    n : int, optional
        Gauss-Legendre points in ``cos(theta)`` (``2 n`` in ``phi``).

    Returns
    -------
    (3, 3, 3, 3) float64 ndarray

    Examples
    --------
    >>> from rve.estimates import stiffness_from_bulk_shear
    >>> S = eshelby_ellipsoid(stiffness_from_bulk_shear(2.0, 1.0), (1.0, 1.0, 5.0))
    >>> bool(abs(S - eshelby_spheroid(0.2857142857142857, 5.0)).max() < 1e-8)
    True
    """
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 4:
        raise EstimateError(f"`n` (quadrature points) must be an integer >= 4; got {n!r}.")
    T0 = tensors.tensor_from_voigt(_as_stiffness(C0, "C0"))
    return np.einsum("ijkl,klmn->ijmn", polarization_tensor(C0, semi_axes, n), T0)


# -- orientations --------------------------------------------------------------------------------


def rotation_to_axis(directions) -> np.ndarray:
    """Rotations (n, 3, 3) whose third column is each unit direction (n, 3): local z -> direction."""
    d = np.asarray(directions, dtype=float).reshape(-1, 3)
    d = d / np.linalg.norm(d, axis=1)[:, None]
    helper = np.where(np.abs(d[:, [0]]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    e1 = np.cross(helper, d)
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    e2 = np.cross(d, e1)
    return np.stack([e1, e2, d], axis=-1)


def _orientations(orientation):
    """'random' or (n, 3, 3) rotations of an orientation argument (module docstring of :func:`mori_tanaka`)."""
    if isinstance(orientation, str):
        if orientation == "random":
            return "random"
        if orientation == "aligned":
            return np.eye(3)[None]
        raise EstimateError(f"`orientation` must be 'aligned', 'random', directions (n, 3) or rotations "
                            f"(n, 3, 3); got {orientation!r}.")
    try:
        o = np.asarray(orientation, dtype=float)
    except (TypeError, ValueError):
        o = np.zeros(0)
    if o.ndim in (1, 2) and o.shape[-1] == 3 and o.size and np.all(np.isfinite(o)):
        o = o.reshape(-1, 3)
        if np.all(np.linalg.norm(o, axis=1) > 0):
            return rotation_to_axis(o)
    if o.ndim == 3 and o.shape[1:] == (3, 3) and o.shape[0] > 0:
        eye = np.einsum("nij,nkj->nik", o, o)
        if np.allclose(eye, np.eye(3), atol=1e-8) and np.all(np.linalg.det(o) > 0):
            return o
    raise EstimateError(f"`orientation` must be 'aligned', 'random', nonzero directions (n, 3) or proper "
                        f"rotations (n, 3, 3); got an array of shape {np.shape(orientation)}.")


def _average(M: np.ndarray, rotations) -> np.ndarray:
    """Orientation average of a Mandel tensor M (6, 6) given in the inclusion frame."""
    if isinstance(rotations, str):  # 'random': exact isotropic projection
        return np.trace(_J @ M) * _J + np.trace(_K @ M) / 5.0 * _K
    Q = _rotation_mandel(rotations)
    return np.einsum("nab,bc,ndc->ad", Q, M, Q) / len(Q)


# -- Mori-Tanaka and Hashin-Shtrikman-Willis -----------------------------------------------------


def _isotropic_nu(C: np.ndarray, name: str) -> float:
    K, G = tensors.bulk_shear_from_stiffness(C)
    Ciso = _voigt_from_mandel(3 * K * _J + 2 * G * _K)
    if np.abs(C - Ciso).max() > _ISO_RTOL * np.abs(C).max():
        raise EstimateError(f"`{name}` must be an isotropic stiffness (the spheroid Eshelby tensor is closed form "
                            "for an isotropic reference only); give an isotropic material's C or use "
                            "`eshelby_ellipsoid` for an anisotropic matrix.")
    return (3 * K - 2 * G) / (2 * (3 * K + G))


def _shape_eshelby(C0: np.ndarray, aspect_ratio, semi_axes) -> np.ndarray:
    """Mandel Eshelby tensor of the inclusion shape in the reference C0 (Voigt, isotropic)."""
    if semi_axes is not None:
        if aspect_ratio is not None:
            raise EstimateError("give the shape once: `aspect_ratio` (spheroid) or `semi_axes` (any ellipsoid).")
        _isotropic_nu(C0, "reference stiffness")
        return _mandel_from_tensor(eshelby_ellipsoid(C0, semi_axes))
    alpha = 1.0 if aspect_ratio is None else aspect_ratio
    return _mandel_from_tensor(eshelby_spheroid(_isotropic_nu(C0, "reference stiffness"), _check_aspect(alpha)))


def _check_fraction(fraction) -> float:
    if isinstance(fraction, bool) or not isinstance(fraction, numbers.Real) or not (0.0 <= fraction <= 1.0):
        raise EstimateError(f"`fraction` (inclusion volume fraction) must be a number in [0, 1]; got {fraction!r}.")
    return float(fraction)


def _reference_estimate(C0, Cm, Ci, f, S0, rotations) -> np.ndarray:
    """Mandel ``[sum f_r <C_r T_r>][sum f_r <T_r>]^-1``, ``T_r = [I + P0 (C_r - C0)]^-1``, P0 = S0 C0^-1."""
    P0 = S0 @ np.linalg.inv(C0)
    Tm = np.linalg.inv(_I6 + P0 @ (Cm - C0))
    Ti = np.linalg.inv(_I6 + P0 @ (Ci - C0))
    num = (1 - f) * _average(Cm @ Tm, rotations) + f * _average(Ci @ Ti, rotations)
    den = (1 - f) * _average(Tm, rotations) + f * _average(Ti, rotations)
    M = num @ np.linalg.inv(den)
    return 0.5 * (M + M.T)


def mori_tanaka(matrix, inclusion, fraction, aspect_ratio=None, *, orientation="aligned",
                semi_axes=None) -> np.ndarray:
    """Mori-Tanaka estimate of ellipsoidal inclusions in an isotropic matrix.

    Parameters
    ----------
    matrix : (6, 6) array_like
        Isotropic matrix stiffness (Voigt, Pa).
    inclusion : (6, 6) array_like
        Inclusion stiffness (Voigt, Pa) in the inclusion's frame (any symmetry; zero matrix: void).
    fraction : float
        Inclusion volume fraction in [0, 1].
    aspect_ratio : float, optional
        Spheroid ``c / a`` (symmetry axis = local z); default 1 (spheres). Exclusive with ``semi_axes``.
    orientation : 'aligned', 'random', (3,) or (n, 3) directions, or (n, 3, 3) rotations
        'aligned': local z along the sample z; a direction array: the spheroid axes (equal weights);
        rotations: local frame -> sample (columns = inclusion axes); 'random': the exact average
        over all rotations (an isotropic C).
    semi_axes : (3,) array_like, optional
        Semi-axes of a general ellipsoid (its Eshelby tensor by quadrature, :func:`eshelby_ellipsoid`).

    Returns
    -------
    (6, 6) float64 ndarray
        ``C_MT`` in the sample frame (Voigt, Pa); see the module docstring.

    Examples
    --------
    >>> from rve.estimates import stiffness_from_bulk_shear, mori_tanaka_spheres
    >>> Cm, Ci = stiffness_from_bulk_shear(58.3e9, 26.9e9), stiffness_from_bulk_shear(227e9, 192e9)
    >>> C = mori_tanaka(Cm, Ci, 0.2, 1.0)
    >>> ref = mori_tanaka_spheres(58.3e9, 26.9e9, [(227e9, 192e9, 0.2)])
    >>> bool(abs(C[3, 3] - ref["G"]) < 1e-3 * ref["G"])
    True
    """
    Cm = _mandel_from_voigt(_as_stiffness(matrix, "matrix"))
    Ci = _mandel_from_voigt(_as_stiffness(inclusion, "inclusion", allow_void=True))
    f = _check_fraction(fraction)
    S = _shape_eshelby(_voigt_from_mandel(Cm), aspect_ratio, semi_axes)
    return _voigt_from_mandel(_reference_estimate(Cm, Cm, Ci, f, S, _orientations(orientation)))


def hashin_shtrikman_spheroids(matrix, inclusion, fraction, aspect_ratio=None, *, orientation="aligned") -> dict:
    """Hashin-Shtrikman-Willis bounds of a two-phase composite with spheroidal two-point statistics.

    Parameters
    ----------
    matrix, inclusion : (6, 6) array_like
        Isotropic, well-ordered stiffnesses (Voigt, Pa): one phase has both the larger bulk and the
        larger shear modulus.
    fraction : float
        Inclusion volume fraction.
    aspect_ratio : float, optional
        ``c / a`` of the distribution (and inclusion) shape; default 1.
    orientation : 'aligned', (3,) direction, or 'random'
        Aligned statistics use the spheroid's polarisation tensor; 'random' (isotropic statistics)
        uses the sphere's, i.e. the classical isotropic HS bounds (``aspect_ratio`` is then ignored).

    Returns
    -------
    dict
        ``C_hs_lower``, ``C_hs_upper`` (6, 6) Voigt [Pa]: the comparison medium is the softer and the
        stiffer phase. With the matrix the softer phase ``C_hs_lower`` equals :func:`mori_tanaka`.
    """
    Cm = _as_stiffness(matrix, "matrix")
    Ci = _as_stiffness(inclusion, "inclusion")
    f = _check_fraction(fraction)
    (Km, Gm), (Ki, Gi) = tensors.bulk_shear_from_stiffness(Cm), tensors.bulk_shear_from_stiffness(Ci)
    if (Km - Ki) * (Gm - Gi) < 0:
        raise EstimateError(f"the phases are not well ordered (K {Km:.4g} vs {Ki:.4g}, G {Gm:.4g} vs {Gi:.4g} Pa); "
                            "HS bounds of this form need one phase stiffer in both moduli.")
    rot = _orientations(orientation)
    if isinstance(rot, str) or rot.shape[0] != 1:
        if not isinstance(rot, str):
            raise EstimateError("`orientation` of the HS-Willis bounds must be 'aligned', one direction, or 'random'.")
        rot, aspect_ratio = np.eye(3)[None], 1.0
    soft, stiff = (Cm, Ci) if Km + Gm <= Ki + Gi else (Ci, Cm)
    out = {}
    for key, C0 in (("C_hs_lower", soft), ("C_hs_upper", stiff)):
        S0 = _shape_eshelby(C0, aspect_ratio, None)
        M = _reference_estimate(_mandel_from_voigt(C0), _mandel_from_voigt(Cm), _mandel_from_voigt(Ci), f, S0, rot)
        out[key] = _voigt_from_mandel(M)
    return out


# -- symmetry measures ---------------------------------------------------------------------------


def transversely_isotropic_constants(C, axis: int = 2) -> dict:
    """The five constants of the transversely isotropic part of ``C`` about ``axis`` (0, 1, 2).

    Parameters
    ----------
    C : (6, 6) array_like
        Voigt stiffness [Pa].
    axis : int
        Symmetry axis of the sample frame (x = 0, y = 1, z = 2).

    Returns
    -------
    dict
        ``C11, C12, C13, C33, C44`` [Pa] of the average of ``C`` over rotations about ``axis``
        (written with the axis as 3; ``C66 = (C11 - C12) / 2``), and ``residual``: the Frobenius
        norm (Mandel) of ``C`` minus that average over the norm of ``C`` (0 for an exactly
        transversely isotropic ``C``).

    Examples
    --------
    >>> from rve.estimates import stiffness_from_bulk_shear
    >>> d = transversely_isotropic_constants(stiffness_from_bulk_shear(3.0, 1.5))
    >>> round(d["C11"], 12), round(d["C44"], 12), round(d["residual"], 12)
    (5.0, 1.5, 0.0)
    """
    C = _as_stiffness(C, "C")
    if C.shape != (6, 6) or isinstance(axis, bool) or axis not in (0, 1, 2):
        raise EstimateError(f"`C` must be a (6, 6) stiffness and `axis` 0, 1 or 2; got {C.shape}, {axis!r}.")
    perm = np.roll(np.eye(3), 2 - axis, axis=0)  # sample axis -> local z
    M = _rotation_mandel(perm) @ _mandel_from_voigt(C) @ _rotation_mandel(perm).T
    th = np.arange(12) * (2 * math.pi / 12)  # exact: the components hold Fourier modes up to 4 theta
    c, s = np.cos(th), np.sin(th)
    R = np.zeros((12, 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    Mt = _average(M, R)
    res = float(np.linalg.norm(M - Mt) / np.linalg.norm(M))
    V = _voigt_from_mandel(Mt)
    return {"C11": float(V[0, 0]), "C12": float(V[0, 1]), "C13": float(V[0, 2]), "C33": float(V[2, 2]),
            "C44": float(V[3, 3]), "residual": res}


def anisotropy_index(C) -> float:
    """Distance of ``C`` from its isotropic (Voigt) projection, relative: ``|C - C_iso| / |C|`` (Mandel norm).

    Examples
    --------
    >>> from rve.estimates import stiffness_from_bulk_shear
    >>> anisotropy_index(stiffness_from_bulk_shear(3.0, 1.5))
    0.0
    """
    M = _mandel_from_voigt(_as_stiffness(C, "C"))
    if M.shape != (6, 6):
        raise EstimateError(f"`C` must be a (6, 6) stiffness; got shape {M.shape}.")
    return float(np.linalg.norm(M - _average(M, "random")) / np.linalg.norm(M))

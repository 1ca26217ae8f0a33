"""Tensor conventions: the one place where Voigt order, shear factors and rotations are defined.

Voigt order (3D) is 11, 22, 33, 23, 13, 12; strains carry engineering shear (gamma = 2 eps), so
that ``sigma_voigt = C @ eps_voigt`` and the strain energy density is ``0.5 eps_voigt @ C @ eps_voigt``.
In 2D the order is 11, 22, 12.

::

    Voigt index   0    1    2    3    4    5
    tensor pair  11   22   33   23   13   12        (3D)
    Voigt index   0    1    2
    tensor pair  11   22   12                        (2D)

    stiffness  C_voigt[a, b] = C[i, j, k, l]              (no factors)
    strain     e_voigt[a]    = eps[i, j] * (1 if i == j else 2)
    stress     s_voigt[a]    = sigma[i, j]

Orientations are Bunge ZXZ Euler angles (phi1, Phi, phi2) in radians. The Bunge orientation matrix
``g`` is passive and maps sample coordinates to crystal coordinates, ``x_crystal = g @ x_sample``.
``rotation_matrix(angles)`` returns its transpose ``R = g.T`` (crystal -> sample, active), which is
what turns crystal-frame vectors and tensors into the sample frame:
``n_sample = R @ n_crystal`` and ``C_sample = rotate_stiffness(C_crystal, R)``.
``R`` equals ``scipy.spatial.transform.Rotation.from_euler('ZXZ', angles).as_matrix()``
(uppercase: intrinsic rotations).

All quantities are SI: stiffness in Pa, lengths in m.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    "VOIGT_PAIRS_3D",
    "VOIGT_PAIRS_2D",
    "voigt_pairs",
    "voigt_from_tensor",
    "tensor_from_voigt",
    "strain_voigt_from_tensor",
    "strain_tensor_from_voigt",
    "stress_voigt_from_tensor",
    "stress_tensor_from_voigt",
    "rotate_stiffness",
    "rotation_matrix",
    "euler_from_matrix",
    "rotation_matrix_2d",
    "isotropic_stiffness",
    "isotropic_stiffness_2d",
    "plane_stiffness",
    "bulk_shear_from_young_poisson",
    "young_poisson_from_bulk_shear",
    "bulk_shear_from_stiffness",
    "is_positive_definite",
]

VOIGT_PAIRS_3D = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))
VOIGT_PAIRS_2D = ((0, 0), (1, 1), (0, 1))


def voigt_pairs(dim: int) -> tuple[tuple[int, int], ...]:
    """Tensor index pairs in Voigt order for ``dim`` = 2 or 3."""
    if dim == 3:
        return VOIGT_PAIRS_3D
    if dim == 2:
        return VOIGT_PAIRS_2D
    raise ValueError(f"`dim` must be 2 or 3; got {dim!r}.")


def _dim_from_voigt(n: int, name: str) -> int:
    if n == 6:
        return 3
    if n == 3:
        return 2
    raise ValueError(f"`{name}` must be a (6, 6) or (3, 3) Voigt matrix; got size {n}.")


def voigt_from_tensor(C: np.ndarray) -> np.ndarray:
    """Fourth-order stiffness tensor (d, d, d, d) -> Voigt matrix (6, 6) or (3, 3)."""
    C = np.asarray(C, dtype=float)
    if C.ndim != 4 or len(set(C.shape)) != 1 or C.shape[0] not in (2, 3):
        raise ValueError(
            f"`C` must be a (3, 3, 3, 3) or (2, 2, 2, 2) tensor; got shape {C.shape}. "
            "Use `tensor_from_voigt()` for Voigt input."
        )
    pairs = voigt_pairs(C.shape[0])
    return np.array([[C[i, j, k, l] for (k, l) in pairs] for (i, j) in pairs])


def tensor_from_voigt(C: np.ndarray) -> np.ndarray:
    """Voigt stiffness (6, 6) or (3, 3) -> fourth-order tensor with minor symmetries."""
    C = np.asarray(C, dtype=float)
    if C.ndim != 2 or C.shape[0] != C.shape[1]:
        raise ValueError(f"`C` must be a square Voigt matrix; got shape {C.shape}.")
    dim = _dim_from_voigt(C.shape[0], "C")
    pairs = voigt_pairs(dim)
    T = np.zeros((dim,) * 4)
    for a, (i, j) in enumerate(pairs):
        for b, (k, l) in enumerate(pairs):
            for p, q in {(i, j), (j, i)}:
                for r, s in {(k, l), (l, k)}:
                    T[p, q, r, s] = C[a, b]
    return T


def strain_voigt_from_tensor(eps: np.ndarray) -> np.ndarray:
    """Symmetric strain tensor -> Voigt vector with engineering shear (gamma = 2 eps)."""
    eps = np.asarray(eps, dtype=float)
    pairs = voigt_pairs(eps.shape[0])
    return np.array([eps[i, j] * (1.0 if i == j else 2.0) for (i, j) in pairs])


def strain_tensor_from_voigt(e: np.ndarray) -> np.ndarray:
    """Voigt strain vector (engineering shear) -> symmetric strain tensor."""
    e = np.asarray(e, dtype=float)
    dim = _dim_from_voigt(e.shape[0], "e")
    eps = np.zeros((dim, dim))
    for a, (i, j) in enumerate(voigt_pairs(dim)):
        v = e[a] if i == j else 0.5 * e[a]
        eps[i, j] = eps[j, i] = v
    return eps


def stress_voigt_from_tensor(sig: np.ndarray) -> np.ndarray:
    """Symmetric stress tensor -> Voigt vector (no factors)."""
    sig = np.asarray(sig, dtype=float)
    return np.array([sig[i, j] for (i, j) in voigt_pairs(sig.shape[0])])


def stress_tensor_from_voigt(s: np.ndarray) -> np.ndarray:
    """Voigt stress vector -> symmetric stress tensor."""
    s = np.asarray(s, dtype=float)
    dim = _dim_from_voigt(s.shape[0], "s")
    sig = np.zeros((dim, dim))
    for a, (i, j) in enumerate(voigt_pairs(dim)):
        sig[i, j] = sig[j, i] = s[a]
    return sig


def rotate_stiffness(C: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotate a Voigt stiffness: ``C'_ijkl = R_ip R_jq R_kr R_ls C_pqrs``.

    ``R`` is (3, 3) for a (6, 6) ``C`` or (2, 2) for a (3, 3) ``C``; it maps the frame in which
    ``C`` is written to the new frame (crystal -> sample for ``R = rotation_matrix(angles)``).
    """
    C = np.asarray(C, dtype=float)
    R = np.asarray(R, dtype=float)
    T = tensor_from_voigt(C)
    if R.shape != (T.shape[0], T.shape[0]):
        raise ValueError(f"`R` must have shape {(T.shape[0],) * 2} for this `C`; got {R.shape}.")
    Tr = np.einsum("ip,jq,kr,ls,pqrs->ijkl", R, R, R, R, T, optimize=True)
    return voigt_from_tensor(Tr)


def rotation_matrix(angles) -> np.ndarray:
    """Bunge ZXZ angles (phi1, Phi, phi2) [rad] -> crystal-to-sample matrix ``R = g.T``.

    Accepts (3,) or (n, 3) and returns (3, 3) or (n, 3, 3).
    """
    a = np.asarray(angles, dtype=float)
    if a.shape[-1] != 3 or a.ndim > 2:
        raise ValueError(f"`angles` must have shape (3,) or (n, 3) in radians; got {a.shape}.")
    return Rotation.from_euler("ZXZ", a).as_matrix()


def euler_from_matrix(R: np.ndarray) -> np.ndarray:
    """Inverse of ``rotation_matrix``: crystal-to-sample matrix -> Bunge angles [rad]."""
    return Rotation.from_matrix(np.asarray(R, dtype=float)).as_euler("ZXZ")


def rotation_matrix_2d(theta: float) -> np.ndarray:
    """In-plane rotation by ``theta`` [rad] (counter-clockwise), crystal -> sample."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def _check_dim_plane(dim, plane) -> int:
    if isinstance(dim, bool) or dim not in (2, 3):
        raise ValueError(f"`dim` must be 2 or 3; got {dim!r}.")
    if plane not in ("strain", "stress"):
        raise ValueError(f"`plane` must be one of 'strain', 'stress'; got {plane!r}.")
    return int(dim)


def bulk_shear_from_young_poisson(E: float, nu: float, dim: int = 3, plane: str = "strain") -> tuple[float, float]:
    """Bulk and shear moduli of an isotropic solid from Young's modulus and Poisson's ratio.

    Parameters
    ----------
    E, nu : float
        Young's modulus [Pa] and Poisson's ratio of the 3D solid.
    dim : {3, 2}
        2 returns the in-plane (area) bulk modulus ``K2`` and shear modulus ``G2`` of the
        ``plane`` reduction (the moduli of :func:`bulk_shear_from_stiffness` of a (3, 3) stiffness).
    plane : {'strain', 'stress'}
        2D assumption (ignored in 3D).

    Returns
    -------
    K, G : float
        ``3D: K = E / (3 (1 - 2 nu))``; plane strain ``K2 = E / (2 (1 + nu)(1 - 2 nu)) = K + G/3``;
        plane stress ``K2 = E / (2 (1 - nu))``; always ``G = E / (2 (1 + nu))``.
    """
    dim = _check_dim_plane(dim, plane)
    G = E / (2.0 * (1.0 + nu))
    if dim == 3:
        return E / (3.0 * (1.0 - 2.0 * nu)), G
    if plane == "strain":
        return E / (2.0 * (1.0 + nu) * (1.0 - 2.0 * nu)), G
    return E / (2.0 * (1.0 - nu)), G


def young_poisson_from_bulk_shear(K: float, G: float, dim: int = 3, plane: str = "strain") -> tuple[float, float]:
    """Young's modulus and Poisson's ratio of the 3D isotropic solid with bulk and shear moduli K, G.

    Parameters
    ----------
    K, G : float
        Bulk and shear modulus [Pa]; for ``dim=2`` the in-plane (area) bulk modulus ``K2`` and
        shear modulus ``G2`` of a plane-strain or plane-stress reduction.
    dim : {3, 2}
    plane : {'strain', 'stress'}
        The 2D reduction ``K2, G2`` belong to (ignored in 3D).

    Returns
    -------
    E, nu : float
        The inverse of :func:`bulk_shear_from_young_poisson`::

            3D:            E = 9 K G / (3 K + G),     nu = (3 K - 2 G) / (2 (3 K + G))
            plane strain:  nu = (K2 - G2) / (2 K2),   E = 2 G2 (1 + nu)
            plane stress:  nu = (K2 - G2) / (K2 + G2), E = 4 K2 G2 / (K2 + G2)

    Examples
    --------
    >>> E, nu = young_poisson_from_bulk_shear(*bulk_shear_from_young_poisson(70e9, 0.3, 2, "stress"), 2, "stress")
    >>> round(E / 1e9, 9), round(nu, 12)
    (70.0, 0.3)
    """
    dim = _check_dim_plane(dim, plane)
    if dim == 3:
        return 9.0 * K * G / (3.0 * K + G), (3.0 * K - 2.0 * G) / (2.0 * (3.0 * K + G))
    if plane == "strain":
        nu = (K - G) / (2.0 * K)
        return 2.0 * G * (1.0 + nu), nu
    nu = (K - G) / (K + G)
    return 4.0 * K * G / (K + G), nu


def bulk_shear_from_stiffness(C: np.ndarray) -> tuple[float, float]:
    """Voigt isotropic projection (K_V, G_V) of a Voigt stiffness, 3D or 2D: the one name of it.

    Parameters
    ----------
    C : (6, 6) or (3, 3) array_like
        Voigt stiffness [Pa] (no symmetry or definiteness check: this is the projection only; a
        void's zero matrix gives (0, 0)).

    Returns
    -------
    K, G : float
        Bulk and shear modulus [Pa]; for a (3, 3) stiffness the area bulk modulus ``K2`` and the
        in-plane shear modulus ``G2`` (``C11 = C22 = K2 + G2``, ``C12 = K2 - G2``, ``C66 = G2``).

    Notes
    -----
    The isotropic projection ``C_iso = 3K J + 2G K`` (3D, ``J = I(x)I / 3``, ``K = I - J``) of a
    fourth-order tensor is its average over all rotations, ``K_V = C_iijj / 9``,
    ``G_V = (C_ijij - C_iijj / 3) / 10``. In 2D ``C_iso = 2 K2 J + 2 G2 K`` with ``J = I(x)I / 2``
    (trace 1) and ``K = I - J`` (trace 2), so ``K2 = C_iijj / 4`` and ``G2 = (C_ijij - C_iijj / 2) / 4``
    with ``C_ijij = C11 + C22 + 2 C66``. In Voigt components:

        3D:  K_V = (C11 + C22 + C33 + 2 (C12 + C13 + C23)) / 9
             G_V = (C11 + C22 + C33 - (C12 + C13 + C23) + 3 (C44 + C55 + C66)) / 15
        2D:  K2_V = (C11 + C22 + 2 C12) / 4,     G2_V = (C11 + C22 - 2 C12 + 4 C66) / 8

    which return (K2, G2) for ``C11 = C22 = K2 + G2``, ``C12 = K2 - G2``, ``C66 = G2``. Rotations
    leave both unchanged. The Reuss projection is ``rve.estimates.isotropic_moduli_reuss``.

    Examples
    --------
    >>> K, G = bulk_shear_from_stiffness(isotropic_stiffness(70e9, 0.3))
    >>> round(K / 1e9, 6), round(G / 1e9, 6)
    (58.333333, 26.923077)
    """
    C = np.asarray(C, dtype=float)
    if C.shape == (3, 3):
        K = (C[0, 0] + C[1, 1] + 2.0 * C[0, 1]) / 4.0
        G = (C[0, 0] + C[1, 1] - 2.0 * C[0, 1] + 4.0 * C[2, 2]) / 8.0
        return float(K), float(G)
    if C.shape != (6, 6):
        raise ValueError(f"`C` must be a (6, 6) or (3, 3) Voigt matrix; got shape {C.shape}.")
    d = C[0, 0] + C[1, 1] + C[2, 2]
    o = C[0, 1] + C[0, 2] + C[1, 2]
    s = C[3, 3] + C[4, 4] + C[5, 5]
    return float((d + 2.0 * o) / 9.0), float((d - o + 3.0 * s) / 15.0)


def isotropic_stiffness(E: float, nu: float) -> np.ndarray:
    """(6, 6) Voigt stiffness of an isotropic solid."""
    lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    mu = E / (2.0 * (1.0 + nu))
    C = np.zeros((6, 6))
    C[:3, :3] = lam
    C[[0, 1, 2], [0, 1, 2]] = lam + 2.0 * mu
    C[[3, 4, 5], [3, 4, 5]] = mu
    return C


def plane_stiffness(C: np.ndarray, plane: str) -> np.ndarray:
    """In-plane (x1, x2) Voigt stiffness (3, 3) of a 3D stiffness (6, 6).

    ``plane="strain"`` keeps the in-plane components (eps_33 = gamma_13 = gamma_23 = 0);
    ``plane="stress"`` condenses out the out-of-plane components at zero out-of-plane stress,
    ``Q = C_pp - C_po C_oo^-1 C_op``.
    """
    C = np.asarray(C, dtype=float)
    if C.shape != (6, 6):
        raise ValueError(f"`C` must be a (6, 6) Voigt matrix; got shape {C.shape}.")
    p = [0, 1, 5]
    o = [2, 3, 4]
    Cpp = C[np.ix_(p, p)]
    if plane == "strain":
        return Cpp.copy()
    if plane == "stress":
        return Cpp - C[np.ix_(p, o)] @ np.linalg.solve(C[np.ix_(o, o)], C[np.ix_(o, p)])
    raise ValueError(f"`plane` must be one of 'strain', 'stress'; got {plane!r}.")


def isotropic_stiffness_2d(E: float, nu: float, plane: str) -> np.ndarray:
    """(3, 3) in-plane Voigt stiffness of an isotropic solid under plane strain or stress."""
    return plane_stiffness(isotropic_stiffness(E, nu), plane)


def is_positive_definite(C: np.ndarray, rtol: float = 1e-12) -> bool:
    """True when the symmetric part of ``C`` has all eigenvalues above ``rtol * max|eig|``."""
    C = np.asarray(C, dtype=float)
    w = np.linalg.eigvalsh(0.5 * (C + C.T))
    return bool(w.min() > rtol * np.abs(w).max())

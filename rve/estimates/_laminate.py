"""Exact effective stiffness of a perfectly bonded periodic laminate.

In-plane strains and the tractions on the layer planes are uniform across the layers, which
gives (``N``: Voigt components containing the normal index, ``P``: the others,
``A = <C_NN^-1>``, ``B = <C_NN^-1 C_NP>``)

    C_NN* = A^-1,   C_NP* = A^-1 B,   C_PP* = <C_PP - C_PN C_NN^-1 C_NP> + B^T A^-1 B.
"""

from __future__ import annotations

import numbers

import numpy as np

from .. import tensors
from ._common import _as_fractions, _as_stiffness_list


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
    >>> from rve.estimates import stiffness_from_bulk_shear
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

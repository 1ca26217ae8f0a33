"""Slow loop-based twins of the numba kernels (the STUMPY ``naive.py`` pattern)."""

import numpy as np


def _sizes_and_strain(model, e):
    """Dimension, particles, volumetric cells and the strain tensor of Voigt ``e`` (zero for None)."""
    from rve.tensors import strain_tensor_from_voigt

    d = model.dim
    E = np.zeros((d, d)) if e is None else strain_tensor_from_voigt(e)
    return d, model.n_particles, max(int(model.n_vcells), 1), E


def energy_naive(model, u, e=None):
    """Total energy of one state u (n, d) with Voigt strain e, by explicit loops over bonds/particles."""
    d, n, G, E = _sizes_and_strain(model, e)
    S = np.zeros((n, G))
    P = np.zeros((n, G))
    U = 0.0
    for b in range(model.n_bonds):
        i, j = model.bonds[b]
        vec = model.vectors[b]
        nb = vec / np.linalg.norm(vec)
        dl = 0.5 * nb @ (u[j] - u[i] + E @ vec)
        U += 2 * 0.5 * model.k[b] * dl * dl  # both ends count 1/2 k dl^2
        c = model.vcell[b]
        S[i, c] += model.w[b, 0] * dl
        S[j, c] += model.w[b, 1] * dl
        P[i, c] += model.tau[b, 0] * dl
        P[j, c] += model.tau[b, 1] * dl
    for p in range(n):
        for c in range(G):
            U += 0.5 * P[p, c] * S[p, c]
    return U


def bond_quantities_naive(model, u, e=None):
    """Half elongations dl (m,), volumetric sums S, P (n, G), bond gradients g = dU/d(dl) (m,) and
    forces f = -dU/du (n, d) of one state, by explicit loops (independent of the kernels).

    From U = sum_b k_b dl_b^2 + sum_pc 1/2 P_pc S_pc with S = sum w dl, P = sum tau dl over the
    particle's bonds in cell c: dU/d(dl_b) = 2 k_b dl_b + sum_ends 1/2 (w_end P + tau_end S), and
    d(dl_b)/du_j = n_b / 2 = -d(dl_b)/du_i.
    """
    d, n, G, E = _sizes_and_strain(model, e)
    m = model.n_bonds
    dl = np.zeros(m)
    nb = np.zeros((m, d))
    for b in range(m):
        i, j = model.bonds[b]
        vec = model.vectors[b]
        nb[b] = vec / np.linalg.norm(vec)
        dl[b] = 0.5 * nb[b] @ (u[j] - u[i] + E @ vec)
    S = np.zeros((n, G))
    P = np.zeros((n, G))
    for b in range(m):
        i, j = model.bonds[b]
        c = model.vcell[b]
        S[i, c] += model.w[b, 0] * dl[b]
        S[j, c] += model.w[b, 1] * dl[b]
        P[i, c] += model.tau[b, 0] * dl[b]
        P[j, c] += model.tau[b, 1] * dl[b]
    g = np.zeros(m)
    f = np.zeros((n, d))
    for b in range(m):
        i, j = model.bonds[b]
        c = model.vcell[b]
        g[b] = (2 * model.k[b] * dl[b] + 0.5 * (model.w[b, 0] * P[i, c] + model.tau[b, 0] * S[i, c])
                + 0.5 * (model.w[b, 1] * P[j, c] + model.tau[b, 1] * S[j, c]))
        f[i] += 0.5 * g[b] * nb[b]
        f[j] -= 0.5 * g[b] * nb[b]
    return dl, S, P, g, f

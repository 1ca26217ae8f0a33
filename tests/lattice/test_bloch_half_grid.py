"""``lattice.calibration.bloch_eigenvalues`` computes half the q grid (``D(-q) = conj(D(q))``) with
real spring terms; here against the plain route: every grid point, ``a_b = 1/2 (exp(i q.r_b) - 1) n_b``
and ``D(q)`` summed bond by bond in complex arithmetic, then the eigenvalues of each point."""

import numpy as np
import pytest

from lattice.calibration import bloch_eigenvalues
from lattice.structures import get_structure


def plain_bloch(structure, k, tau, n_q):
    v = structure.vectors
    n = v / np.linalg.norm(v, axis=1)[:, None]
    d = structure.dim
    recip = 2 * np.pi * np.linalg.inv(structure.cell).T
    f = np.arange(n_q) * (2.0 / n_q)
    F = np.stack(np.meshgrid(*([f] * d), indexing="ij"), axis=-1).reshape(-1, d)[1:]
    out = []
    for q in F @ recip:
        a = 0.5 * (np.exp(1j * (v @ q)) - 1.0)[:, None] * n
        D = sum(k[g] * np.outer(a[b].conj(), a[b]) for b, g in enumerate(structure.group))
        for cell in range(structure.n_vcells):
            inc = np.flatnonzero(structure.vcell == cell)
            X = np.outer(a[inc].sum(0).conj(), (tau[structure.group[inc], None] * a[inc]).sum(0))
            D = D + 0.5 * (X + X.conj().T)
        out.append(np.linalg.eigvalsh(D))
    return np.array(out)


@pytest.mark.parametrize(("name", "shells"), [("sc", 2), ("bcc", 4), ("fcc", 3), ("hex", 4), ("square", 2)])
@pytest.mark.parametrize("n_q", [5, 6])
def test_half_grid_equals_every_point_summed_bond_by_bond(name, shells, n_q):
    s = get_structure(name, shells)
    rng = np.random.default_rng(shells + n_q)
    G = int(s.group.max()) + 1
    k, tau = rng.uniform(0.5, 2.0, G), rng.uniform(-0.3, 0.3, G)  # indefinite D at some q: a real test
    w = bloch_eigenvalues(s, k, tau, n_q=n_q)
    ref = plain_bloch(s, k, tau, n_q)
    assert w.shape == ref.shape == (n_q ** s.dim - 1, s.dim)
    np.testing.assert_allclose(w, ref, rtol=0, atol=1e-12 * np.abs(ref).max())

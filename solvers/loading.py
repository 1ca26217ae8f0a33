"""Macroscopic load paths with mixed strain / stress control on a periodic RVE.

A path is a ray in the space of macroscopic states, parametrized by a load multiplier ``lambda``.
It is given by ``k`` strain constraints and ``nv - k`` stress constraints (Voigt, engineering
shear; ``nv`` = 6 in 3D, 3 in 2D)::

    G e = lambda g            (k rows)
    Q sigma = lambda q        (nv - k rows),    with  Q G^T = 0  and  [G; Q] of full rank.

For a linear (possibly damaged) RVE with secant stiffness ``C`` (``sigma = C e``) the state at
``lambda`` is ``e = lambda e_hat`` with

    [G; Q C] e_hat = [g; q],

a small dense ``nv x nv`` system; it is singular when the RVE cannot carry the path any more
(e.g. a crack cutting the box normal to a uniaxial stress): that is complete failure. Because the
rows of ``Q`` span the complement of the rows of ``G`` under the work pairing ``sigma . e``, a
change ``de`` at fixed ``lambda`` (``G de = 0``, so ``de = Q^T beta``) does the work
``sigma . de = lambda q . beta`` per unit volume: zero when the stress constraints are homogeneous
(``q = 0``, every path built here except ``mixed`` with nonzero stress values).

The scalar strain of a path is ``lambda`` itself and its scalar stress is the work-conjugate
``s = sigma . e / lambda`` (``sigma . de = s dlambda`` along the ray), so that the initial slope of
the curve is ``e_hat . C e_hat``:

========================  ==================================  ============================  =========================
constructor               constraints                         lambda                        s
========================  ==================================  ============================  =========================
``uniaxial_stress(n)``    ``N . e = lambda``, ``sigma || N``  ``n.eps.n``                   ``n.sigma.n``; slope 1/(N.S.N)
``uniaxial_strain(n)``    ``e = lambda n (x) n``              ``n.eps.n``                   ``n.sigma.n``
``shear(i, j)``           ``e = lambda gamma_ij``             ``gamma_ij``                  ``sigma_ij``
``strain_path(E)``        ``e = lambda E``                    multiplier of ``E``           ``sigma . E``
``stress_path(S)``        ``S . e = lambda``, ``sigma || S``  ``S . e``                     ``sigma = s S``
``mixed(strain, stress)`` per Voigt component                 multiplier                    ``sigma . e / lambda``
========================  ==================================  ============================  =========================

(``N`` is the Voigt stress of ``n (x) n``; ``uniaxial_stress`` controls the axial strain, so the
softening branch and snap-backs are followed: the lateral stresses stay exactly zero.) A pure
strain path needs one right-hand side per state (``e_hat`` is fixed); every other path needs the
secant ``C`` and so the ``nv`` unit-strain responses, or one bordered solve of the fluctuation and
the free strain components ``beta`` of ``e = lambda e_G + Q^T beta`` (``LoadPath.strain_basis``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rve.errors import InputError

__all__ = ["LoadPath", "uniaxial_stress", "uniaxial_strain", "shear", "strain_path", "stress_path", "mixed",
           "LOADS", "load_path", "voigt_index"]

#: Condition number above which ``[G; Q C]`` counts as singular (the RVE cannot carry the path).
SINGULAR_COND = 1e12


def _nv(dim: int) -> int:
    if dim not in (2, 3):
        raise InputError(f"`dim` must be 2 or 3; got {dim!r}.")
    return 6 if dim == 3 else 3


def _stress_dyad(n: np.ndarray) -> np.ndarray:
    """Voigt stress (no factor 2) of the dyad n (x) n."""
    if n.size == 3:
        return np.array([n[0] ** 2, n[1] ** 2, n[2] ** 2, n[1] * n[2], n[0] * n[2], n[0] * n[1]])
    return np.array([n[0] ** 2, n[1] ** 2, n[0] * n[1]])


def _strain_dyad(n: np.ndarray) -> np.ndarray:
    """Voigt strain (engineering shear) of the dyad n (x) n."""
    c = _stress_dyad(n)
    c[n.size:] *= 2.0
    return c


def _unit(direction, dim: int) -> np.ndarray:
    n = np.asarray(direction, dtype=float).ravel()
    if n.size != dim or not np.all(np.isfinite(n)) or np.linalg.norm(n) == 0:
        raise InputError(f"`direction` must be a nonzero {dim}-vector; got {direction!r}.")
    return n / np.linalg.norm(n)


def _complement(rows: np.ndarray, nv: int) -> np.ndarray:
    """Orthonormal rows spanning the complement of ``rows`` (Euclidean Voigt pairing)."""
    if rows.shape[0] == 0:
        return np.eye(nv)
    _, s, vt = np.linalg.svd(rows, full_matrices=True)
    r = int(np.sum(s > 1e-12 * s.max()))
    return vt[r:]


@dataclass(frozen=True, slots=True, eq=False)
class LoadPath:
    """A proportional mixed-control path (module docstring). Build it with the constructors."""

    name: str
    dim: int
    G: np.ndarray
    g: np.ndarray
    Q: np.ndarray
    q: np.ndarray
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        nv = _nv(self.dim)
        G = np.atleast_2d(np.asarray(self.G, float)).reshape(-1, nv)
        Q = np.asarray(self.Q, float).reshape(-1, nv)
        g = np.asarray(self.g, float).ravel()
        q = np.asarray(self.q, float).ravel()
        if g.size != G.shape[0] or q.size != Q.shape[0]:
            raise InputError(f"`g` must have one value per row of `G` and `q` one per row of `Q`; got "
                             f"{g.size}/{G.shape[0]} and {q.size}/{Q.shape[0]}.")
        if G.shape[0] + Q.shape[0] != nv:
            raise InputError(f"a path needs {nv} constraints in {self.dim}D (strain rows + stress rows); got "
                             f"{G.shape[0]} + {Q.shape[0]}.")
        M = np.vstack([G, Q])
        if np.linalg.matrix_rank(M) != nv:
            raise InputError("the strain and stress constraint rows of the path must be linearly independent.")
        if G.size and Q.size and np.abs(Q @ G.T).max() > 1e-12 * max(np.abs(G).max(), 1.0) * max(np.abs(Q).max(), 1.0):
            raise InputError("the stress rows `Q` must be orthogonal to the strain rows `G` (work-conjugate control).")
        if not (np.any(g != 0) or np.any(q != 0)):
            raise InputError("the path must load something: `g` and `q` are all zero.")
        for name, a in (("G", G), ("g", g), ("Q", Q), ("q", q)):
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def nv(self) -> int:
        return _nv(self.dim)

    @property
    def strain_controlled(self) -> bool:
        """True for a pure strain path: ``e_hat`` does not depend on the damage (one RHS per state)."""
        return self.Q.shape[0] == 0

    def direction(self, C: np.ndarray | None = None) -> np.ndarray | None:
        """``e_hat`` with ``[G; Q C] e_hat = [g; q]``; None when that system is singular (failure)."""
        if self.strain_controlled:
            return np.linalg.solve(self.G, self.g)
        if C is None:
            raise InputError(f"the {self.name} path needs the secant stiffness `C`.")
        M = np.vstack([self.G, self.Q @ np.asarray(C, float)])
        rhs = np.concatenate([self.g, self.q])
        if not np.all(np.isfinite(M)) or np.linalg.cond(M) > SINGULAR_COND:
            return None
        return np.linalg.solve(M, rhs)

    def strain_basis(self) -> tuple[np.ndarray, np.ndarray]:
        """``(e_G, Q)`` with every strain of the path at load ``lambda`` written ``e = lambda e_G + Q^T beta``.

        ``e_G = G^T (G G^T)^-1 g`` meets the strain constraints (``G e_G = g``) and ``Q e_G = 0``;
        since ``G Q^T = 0``, ``G e = lambda g`` for every ``beta``. The free components ``beta``
        make the energy ``1/2 V e.C e - V lambda q.beta`` stationary exactly when ``Q C e = lambda q``
        (its ``beta``-gradient is ``V (Q sigma - lambda q)``), so minimizing it over ``beta`` (and
        over the fluctuation of a discrete model, whose Schur complement is ``V C``) gives ``e_hat``
        without ``C`` (the one-right-hand-side solve of ``solvers.fracture``).
        """
        if self.G.shape[0] == 0:
            return np.zeros(self.nv), np.array(self.Q)
        e_G = self.G.T @ np.linalg.solve(self.G @ self.G.T, self.g)
        return e_G, np.array(self.Q)

    def relax_work(self, lam: float, de: np.ndarray) -> float:
        """Work per unit volume of the stress constraints over a change ``de`` at fixed ``lambda``."""
        if self.Q.shape[0] == 0 or not np.any(self.q):
            return 0.0
        beta = np.linalg.solve(self.Q @ self.Q.T, self.Q @ np.asarray(de, float))
        return float(lam * self.q @ beta)

    def describe(self) -> str:
        return self.info.get("text", self.name)


def uniaxial_stress(direction, dim: int = 3, *, compression: bool = False) -> LoadPath:
    """Uniaxial stress along ``direction``, controlled by the axial strain ``n.eps.n``; other stresses zero."""
    nv = _nv(dim)
    n = _unit(direction, dim)
    N = _stress_dyad(n)
    Q = _complement(N[None, :], nv)
    sign = -1.0 if compression else 1.0
    return LoadPath("uniaxial-stress", dim, N[None, :], [sign], Q, np.zeros(nv - 1),
                    {"direction": n.tolist(), "text": f"uniaxial {'compression' if compression else 'tension'} "
                     f"(stress) along {np.round(n, 6).tolist()}"})


def uniaxial_strain(direction, dim: int = 3, *, compression: bool = False) -> LoadPath:
    """Uniaxial strain ``e = lambda n (x) n`` (all other strains zero)."""
    nv = _nv(dim)
    n = _unit(direction, dim)
    sign = -1.0 if compression else 1.0
    return LoadPath("uniaxial-strain", dim, np.eye(nv), sign * _strain_dyad(n), np.zeros((0, nv)), [],
                    {"direction": n.tolist(), "text": f"uniaxial strain along {np.round(n, 6).tolist()}"})


def voigt_index(i: int, j: int, dim: int) -> int:
    """Voigt index of the tensor component (i, j) (order 11, 22, 33, 23, 13, 12; 2D: 11, 22, 12)."""
    pairs = [(0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1)] if dim == 3 else [(0, 0), (1, 1), (0, 1)]
    key = (min(i, j), max(i, j))
    if key not in pairs:
        raise InputError(f"component ({i}, {j}) does not exist in {dim}D.")
    return pairs.index(key)


def shear(i: int = 0, j: int = 1, dim: int = 3) -> LoadPath:
    """Simple shear strain ``gamma_ij = lambda`` (engineering), all other strains zero."""
    if i == j:
        raise InputError(f"a shear needs two different axes; got ({i}, {j}).")
    nv = _nv(dim)
    E = np.zeros(nv)
    E[voigt_index(i, j, dim)] = 1.0
    return LoadPath("shear", dim, np.eye(nv), E, np.zeros((0, nv)), [], {"text": f"shear gamma_{i + 1}{j + 1}"})


def strain_path(E, dim: int | None = None) -> LoadPath:
    """Proportional strain path ``e = lambda E`` (Voigt, engineering shear)."""
    E = np.asarray(E, float).ravel()
    dim = {6: 3, 3: 2}.get(E.size) if dim is None else dim
    if dim is None or E.size != _nv(dim):
        raise InputError(f"`E` must be a Voigt strain with 6 (3D) or 3 (2D) components; got {E.size}.")
    return LoadPath("strain", dim, np.eye(E.size), E, np.zeros((0, E.size)), [], {"text": f"strain path {E.tolist()}"})


def stress_path(S, dim: int | None = None) -> LoadPath:
    """Proportional stress path ``sigma = s S``, controlled by the conjugate strain ``S . e = lambda``."""
    S = np.asarray(S, float).ravel()
    dim = {6: 3, 3: 2}.get(S.size) if dim is None else dim
    if dim is None or S.size != _nv(dim) or not np.any(S):
        raise InputError(f"`S` must be a nonzero Voigt stress with 6 (3D) or 3 (2D) components; got {S.tolist()}.")
    Q = _complement(S[None, :], S.size)
    return LoadPath("stress", dim, S[None, :], [1.0], Q, np.zeros(S.size - 1), {"text": f"stress path {S.tolist()}"})


def mixed(strain: dict, stress: dict, dim: int = 3) -> LoadPath:
    """Mixed control per Voigt component: ``e_i = lambda strain[i]``, ``sigma_j = lambda stress[j]``.

    Every Voigt index 0..nv-1 must appear in exactly one of the two dicts.
    """
    nv = _nv(dim)
    keys = sorted(list(strain) + list(stress))
    if keys != list(range(nv)):
        raise InputError(f"`strain` and `stress` must together name each Voigt index 0..{nv - 1} once; got "
                         f"strain {sorted(strain)} and stress {sorted(stress)}.")
    I = np.eye(nv)
    si, ti = sorted(strain), sorted(stress)
    return LoadPath("mixed", dim, I[si], [strain[i] for i in si], I[ti], [stress[i] for i in ti],
                    {"text": f"mixed strain {strain} stress {stress}"})


LOADS = ("uniaxial-stress", "uniaxial-strain", "shear", "hydrostatic")


def load_path(name: str, dim: int, direction=None, *, compression: bool = False) -> LoadPath:
    """Build a named path (the CLI's ``--load``): one of ``LOADS``."""
    if name not in LOADS:
        raise InputError(f"`load` must be one of {', '.join(map(repr, LOADS))}; got {name!r}.")
    if direction is None:
        direction = np.eye(dim)[0]
    if name == "uniaxial-stress":
        return uniaxial_stress(direction, dim, compression=compression)
    if name == "uniaxial-strain":
        return uniaxial_strain(direction, dim, compression=compression)
    if name == "shear":
        return shear(0, 1, dim)
    nv = _nv(dim)
    E = np.zeros(nv)
    E[:dim] = -1.0 if compression else 1.0
    return strain_path(E, dim)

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
(e.g. a crack cutting the box normal to a uniaxial stress): that is complete failure. Its rows mix
dimensionless strain rows with stress rows in the unit of ``C``, so singularity is judged on the
stress block alone (``LoadPath.direction``), relative to a stiffness scale: the same in any unit.
Every constructor refuses NaN, infinite, bool and string values, wrong sizes and bad Voigt indices,
naming the argument (``TypeError`` for a wrong type, ``InputError`` for a wrong value). Because the
rows of ``Q`` span the complement of the rows of ``G`` under the work pairing ``sigma . e``, a
change ``de`` at fixed ``lambda`` (``G de = 0``, so ``de = Q^T beta``) does the work
``sigma . de = lambda q . beta`` per unit volume: zero when the stress constraints are homogeneous
(``q = 0``, every path built here except ``mixed`` with nonzero stress values).

The scalar strain of a path is ``lambda`` itself and its scalar stress is the work-conjugate
``s = sigma . e / lambda`` (``sigma . de = s dlambda`` along the ray), so that the initial slope of
the curve is ``e_hat . C e_hat``:

========================  ==================================  ===================  ================================
constructor               constraints                         lambda               s
========================  ==================================  ===================  ================================
``uniaxial_stress(n)``    ``N . e = lambda``, ``sigma || N``  ``n.eps.n``          ``n.sigma.n``; slope 1/(N.S.N)
``uniaxial_strain(n)``    ``e = lambda n (x) n``              ``n.eps.n``          ``n.sigma.n``
``shear(i, j)``           ``e = lambda gamma_ij``             ``gamma_ij``         ``sigma_ij``
``strain_path(E)``        ``e = lambda E``                    multiplier of ``E``  ``sigma . E``
``stress_path(S)``        ``S . e = lambda``, ``sigma || S``  ``S . e``            ``sigma = s S``
``mixed(strain, stress)`` per Voigt component                 multiplier           ``sigma . e / lambda``
========================  ==================================  ===================  ================================

(``N`` is the Voigt stress of ``n (x) n``; ``uniaxial_stress`` controls the axial strain, so the
softening branch and snap-backs are followed: the lateral stresses stay exactly zero.) A pure
strain path needs one right-hand side per state (``e_hat`` is fixed); every other path needs the
secant ``C`` and so the ``nv`` unit-strain responses, or one bordered solve of the fluctuation and
the free strain components ``beta`` of ``e = lambda e_G + Q^T beta`` (``LoadPath.strain_basis``).
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from rve._validation import as_real_array
from rve.errors import InputError

from ._validation import as_choice, as_finite, as_flag, as_vector

__all__ = ["LoadPath", "uniaxial_stress", "uniaxial_strain", "shear", "strain_path", "stress_path", "mixed",
           "LOADS", "load_path", "voigt_index"]

#: ``[G; Q C]`` counts as singular (the RVE cannot carry the path) when the smallest singular value
#: of its stress block ``P C P^T`` (``P`` an orthonormal basis of the rows of ``Q``) is at most
#: ``1 / SINGULAR_COND`` times the larger of its largest one and the caller's stiffness ``scale``
#: (``LoadPath.direction``): a dimensionless test, the same in Pa, GPa or any unit.
SINGULAR_COND = 1e12


def _as_dim(dim) -> int:
    if isinstance(dim, (bool, np.bool_)) or not isinstance(dim, numbers.Integral):
        raise TypeError(f"`dim` must be the integer 2 or 3; got {type(dim).__name__} {dim!r}.")
    if dim not in (2, 3):
        raise InputError(f"`dim` must be 2 or 3; got {dim!r}.")
    return int(dim)


def _nv(dim: int) -> int:
    return 6 if _as_dim(dim) == 3 else 3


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
    n = as_vector(direction, "direction", dim)
    with np.errstate(over="ignore", under="ignore"):
        norm = float(np.linalg.norm(n))
        if np.any(n) and not 0 < norm < np.inf:  # |n|^2 over- or underflows: scale first
            n = n / np.abs(n).max()
            norm = float(np.linalg.norm(n))
    if not norm > 0:
        raise InputError(f"`direction` must be a nonzero {dim}-vector; got {np.asarray(direction).tolist()}.")
    return n / norm


def _rows(value, name: str, nv: int) -> np.ndarray:
    """Constraint rows: a (k, nv) array, one row as an (nv,) vector, or an empty sequence (k = 0)."""
    a = as_real_array(value, name, finite=False)
    if a.size == 0:
        return np.zeros((0, nv))
    if a.ndim == 1 and a.size == nv:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != nv:
        raise InputError(f"`{name}` must have shape (k, {nv}) (one Voigt row per constraint); got shape {a.shape}.")
    if not np.all(np.isfinite(a)):
        raise InputError(f"`{name}` must be finite; got {a.tolist()}.")
    return a


def _values(value, name: str) -> np.ndarray:
    a = as_real_array(value, name, finite=False)
    if a.ndim > 1:
        raise InputError(f"`{name}` must be a 1-D sequence (one value per constraint row); got shape {a.shape}.")
    a = a.ravel()
    if not np.all(np.isfinite(a)):
        raise InputError(f"`{name}` must be finite; got {a.tolist()}.")
    return a


def _voigt_vector(value, name: str, dim) -> tuple[np.ndarray, int]:
    """A Voigt vector (6 components in 3D, 3 in 2D) and its dimension (``dim`` None: from the size)."""
    v = as_vector(value, name)
    if dim is None:
        if v.size not in (3, 6):
            raise InputError(f"`{name}` must be a Voigt vector with 6 (3D) or 3 (2D) components; got {v.size}.")
        dim = 3 if v.size == 6 else 2
    nv = _nv(dim)
    if v.size != nv:
        raise InputError(f"`{name}` must have {nv} Voigt components in {dim}D; got {v.size}.")
    if not np.any(v):
        raise InputError(f"`{name}` must be nonzero (a path must load something); got {v.tolist()}.")
    return v, dim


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
        if not isinstance(self.name, str) or not self.name:
            raise TypeError(f"`name` must be a non-empty string; got {self.name!r}.")
        dim = _as_dim(self.dim)
        nv = _nv(dim)
        if not isinstance(self.info, Mapping):
            raise TypeError(f"`info` must be a mapping (dict); got {type(self.info).__name__}.")
        G, Q = _rows(self.G, "G", nv), _rows(self.Q, "Q", nv)
        g, q = _values(self.g, "g"), _values(self.q, "q")
        if g.size != G.shape[0] or q.size != Q.shape[0]:
            raise InputError(f"`g` must have one value per row of `G` and `q` one per row of `Q`; got "
                             f"{g.size}/{G.shape[0]} and {q.size}/{Q.shape[0]}.")
        if G.shape[0] + Q.shape[0] != nv:
            raise InputError(f"a path needs {nv} constraints in {dim}D (strain rows `G` + stress rows `Q`); got "
                             f"{G.shape[0]} + {Q.shape[0]}.")
        M = np.vstack([G, Q])
        norms = np.linalg.norm(M, axis=1)
        # rank of the row-normalized rows: independent of the scale of either block
        if np.any(norms == 0) or np.linalg.matrix_rank(M / norms[:, None]) != nv:
            raise InputError("the strain rows `G` and stress rows `Q` of the path must be nonzero and linearly "
                             "independent.")
        if G.size and Q.size and np.abs(Q @ G.T).max() > 1e-12 * np.abs(G).max() * np.abs(Q).max():
            raise InputError("the stress rows `Q` must be orthogonal to the strain rows `G` (work-conjugate control).")
        if not (np.any(g != 0) or np.any(q != 0)):
            raise InputError("the path must load something: `g` and `q` are all zero.")
        object.__setattr__(self, "dim", dim)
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

    def direction(self, C: np.ndarray | None = None, scale: float | None = None) -> np.ndarray | None:
        """``e_hat`` with ``[G; Q C] e_hat = [g; q]``; None when that system is singular (failure).

        Writing ``e = G^T a + P^T b`` (``P`` an orthonormal basis of the rows of ``Q``, which span
        the complement of those of ``G``), the strain rows fix ``a`` and the stress rows leave
        ``Q C P^T b = q - Q C G^T a``: the system is singular exactly when the stress block
        ``S = P C P^T`` is. It counts as singular when ``s_min(S) <= max(s_max(S), scale) /
        SINGULAR_COND``; ``scale`` (a stiffness in the unit of ``C``, e.g. that of the intact RVE)
        makes a one-row block testable too. Both sides scale with ``C``: the test does not depend on
        the unit of the stiffness (the rows of ``G`` are dimensionless, those of ``Q C`` are not).
        """
        if self.strain_controlled:
            return np.linalg.solve(self.G, self.g)
        if C is None:
            raise InputError(f"the {self.name} path needs the secant stiffness `C`.")
        C = np.asarray(C, float)
        if C.shape != (self.nv, self.nv):
            raise InputError(f"`C` must be the ({self.nv}, {self.nv}) Voigt stiffness of a {self.dim}D RVE; got "
                             f"shape {C.shape}.")
        if not np.all(np.isfinite(C)):
            return None
        P = _complement(self.G, self.nv)
        s = np.linalg.svd(P @ C @ P.T, compute_uv=False)
        ref = s[0] if scale is None else max(s[0], float(scale))
        if not s[-1] > ref / SINGULAR_COND:
            return None
        M = np.vstack([self.G, self.Q @ C])
        return np.linalg.solve(M, np.concatenate([self.g, self.q]))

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
    sign = -1.0 if as_flag(compression, "compression") else 1.0
    N = _stress_dyad(n)
    Q = _complement(N[None, :], nv)
    return LoadPath("uniaxial-stress", dim, N[None, :], [sign], Q, np.zeros(nv - 1),
                    {"direction": n.tolist(), "text": f"uniaxial {'compression' if compression else 'tension'} "
                     f"(stress) along {np.round(n, 6).tolist()}"})


def uniaxial_strain(direction, dim: int = 3, *, compression: bool = False) -> LoadPath:
    """Uniaxial strain ``e = lambda n (x) n`` (all other strains zero)."""
    nv = _nv(dim)
    n = _unit(direction, dim)
    sign = -1.0 if as_flag(compression, "compression") else 1.0
    return LoadPath("uniaxial-strain", dim, np.eye(nv), sign * _strain_dyad(n), np.zeros((0, nv)), [],
                    {"direction": n.tolist(), "text": f"uniaxial strain along {np.round(n, 6).tolist()}"})


def _axis(value, name: str, dim: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"`{name}` must be an axis index (an integer 0..{dim - 1}); got {type(value).__name__} "
                        f"{value!r}.")
    if not 0 <= value < dim:
        raise InputError(f"`{name}` must be an axis index 0..{dim - 1} in {dim}D; got {value}.")
    return int(value)


def voigt_index(i: int, j: int, dim: int) -> int:
    """Voigt index of the tensor component (i, j) (order 11, 22, 33, 23, 13, 12; 2D: 11, 22, 12)."""
    dim = _as_dim(dim)
    i, j = _axis(i, "i", dim), _axis(j, "j", dim)
    pairs = [(0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1)] if dim == 3 else [(0, 0), (1, 1), (0, 1)]
    return pairs.index((min(i, j), max(i, j)))


def shear(i: int = 0, j: int = 1, dim: int = 3) -> LoadPath:
    """Simple shear strain ``gamma_ij = lambda`` (engineering), all other strains zero."""
    nv = _nv(dim)
    k = voigt_index(i, j, dim)
    if i == j:
        raise InputError(f"a shear needs two different axes `i` and `j`; got ({i}, {j}).")
    E = np.zeros(nv)
    E[k] = 1.0
    return LoadPath("shear", dim, np.eye(nv), E, np.zeros((0, nv)), [], {"text": f"shear gamma_{i + 1}{j + 1}"})


def strain_path(E, dim: int | None = None) -> LoadPath:
    """Proportional strain path ``e = lambda E`` (Voigt, engineering shear); ``dim`` None: from the size of ``E``."""
    E, dim = _voigt_vector(E, "E", dim)
    return LoadPath("strain", dim, np.eye(E.size), E, np.zeros((0, E.size)), [], {"text": f"strain path {E.tolist()}"})


def stress_path(S, dim: int | None = None) -> LoadPath:
    """Proportional stress path ``sigma = s S``, controlled by the conjugate strain ``S . e = lambda``."""
    S, dim = _voigt_vector(S, "S", dim)
    Q = _complement(S[None, :], S.size)
    return LoadPath("stress", dim, S[None, :], [1.0], Q, np.zeros(S.size - 1), {"text": f"stress path {S.tolist()}"})


def _components(values, name: str, nv: int) -> dict:
    """``{voigt index: finite value}`` from a mapping with integer keys 0..nv-1."""
    if not isinstance(values, Mapping):
        raise TypeError(f"`{name}` must be a dict {{Voigt index: value}}; got {type(values).__name__} {values!r}.")
    out = {}
    for key, v in values.items():
        if isinstance(key, (bool, np.bool_)) or not isinstance(key, numbers.Integral):
            raise TypeError(f"`{name}` keys must be Voigt indices (integers 0..{nv - 1}); got {type(key).__name__} "
                            f"{key!r}.")
        if not 0 <= key < nv:
            raise InputError(f"`{name}` keys must be Voigt indices 0..{nv - 1}; got {key}.")
        out[int(key)] = as_finite(v, f"{name}[{key}]")
    return out


def mixed(strain: dict, stress: dict, dim: int = 3) -> LoadPath:
    """Mixed control per Voigt component: ``e_i = lambda strain[i]``, ``sigma_j = lambda stress[j]``.

    Every Voigt index 0..nv-1 must appear in exactly one of the two dicts, and at least one value
    must be nonzero. Stress values are in the unit of the stiffness (Pa), per unit load.
    """
    nv = _nv(dim)
    strain, stress = _components(strain, "strain", nv), _components(stress, "stress", nv)
    keys = sorted(list(strain) + list(stress))
    if keys != list(range(nv)):
        raise InputError(f"`strain` and `stress` must together name each Voigt index 0..{nv - 1} once; got "
                         f"strain {sorted(strain)} and stress {sorted(stress)}.")
    if not any(list(strain.values()) + list(stress.values())):
        raise InputError(f"`strain` and `stress` must not all be zero (a path must load something); got strain "
                         f"{strain} and stress {stress}.")
    I = np.eye(nv)
    si, ti = sorted(strain), sorted(stress)
    return LoadPath("mixed", dim, I[si], [strain[i] for i in si], I[ti], [stress[i] for i in ti],
                    {"text": f"mixed strain {strain} stress {stress}"})


LOADS = ("uniaxial-stress", "uniaxial-strain", "shear", "hydrostatic")


def load_path(name: str, dim: int, direction=None, *, compression: bool = False) -> LoadPath:
    """Build a named path (the CLI's ``--load``): one of ``LOADS``.

    ``direction`` (default the first axis) applies to the uniaxial loads only; 'shear' (gamma_12)
    and 'hydrostatic' refuse one, and 'shear' refuses ``compression`` (the sign of a shear is a
    choice of axes, not a compression).
    """
    name = as_choice(name, "load", LOADS)
    nv = _nv(dim)
    compression = as_flag(compression, "compression")
    if direction is not None and name in ("shear", "hydrostatic"):
        raise InputError(f"`direction` does not apply to the {name!r} load; got {direction!r}. Drop it, or use "
                         "'uniaxial-stress' / 'uniaxial-strain'.")
    if name == "shear" and compression:
        raise InputError("`compression` does not apply to the 'shear' load; got True.")
    if direction is None:
        direction = np.eye(dim)[0]
    if name == "uniaxial-stress":
        return uniaxial_stress(direction, dim, compression=compression)
    if name == "uniaxial-strain":
        return uniaxial_strain(direction, dim, compression=compression)
    if name == "shear":
        return shear(0, 1, dim)
    E = np.zeros(nv)
    E[:dim] = -1.0 if compression else 1.0
    return strain_path(E, dim)

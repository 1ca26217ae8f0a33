"""Bond parameters of the VCPM lattice from a target stiffness, and the inverse map.

Energy of one particle (dissertation eqs. 2.4.1-2.4.4 and 3.4.2, "half-elongation" convention)::

    U_p = sum_b 1/2 k_b dl_b**2  +  sum_c 1/2 (sum_{b in c} tau_b dl_b) (sum_{b in c} dl_b)

where ``b`` runs over the particle's bonds, ``c`` over its volumetric cells (see ``structures``)
and ``dl_b`` is half the elongation of bond ``b``. When ``tau_b = T`` on a whole cell the second
term is the dissertation's ``1/2 T (sum dl)**2``; per-direction ``tau`` is the orthotropic and
2D-anisotropic form of eqs. 3.2.1 and 3.4.2. (Chapter 2.2 instead writes the volumetric energy as
``1/2 V T eps_v**2``; its ``T`` is a different number for the same physics. We use the 2.3/2.4
convention everywhere.)

Under an affine strain ``eps``, ``dl_b = l_b n_b.eps.n_b`` with ``l_b`` half the bond length. In
Voigt form ``n.eps.n = c_b . e`` with ``c_b = (n1^2, n2^2, n3^2, n2 n3, n1 n3, n1 n2)`` (engineering
shear), so the energy density ``U_p / V_p = 1/2 e.C.e`` gives the *linear* map

    C = 1/V_p [ sum_b k_b l_b^2 c_b c_b^T + sum_c sym( (sum_{b in c} tau_b l_b c_b)(sum_{b in c} l_b c_b)^T ) ]

(``V_p`` the volume per particle; in 2D the area per particle times the thickness). Eq. 3.5.6 of the
dissertation prints an extra factor 1/2 in front of this sum; the closed forms 2.4.8-2.4.12 and
3.4.5, which the tests check, agree with the expression above and not with that factor.

``calibrate`` writes this map as a matrix acting on a few free parameters (a *scheme* that ties
parameters together: per shell, per direction, ...), solves it for the target and accepts the
result only when it reproduces the target exactly and the lattice is stable: the Bloch-wave
(dynamical) matrix ``D(q)`` must be positive semi-definite over the whole Brillouin zone.

Per-direction springs (``calibrate_directions``): write ``C = S + N`` with ``S`` the fully symmetric
part of the tensor (15 components) and ``N`` the rest (6). Springs give
``sum_b k_b l_b^2 n_b^(x)4 / V_p``, which is fully symmetric; a volumetric weight ``t`` on a whole
cubic shell gives ``c t delta (x) delta`` (the shell's ``sum l_b n_b n_b`` is isotropic), whose
non-symmetric part is ``c t (delta(x)delta - J)`` with ``J = sym(delta (x) delta)``. So ``C`` is
representable iff ``N`` is isotropic, i.e. ``N`` is ``(C12 - C44)``-like: true for every rotation of
a cubic or isotropic crystal (for cubic
``C = C12 dd + C44 (d_ik d_jl + d_il d_jk) + (C11 - C12 - 2 C44) sum_i e_i^(x)4`` and only the first
two terms carry a non-symmetric part, both isotropic), and ``t`` is then the same for every
rotation. ``S`` needs bond directions whose ``n^(x)4`` span all 15 dimensions: under the cubic group
the fully symmetric tensors hold an irreducible part ``T1`` (in the l = 4 harmonics) that the <100>,
<110> and <111> directions cannot produce; the bcc <311> shell (4th) and the fcc <211> shell (3rd)
can (``DIRECTION_SHELLS``). The fit then has a 10- (bcc) or 6-dimensional (fcc) null space; of the
exact fits it takes the one closest to shell-uniform springs of the orientation average of ``C``
(rotation covariant: a rotation by a symmetry of the lattice permutes the springs), with every
spring non-negative when some exact fit allows it (a linear programme decides), otherwise with the
smallest possible negative spring and a Bloch-wave stability check.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from rve._validation import as_int, as_real, as_real_array
from rve.errors import InputError
from rve.materials import Isotropic, Material, as_material
from rve.tensors import bulk_shear_from_stiffness

from .options import check_flag
from .structures import DIRECTION_SHELLS, MAX_SHELLS, STRUCTURES, Structure, get_structure

__all__ = [
    "CalibrationError",
    "BondParameters",
    "calibrate",
    "stiffness_from_bonds",
    "bloch_eigenvalues",
    "SCHEMES",
    "bond_strain_rows",
    "calibrate_directions",
]


class CalibrationError(InputError):
    """The target stiffness cannot be represented by, or is unstable on, the requested lattice."""


SCHEMES = {
    "sc": ("shell", "orthotropic"),
    "bcc": ("shell",),
    "fcc": ("shell",),
    "square": ("shell", "orthotropic"),
    "hex": ("shared", "direction"),
}

_SCHEME_TEXT = {
    "shell": "one spring per shell and one volumetric T (isotropic or cubic stiffness)",
    "shared": "one spring and one volumetric T for all shells (isotropic stiffness)",
    "orthotropic": "springs per axis and per face diagonal, T per axis (orthotropic in the lattice frame)",
    "direction": "spring and T per bond direction (general 2D anisotropy; first shell only)",
    "shell-equal": "one spring per shell and one T, the exact fit with k l^2 closest to equal over the shells",
}


@dataclass(frozen=True, slots=True, eq=False)
class BondParameters:
    """Calibrated parameters of one material on one lattice, in the lattice (crystal) frame.

    Attributes
    ----------
    structure : the lattice structure (with its shell count).
    k : (n_groups,) spring parameter of each direction group [N/m in 3D; N/m in 2D for the given
        ``thickness``]. Each of the two particles of a bond counts ``1/2 k dl**2``.
    tau : (n_groups,) volumetric weight of each direction group [same unit as ``k``].
    spacing : conventional cell edge ``a`` [m].
    thickness : out-of-plane thickness for 2D lattices [m] (1 for 3D).
    scheme : which tie scheme produced the parameters.
    target : the stiffness the parameters reproduce (Voigt, lattice frame).
    """

    structure: Structure
    k: np.ndarray
    tau: np.ndarray
    spacing: float
    thickness: float = 1.0
    scheme: str = "custom"
    target: np.ndarray | None = field(default=None)

    def __post_init__(self) -> None:
        for name, a in zip(("k", "tau"), _group_values(self.structure, self.k, self.tau)):
            a = a.copy()
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        for name in ("spacing", "thickness"):
            v = as_real(getattr(self, name), name)
            if v <= 0.0:
                raise ValueError(f"`{name}` must be > 0 m; got {v}.")
            object.__setattr__(self, name, v)
        if not isinstance(self.scheme, str):
            raise TypeError(f"`scheme` must be a str; got {type(self.scheme).__name__}.")
        if self.target is not None:
            nv = 6 if self.structure.dim == 3 else 3
            t = as_real_array(self.target, "target").copy()
            if t.shape != (nv, nv):
                raise ValueError(f"`target` must be None or a ({nv}, {nv}) Voigt matrix; got shape {t.shape}.")
            t.setflags(write=False)
            object.__setattr__(self, "target", t)

    @property
    def stiffness(self) -> np.ndarray:
        """Affine-strain stiffness of the perfect lattice, Voigt, lattice frame [Pa]."""
        return stiffness_from_bonds(self.structure, self.k, self.tau, self.spacing, self.thickness)

    def scaled(self, factor: float) -> BondParameters:
        """Parameters of a material ``factor`` times stiffer."""
        return BondParameters(self.structure, self.k * factor, self.tau * factor, self.spacing,
                              self.thickness, self.scheme,
                              None if self.target is None else self.target * factor)


def bond_strain_rows(n: np.ndarray) -> np.ndarray:
    """Rows ``c_b`` with ``n_b . eps . n_b = c_b . e`` for unit vectors ``n`` (m, d), Voigt ``e``
    with engineering shear: ``(n1^2, n2^2, n3^2, n2 n3, n1 n3, n1 n2)``, in 2D ``(n1^2, n2^2, n1 n2)``."""
    if n.shape[1] == 3:
        return np.stack([n[:, 0] ** 2, n[:, 1] ** 2, n[:, 2] ** 2,
                         n[:, 1] * n[:, 2], n[:, 0] * n[:, 2], n[:, 0] * n[:, 1]], axis=1)
    return np.stack([n[:, 0] ** 2, n[:, 1] ** 2, n[:, 0] * n[:, 1]], axis=1)


def _design(structure: Structure, spacing: float, thickness: float) -> tuple[np.ndarray, np.ndarray]:
    """Return (Dk, Dt), each (nv, nv, n_groups): C = Dk @ k + Dt @ tau."""
    v = structure.vectors * spacing
    L = np.linalg.norm(v, axis=1)
    n = v / L[:, None]
    lb = 0.5 * L
    c = bond_strain_rows(n) * lb[:, None]  # l_b c_b
    Vp = structure.particle_volume * spacing**structure.dim * (thickness if structure.dim == 2 else 1.0)
    nv = c.shape[1]
    G = structure.n_groups
    Dk = np.zeros((nv, nv, G))
    for b in range(len(v)):
        Dk[:, :, structure.group[b]] += np.outer(c[b], c[b])
    Dt = np.zeros((nv, nv, G))
    for cell in range(structure.n_vcells):
        inc = structure.vcell == cell
        S = c[inc].sum(axis=0)
        for b in np.flatnonzero(inc):
            o = np.outer(c[b], S)
            Dt[:, :, structure.group[b]] += 0.5 * (o + o.T)
    return Dk / Vp, Dt / Vp


def stiffness_from_bonds(structure: Structure, k, tau, spacing: float = 1.0, thickness: float = 1.0) -> np.ndarray:
    """Affine-strain Voigt stiffness [Pa] of a perfect lattice with per-group ``k`` and ``tau``.

    The inverse of ``calibrate`` (round trip tested). ``k`` and ``tau`` are real (n_groups,)
    arrays (no strings or bools); ``spacing`` and ``thickness`` lengths in m.
    """
    k, tau = _group_values(structure, k, tau)
    Dk, Dt = _design(structure, _positive_length(spacing, "spacing"), _positive_length(thickness, "thickness"))
    return Dk @ k + Dt @ tau


def _group_values(structure, k, tau) -> tuple[np.ndarray, np.ndarray]:
    """``k`` and ``tau`` as finite float arrays of one value per direction group of ``structure``."""
    if not isinstance(structure, Structure):
        raise TypeError("`structure` must be a lattice.structures.Structure (lattice.structures.get_structure); got "
                        f"{type(structure).__name__}.")
    out = []
    for name, v in (("k", k), ("tau", tau)):
        a = as_real_array(v, name)
        if a.shape != (structure.n_groups,):
            raise ValueError(f"`{name}` must have shape ({structure.n_groups},) for {structure.name} with "
                             f"{structure.n_shells} shells; got {a.shape}.")
        out.append(a)
    return out[0], out[1]


def _tie_matrix(structure: Structure, scheme: str) -> np.ndarray:
    """M with [k; tau] = M @ q for the free parameters q of ``scheme``."""
    G = structure.n_groups
    reps = structure.vectors[structure.half]
    if scheme == "shell":
        shells = structure.shell[structure.half]
        ns = structure.n_shells
        M = np.zeros((2 * G, ns + 1))
        M[np.arange(G), shells] = 1.0
        M[G:, ns] = 1.0
        return M
    if scheme == "shared":
        M = np.zeros((2 * G, 2))
        M[:G, 0] = 1.0
        M[G:, 1] = 1.0
        return M
    if scheme == "direction":
        return np.eye(2 * G)
    if scheme == "orthotropic":
        d = structure.dim
        nz = np.abs(reps) > 1e-9
        if d == 3:
            planes = {(1, 2): 3, (0, 2): 4, (0, 1): 5}
            M = np.zeros((2 * G, 9))
            for g in range(G):
                axes = tuple(np.flatnonzero(nz[g]))
                M[g, axes[0] if len(axes) == 1 else planes[axes]] = 1.0
                for ax in axes:
                    M[G + g, 6 + ax] = 1.0 / len(axes)
            return M
        M = np.zeros((2 * G, 4))
        for g in range(G):
            axes = tuple(np.flatnonzero(nz[g]))
            M[g, axes[0] if len(axes) == 1 else 2] = 1.0
            M[G + g, 3] = 1.0
        return M
    raise ValueError(f"unknown scheme {scheme!r}")


def _applicable(structure: Structure, scheme: str) -> bool:
    if scheme == "direction":
        return structure.n_shells == 1
    if scheme == "orthotropic":
        return structure.name in ("sc", "square") and structure.n_shells == 2
    return True


def bloch_eigenvalues(structure: Structure, k, tau, n_q: int | None = None, spacing: float = 1.0) -> np.ndarray:
    """Eigenvalues (n_q**dim - 1, dim) of the Bloch-wave matrix D(q) over a grid covering the zone.

    For a plane wave ``u_p = U exp(i q.x_p)`` the half elongation of bond ``b`` is ``a_b . U`` with
    ``a_b = c_b n_b``, ``c_b = 1/2 (exp(i q.r_b) - 1)``, and the energy per particle is
    ``1/2 U^H D(q) U`` with

        D(q) = sum_b k_b |c_b|^2 n_b n_b^T + sum_c herm( conj(sum_{b in c} a_b) (sum_{b in c} tau_b a_b)^T ),

    ``|c_b|^2 = (1 - cos q.r_b) / 2``. The lattice is stable iff D(q) is positive semi-definite for
    every q. The grid spans ``[0, 2)`` times each conventional reciprocal vector (``n_q`` points per
    axis, 24 in 3D and 96 in 2D by default, zone-boundary points included; q = 0 left out), a full
    period of the reciprocal lattice for all five structures. ``D(-q) = conj(D(q))`` has the same
    eigenvalues, so they are computed on half the grid and copied to the mirrored points.
    """
    k, tau = _group_values(structure, k, tau)
    spacing = _positive_length(spacing, "spacing")
    v = structure.vectors * spacing
    n = v / np.linalg.norm(v, axis=1)[:, None]
    d = structure.dim
    recip = 2 * np.pi * np.linalg.inv(structure.cell * spacing).T  # rows b_j
    n_q = (24 if d == 3 else 96) if n_q is None else as_int(n_q, "n_q", 2)
    idx = np.stack(np.meshgrid(*([np.arange(n_q)] * d), indexing="ij"), axis=-1).reshape(-1, d)[1:]  # q = 0 out
    lin = np.ravel_multi_index(idx.T, (n_q,) * d)
    mirror = np.ravel_multi_index(((-idx) % n_q).T, (n_q,) * d)  # the grid point of -q (period 2 in f)
    half = lin <= mirror
    theta = (idx[half] * (2.0 / n_q)) @ recip @ v.T  # (nq, z): q . r_b
    cos = np.cos(theta)
    c = 0.5 * (cos - 1.0) + 0.5j * np.sin(theta)
    kb, tb = k[structure.group], tau[structure.group]
    nn = (n[:, :, None] * n[:, None, :]).reshape(-1, d * d)
    D = ((0.5 * (1.0 - cos) * kb) @ nn).reshape(-1, d, d).astype(complex)
    for cell in range(structure.n_vcells):
        inc = structure.vcell == cell
        beta = c[:, inc] @ n[inc]
        alpha = (c[:, inc] * tb[inc]) @ n[inc]
        X = beta.conj()[:, :, None] * alpha[:, None, :]
        D += 0.5 * (X + np.conj(np.swapaxes(X, 1, 2)))
    w_half = np.linalg.eigvalsh(D)
    pos = -np.ones(n_q ** d, dtype=np.int64)
    pos[lin[half]] = np.arange(w_half.shape[0])
    return w_half[pos[np.where(half, lin, mirror)]]


def _is_stable(structure, k, tau, spacing) -> tuple[bool, float]:
    scale = max(np.abs(k).max(), np.abs(tau).max(), 1e-300)
    key = (structure.name, structure.n_shells, tuple(np.round(np.asarray(k) / scale, 13)),
           tuple(np.round(np.asarray(tau) / scale, 13)))
    return _is_stable_cached(key)


@lru_cache(maxsize=512)
def _is_stable_cached(key) -> tuple[bool, float]:
    name, shells, k, tau = key
    structure = get_structure(name, shells)
    w = bloch_eigenvalues(structure, np.array(k), np.array(tau))
    scale = np.abs(w).max()
    ratio = float(w.min() / scale) if scale > 0 else -1.0
    return ratio > -1e-9, ratio


def _solve_scheme(structure, scheme, target, spacing, thickness):
    Dk, Dt = _design(structure, spacing, thickness)
    nv = target.shape[0]
    iu = np.triu_indices(nv)
    D = np.concatenate([Dk, Dt], axis=2)[iu]  # (n_indep, 2G)
    M = _tie_matrix(structure, scheme)
    A = D @ M
    c = target[iu]
    q, *_ = np.linalg.lstsq(A, c, rcond=None)
    rank = np.linalg.matrix_rank(A, tol=1e-10 * np.abs(A).max())
    resid = float(np.linalg.norm(A @ q - c) / np.linalg.norm(c))
    p = M @ q
    G = structure.n_groups
    return p[:G], p[G:], resid, rank == A.shape[1]


PLANES = ("strain", "stress")


def _target_for(material, dim, plane):
    """The Voigt stiffness to calibrate: a Material's for ``dim`` (reduced by ``plane`` in 2D), or a
    raw Voigt array as given (validated like ``rve.Anisotropic``: finite, symmetric, positive definite)."""
    if isinstance(material, Material):
        return material.stiffness_for(dim, plane)
    if material is None or not isinstance(material, (np.ndarray, list, tuple)):
        raise TypeError(f"`material` must be a Material (e.g. rve.Isotropic) or a (6, 6) / (3, 3) Voigt array [Pa]; "
                        f"got {type(material).__name__}.")
    return as_material(material, "material").stiffness


def _calibrates(material, plane, st: Structure) -> bool:
    """True if some scheme reproduces ``material`` on ``st`` exactly, uniquely and stably (or by one of
    the rules of :func:`calibrate` for a fit that is not unique)."""
    target = _target_for(material, st.dim, plane)
    for scheme in SCHEMES[st.name]:
        if _applicable(st, scheme):
            k, tau, resid, unique = _solve_scheme(st, scheme, target, 1.0, 1.0)
            if resid < 1e-9 and unique:
                return _is_stable(st, k, tau, 1.0)[0]
    rule = _not_unique_rule(st, target, 1.0)
    return rule is not None and _is_stable(st, rule[0], rule[1], 1.0)[0]


def _not_unique_rule(st: Structure, target, spacing: float):
    """``(k, tau, scheme)`` for a cubic lattice whose one-spring-per-shell fit is exact but not unique
    (bcc 3-4, fcc 3 shells with a cubic or isotropic stiffness), else None:

    1. ``'shell-equal'``: the exact shell fit whose bond-strain stiffnesses ``k_s l_s^2`` (the energy
       ``1/2 k l^2 s^2`` of a bond of strain ``s``) are closest to equal over the shells, if all its
       springs are non-negative and the lattice is stable (it gives the least direction-biased peak
       strength; ``benchmarks/bench_direction_bias.py``);
    2. ``'direction'``: the direction fit of :func:`calibrate_directions` (bcc 4, fcc 3; any stability).
    """
    if st.dim != 3 or not _solve_scheme(st, "shell", target, spacing, 1.0)[2] < 1e-9:
        return None
    member = _equal_strain_member(st, target, spacing)
    if member is not None:
        return member[0], member[1], "shell-equal"
    if st.n_shells < DIRECTION_SHELLS.get(st.name, MAX_SHELLS[st.name] + 1):
        return None
    try:  # its stability is checked by calibrate (check_stability)
        p = calibrate_directions(target, st.name, shells=st.n_shells, spacing=spacing, check_stability=False)
    except CalibrationError:
        return None
    return p.k, p.tau, "direction"


def _equal_strain_member(st: Structure, target, spacing: float):
    """Rule 1 of :func:`_not_unique_rule`: ``(k, tau)`` or None."""
    Dk, Dt = _design(st, spacing, 1.0)
    iu = np.triu_indices(6)
    M = _tie_matrix(st, "shell")
    A = np.concatenate([Dk, Dt], axis=2)[iu] @ M
    c = target[iu]
    q, *_ = np.linalg.lstsq(A, c, rcond=None)
    _, sv, Vt = np.linalg.svd(A)
    null = Vt[int(np.sum(sv > 1e-10 * sv[0])):]  # exact fits: q + a @ null
    ns = st.n_shells
    l2 = (0.5 * spacing * st.shell_lengths()) ** 2
    # min over a and K of sum_s ((q + a @ null)_s l_s^2 - K)^2: linear least squares in (a, K)
    design = np.c_[null[:, :ns].T * l2[:, None], -np.ones(ns)]
    a = np.linalg.lstsq(design, -q[:ns] * l2, rcond=None)[0][:-1]
    x = M @ (q + a @ null)
    G = st.n_groups
    k, tau = x[:G], x[G:]
    if k.min() < 0 or not _is_stable(st, k, tau, spacing)[0]:
        return None
    return k, tau


def _alternatives(material, plane, st: Structure) -> list[str]:
    """What to use instead of ``st`` for ``material``: other shell counts of the same structure,
    then other structures of the same dimension (a 3D scene cannot take a 2D lattice), each with
    the fewest shells that calibrate exactly, uniquely and stably."""
    out = []
    same = [s for s in range(1, MAX_SHELLS[st.name] + 1) if s != st.n_shells]
    ok = [s for s in same if _calibrates(material, plane, get_structure(st.name, s))]
    if ok:
        out.append(f"shells={ok[0]} on {st.name!r}" + (" (the default)" if get_structure(st.name).n_shells == ok[0]
                                                       else ""))
    for name in STRUCTURES:
        if name == st.name or get_structure(name).dim != st.dim:
            continue
        for s in range(1, MAX_SHELLS[name] + 1):
            if _calibrates(material, plane, get_structure(name, s)):
                out.append(f"structure={name!r}" + ("" if s == get_structure(name).n_shells else f" with shells={s}"))
                break
    return out


def _describe(material) -> str:
    """A Material's repr, or the shape of a raw Voigt array (whose repr would fill the message)."""
    return repr(material) if isinstance(material, Material) else f"the {np.shape(material)} Voigt stiffness"


def _use(alternatives: list[str]) -> str:
    return " Try " + ", or ".join(alternatives) + "." if alternatives else ""


def _aligned(target: np.ndarray) -> bool:
    """The stiffness has no normal-shear or shear-shear coupling (orthotropic in the lattice frame)."""
    if target.shape[0] == 6:
        off = [target[:3, 3:], target[3:, 3:] - np.diag(np.diag(target[3:, 3:]))]
    else:
        off = [target[:2, 2]]
    return max(float(np.abs(o).max()) for o in off) <= 1e-9 * float(np.abs(target).max())


def calibrate(material, structure: str = "bcc", *, shells: int | None = None, spacing: float = 1.0,
              plane: str = "strain", thickness: float = 1.0, check_stability: bool = True) -> BondParameters:
    """Bond parameters that make ``structure`` reproduce the stiffness of ``material`` exactly.

    Parameters
    ----------
    material : Material or (6, 6) / (3, 3) Voigt array [Pa], in the lattice frame.
    structure : 'sc', 'bcc', 'fcc' (3D) or 'hex', 'square' (2D).
    shells : number of neighbour shells (default: 2 in 3D and for 'square', 1 for 'hex').
    spacing : conventional cell edge ``a`` [m].
    plane : 'strain' or 'stress', how a 3D material is reduced for a 2D lattice.
    thickness : out-of-plane thickness of a 2D lattice [m].
    check_stability : bool, refuse parameters whose Bloch matrix has a negative eigenvalue.

    Raises
    ------
    CalibrationError
        The target is not representable by the lattice, or only non-uniquely (too many shells for
        its symmetry), or the calibrated lattice is unstable; the message lists the shell counts
        and lattices of the same dimension that do calibrate it.
    TypeError, ValueError (InputError)
        A bool, string, non-finite number or a length outside ``LENGTH_RANGE`` for ``spacing``
        or ``thickness``, ``check_stability`` not a bool, an unknown ``plane``, a ``material``
        that is neither a Material nor a valid Voigt array.

    Notes
    -----
    Tie schemes are tried in the order of ``SCHEMES[structure]``; the first one whose linear map
    reproduces the target to 1e-9 relative with a unique solution wins. On bcc with 3 or 4 shells
    and fcc with 3, one spring per shell is exact but not unique for a cubic or isotropic stiffness
    (a family of 1, 2 and 1 free parameters); there calibrate takes the exact fit whose bond-strain
    stiffnesses ``k_s l_s^2`` are closest to equal over the shells (scheme ``'shell-equal'``), when
    its springs are non-negative and the lattice stable, else (bcc 4, fcc 3) the direction fit of
    :func:`calibrate_directions` (scheme ``'direction'``, the springs of a global-lattice
    polycrystal's grains). The equal rule gives the least direction-biased peak strength of the
    perfect lattice (``benchmarks/bench_direction_bias.py``, docs/strength.md).
    """
    st = get_structure(structure, shells)
    spacing = _positive_length(spacing, "spacing")
    thickness = _positive_length(thickness, "thickness")
    if not isinstance(plane, str) or plane not in PLANES:
        raise InputError(f"`plane` must be one of {', '.join(map(repr, PLANES))}; got {plane!r}.")
    check_flag(check_stability, "check_stability")
    target = _target_for(material, st.dim, plane)
    nv = 6 if st.dim == 3 else 3
    if target.shape != (nv, nv):
        raise CalibrationError(
            f"{structure!r} is a {st.dim}D lattice and needs a ({nv}, {nv}) stiffness; got {target.shape}."
        )
    k, tau, scheme = _first_exact_scheme(material, plane, st, target, spacing, thickness)
    if check_stability:
        _check_calibrated_stability(material, plane, st, k, tau, spacing)
    if np.any(k < 0):
        warnings.warn(
            f"the {st.name} lattice calibrated to {_describe(material)} has negative spring parameters "
            f"(min k = {k.min():.3g}); it is stable (Bloch test), so elastic results are valid, but a "
            "negative spring makes bond-breaking criteria meaningless. "
            + ("bcc gives positive springs for cubic crystals with C11 < C12 + C44." if st.name == "fcc" else ""),
            stacklevel=2,
        )
    return BondParameters(st, k, tau, float(spacing), float(thickness), scheme, target)


def _first_exact_scheme(material, plane, st, target, spacing, thickness) -> tuple:
    """(k, tau, scheme) of the first tie scheme of ``SCHEMES[st.name]`` that reproduces ``target``
    exactly with a unique solution; refuses (naming the alternatives) when none does."""
    tried, exact_not_unique = [], []
    for scheme in SCHEMES[st.name]:
        if not _applicable(st, scheme):
            continue
        k, tau, resid, unique = _solve_scheme(st, scheme, target, spacing, thickness)
        if resid < 1e-9 and unique:
            return k, tau, scheme
        if resid < 1e-9:
            exact_not_unique.append(scheme)
        tried.append(f"{scheme} ({_SCHEME_TEXT[scheme]}): relative misfit "
                     f"{resid:.2e}" + ("" if unique else ", not unique"))
    if exact_not_unique:
        rule = _not_unique_rule(st, target, spacing)
        if rule is not None:
            return rule
    raise CalibrationError(_not_calibrated(material, plane, st, target, tried, exact_not_unique))


def _check_calibrated_stability(material, plane, st, k, tau, spacing) -> None:
    stable, ratio = _is_stable(st, k, tau, spacing)
    if not stable:
        neg = [f"k[{g}] = {k[g]:.3g}" for g in range(st.n_groups) if k[g] < 0]
        detail = f" Negative springs: {', '.join(sorted(set(neg)))}." if neg else ""
        raise CalibrationError(
            f"The {st.name} lattice with {st.n_shells} shell(s) calibrated to {_describe(material)} is unstable: its "
            f"Bloch-wave matrix has a negative eigenvalue ({ratio:.3g} of the largest).{detail}"
            + _use(_alternatives(material, plane, st))
        )


#: Lengths (cell edge, 2D thickness) that calibrate accepts [m]. With moduli within
#: ``rve.materials.MIN_MODULUS .. MAX_MODULUS`` every product of the fit (``l^2 / V_p``, ``k = C a``)
#: stays far inside float64; beyond them the design under- or overflows.
LENGTH_RANGE = (1e-30, 1e30)


def _positive_length(value, name: str) -> float:
    v = as_real(value, name)
    lo, hi = LENGTH_RANGE
    if not lo <= v <= hi:
        raise InputError(f"`{name}` must be a positive length in m within [{lo:.0e}, {hi:.0e}]; got {v}. "
                         "Give lengths in m (a micrometre is 1e-6).")
    return v


def _not_calibrated(material, plane, st: Structure, target, tried: list[str], exact_not_unique: list[str]) -> str:
    """The message of a target that no scheme of ``st`` reproduces exactly and uniquely."""
    alternatives = _alternatives(material, plane, st)
    if exact_not_unique:
        M = _tie_matrix(st, exact_not_unique[0])
        msg = (f"The {st.name} lattice with {st.n_shells} shell(s) reproduces {_describe(material)} exactly, but not "
               "uniquely: "
               f"its {exact_not_unique[0]!r} scheme ({_SCHEME_TEXT[exact_not_unique[0]]}) has {M.shape[1]} free "
               "parameters and the stiffness fixes fewer, so the springs are undetermined. Calibrate with fewer "
               "shells." + _use(alternatives))
        if st.dim == 3:
            rules = "the shell fit with equal k l^2"
            if st.n_shells >= DIRECTION_SHELLS.get(st.name, MAX_SHELLS[st.name] + 1):
                rules += " and the per-direction springs of lattice.calibrate_directions"
            msg += f" (Tried next: {rules}; not non-negative and stable.)"
        return msg
    msg = (f"The stiffness of {_describe(material)} cannot be represented by the {st.name} lattice with {st.n_shells} "
           "shell(s). Tried: " + "; ".join(tried) + ".")
    if alternatives:
        return msg + _use(alternatives)
    if not _aligned(target):
        return msg + (f" No built-in {st.dim}D lattice represents it in this frame; give the material in its "
                      "principal (crystal) frame and orient it with Euler angles instead.")
    return msg + f" No built-in {st.dim}D lattice represents it exactly and stably."




def _volumetric_column(Dt: np.ndarray, structure: Structure) -> np.ndarray:
    """Design column of one volumetric weight ``t`` on the first shell (``tau`` 0 elsewhere)."""
    return Dt @ (structure.shell[structure.half] == 0).astype(float)


def _direction_reference(structure: Structure, A: np.ndarray, iu, C: np.ndarray, scale: float) -> np.ndarray:
    """Shell-uniform springs and ``t`` of the orientation average (Voigt isotropic part) of ``C``:
    the same for every rotation of a crystal, so fits that stay close to it are rotation covariant."""
    iso = Isotropic.from_bulk_shear(*bulk_shear_from_stiffness(C)).stiffness
    Gn = structure.n_groups
    M = np.zeros((Gn + 1, structure.n_shells + 1))
    M[np.arange(Gn), structure.shell[structure.half]] = 1.0
    M[Gn, -1] = 1.0
    q, *_ = np.linalg.lstsq(A @ M, iso[iu] / scale, rcond=None)
    return M @ q


def calibrate_directions(stiffness, structure: str = "bcc", *, shells: int | None = None, spacing: float = 1.0,
                         check_stability: bool = True) -> BondParameters:
    """One spring per direction group and one volumetric weight that reproduce ``stiffness`` exactly.

    For a stiffness given in the *lattice* frame, typically a cubic crystal rotated onto an
    unrotated lattice (the global-lattice polycrystal, ``lattice.global_grains``).

    The derivation is in the module docstring (*Per-direction springs*).

    Raises
    ------
    CalibrationError
        Too few shells, a non-symmetric part that is not isotropic (e.g. a hexagonal crystal), no
        exact fit, or (with ``check_stability``) an unstable lattice.
    """
    st = get_structure(structure, shells)
    if st.dim != 3 or st.name not in DIRECTION_SHELLS or st.n_shells < DIRECTION_SHELLS[st.name]:
        need = ", ".join(f"{n!r} with shells >= {s}" for n, s in DIRECTION_SHELLS.items())
        raise CalibrationError(
            f"per-direction springs for a rotated stiffness need bond directions that span every fully symmetric "
            f"4th-order tensor: {need}; got {st.name!r} with {st.n_shells} shell(s)."
        )
    spacing = _positive_length(spacing, "spacing")
    check_flag(check_stability, "check_stability")
    C = as_real_array(stiffness, "stiffness", finite=False)
    if C.shape != (6, 6) or not np.all(np.isfinite(C)):
        raise CalibrationError(f"`stiffness` must be a finite (6, 6) Voigt matrix; got shape {C.shape}.")
    Dk, Dt = _design(st, 1.0, 1.0)
    iu = np.triu_indices(6)
    A = np.concatenate([Dk[iu], _volumetric_column(Dt, st)[iu][:, None]], axis=1)
    scale = float(np.abs(C).max())
    c = C[iu] / scale
    U, sv, _ = np.linalg.svd(A, full_matrices=False)
    Ur = U[:, sv > 1e-10 * sv[0]].T  # independent combinations of the 21 equations (rank 16)
    Ar, cr = Ur @ A, Ur @ c
    G = st.n_groups
    ref = _direction_reference(st, A, iu, C, scale)
    y = ref + np.linalg.lstsq(Ar, cr - Ar @ ref, rcond=None)[0]
    if np.linalg.norm(A @ y - c) > 1e-9 * np.linalg.norm(c):
        raise CalibrationError(
            "the stiffness cannot be represented by springs and one volumetric term on a cubic lattice: its "
            "part that is not fully symmetric (C_ijkl - C_ikjl) is not isotropic (true for rotated cubic and "
            "isotropic crystals only); use the rotated-lattice polycrystal instead."
        )
    if y[:G].min() < 0.0:
        y = _bounded_direction_fit(A, c, Ar, cr, ref, G)
    k = y[:G] * scale * spacing
    tau = np.where(st.shell[st.half] == 0, y[G], 0.0) * scale * spacing
    if check_stability and (k.min() < 0.0 or tau.min() < 0.0):
        _check_direction_stability(st, k, tau, spacing)
    return BondParameters(st, k, tau, float(spacing), 1.0, "direction", C.copy())


def _bounded_direction_fit(A, c, Ar, cr, ref, G: int) -> np.ndarray:
    """The exact direction fit closest to ``ref`` whose smallest spring is as large as any exact fit
    allows (``calibrate_directions``: a linear programme, then bounded least squares)."""
    from scipy.optimize import linprog, lsq_linear

    # The largest smallest spring of any exact fit (variables k, t, m; maximize m; k >= m).
    lp = linprog(np.r_[np.zeros(G + 1), -1.0], A_ub=np.c_[-np.eye(G), np.zeros(G), np.ones(G)], b_ub=np.zeros(G),
                 A_eq=np.c_[Ar, np.zeros(len(cr))], b_eq=cr, bounds=[(None, None)] * (G + 1) + [(None, 1.0)],
                 method="highs")
    if lp.status != 0:
        raise CalibrationError(f"no exact direction fit found ({lp.message}).")
    # A small positive floor when positive fits exist (no spring exactly zero), else just below the
    # least negative one (room for the distance to the reference).
    best, room = float(lp.x[-1]), 1e-3 * float(np.mean(ref[:G]))
    low = np.full(G, min(0.5 * best, room) if best > 0 else best - room)
    # Closest exact fit with k >= low: bounded least squares (active set, deterministic) with the
    # equations weighted 1e5 above the distance, then projected back onto them exactly.
    W = 1e5
    res = lsq_linear(np.vstack([W * Ar, np.eye(G + 1)]), np.r_[W * cr, ref], method="bvls",
                     bounds=(np.r_[low, -np.inf], np.full(G + 1, np.inf)), tol=1e-14)
    y = res.x + np.linalg.lstsq(Ar, cr - Ar @ res.x, rcond=None)[0]
    if np.linalg.norm(A @ y - c) > 1e-9 * np.linalg.norm(c) or np.any(y[:G] < low - 1e-3 * room):
        raise CalibrationError(f"the direction fit did not converge ({res.message}).")
    return y


def _check_direction_stability(st, k, tau, spacing) -> None:
    stable, ratio = _is_stable(st, k, tau, spacing)
    if not stable:
        raise CalibrationError(
            f"the {st.name} lattice with {st.n_shells} shells fitted to this stiffness is unstable (Bloch-wave "
            f"matrix eigenvalue {ratio:.3g} of the largest; smallest spring {k.min():.3g} N/m)."
        )

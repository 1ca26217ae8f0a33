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
"""

from __future__ import annotations

from dataclasses import dataclass, field

import warnings
from functools import lru_cache

import numpy as np

from rve.materials import Isotropic, Material
from rve.tensors import bulk_shear_from_stiffness
from rve.errors import InputError

from .structures import STRUCTURES, Structure, get_structure

__all__ = [
    "CalibrationError",
    "BondParameters",
    "calibrate",
    "stiffness_from_bonds",
    "bloch_eigenvalues",
    "SCHEMES",
    "bond_strain_rows",
    "calibrate_directions",
    "DIRECTION_SHELLS",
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
        for name in ("k", "tau"):
            a = np.array(getattr(self, name), dtype=float)
            if a.shape != (self.structure.n_groups,):
                raise ValueError(
                    f"`{name}` must have shape ({self.structure.n_groups},) for {self.structure.name} "
                    f"with {self.structure.n_shells} shells; got {a.shape}."
                )
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def stiffness(self) -> np.ndarray:
        """Affine-strain stiffness of the perfect lattice, Voigt, lattice frame [Pa]."""
        return stiffness_from_bonds(self.structure, self.k, self.tau, self.spacing, self.thickness)

    def scaled(self, factor: float) -> "BondParameters":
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

    The inverse of ``calibrate`` (round trip tested).
    """
    Dk, Dt = _design(structure, spacing, thickness)
    return Dk @ np.asarray(k, float) + Dt @ np.asarray(tau, float)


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
    """Eigenvalues (n_q**dim, dim) of the Bloch-wave matrix D(q) over a grid covering the zone.

    For a plane wave ``u_p = U exp(i q.x_p)`` the half elongation of bond ``b`` is ``a_b . U`` with
    ``a_b = 1/2 n_b (exp(i q.r_b) - 1)``, and the energy per particle is ``1/2 U^H D(q) U`` with

        D(q) = sum_b k_b conj(a_b) a_b^T + sum_c herm( conj(sum_{b in c} a_b) (sum_{b in c} tau_b a_b)^T ).

    The lattice is stable iff D(q) is positive semi-definite for every q. The grid spans
    ``[0, 2)`` times each conventional reciprocal vector (``n_q`` points per axis, 24 in 3D and
    96 in 2D by default, zone-boundary points included), a full period of the reciprocal lattice
    for all five structures.
    """
    k = np.asarray(k, float)
    tau = np.asarray(tau, float)
    v = structure.vectors * spacing
    n = v / np.linalg.norm(v, axis=1)[:, None]
    d = structure.dim
    recip = 2 * np.pi * np.linalg.inv(structure.cell * spacing).T  # rows b_j
    if n_q is None:
        n_q = 24 if d == 3 else 96
    f = np.arange(n_q) * (2.0 / n_q)  # includes the zone-boundary points f = 1/2, 1
    F = np.stack(np.meshgrid(*([f] * d), indexing="ij"), axis=-1).reshape(-1, d)[1:]  # drop q = 0
    q = F @ recip
    phase = np.exp(1j * (q @ v.T))  # (nq, z)
    a = 0.5 * (phase - 1.0)[:, :, None] * n[None, :, :]  # (nq, z, d)
    kb = k[structure.group]
    tb = tau[structure.group]
    D = np.einsum("b,qbi,qbj->qij", kb, a.conj(), a)
    for cell in range(structure.n_vcells):
        inc = structure.vcell == cell
        beta = a[:, inc, :].sum(axis=1)
        alpha = (a[:, inc, :] * tb[inc][None, :, None]).sum(axis=1)
        X = np.einsum("qi,qj->qij", beta.conj(), alpha)
        D += 0.5 * (X + np.conj(np.swapaxes(X, 1, 2)))
    return np.linalg.eigvalsh(D)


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


def _target_for(material, dim, plane):
    if isinstance(material, Material):
        return material.stiffness_for(dim, plane)
    C = np.asarray(material, dtype=float)
    if C.shape not in ((6, 6), (3, 3)):
        raise TypeError(f"`material` must be a Material or a Voigt matrix; got {type(material).__name__}.")
    return C


def _representable_elsewhere(material, plane, exclude) -> list[str]:
    good = []
    for name in STRUCTURES:
        if name == exclude:
            continue
        st = get_structure(name)
        try:
            target = _target_for(material, st.dim, plane)
        except ValueError:
            continue
        if target.shape[0] != (6 if st.dim == 3 else 3):
            continue
        for scheme in SCHEMES[name]:
            if not _applicable(st, scheme):
                continue
            k, tau, resid, unique = _solve_scheme(st, scheme, target, 1.0, 1.0)
            if resid < 1e-9 and unique and _is_stable(st, k, tau, 1.0)[0]:
                good.append(name)
                break
    return good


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
    check_stability : refuse parameters whose Bloch matrix has a negative eigenvalue.

    Raises
    ------
    CalibrationError
        The target is not representable by the lattice (with a list of lattices that can), or the
        calibrated lattice is unstable.

    Notes
    -----
    Tie schemes are tried in the order of ``SCHEMES[structure]``; the first one whose linear map
    reproduces the target to 1e-9 relative with a unique solution wins.
    """
    st = get_structure(structure, shells)
    if not (isinstance(spacing, (int, float)) and spacing > 0):
        raise ValueError(f"`spacing` must be a positive length in m; got {spacing!r}.")
    target = _target_for(material, st.dim, plane)
    nv = 6 if st.dim == 3 else 3
    if target.shape != (nv, nv):
        raise CalibrationError(
            f"{structure!r} is a {st.dim}D lattice and needs a ({nv}, {nv}) stiffness; got {target.shape}."
        )
    tried = []
    for scheme in SCHEMES[st.name]:
        if not _applicable(st, scheme):
            continue
        k, tau, resid, unique = _solve_scheme(st, scheme, target, spacing, thickness)
        tried.append(f"{scheme} ({_SCHEME_TEXT[scheme]}): relative misfit {resid:.2e}"
                     + ("" if unique else ", not unique (more free parameters than the stiffness fixes: "
                        "use fewer shells, or calibrate_directions on the global-lattice polycrystal)"))
        if resid < 1e-9 and unique:
            break
    else:
        others = _representable_elsewhere(material, plane, st.name)
        hint = (f" Lattices that can represent it: {', '.join(others)}." if others else
                " No built-in lattice represents it in this frame; give the material in its "
                "principal (crystal) frame and orient it with Euler angles instead.")
        raise CalibrationError(
            f"The stiffness of {material!r} cannot be represented by the {st.name} lattice with "
            f"{st.n_shells} shell(s). Tried: " + "; ".join(tried) + "." + hint
        )
    if check_stability:
        stable, ratio = _is_stable(st, k, tau, spacing)
        if not stable:
            others = _representable_elsewhere(material, plane, st.name)
            neg = [f"k[{g}] = {k[g]:.3g}" for g in range(st.n_groups) if k[g] < 0]
            detail = f" Negative springs: {', '.join(sorted(set(neg)))}." if neg else ""
            hint = f" Try structure={others[0]!r} (stable for this material)." if others else ""
            raise CalibrationError(
                f"The {st.name} lattice calibrated to {material!r} is unstable: its Bloch-wave matrix "
                f"has a negative eigenvalue ({ratio:.3g} of the largest).{detail}{hint}"
            )
    if np.any(k < 0):
        warnings.warn(
            f"the {st.name} lattice calibrated to {material!r} has negative spring parameters "
            f"(min k = {k.min():.3g}); it is stable (Bloch test), so elastic results are valid, but a "
            "negative spring makes bond-breaking criteria meaningless. "
            + ("bcc gives positive springs for cubic crystals with C11 < C12 + C44." if st.name == "fcc" else ""),
            stacklevel=2,
        )
    return BondParameters(st, k, tau, float(spacing), float(thickness), scheme, target)


#: Fewest shells whose direction groups span the 15 fully symmetric 4th-order tensors (3D).
DIRECTION_SHELLS = {"bcc": 4, "fcc": 3}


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

    Derivation. Write ``C = S + N`` with ``S`` the fully symmetric part of the tensor (15
    components) and ``N`` the rest (6). Springs give ``sum_b k_b l_b^2 n_b^(x)4 / V_p``, which is fully
    symmetric; a volumetric weight ``t`` on a whole cubic shell gives ``c t delta (x) delta`` (the shell's
    ``sum l_b n_b n_b`` is isotropic), whose non-symmetric part is ``c t (delta(x)delta - J)`` with
    ``J = sym(delta (x) delta)``. So ``C`` is representable iff ``N`` is isotropic, i.e. ``N`` is
    ``(C12 - C44)``-like: true for every rotation of a cubic or isotropic crystal (for cubic
    ``C = C12 dd + C44 (d_ik d_jl + d_il d_jk) + (C11 - C12 - 2 C44) sum_i e_i^(x)4`` and only the first
    two terms carry a non-symmetric part, both isotropic), and ``t`` is then the same for every
    rotation. ``S`` needs bond directions whose ``n^(x)4`` span all 15 dimensions: under the cubic
    group the fully symmetric tensors hold an irreducible part ``T1`` (in the l = 4 harmonics) that
    the <100>, <110> and <111> directions cannot produce; the bcc <311> shell (4th) and the fcc <211>
    shell (3rd) can (``DIRECTION_SHELLS``). The fit then has a 10- (bcc) or 6-dimensional (fcc)
    null space; of the exact fits it takes the one closest to shell-uniform springs of the
    orientation average of ``C`` (rotation covariant: a rotation by a symmetry of the lattice
    permutes the springs), with every spring non-negative when some exact fit allows it (a
    linear programme decides), otherwise with the smallest possible negative spring and a
    Bloch-wave stability check.

    Raises
    ------
    CalibrationError
        Too few shells, a non-symmetric part that is not isotropic (e.g. a hexagonal crystal), no
        exact fit, or (with ``check_stability``) an unstable lattice.
    """
    from scipy.optimize import linprog, lsq_linear

    st = get_structure(structure, shells)
    if st.dim != 3 or st.name not in DIRECTION_SHELLS or st.n_shells < DIRECTION_SHELLS[st.name]:
        need = ", ".join(f"{n!r} with shells >= {s}" for n, s in DIRECTION_SHELLS.items())
        raise CalibrationError(
            f"per-direction springs for a rotated stiffness need bond directions that span every fully symmetric "
            f"4th-order tensor: {need}; got {st.name!r} with {st.n_shells} shell(s)."
        )
    if not (isinstance(spacing, (int, float)) and spacing > 0):
        raise ValueError(f"`spacing` must be a positive length in m; got {spacing!r}.")
    C = np.asarray(stiffness, dtype=float)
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
    k = y[:G] * scale * spacing
    tau = np.where(st.shell[st.half] == 0, y[G], 0.0) * scale * spacing
    if check_stability and (k.min() < 0.0 or tau.min() < 0.0):
        stable, ratio = _is_stable(st, k, tau, spacing)
        if not stable:
            raise CalibrationError(
                f"the {st.name} lattice with {st.n_shells} shells fitted to this stiffness is unstable (Bloch-wave "
                f"matrix eigenvalue {ratio:.3g} of the largest; smallest spring {k.min():.3g} N/m)."
            )
    return BondParameters(st, k, tau, float(spacing), 1.0, "direction", C.copy())

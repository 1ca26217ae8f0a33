"""Effective stiffness of a periodic particle model by the energy method.

For each load case ``a`` a macroscopic strain ``e_a`` (Voigt, engineering shear) is applied as an
affine field plus a fluctuation ``w_a``; the fluctuation minimizes the energy (periodic: ``w``
periodic with one pinned particle per cluster; ``bc="kubc"``: ``w = 0`` on every particle with a
bond across the box boundary, i.e. uniform displacement on the boundary). With ``dl_a`` the
relaxed half elongations, the strain energy ``U_a`` and the cross energies give

    C_aa = 2 U_a / (V eps0^2),     C_ab = (U(dl_a + dl_b) - U_a - U_b) / (V eps0^2)

(linear superposition: no extra solve for the cross terms). The volume-averaged virial stress
``sigma_a = 1/V A^T g_a`` gives a second, force-based route ``C[:, a] = sigma_a / eps0``; the two
agree at equilibrium and their difference is reported.

``only="KG"`` runs the two loadings of dissertation eq. 4.5.4 (3.3.8 in 2D): hydrostatic
``e = eps0 (1, 1, 1)`` and ``e = eps0 (-1, 1, 1)``, which for an isotropic continuum give

    3D:  K = 2 U1 / (9 V eps0^2),   G = (9 U2 - U1) / (24 V eps0^2)
    2D:  K = U1 / (2 V eps0^2),     G = U2 / (2 V eps0^2)      (area bulk and shear moduli)

For the full ``C``, ``K`` and ``G`` are its Voigt (Euclidean-projection) isotropic parts and
``E``, ``nu`` follow from them (in 2D via the plane-strain or plane-stress relations).

**Boundary correction (global-lattice polycrystals).** A model with ``boundary_lines``
(``lattice.model.BoundaryLines``) gets the energy its grain-boundary bonds miss added to the
relaxed energies: ``U_a + Q_aa`` and ``C = C_lattice + 2 Q / (V eps0^2)`` with the bilinear form
``Q`` of ``lattice.energy.boundary_line_form`` evaluated on the relaxed half elongations. This is
the first-order perturbation of the minimum energy: with the continuum energy of the two crystals
written as the lattice energy plus the boundary-line term ``dU``, ``min (U + dU) = U(w_lat) +
dU(w_lat) + O(dU^2)`` at the lattice minimizer ``w_lat``. It is *not* minimized: minimizing
``U + dU`` lets the fluctuation play against the collinear bonds that ``dU`` reads its strains
from and overshoots (Cu tilt bicrystal, 16 cells, no balance: G +0.38 % -> -0.23 %), while the correction at the
lattice's own solution took the Cu polycrystal's G error at 32 cells from +1.12 % to -0.05 %
(BENCHMARKS.md). ``dU`` vanishes under uniform strains, so ``K`` stays exact. The uncorrected
stiffness is ``C_lattice``; ``boundary_correction=False`` leaves the correction out; the virial
route is the lattice's own (it is compared with ``C_lattice``).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from lattice.energy import Evaluator, boundary_line_form, voigt_size
from lattice.model import ParticleModel
from lattice.references import BoundsWarning, bounds_hint
from lattice.state import BondState
from rve.tensors import bulk_shear_from_stiffness, young_poisson_from_bulk_shear

from . import constraints
from .constraints import BOUNDARY_CONDITIONS
from .errors import SolverInputError
from .implicit import SolveInfo, solve
from .options import HomogenizeOptions, _check_options

__all__ = ["Homogenization", "homogenize"]


_D = HomogenizeOptions()  # the defaults of homogenize's keywords


@dataclass(frozen=True)
class Homogenization:
    """Effective properties of one model. Moduli in Pa; ``C`` is None when ``only="KG"``.

    Attributes
    ----------
    C : (6, 6) or (3, 3) Voigt stiffness [Pa] (energy route), or None for ``only="KG"``
    K, G, E, nu : isotropic moduli [Pa] (Voigt projection of C, or the two loadings of eq. 4.5.4);
        2D: area bulk modulus, in-plane shear, and E, nu by the scene's plane relation
    strains : (nr, nv) applied macroscopic strains; energies : (nr,) relaxed energies [J]
    C_virial : the force route (volume-averaged virial stress per unit strain), or None
    bc : 'periodic' or 'kubc'
    solve_info : ``solvers.implicit.SolveInfo`` of the batched solve
    info : dict with ``particles``, ``bonds``, ``dof``, ``load_cases``, ``n_fixed`` (counts),
        ``setup_time`` and ``wall_time`` [s], and for the full C ``virial_mismatch`` (max
        ``|C_virial - C|`` over max ``|C|``: zero at exact equilibrium), ``virial_asymmetry``
        (max ``|C_virial - C_virial^T|`` over max ``|C|``) and ``min_eigenvalue_ratio``
        (smallest over largest eigenvalue of C; positive for a stable material); with the
        boundary correction also ``boundary_lines`` (count) and ``boundary_correction`` (max
        ``|C - C_lattice|`` over max ``|C_lattice|``, or the relative change of the energies for
        ``only="KG"``), ``K_lattice`` and ``G_lattice`` (the moduli without it)
    C_lattice : C without the boundary correction (equal to C for models without
        ``boundary_lines``; None for ``only="KG"``)
    K_lattice, G_lattice : K and G without the boundary correction (equal to K, G for models
        without ``boundary_lines``)
    """

    C: np.ndarray | None
    K: float
    G: float
    E: float
    nu: float
    strains: np.ndarray
    energies: np.ndarray
    C_virial: np.ndarray | None
    bc: str
    solve_info: SolveInfo
    info: dict = field(default_factory=dict)
    C_lattice: np.ndarray | None = None
    K_lattice: float | None = None
    G_lattice: float | None = None

    def __post_init__(self) -> None:
        for name, value in (("K_lattice", self.K), ("G_lattice", self.G)):
            if getattr(self, name) is None:
                object.__setattr__(self, name, float(self.info.get(name, value)))

    def to_record(self) -> dict:
        """The one flat record of this result (SI units in the key names; what the command line,
        the studies and the reports store): moduli ``K_Pa``, ``G_Pa``, ``E_Pa``, ``nu``; for the
        full C the array ``C_Pa`` and its upper triangle ``C11_Pa`` ... (2D Voigt labels 1, 2, 6);
        the bound check (``bounds_violation``, ``bounds_excess``); the energy/virial checks; the
        lattice's own moduli of a boundary-corrected model (``K_lattice_Pa``, ``G_lattice_Pa``,
        ``boundary_correction``); the model's size and the solver's diagnostics (``solver_*``,
        times in ``_s``). Keys without a unit are dimensionless, counts or text."""
        info, si = self.info, self.solve_info
        rec = {"K_Pa": self.K, "G_Pa": self.G, "E_Pa": self.E, "nu": self.nu, "bc": self.bc,
               "only": "full" if self.C is not None else "KG",
               "bounds_violation": info.get("bounds_violation", ""), "bounds_excess": info.get("bounds_excess", 0.0)}
        if self.C is not None:
            rec["C_Pa"] = np.array(self.C)
            lab = ("1", "2", "3", "4", "5", "6") if self.C.shape[0] == 6 else ("1", "2", "6")
            n = self.C.shape[0]
            rec.update({f"C{lab[i]}{lab[j]}_Pa": float(self.C[i, j]) for i in range(n) for j in range(i, n)})
        for key in ("virial_mismatch", "virial_asymmetry", "min_eigenvalue_ratio", "boundary_correction"):
            if key in info:
                rec[key] = float(info[key])
        for key in ("K_lattice", "G_lattice"):
            if key in info:
                rec[f"{key}_Pa"] = float(info[key])
        rec.update({"particles": int(info["particles"]), "bonds": int(info["bonds"]), "dof": int(info["dof"]),
                    "load_cases": int(info["load_cases"]), "solver_method": si.method,
                    "solver_preconditioner": si.preconditioner, "solver_iterations": int(si.n_iter),
                    "solver_converged": bool(si.converged),
                    "solver_residual_N": float(max(si.residual_norm, default=0.0)),
                    "setup_time_s": float(si.setup_time), "solve_time_s": float(si.solve_time),
                    "wall_time_s": float(info["wall_time"])})
        return rec

    def summary(self) -> str:
        lines = [f"K = {self.K / 1e9:.4f} GPa, G = {self.G / 1e9:.4f} GPa, E = {self.E / 1e9:.4f} GPa, nu = "
                 f"{self.nu:.4f}"]
        if self.C is not None:
            lines.append("C [GPa] (Voigt 11,22,33,23,13,12):" if self.C.shape[0] == 6 else "C [GPa] (11,22,12):")
            lines += ["  " + " ".join(f"{v:10.4f}" for v in row) for row in self.C / 1e9]
        return "\n".join(lines)


def _kg_from_energies(U1: float, U2: float, dim: int, Ve2: float) -> tuple[float, float]:
    """K, G of the two loadings of eq. 4.5.4 (module docstring) from their energies."""
    if dim == 3:
        return 2 * U1 / (9 * Ve2), (9 * U2 - U1) / (24 * Ve2)
    return U1 / (2 * Ve2), U2 / (2 * Ve2)


def _load_cases(dim: int, only) -> np.ndarray:
    nv = voigt_size(dim)
    if only is None:
        return np.eye(nv)
    if only == "KG":
        if dim == 3:
            return np.array([[1.0, 1, 1, 0, 0, 0], [-1.0, 1, 1, 0, 0, 0]])
        return np.array([[1.0, 1, 0], [-1.0, 1, 0]])
    raise SolverInputError(f"`only` must be None (full C) or 'KG'; got {only!r}.")


def _check_bounds(model: ParticleModel, bc: str, bonds, K: float, G: float, C, what: str = "") -> dict:
    """The bound self-check (``lattice.references``): record entries, and a warning when outside
    (``what`` begins its text: whose value it is, e.g. an extrapolation's limit).

    Not run on a damaged model (the bounds are the intact microstructure's) or a model without
    bounds (built by hand). ``kubc`` gives an apparent stiffness above the effective one, so only
    the Voigt/Reuss bounds apply there.
    """
    mb = model.bounds
    if mb is None or (bonds is not None and bonds.n_broken):
        return {"bounds_violation": "", "bounds_excess": 0.0, "bounds_checked": ""}
    check = mb.check(K, G, C, hs=(bc == "periodic"), g_projection=C is not None)
    if not check.inside:
        hint = bounds_hint(model, check, g_projection=C is not None)
        warnings.warn(f"{what}outside the bounds of this microstructure (the scene's): {check.text()}. "
                      f"{hint[0].upper()}{hint[1:]}.", BoundsWarning, stacklevel=3)
    return {**check.record(), "bounds": check}


def _check_inputs(model, bc, strain, progress, boundary_correction, bonds, method, preconditioner, rtol, maxiter):
    """Every argument of ``homogenize`` checked before any work."""
    if not isinstance(model, ParticleModel):
        raise TypeError("`model` must be a lattice.model.ParticleModel (from lattice.discretize); got "
                        f"{type(model).__name__}.")
    if bc not in BOUNDARY_CONDITIONS:
        raise SolverInputError(f"`bc` must be one of {', '.join(map(repr, BOUNDARY_CONDITIONS))}; got {bc!r}.")
    if isinstance(strain, bool) or not isinstance(strain, (int, float, np.integer, np.floating)) or not (
            np.isfinite(strain) and strain > 0):
        raise SolverInputError(f"`strain` must be a positive number (the amplitude eps0); got {strain!r}.")
    for name, flag in (("progress", progress), ("boundary_correction", boundary_correction)):
        if not isinstance(flag, (bool, np.bool_)):
            raise TypeError(f"`{name}` must be True or False; got {flag!r}.")
    if bonds is not None and not isinstance(bonds, BondState):
        raise TypeError(f"`bonds` must be a lattice.state.BondState or None; got {type(bonds).__name__}.")
    _check_options(method, preconditioner, rtol, 0.0, 0.0, maxiter)  # before any work, not only inside solve


def _held(model: ParticleModel, bc: str, bonds) -> np.ndarray:
    """The held particles of ``bc`` (``solvers.constraints``); warns when kubc holds all of them."""
    fixed = (constraints.periodic if bc == "periodic" else constraints.kubc)(model, bonds).fixed
    if bc == "kubc" and fixed.all():
        warnings.warn(
            "bc='kubc' fixes every particle of this model (each one has a bond across the box boundary), "
            "so the result is the affine (Voigt-type) upper bound, not a relaxed stiffness; raise `cells`.",
            UserWarning, stacklevel=3,
        )
    return np.array(fixed)


def _stiffness_from_energies(ev: Evaluator, dl: np.ndarray, energies: np.ndarray, Ve2: float) -> np.ndarray:
    """C from the relaxed energies and the cross energies of pairs (module docstring)."""
    nr = len(energies)
    C = np.diag(2 * energies / Ve2)
    pairs = [(a, b) for a in range(nr) for b in range(a + 1, nr)]
    for start in range(0, len(pairs), 3):
        chunk = pairs[start:start + 3]
        Uab = ev.energy_of(np.stack([dl[a] + dl[b] for a, b in chunk]))
        for (a, b), u in zip(chunk, Uab):
            C[a, b] = C[b, a] = (u - energies[a] - energies[b]) / Ve2
    return C


def _moduli_kg(model, energies, Q, Ve2):
    """(C, C_virial, C_lattice, K, G, info) of the two loadings of ``only='KG'``."""
    dim = model.dim
    info = {}
    if Q is not None:
        info["boundary_lines"] = model.boundary_lines.n_lines
        info["boundary_correction"] = float(np.abs(np.diag(Q)).max() / np.abs(energies).max())
        info["K_lattice"], info["G_lattice"] = _kg_from_energies(*energies, dim, Ve2)
    U1, U2 = energies if Q is None else energies + np.diag(Q)
    K, G = _kg_from_energies(U1, U2, dim, Ve2)
    return None, None, None, K, G, info


def _moduli_full(model, ev, dl, energies, Q, strain, Ve2):
    """(C, C_virial, C_lattice, K, G, info) of the full set of load cases, with the virial and
    stability checks and the boundary correction."""
    C_lat = _stiffness_from_energies(ev, dl, energies, Ve2)
    C_vir = (ev.virial_stress(dl) / strain).T  # column a = stress of case a
    scale = np.abs(C_lat).max()
    C, corr = C_lat, {}
    if Q is not None:
        C = C_lat + 2.0 * Q / Ve2
        corr = {"boundary_lines": model.boundary_lines.n_lines,
                "boundary_correction": float(np.abs(C - C_lat).max() / scale)}
        corr["K_lattice"], corr["G_lattice"] = (float(x) for x in bulk_shear_from_stiffness(C_lat))
    eig = np.linalg.eigvalsh(C)
    info = {
        "virial_mismatch": float(np.abs(C_vir - C_lat).max() / scale),
        "virial_asymmetry": float(np.abs(C_vir - C_vir.T).max() / scale),
        "min_eigenvalue_ratio": float(eig.min() / eig.max()),
        **corr,
    }
    K, G = bulk_shear_from_stiffness(C)
    return C, C_vir, C_lat, K, G, info


def homogenize(model: ParticleModel, bc: str = _D.bc, only: str | None = _D.only, *, method: str = _D.method,
               preconditioner: str = _D.preconditioner, rtol: float = _D.rtol, maxiter: int | None = _D.maxiter,
               strain: float = _D.strain, progress: bool = False, bonds: BondState | None = None,
               boundary_correction: bool = _D.boundary_correction) -> Homogenization:
    """Effective elastic properties of ``model`` (see the module docstring for the method).

    The defaults are ``solvers.HomogenizeOptions()``'s; ``homogenize(model, **options.kwargs())``
    runs an options object. Load cases -> constraints (``solvers.constraints``) -> one batched solve -> C from the
    energies -> boundary correction -> bound check.

    Parameters
    ----------
    model : a ``lattice.model.ParticleModel`` from ``lattice.discretize``.
    bc : 'periodic' (default) or 'kubc' (uniform displacement on the boundary particles).
    only : None for the full C (6 solves in 3D, 3 in 2D) or 'KG' for K and G from 2 solves.
    method, preconditioner, rtol, maxiter : passed to ``solvers.solve``. The default rtol = 1e-6
        (relative to the affine bond-force scale) gives C to about 1e-7 relative on the benchmark
        composite, far below the discretization error; use 1e-10 for reference values.
    strain : amplitude eps0 of the applied strains (the model is linear; it scales energies only).
    progress : show solver progress.
    bonds : ``lattice.state.BondState`` of a damaged model (broken bonds left out; particles in
        clusters that no longer wrap around the box are held fixed, they carry no load).
    boundary_correction : add the boundary-line energy of a global-lattice polycrystal (module
        docstring); no effect on models without ``boundary_lines``.

    Raises
    ------
    ValueError
        Unknown ``bc`` / ``only``, or a model that is not a ``ParticleModel``.
    rve.errors.ConvergenceError
        The iterative solver did not converge (no result is returned).
    """
    _check_inputs(model, bc, strain, progress, boundary_correction, bonds, method, preconditioner, rtol, maxiter)
    t0 = time.perf_counter()
    dim = model.dim
    E_cases = _load_cases(dim, only) * strain
    nr = len(E_cases)
    ev = Evaluator(model, bonds)
    dl_aff = ev.half_elongations(np.zeros((nr, model.n_particles, dim)), E_cases)
    g_aff = ev.bond_gradient(dl_aff)
    F = ev.forces_from_gradient(g_aff)
    f_scale = float(np.sqrt(np.mean(np.einsum("rb,rb->r", g_aff, g_aff))))
    fixed = _held(model, bc, bonds)
    t_setup = time.perf_counter() - t0
    U, sinfo = solve(model, F, fixed=fixed, method=method, preconditioner=preconditioner, rtol=rtol,
                     f_scale=f_scale, maxiter=maxiter, evaluator=ev, progress=progress)
    dl = ev.half_elongations(U, E_cases)
    energies = ev.energy_of(dl)
    Ve2 = model.volume * strain**2
    Q = boundary_line_form(model, dl, bonds) if boundary_correction else None
    if only == "KG":
        C, C_vir, C_lat, K, G, info = _moduli_kg(model, energies, Q, Ve2)
    else:
        C, C_vir, C_lat, K, G, info = _moduli_full(model, ev, dl, energies, Q, strain, Ve2)
    E_, nu = young_poisson_from_bulk_shear(K, G, dim, model.plane)
    info.update(_check_bounds(model, bc, bonds, K, G, C))
    info.update({"particles": model.n_particles, "bonds": model.n_bonds, "dof": model.n_dof, "load_cases": nr,
                 "setup_time": t_setup, "wall_time": time.perf_counter() - t0, "n_fixed": int(fixed.sum())})
    return Homogenization(C=C, K=float(K), G=float(G), E=float(E_), nu=float(nu), strains=E_cases,
                          energies=energies, C_virial=C_vir, bc=bc, solve_info=sinfo, info=info, C_lattice=C_lat)

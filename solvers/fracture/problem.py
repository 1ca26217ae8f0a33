"""What stays fixed during a fracture run: model, thresholds, path, settings and solver caches."""

from __future__ import annotations

import numpy as np

from lattice.energy import Evaluator, voigt_size
from lattice.failure import MEASURES, FailureCriteria, bond_thresholds, check_fracture_lattice
from lattice.model import ParticleModel
from rve._validation import as_real_array
from rve.errors import InputError

from .._validation import as_choice
from ..implicit import check_direct_size
from ..loading import LoadPath, _complement
from ..preconditioners import PreconditionerCache
from .caches import AffineForces, Mechanics
from .settings import AMG_MAX_COARSE, AMG_SMOOTHER, DIRECT_MAX_DOF, FractureSettings

__all__ = ["FractureProblem", "make_problem"]


class FractureProblem:
    """Everything that stays fixed during a run: model, thresholds, path, settings and solver caches.

    Not part of the state: the evaluator's incidence lists and the preconditioner are caches (the
    preconditioner is rebuilt from the state it was built on when a run resumes).
    """

    def __init__(self, model: ParticleModel, thresholds: np.ndarray, measure: str, path: LoadPath,
                 settings: FractureSettings):
        _check_model(model)
        _check_path(path, model)
        _check_settings(settings)
        t = _check_thresholds(thresholds, model)
        as_choice(measure, "measure", MEASURES)
        check_fracture_lattice(model.k, f"the {model.structure} model")
        self.model = model
        self.thresholds = t
        self.measure = measure
        self.path = path
        self.settings = settings
        self.length = np.linalg.norm(model.vectors, axis=1)
        self.evaluator = Evaluator(model)
        nv = voigt_size(model.dim)
        self.nv = nv
        e0 = path.direction(None) if path.strain_controlled else None
        self.cases = e0[None, :] if path.strain_controlled else np.eye(nv)
        zero = np.zeros((len(self.cases), model.n_particles, model.dim))
        g_aff = self.evaluator.bond_gradient(self.evaluator.half_elongations(zero, self.cases))
        self.f_scale = float(np.sqrt(np.mean(np.einsum("rb,rb->r", g_aff, g_aff))))
        self.method, self.preconditioner_name = _solver(model, settings)
        #: one right-hand side per solve: the bordered system in (u, beta) (module docstring)
        self.path_rhs = (self.method == "cg" and not path.strain_controlled and settings.rhs != "unit")
        self.e_G, self.Q = path.strain_basis()
        #: (nv, m) affine half elongations of the unit Voigt strains, ``A^T``
        self.affine_dl = np.ascontiguousarray(self.evaluator.A.T)
        self.QQt = self.Q @ self.Q.T
        D0 = g_aff @ self.evaluator.A if len(self.cases) == nv else None
        #: scale of the stress-constraint residual (J): the affine stiffness of the intact RVE on the free strains
        self.beta_scale = (float(np.linalg.norm(self.Q @ (0.5 * (D0 + D0.T)) @ self.Q.T, 2))
                           if D0 is not None and self.Q.shape[0] else 0.0)
        #: stiffness scale [Pa] of the singularity test of the path system (``LoadPath.direction``): the
        #: affine stiffness of the intact RVE on the stress-controlled strains (unit-free, damage-free)
        P = _complement(path.G, nv)
        self.stiffness_scale = (float(np.linalg.norm(P @ (0.5 * (D0 + D0.T)) @ P.T, 2)) / model.volume
                                if D0 is not None and P.shape[0] else None)
        #: the run's preconditioner and its rebuild rule (None for the direct solver)
        self.preconditioners = _preconditioners(self.method, self.preconditioner_name, model, settings)
        self.fingerprint = _fingerprint(model, t, path)
        #: caches of the last bond state solved (``caches``): constraints, unit affine forces, the path response
        self.mechanics = Mechanics(model)
        self.affine_forces = AffineForces(self.affine_dl)
        self.response_memo = None

    @property
    def damage_dependent_preconditioner(self) -> bool:
        return self.preconditioners is not None and self.preconditioners.damage_dependent

    def checkpoint_settings(self) -> dict:
        """The options a checkpoint must share with the run that resumes it: they change the break
        sequence (stop_ratio, tie_tol, measure), the solutions at the tolerance level (rtol, the solver,
        the right-hand sides, the preconditioner and its rebuild rule) or the meaning of the solver state
        the checkpoint holds. The limits (max_events, max_load, max_seconds), maxiter and threads may change."""
        st = self.settings
        return {"stop_ratio": st.stop_ratio, "tie_tol": st.tie_tol, "rtol": st.rtol,
                "rebuild_factor": st.rebuild_factor, "method": self.method, "rhs": "path" if self.path_rhs else "unit",
                "preconditioner": self.preconditioner_name, "measure": self.measure}


def _solver(model: ParticleModel, settings: FractureSettings) -> tuple:
    """(method, preconditioner name) of a run; CG-only options with the direct solver are refused."""
    free = model.n_particles * model.dim
    auto_direct = model.dim == 2 and free <= DIRECT_MAX_DOF
    method = settings.method if settings.method != "auto" else ("direct" if auto_direct else "cg")
    name = None
    if method == "cg":
        name = "grain-amg" if settings.preconditioner == "auto" else settings.preconditioner
    if method == "direct" and settings.cg_options:
        raise InputError(f"{' and '.join(settings.cg_options)} apply only to CG, but method='auto' picks the direct "
                         f"solver for this {model.dim}D model of {free:,} DOFs; set method='cg' or drop them.")
    if method == "direct":
        check_direct_size(model)
    if settings.rhs == "path" and method != "cg":
        raise InputError("`rhs='path'` (one right-hand side per solve) needs method='cg'; use rhs='unit' or 'auto' "
                         "with the direct solver.")
    return method, name


def _preconditioners(method: str, name, model: ParticleModel, settings: FractureSettings):
    """The run's ``PreconditionerCache`` (None for the direct solver)."""
    if method != "cg":
        return None
    import numba

    # a small coarsest level: pyamg counts (d x d) block rows, so with its default (500) a model below
    # ~500 particles gets no coarsening and a dense pseudo-inverse of the whole matrix
    options = ({"max_coarse": AMG_MAX_COARSE, "smoother": AMG_SMOOTHER} if name == "grain-amg"
               else {"workers": numba.get_num_threads()} if name == "fft" else {})
    return PreconditionerCache(name, model, rebuild_factor=settings.rebuild_factor, **options)


def _check_model(model) -> None:
    if not isinstance(model, ParticleModel):
        hint = (" Discretize the scene first: `lattice.discretize(scene, 'bcc', cells=...)`, and pass the scene as "
                "`materials`." if hasattr(model, "phases") else "")
        raise TypeError(f"`model` must be a ParticleModel (lattice.discretize); got {type(model).__name__}.{hint}")


def _check_path(path, model) -> None:
    if not isinstance(path, LoadPath):
        raise TypeError(f"`path` must be a LoadPath (solvers.loading, e.g. loading.uniaxial_stress([1, 0, 0])); got "
                        f"{type(path).__name__}.")
    if path.dim != model.dim:
        raise InputError(f"`path` must be a {model.dim}D path for the {model.dim}D model; got a {path.dim}D path.")


def _check_settings(settings) -> None:
    if not isinstance(settings, FractureSettings):
        hint = " Build it with `FractureSettings(**settings)`." if isinstance(settings, dict) else ""
        raise TypeError(f"`settings` must be None or a FractureSettings; got {type(settings).__name__}.{hint}")


def _check_thresholds(thresholds, model) -> np.ndarray:
    t = as_real_array(thresholds, "thresholds", finite=False)
    if t.shape != (model.n_bonds,):
        raise InputError(f"`thresholds` must have shape ({model.n_bonds},) (one per bond, "
                         "lattice.failure.bond_thresholds); "
                         f"got shape {t.shape}.")
    if not np.all(np.isfinite(t) & (t > 0)):
        bad = ~(np.isfinite(t) & (t > 0))
        raise InputError(f"`thresholds` must be positive and finite; got {int(np.count_nonzero(bad))} other value(s), "
                         f"e.g. {t[bad][:3].tolist()} at bonds {np.flatnonzero(bad)[:3].tolist()}.")
    return t


def _fingerprint(model, thresholds, path) -> str:
    import hashlib

    h = hashlib.sha256()
    for a in (model.bonds, model.k, model.tau, model.positions, thresholds, path.G, path.g, path.Q, path.q):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def make_problem(model, criteria, path, materials, settings, thresholds) -> FractureProblem:
    """The :class:`FractureProblem` of the arguments of :func:`init` / :func:`run`, all checked first."""
    _check_model(model)
    _check_path(path, model)
    settings = FractureSettings() if settings is None else settings
    _check_settings(settings)
    if thresholds is None:
        if not isinstance(criteria, FailureCriteria):
            hint = " (a measure name needs explicit `thresholds`)" if isinstance(criteria, str) else ""
            raise TypeError(f"`criteria` must be a FailureCriteria{hint}; got {type(criteria).__name__} {criteria!r}.")
        t, measure = bond_thresholds(model, criteria, materials), criteria.measure
    else:
        if not isinstance(criteria, str) or criteria not in MEASURES:
            raise InputError(f"with explicit `thresholds`, `criteria` must name the measure 'stretch' or 'force'; got "
                             f"{criteria!r}.")
        if materials is not None:
            raise InputError("`materials` calibrates TensileStrength criteria and does not apply to explicit "
                             "`thresholds`; drop it.")
        t, measure = _check_thresholds(thresholds, model), criteria
    return FractureProblem(model, t, measure, path, settings)

"""Per-case computations of a study: the registry and the built-in entries.

A computation is ``func(ctx, **options) -> dict``: a flat dict of scalars and named numpy arrays,
where ``ctx`` (:class:`CaseContext`) gives the case, its scene, bounds, model and
homogenizations, each built once per case and shared. Built in: ``C`` (full stiffness), ``KG``
(K and G from the two loadings of eq. 4.5.4), ``bounds`` (Voigt, Reuss, Hill, Hashin-Shtrikman,
exact values), ``estimates`` (dilute, Mori-Tanaka, self-consistent, ...), ``s2`` (two-point
correlation and Percus-Yevick). Register more with :func:`register_computation`, e.g.
``register_computation("strength", strength_case)``.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .scenefile import read_scene_data

__all__ = ["Computation", "CaseContext", "register_computation", "computations",
           "RESULT_NAMES", "EXCLUSIVE", "KG_COLUMNS", "C_CHECK_COLUMNS", "BOUND_CHECK_COLUMNS"]



@dataclass(frozen=True, slots=True)
class Computation:
    """A named per-case computation: ``func(ctx, **options) -> dict`` of scalars and arrays.

    ``version`` is part of every case key: bump it when the computation's definition changes so
    that stores recompute it.
    """

    name: str
    func: Callable
    version: int = 1
    description: str = ""

    def option_names(self) -> list[str]:
        params = list(inspect.signature(self.func).parameters.values())[1:]
        return [p.name for p in params if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)]


_REGISTRY: dict[str, Computation] = {}


def register_computation(name: str, func: Callable | None = None, *, version: int = 1, description: str = "",
                         replace: bool = False):
    """Register a computation under ``name`` (usable as a decorator).

    Parameters
    ----------
    name : str
        The name a study's ``compute`` list uses.
    func : callable
        ``func(ctx: CaseContext, **options) -> dict``: flat dict of scalars (numbers, bool, str,
        None) and numpy arrays of numbers (what ``studies.store.check_value`` accepts; anything
        else fails the case). Its keyword parameters are the options a study may set.
    version : int
        Part of the case key; bump it to invalidate stored results of this computation.
    replace : bool
        Allow replacing an existing entry (otherwise a second registration is an error).
    """
    def deco(f):
        if not isinstance(name, str) or not name.isidentifier():
            raise ValueError(f"computation `name` must be an identifier string; got {name!r}.")
        if name in _REGISTRY and not replace:
            raise ValueError(f"computation {name!r} is already registered; pass `replace=True` to replace it.")
        if not callable(f):
            raise TypeError(f"computation `func` must be callable; got {type(f).__name__}.")
        _REGISTRY[name] = Computation(name, f, int(version), description or (f.__doc__ or "").strip().split("\n")[0])
        return f

    return deco if func is None else deco(func)


def computations() -> dict[str, Computation]:
    """The registered computations by name."""
    return dict(_REGISTRY)


#: Pairs that would write the same columns; the message says which one to keep.
EXCLUSIVE = {frozenset(("C", "KG")): "'C' already gives K and G (the isotropic part of C); keep one of them."}


class CaseContext:
    """What a computation sees of its case; scene, bounds, model and homogenizations are built once.

    Attributes
    ----------
    case : Case
    diagnostics : list of dict
        One entry per homogenization (load cases, iterations, residual, method, preconditioner).
    timings : dict
        ``build_s`` (discretization) and ``solve_s`` (homogenizations), seconds.
    """

    def __init__(self, case) -> None:
        self.case = case
        self.diagnostics: list[dict] = []
        self.timings = {"scene_s": 0.0, "build_s": 0.0, "solve_s": 0.0}
        self._scene_file = self._bounds = self._model = None
        self._homog: dict = {}

    @property
    def scene_file(self):
        """The case's ``studies.scenefile.SceneFile`` (scene, materials by name, [strength] spec)."""
        if self._scene_file is None:
            t0 = time.perf_counter()
            self._scene_file = read_scene_data(self.case.scene_data(), self.case.base_dir)
            self.timings["scene_s"] += time.perf_counter() - t0
        return self._scene_file

    @property
    def scene(self):
        return self.scene_file.scene

    @property
    def bounds(self) -> dict:
        if self._bounds is None:
            import rve

            self._bounds = rve.bounds(self.scene)
        return self._bounds

    @property
    def model(self):
        if self._model is None:
            import lattice

            scene = self.scene
            t0 = time.perf_counter()
            self._model = lattice.discretize(scene, **self.case.lattice.kwargs())
            self.timings["build_s"] += time.perf_counter() - t0
        return self._model

    def homogenize(self, only: str | None):
        """``solvers.homogenize(model, only=only, **solver options)``, once per ``only``."""
        if only not in self._homog:
            import solvers

            model = self.model
            t0 = time.perf_counter()
            h = solvers.homogenize(model, only=only, **self.case.solve.kwargs())
            self.timings["solve_s"] += time.perf_counter() - t0
            si = h.solve_info
            self.diagnostics.append({
                "only": "C" if only is None else only, "method": si.method, "preconditioner": si.preconditioner,
                "iterations": int(np.max(si.n_iter)) if si.n_iter is not None else 0,
                "residual": (float(np.max(si.residual_norm))
                             if si.residual_norm is not None and len(si.residual_norm) else 0.0),
                "converged": bool(np.all(si.converged)),
            })
            self._homog[only] = h
        return self._homog[only]


def _model_columns(ctx: CaseContext) -> dict:
    from rve.composite import Spheres

    from .composites import model_summary

    m = ctx.model
    out = {"particles": m.n_particles, "bonds": m.n_bonds, "dof": m.n_dof}
    if isinstance(ctx.scene, Spheres):
        out.update(model_summary(ctx.scene, m))
    return out


#: Result columns of the built-in computations that an axis's last path component could also be
#: (``materials.sphere.nu``): such an axis is named by its full path, so that a result never
#: replaces an axis value (a custom computation that still clashes with a different value fails
#: its case).
RESULT_NAMES = frozenset({"nu", "phi", "fractions"})

#: Entries of ``Homogenization.to_record`` that the ``KG`` computation stores, and ``C`` with the
#: stiffness entries and its checks: a new column is one entry here. Columns are SI with the unit
#: in the name (``K_Pa``; ``studies.units`` gives GPa at the presentation edge).
#: ``bounds_violation``: the bound K, G or C_ij violates ('' inside every bound);
#: ``bounds_excess``: its relative amount (0 inside).
KG_COLUMNS = ("K_Pa", "G_Pa", "E_Pa", "nu")
C_CHECK_COLUMNS = ("virial_mismatch", "min_eigenvalue_ratio")
BOUND_CHECK_COLUMNS = ("bounds_violation", "bounds_excess")


def _stored(rec: dict, keys) -> dict:
    """Entries ``keys`` of a ``to_record()`` (study columns)."""
    return {k: rec[k] for k in keys}


def compute_C(ctx: CaseContext) -> dict:
    """Full stiffness C (Voigt, Pa), its isotropic part K, G and the energy/virial checks."""
    rec = ctx.homogenize(None).to_record()
    cij = [k for k in rec if len(k) == 6 and k.startswith("C") and k.endswith("_Pa") and k[1:3].isdigit()]
    out = {**_stored(rec, KG_COLUMNS + tuple(cij)), "C_Pa": rec["C_Pa"],
           **_stored(rec, C_CHECK_COLUMNS + BOUND_CHECK_COLUMNS)}
    out.update(_model_columns(ctx))
    return out


def compute_KG(ctx: CaseContext) -> dict:
    """K and G from the hydrostatic and the (-1, 1, 1) loadings (dissertation eq. 4.5.4)."""
    rec = ctx.homogenize("KG").to_record()
    out = _stored(rec, KG_COLUMNS + BOUND_CHECK_COLUMNS)
    out.update(_model_columns(ctx))
    return out


_BOUND_SUFFIXES = ("_voigt", "_reuss", "_hill", "_hs_lower", "_hs_upper")
_EXACT_KEYS = ("K_exact_cubic",)


def _is_bound_key(k: str) -> bool:
    return k.endswith(_BOUND_SUFFIXES) or k in _EXACT_KEYS or k == "C_exact"


def _pa(v):
    """A modulus of ``rve.bounds`` as a stored value in Pa (float, or a float array for C)."""
    return float(v) if np.ndim(v) == 0 else np.asarray(v, float)


def compute_bounds(ctx: CaseContext) -> dict:
    """Voigt, Reuss, Hill, Hashin-Shtrikman bounds and exact values of the scene (Pa)."""
    out = {f"{k}_Pa": _pa(v) for k, v in ctx.bounds.items() if _is_bound_key(k)}  # C_voigt, ... (6, 6) arrays
    out["fractions"] = np.asarray(ctx.bounds["fractions"], float)
    return out


def compute_estimates(ctx: CaseContext) -> dict:
    """Closed-form estimates of the scene: dilute, Mori-Tanaka, self-consistent (Pa) and descriptors."""
    out = {}
    for k, v in ctx.bounds.items():
        if _is_bound_key(k) or k == "fractions" or np.ndim(v) != 0:
            continue
        if k[:2] in ("K_", "G_", "E_"):
            out[f"{k}_Pa"] = float(v)
        else:
            out[k] = v.item() if isinstance(v, np.generic) else v
    return out


def compute_s2(ctx: CaseContext, *, grid: int = 64, phase: int = 1, bins: int | None = None) -> dict:
    """Two-point correlation S2 of a phase on a ``grid``-voxel image; Percus-Yevick for equal spheres.

    Returns ``s2_r`` (bin mean distance, box units), ``s2`` and, for a monodisperse sphere
    scene, ``s2_py`` (:func:`rve.correlation.percus_yevick_s2` at the same ``r`` and the image's fraction)
    and the RVE-size check of :func:`rve.rve_size_criterion` (``s2_max_dev_py``,
    ``s2_correlation_length``, ``rve_size_passed``).
    """
    import rve
    from rve.composite import Spheres
    from rve.correlation import percus_yevick_s2

    scene = ctx.scene
    c = rve.two_point_correlation(scene, grid=grid, phase=phase, bins=bins)
    ok = c.counts > 0
    out = {"s2_r": c.r[ok], "s2": c.S2[ok], "s2_phi": c.phi}
    R = None
    if isinstance(scene, Spheres) and np.ptp(scene.radii) <= 1e-12 * scene.radii.max():
        R = float(scene.radii[0])
        out["s2_py"] = percus_yevick_s2(c.r[ok], R, c.phi)
    chk = rve.rve_size_criterion(c, radius=R)
    out.update({"s2_correlation_length": chk.correlation_length, "s2_max_dev_py": chk.max_theory_deviation,
                "rve_size_passed": chk.passed, "s2_radius": R})
    return out


#: Versions of the built-in computations (2: SI columns, ``studies.migrations.RESULT_MIGRATIONS``).
for _name, _func, _version in (("C", compute_C, 2), ("KG", compute_KG, 2), ("bounds", compute_bounds, 2),
                               ("estimates", compute_estimates, 2), ("s2", compute_s2, 1)):
    register_computation(_name, _func, version=_version)

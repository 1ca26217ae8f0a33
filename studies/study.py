"""Study files: a scene template, axes and computations, run case by case into a store.

A study is a TOML file (or the same structure as a Python dict)::

    compute = ["KG", "bounds", "estimates"]     # or a [compute] table: KG = {}, s2 = { grid = 48 }
    # (in TOML, top-level keys come before the first [table])

    [study]
    name = "composite_validation"
    description = "K and G of Table 4.5.1 against the HS bounds"

    # the scene template: any scene file (studies.scenefile), inline or `scene_file = "x.toml"`
    [materials]
    matrix = { type = "isotropic", E = 70e9, nu = 0.3 }
    sphere = { type = "isotropic", E = 450e9, nu = 0.17 }
    [scene]
    type = "spheres"
    volume_fraction = 0.3
    n = 30
    matrix = "matrix"
    inclusion = "sphere"
    [lattice]
    structure = "bcc"
    [solve]                           # solver options (arguments of solvers.homogenize)
    rtol = 1e-6

    [axes]                            # values that vary, by dotted path into the template
    grid = { "scene.volume_fraction" = [0.1, 0.3, 0.5] }           # Cartesian product
    zip = { "materials.sphere.E" = [140e9, 450e9], "materials.sphere.nu" = [0.17, 0.2] }
    seeds = [0, 1, 2]                 # = scene.seed
    resolutions = [12, 24]            # = lattice.cells

    [report]                          # optional: speed-versus-error grouping and external points
    method = "lattice.structure"
    reference = [{ label = "FFT 128^3", wall_time_s = 40.0, K_GPa = 81.6 }]

With ``[study] scene_file = "scene.toml"`` the template is that scene file (relative to the
study file); a ``[lattice]`` or ``[solve]`` section of the study replaces the file's section.

The cases are the Cartesian product of the grid axes, the zip groups (each varied together),
the seeds and the resolutions, in that order (resolutions innermost). Each case is the template
with its values substituted, built through :func:`studies.scenefile.read_scene_data`.

Checks before any case runs
---------------------------
Every case is resolved and checked when the study is loaded, before the store is touched: the
keys of every section, the materials, the ``[lattice]``, ``[solve]`` and ``[strength]`` values,
and the ``[scene]`` values (types and ranges; laminates and homogeneous blocks are built in full,
sphere packings, polycrystals and label images are checked without generating them, see
``studies._scenecheck``). A scalar axis value must also be of the kind (bool, number, string) of
the template value it replaces. The one error names the axis, the value and the case::

    axis `seeds` (`scene.seed`) value 0.5 in case 1 (volume_fraction=0.1, seed=0.5, cells=4):
    [scene] (spheres): `seed` must be an integer (explicit seeds only); got float 0.5.

What only generating the geometry can tell (a packing that jams) fails that case when it runs;
the failure is recorded in the store and the other cases go on. So does a computation whose
result the store could not give back exactly (a dict, a list, a complex scalar; see
``studies.store.check_value``): the case is recorded as failed with a ``TypeError`` naming the
computation, the key and the type.

Case keys
---------
A case's key is the SHA-256 (first 20 hex digits) of the canonical JSON of the resolved scene
(materials and scene sections), the lattice and solver options with every default filled in
(so spelling out a default does not change the key), the computations with their versions and
options, the vcpm version and the store format. The git commit is recorded in every row but is
not part of the key, so editing code between runs of a study does not recompute finished cases
(bump the package version or a computation's ``version`` to do so).

Computations
------------
``compute`` names entries of a registry; a computation is ``func(ctx, **options) -> dict``, a
flat dict of scalars and named numpy arrays, where ``ctx`` (:class:`CaseContext`) gives the case,
its scene, bounds, model and homogenizations, each built once per case and shared. Built in:
``C`` (full stiffness), ``KG`` (K and G from the two loadings of eq. 4.5.4), ``bounds``
(Voigt, Reuss, Hill, Hashin-Shtrikman, exact values), ``estimates`` (dilute, Mori-Tanaka,
self-consistent, ...), ``s2`` (two-point correlation and Percus-Yevick). Register more with
:func:`register_computation`, e.g. ``register_computation("strength", strength_case)``.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import inspect
import itertools
import json
import math
import numbers
import os
import platform
import socket
import subprocess
import sys
import time
import traceback
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rve.errors import InputError

from .scenefile import SECTIONS, check_scene_data, read_scene_data
from .store import STORE_FORMAT_VERSION, Store, StoreCorruptError, check_value

__all__ = [
    "Study",
    "Axis",
    "Case",
    "CaseContext",
    "Computation",
    "LatticeOptions",
    "SolverOptions",
    "StudyError",
    "SchedulerError",
    "load_study",
    "register_computation",
    "computations",
    "run_study",
    "execute_case",
]


class StudyError(InputError):
    """A study file or study dict is not valid (the message names the key and the valid ones)."""


class SchedulerError(InputError):
    """The Dask scheduler cannot be reached or a local cluster cannot be started."""


def _refuse_unknown(got, valid, where: str) -> None:
    unknown = sorted(set(got) - set(valid))
    if unknown:
        raise StudyError(f"{where} has unknown keys {unknown}; valid keys are {sorted(valid)}.")


# ------------------------------------------------------------------------------------------------
# typed options


@dataclass(frozen=True, slots=True)
class LatticeOptions:
    """Arguments of ``lattice.discretize`` (every default explicit, so case keys are canonical).

    ``boundaries`` holds the grain-boundary options of a polycrystal as a dict of
    ``lattice.GrainBoundaries`` fields (all of them, filled in from the defaults).
    """

    structure: str = "bcc"
    cells: int | None = None
    shells: int | None = None
    interface: str | None = None
    boundaries: dict | None = None
    check_stability: bool = True
    max_memory: float | None = field(default=None, compare=False)  # a resource limit, not a parameter

    def __post_init__(self) -> None:
        from lattice import INTERFACE_RULES, STRUCTURES, GrainBoundaries

        if self.structure not in STRUCTURES:
            raise StudyError(f"[lattice] `structure` must be one of {', '.join(map(repr, STRUCTURES))}; "
                             f"got {self.structure!r}.")
        if self.interface is not None and self.interface not in INTERFACE_RULES:
            raise StudyError(f"[lattice] `interface` must be one of {', '.join(map(repr, INTERFACE_RULES))}; "
                             f"got {self.interface!r}.")
        if self.cells is not None and (isinstance(self.cells, bool) or not isinstance(self.cells, int)
                                       or self.cells < 1):
            raise StudyError(f"[lattice] `cells` must be a positive integer; got {self.cells!r}.")
        if self.shells is not None:
            from lattice import get_structure

            try:
                get_structure(self.structure, self.shells)  # the lattice's own check (cached, cheap)
            except (TypeError, ValueError) as exc:
                raise StudyError(f"[lattice] {exc}") from None
        if not isinstance(self.check_stability, bool):
            raise StudyError(f"[lattice] `check_stability` must be true or false; got {self.check_stability!r}.")
        m = self.max_memory
        if m is not None and (isinstance(m, bool) or not isinstance(m, numbers.Real)
                              or not (math.isfinite(m) and m > 0)):
            raise StudyError(f"[lattice] `max_memory` must be a positive number of bytes; got {m!r}.")
        if self.boundaries is not None:
            if not isinstance(self.boundaries, Mapping):
                raise StudyError(f"[lattice] `boundaries` must be a table of grain-boundary options; "
                                 f"got {self.boundaries!r}.")
            valid = [f.name for f in dataclasses.fields(GrainBoundaries)]
            _refuse_unknown(self.boundaries, valid, "[lattice.boundaries]")
            gb = GrainBoundaries(**self.boundaries)  # checks the values
            object.__setattr__(self, "boundaries", dataclasses.asdict(gb))

    def kwargs(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        if d["boundaries"] is not None:
            from lattice import GrainBoundaries

            d["boundaries"] = GrainBoundaries(**d["boundaries"])
        return d

    def canonical(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d.pop("max_memory")
        if d["boundaries"] is not None:
            # Fields added after stores were written are left out at their default, so the case keys of
            # those stores stay valid (`lattice`, 2026-12-21: 'rotated' before it existed).
            d["boundaries"] = {k: v for k, v in d["boundaries"].items()
                               if not (k in _LATER_BOUNDARY_FIELDS and v == _LATER_BOUNDARY_FIELDS[k])}
            if d["boundaries"].get("lattice") == "global":
                # homogenize adds the boundary-line energy of global-lattice models since 2026-12-21
                # (third session): cases stored before it hold the uncorrected moduli and are not reused.
                d["boundaries"]["boundary_lines"] = 1
        return d


#: Grain-boundary fields added after the first stores, with the default they had implicitly.
_LATER_BOUNDARY_FIELDS = {"lattice": "rotated"}


@dataclass(frozen=True, slots=True)
class SolverOptions:
    """Arguments of ``solvers.homogenize`` except ``only`` (chosen by the computation)."""

    bc: str = "periodic"
    method: str = "auto"
    preconditioner: str = "auto"
    rtol: float = 1e-6
    maxiter: int | None = None
    strain: float = 1e-3
    boundary_correction: bool = True

    def __post_init__(self) -> None:
        from solvers import BOUNDARY_CONDITIONS, METHODS, PRECONDITIONERS

        for name, valid in (("bc", BOUNDARY_CONDITIONS), ("method", METHODS), ("preconditioner", PRECONDITIONERS)):
            if getattr(self, name) not in valid:
                raise StudyError(f"[solve] `{name}` must be one of {', '.join(map(repr, valid))}; "
                                 f"got {getattr(self, name)!r}.")
        for name in ("rtol", "strain"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not (math.isfinite(v) and v > 0):
                raise StudyError(f"[solve] `{name}` must be a positive number; got {v!r}.")
        if self.maxiter is not None and (isinstance(self.maxiter, bool) or not isinstance(self.maxiter, int)
                                         or self.maxiter < 1):
            raise StudyError(f"[solve] `maxiter` must be a positive integer; got {self.maxiter!r}.")

        if not isinstance(self.boundary_correction, bool):
            raise StudyError(f"[solve] `boundary_correction` must be true or false; got {self.boundary_correction!r}.")

    def kwargs(self) -> dict:
        return dataclasses.asdict(self)

    def canonical(self) -> dict:
        """What the case key hashes: ``boundary_correction`` only when it is off (it was added
        after the first stores; on, it changes global-lattice results only, and their keys change
        through ``LatticeOptions.canonical``)."""
        d = self.kwargs()
        if d["boundary_correction"]:
            del d["boundary_correction"]
        return d


def _options(cls, spec: dict, where: str, extra_hint: str = ""):
    valid = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(spec) - set(valid))
    if unknown:
        raise StudyError(f"{where} has unknown keys {unknown}; valid keys are {valid}.{extra_hint}")
    return cls(**spec)


# ------------------------------------------------------------------------------------------------
# computations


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
_EXCLUSIVE = {frozenset(("C", "KG")): "'C' already gives K and G (the isotropic part of C); keep one of them."}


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

    def __init__(self, case: "Case") -> None:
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
                "residual": float(np.max(si.residual_norm)) if si.residual_norm is not None and len(si.residual_norm) else 0.0,
                "converged": bool(np.all(si.converged)),
            })
            self._homog[only] = h
        return self._homog[only]


def _gpa(x):
    return float(x) / 1e9


def _voigt_labels(nv: int) -> list[str]:
    return ["1", "2", "3", "4", "5", "6"] if nv == 6 else ["1", "2", "6"]


def stiffness_columns(C: np.ndarray, suffix: str = "") -> dict:
    """Upper-triangle entries of a Voigt stiffness [Pa] as ``C11{suffix}_GPa``, ... (2D: 11, 12, 16, 22, 26, 66)."""
    lab = _voigt_labels(C.shape[0])
    return {f"C{lab[i]}{lab[j]}{suffix}_GPa": _gpa(C[i, j]) for i in range(C.shape[0]) for j in range(i, C.shape[0])}


def _model_columns(ctx: CaseContext) -> dict:
    from rve.composite import Spheres

    from .composites import model_summary

    m = ctx.model
    out = {"particles": m.n_particles, "bonds": m.n_bonds, "dof": m.n_dof}
    if isinstance(ctx.scene, Spheres):
        out.update(model_summary(ctx.scene, m))
    return out


#: Scalar entries of ``Homogenization.info`` that the ``C`` and ``KG`` records carry as columns,
#: with the value of a homogenization that does not report them. A new column is one entry here.
#: ``bounds_violation``: the bound K, G or C_ij violates ('' inside every bound); ``bounds_excess``:
#: its relative amount (0 inside).
INFO_COLUMNS = {"bounds_violation": "", "bounds_excess": 0.0}

#: Result columns of the built-in computations that an axis's last path component could also be
#: (``materials.sphere.nu``): such an axis is named by its full path, so that a result never
#: replaces an axis value (a custom computation that still clashes with a different value fails
#: its case).
RESULT_NAMES = frozenset({"nu", "phi", "fractions"})


def _info_columns(h) -> dict:
    return {k: h.info.get(k, default) for k, default in INFO_COLUMNS.items()}


def compute_C(ctx: CaseContext) -> dict:
    """Full stiffness C (Voigt, GPa), its isotropic part K, G and the energy/virial checks."""
    h = ctx.homogenize(None)
    out = {"K_GPa": _gpa(h.K), "G_GPa": _gpa(h.G), "E_GPa": _gpa(h.E), "nu": h.nu, **stiffness_columns(h.C),
           "C_GPa": h.C / 1e9, "virial_mismatch": h.info["virial_mismatch"],
           "min_eigenvalue_ratio": h.info["min_eigenvalue_ratio"], **_info_columns(h)}
    out.update(_model_columns(ctx))
    return out


def compute_KG(ctx: CaseContext) -> dict:
    """K and G from the hydrostatic and the (-1, 1, 1) loadings (dissertation eq. 4.5.4)."""
    h = ctx.homogenize("KG")
    out = {"K_GPa": _gpa(h.K), "G_GPa": _gpa(h.G), "E_GPa": _gpa(h.E), "nu": h.nu, **_info_columns(h)}
    out.update(_model_columns(ctx))
    return out


_BOUND_SUFFIXES = ("_voigt", "_reuss", "_hill", "_hs_lower", "_hs_upper")
_EXACT_KEYS = ("K_exact_cubic",)


def _is_bound_key(k: str) -> bool:
    return k.endswith(_BOUND_SUFFIXES) or k in _EXACT_KEYS or k == "C_exact"


def compute_bounds(ctx: CaseContext) -> dict:
    """Voigt, Reuss, Hill, Hashin-Shtrikman bounds and exact values of the scene (GPa)."""
    out = {}
    for k, v in ctx.bounds.items():
        if not _is_bound_key(k):
            continue
        if np.ndim(v) == 0:
            out[f"{k}_GPa"] = _gpa(v)
        else:
            out[f"{k}_GPa"] = np.asarray(v, float) / 1e9  # C_voigt, C_reuss, C_exact as (6, 6) arrays
    out["fractions"] = np.asarray(ctx.bounds["fractions"], float)
    return out


def compute_estimates(ctx: CaseContext) -> dict:
    """Closed-form estimates of the scene: dilute, Mori-Tanaka, self-consistent (GPa) and descriptors."""
    out = {}
    for k, v in ctx.bounds.items():
        if _is_bound_key(k) or k == "fractions" or np.ndim(v) != 0:
            continue
        if k[:2] in ("K_", "G_", "E_"):
            out[f"{k}_GPa"] = _gpa(v)
        else:
            out[k] = v.item() if isinstance(v, np.generic) else v
    return out


def compute_s2(ctx: CaseContext, *, grid: int = 64, phase: int = 1, bins: int | None = None) -> dict:
    """Two-point correlation S2 of a phase on a ``grid``-voxel image; Percus-Yevick for equal spheres.

    Returns ``s2_r`` (bin mean distance, box units), ``s2`` and, for a monodisperse sphere
    scene, ``s2_py`` (:func:`rve.percus_yevick_s2` at the same ``r`` and the image's fraction)
    and the RVE-size check of :func:`rve.rve_size_criterion` (``s2_max_dev_py``,
    ``s2_correlation_length``, ``rve_size_passed``).
    """
    import rve
    from rve.composite import Spheres

    scene = ctx.scene
    c = rve.two_point_correlation(scene, grid=grid, phase=phase, bins=bins)
    ok = c.counts > 0
    out = {"s2_r": c.r[ok], "s2": c.S2[ok], "s2_phi": c.phi}
    R = None
    if isinstance(scene, Spheres) and np.ptp(scene.radii) <= 1e-12 * scene.radii.max():
        R = float(scene.radii[0])
        out["s2_py"] = rve.percus_yevick_s2(c.r[ok], R, c.phi)
    chk = rve.rve_size_criterion(c, radius=R)
    out.update({"s2_correlation_length": chk.correlation_length, "s2_max_dev_py": chk.max_theory_deviation,
                "rve_size_passed": chk.passed, "s2_radius": R})
    return out


for _name, _func in (("C", compute_C), ("KG", compute_KG), ("bounds", compute_bounds),
                     ("estimates", compute_estimates), ("s2", compute_s2)):
    register_computation(_name, _func)


# ------------------------------------------------------------------------------------------------
# study spec


@dataclass(frozen=True, slots=True)
class Axis:
    """One swept parameter: ``path`` into the template, ``column`` in the table, ``kind``."""

    path: str
    column: str
    values: tuple
    kind: str  # 'grid', 'zip<i>', 'seed', 'resolution'


@dataclass(frozen=True, slots=True)
class Case:
    """One case of a study: its axis values and resolved, canonical parameters (frozen).

    ``values`` is ``((column, value), ...)`` in axis order; :meth:`value` looks one up and
    raises ``KeyError`` naming the valid columns (no silent default).
    """

    index: int
    key: str
    values: tuple
    template_json: str
    lattice: LatticeOptions
    solve: SolverOptions
    compute: tuple  # ((name, version, options_json), ...)
    base_dir: str = "."
    study: str = ""

    def value(self, column: str):
        for c, v in self.values:
            if c == column:
                return v
        raise KeyError(f"case has no axis {column!r}; its axes are {[c for c, _ in self.values]}.")

    def scene_data(self) -> dict:
        """The resolved scene-file data (materials, scene) of this case."""
        return json.loads(self.template_json)

    def params(self) -> dict:
        """Canonical parameters (what the key hashes, without the code version)."""
        return {"scene": self.scene_data(), "lattice": self.lattice.canonical(), "solve": self.solve.canonical(),
                "compute": [list(c) for c in self.compute]}


_ALIASES = {"seeds": "scene.seed", "resolutions": "lattice.cells"}
_STUDY_KEYS = ("study", "axes", "compute", "report") + SECTIONS
_AXES_KEYS = ("grid", "zip", "seeds", "resolutions")
_REPORT_KEYS = ("method", "reference", "quantities")
_REFERENCE_KEYS = ("label", "wall_time_s", "K_GPa", "G_GPa", "K_err_pct", "G_err_pct", "note")


def _canonical_json(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=True)


def _set_path(data: dict, path: str, value) -> None:
    parts = path.split(".")
    node = data
    for i, p in enumerate(parts[:-1]):
        if not isinstance(node.get(p), dict):
            where = ".".join(parts[: i + 1])
            raise StudyError(f"axis path {path!r}: {where!r} is not a table of the scene template.")
        node = node[p]
    node[parts[-1]] = value


def _values(name: str, vals) -> tuple:
    if isinstance(vals, (str, bytes, Mapping)) or not isinstance(vals, (list, tuple)):
        raise StudyError(f"axis `{name}` must be a list of values; got {type(vals).__name__} {vals!r}.")
    if len(vals) == 0:
        raise StudyError(f"axis `{name}` has no values; give at least one.")
    if len({_canonical_json(v) for v in vals}) != len(vals):
        raise StudyError(f"axis `{name}` repeats a value ({list(vals)}); every value must be distinct.")
    return tuple(vals)


def _json_kind(v) -> str:
    if isinstance(v, bool):
        return "a bool"
    if isinstance(v, numbers.Real):
        return "a number"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, (list, tuple)):
        return "a list"
    return "a table" if isinstance(v, Mapping) else type(v).__name__


def _get_path(data: dict, path: str):
    node = data
    for p in path.split("."):
        if not isinstance(node, Mapping) or p not in node:
            return None
        node = node[p]
    return node


def _check_kind(ax: "Axis", value, template: dict) -> None:
    """A scalar axis value must be of the kind (bool, number or string) of the template's scalar
    it replaces: a bool is never a number, a number never a name. Lists and tables may replace
    scalars (``inclusion``, ``polydispersity``, ``box`` take both); values and ranges are checked
    by the section's own checks."""
    base = _get_path(template, ax.path)
    scalar = ("a bool", "a number", "a string")
    if _json_kind(base) in scalar and _json_kind(value) in scalar and _json_kind(base) != _json_kind(value):
        section, *_, key = ax.path.split(".")
        raise StudyError(f"[{section}] `{key}` must be {_json_kind(base)} (as in the template, {base!r}); "
                         f"got {_json_kind(value)} {value!r}.")


def _axis_name(ax: "Axis") -> str:
    alias = {"seed": "seeds", "resolution": "resolutions"}.get(ax.kind)
    return f"`{alias}` (`{ax.path}`)" if alias else f"`{ax.path}`"


def _case_error(where: str, vals, exc: BaseException) -> str:
    """The message of an invalid case, naming the axis values it blames (the axes whose section and
    key the message names), e.g. "axis `scene.volume_fraction` value 2.0 in case 3 (...): ..."."""
    msg = str(exc)
    blamed = []
    for ax, v in vals:
        section, *keys = ax.path.split(".")
        if f"[{section}" in msg and any(f"`{k}`" in msg for k in keys):
            blamed.append(f"axis {_axis_name(ax)} value {v!r}")
    return f"{' and '.join(blamed)} in {where}: {msg}" if blamed else f"{where}: {msg}"


def _check_path(path: str) -> None:
    if not isinstance(path, str) or path.split(".")[0] not in SECTIONS or len(path.split(".")) < 2:
        raise StudyError(f"axis path {path!r} must start with one of {list(SECTIONS)} and name a key, "
                         "e.g. 'scene.volume_fraction' or 'materials.sphere.E'.")


@dataclass(frozen=True)
class Study:
    """A parsed, validated study: template, axes, computations, options and report settings."""

    name: str
    description: str
    template: dict
    axes: tuple
    compute: tuple  # ((name, options dict), ...)
    report: dict
    base_dir: str = "."

    # -- construction ---------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: Mapping, base_dir=".", default_name: str = "study") -> "Study":
        """Validate a study dict (the structure of a study TOML file)."""
        if not isinstance(data, Mapping):
            raise TypeError(f"a study must be a dict (or a TOML file); got {type(data).__name__}.")
        data = copy.deepcopy(dict(data))
        _refuse_scene_file(data, "the study")
        _refuse_unknown(data, _STUDY_KEYS, "study")
        head = data.pop("study", {})
        if not isinstance(head, Mapping):
            raise StudyError(f"[study] must be a table; got {type(head).__name__}.")
        _refuse_unknown(head, ("name", "description", "scene_file"), "[study]")
        base = Path(base_dir)
        template = {k: data.pop(k) for k in SECTIONS if k in data}
        if "scene_file" in head:
            if set(template) & {"materials", "scene"}:
                raise StudyError("give the scene template once: [study] `scene_file` or inline [materials] and "
                                 "[scene] sections, not both.")
            from .scenefile import _read

            sf = (base / head["scene_file"]).resolve()
            if not sf.exists():
                raise StudyError(f"[study] `scene_file` {str(sf)!r} does not exist.")
            template = {**_read(sf), **template}
        for sec in ("materials", "scene"):
            if sec not in template:
                raise StudyError(f"study needs a scene template: a [{sec}] section (or [study] `scene_file`).")
        template.setdefault("lattice", {})
        template.setdefault("solve", {})
        if "only" in template["solve"]:
            raise StudyError("[solve] `only` is chosen by `compute`: list 'C' for the full stiffness or 'KG' "
                             "for the two loadings of eq. 4.5.4.")
        name = head.get("name", default_name)
        if not isinstance(name, str) or not name:
            raise StudyError(f"[study] `name` must be a non-empty string; got {name!r}.")
        axes = cls._parse_axes(data.pop("axes", None))
        compute = cls._parse_compute(data.pop("compute", None))
        report = cls._parse_report(data.pop("report", {}), axes)
        study = cls(name=name, description=str(head.get("description", "")), template=template, axes=axes,
                    compute=compute, report=report, base_dir=str(base.resolve()))
        study.cases()  # every case resolves and is valid before any heavy work
        return study

    @staticmethod
    def _parse_axes(spec) -> tuple:
        if spec is None:
            return ()
        if not isinstance(spec, Mapping):
            raise StudyError(f"[axes] must be a table; got {type(spec).__name__}.")
        _refuse_unknown(spec, _AXES_KEYS, "[axes]")
        axes: list[tuple[str, tuple, str]] = []
        grid = spec.get("grid", {})
        if not isinstance(grid, Mapping):
            raise StudyError(f"[axes] `grid` must be a table of path = [values]; got {type(grid).__name__}.")
        for path, vals in grid.items():
            _check_path(path)
            axes.append((path, _values(path, vals), "grid"))
        zips = spec.get("zip", [])
        zips = [zips] if isinstance(zips, Mapping) else zips
        if not isinstance(zips, list):
            raise StudyError(f"[axes] `zip` must be a table (or a list of tables) of path = [values]; got {zips!r}.")
        for gi, group in enumerate(zips):
            if not isinstance(group, Mapping) or not group:
                raise StudyError(f"[axes] `zip` group {gi} must be a non-empty table of path = [values].")
            lens = {p: len(_values(p, v)) for p, v in group.items()}
            if len(set(lens.values())) != 1:
                raise StudyError(f"[axes] `zip` group {gi} needs lists of one length; got {lens}.")
            for path, vals in group.items():
                _check_path(path)
                axes.append((path, tuple(vals), f"zip{gi}"))
        for alias, kind in (("seeds", "seed"), ("resolutions", "resolution")):
            if alias in spec:
                axes.append((_ALIASES[alias], _values(alias, spec[alias]), kind))
        paths = [a[0] for a in axes]
        dup = sorted({p for p in paths if paths.count(p) > 1})
        if dup:
            raise StudyError(f"[axes] varies {dup} more than once (an alias `seeds` / `resolutions` counts as "
                             "'scene.seed' / 'lattice.cells').")
        last = [p.split(".")[-1] for p in paths]
        out = []
        for (path, vals, kind), short in zip(axes, last):
            column = short if last.count(short) == 1 and short not in RESULT_NAMES else path
            if kind == "resolution":
                column = "cells"
            out.append(Axis(path, column, vals, kind))
        return tuple(out)

    @staticmethod
    def _parse_compute(spec) -> tuple:
        if spec is None:
            raise StudyError(f"study needs `compute`: a list of computations from {sorted(_REGISTRY)}.")
        if isinstance(spec, (list, tuple)):
            if not all(isinstance(s, str) for s in spec):
                raise StudyError(f"`compute` must be a list of names; got {spec!r}.")
            spec = {s: {} for s in spec}
        if not isinstance(spec, Mapping) or not spec:
            raise StudyError(f"`compute` must name at least one computation from {sorted(_REGISTRY)}; got {spec!r}.")
        unknown = sorted(set(spec) - set(_REGISTRY))
        if unknown:
            raise StudyError(f"`compute` has unknown computations {unknown}; registered: {sorted(_REGISTRY)}.")
        for pair, why in _EXCLUSIVE.items():
            if pair <= set(spec):
                raise StudyError(f"`compute` lists both {sorted(pair)}: {why}")
        out = []
        for name, opts in spec.items():
            if not isinstance(opts, Mapping):
                raise StudyError(f"options of computation {name!r} must be a table; got {opts!r}.")
            valid = _REGISTRY[name].option_names()
            _refuse_unknown(opts, valid, f"options of computation {name!r}")
            out.append((name, dict(opts)))
        return tuple(out)

    @staticmethod
    def _parse_report(spec, axes) -> dict:
        if not isinstance(spec, Mapping):
            raise StudyError(f"[report] must be a table; got {type(spec).__name__}.")
        _refuse_unknown(spec, _REPORT_KEYS, "[report]")
        method = spec.get("method")
        if method is not None and method not in [a.path for a in axes] + [a.column for a in axes]:
            raise StudyError(f"[report] `method` must be one of the axes {[a.path for a in axes]}; got {method!r}.")
        refs = spec.get("reference", [])
        if not isinstance(refs, list):
            raise StudyError(f"[report] `reference` must be a list of tables; got {type(refs).__name__}.")
        for i, r in enumerate(refs):
            if not isinstance(r, Mapping):
                raise StudyError(f"[report] `reference` entry {i} must be a table; got {r!r}.")
            _refuse_unknown(r, _REFERENCE_KEYS, f"[report] `reference` entry {i}")
            for req in ("label", "wall_time_s"):
                if req not in r:
                    raise StudyError(f"[report] `reference` entry {i} needs `{req}`.")
            if not set(r) & {"K_GPa", "G_GPa", "K_err_pct", "G_err_pct"}:
                raise StudyError(f"[report] `reference` entry {i} needs a value (K_GPa, G_GPa) or an error "
                                 "(K_err_pct, G_err_pct).")
        column = next((a.column for a in axes if method in (a.path, a.column)), None)
        quantities = spec.get("quantities")
        if quantities is not None and (not isinstance(quantities, list) or not all(isinstance(q, str) for q in quantities)):
            raise StudyError(f"[report] `quantities` must be a list of column names; got {quantities!r}.")
        return {"method": column, "reference": [dict(r) for r in refs], "quantities": quantities}

    # -- cases ----------------------------------------------------------------------------------
    def _combinations(self):
        groups: list[list[Axis]] = []
        for ax in self.axes:
            if ax.kind.startswith("zip") and groups and groups[-1][0].kind == ax.kind:
                groups[-1].append(ax)
            else:
                groups.append([ax])
        choices = [list(zip(*(ax.values for ax in g))) for g in groups]
        for combo in itertools.product(*choices):
            vals = []
            for g, picked in zip(groups, combo):
                vals += [(ax, v) for ax, v in zip(g, picked)]
            yield vals

    def cases(self) -> list[Case]:
        """Every case, in order, with its key; each resolved template is checked (no heavy work)."""
        from .store import _vcpm_version

        code = {"vcpm": _vcpm_version(), "store_format": STORE_FORMAT_VERSION}
        comp = tuple((n, _REGISTRY[n].version, _canonical_json(o)) for n, o in self.compute)
        out = []
        for i, vals in enumerate(self._combinations()):
            data = copy.deepcopy(self.template)
            for ax, v in vals:
                _set_path(data, ax.path, v)
            where = f"case {i} ({', '.join(f'{ax.column}={v!r}' for ax, v in vals)})"
            scene_part = {k: data[k] for k in ("materials", "scene", "strength") if k in data}
            try:
                lat, sol = self._check_case(data, vals)
            except (ValueError, TypeError) as exc:  # InputError, and what the option classes raise
                raise StudyError(_case_error(where, vals, exc)) from None
            if lat.cells is None:
                raise StudyError(f"{where}: give the lattice resolution, [lattice] `cells` or [axes] `resolutions`.")
            scene_json = _canonical_json(scene_part)  # [strength] only when given: other keys stay as they were
            lat_key = lat.canonical()
            if data.get("scene", {}).get("type") == "polycrystal" and (
                    lat_key["boundaries"] is None or lat_key["boundaries"].get("lattice") == "auto"):
                # the default lattice of a 3D cubic polycrystal is the global one since 2026-12-22 (issue 18):
                # default cases stored before hold rotated-lattice results and are not reused
                lat_key["grain_lattice"] = "auto"
            key_src = _canonical_json({"scene": json.loads(scene_json), "lattice": lat_key,
                                       "solve": sol.canonical(), "compute": [list(c) for c in comp], "code": code})
            key = hashlib.sha256(key_src.encode()).hexdigest()[:20]
            out.append(Case(index=i, key=key, values=tuple((ax.column, v) for ax, v in vals), template_json=scene_json,
                            lattice=lat, solve=sol, compute=comp, base_dir=self.base_dir, study=self.name))
        keys = [c.key for c in out]
        if len(set(keys)) != len(keys):  # pragma: no cover - distinct axis values give distinct keys
            raise StudyError("two cases of the study have the same parameters.")
        return out

    def _check_case(self, data: dict, vals) -> tuple:
        """Every value of one resolved case, as a scene file would be checked, without generating
        a geometry (``studies._scenecheck``); returns the lattice and solver options."""
        from ._scenecheck import check_scene_values

        scene_data = {k: data[k] for k in ("materials", "scene")}
        materials = check_scene_data(scene_data)
        for ax, v in vals:
            _check_kind(ax, v, self.template)
        check_scene_values(scene_data, self.base_dir)
        if "strength" in data:
            from .strengthfile import strength_from_dict

            strength_from_dict(data, materials)
        return (_options(LatticeOptions, data["lattice"], "[lattice]"),
                _options(SolverOptions, data["solve"], "[solve]"))

    def to_json(self) -> dict:
        """The study as JSON-able metadata (what ``study.json`` of a store holds)."""
        return {
            "name": self.name, "description": self.description, "template": self.template,
            "axes": [{"path": a.path, "column": a.column, "values": list(a.values), "kind": a.kind} for a in self.axes],
            "compute": [[n, o] for n, o in self.compute], "report": self.report,
            "cases": [{"index": c.index, "key": c.key, "values": dict(c.values)} for c in self.cases()],
        }


def _refuse_scene_file(data: Mapping, what: str) -> None:
    """A scene file given where a study file belongs gets a message that says so."""
    if not set(data) & {"study", "axes", "compute"} and {"materials", "scene"} <= set(data):
        raise StudyError(
            f"{what} is a scene file ([materials] and [scene], but no `compute`, [study] or [axes]), not a study "
            "file: `vcpm homogenize FILE` and `vcpm strength FILE` run scene files; `vcpm sweep` needs a study file "
            "(`compute = [...]`, [study] and [axes] around a scene template, e.g. "
            "examples/composite_validation_study.toml).")


def load_study(study) -> Study:
    """A :class:`Study` from a TOML/JSON path, a dict, or a Study (returned as is)."""
    if isinstance(study, Study):
        return study
    if isinstance(study, Mapping):
        return Study.from_dict(study)
    if isinstance(study, (str, os.PathLike)):
        path = Path(study)
        if not path.exists():
            raise StudyError(f"study file {str(path)!r} does not exist.")
        if path.suffix.lower() not in (".toml", ".json"):
            raise StudyError(f"study file must end in .toml or .json; got {path.name!r}.")
        from .scenefile import _read

        try:
            data = _read(path)
        except ValueError as exc:  # syntax errors, not UTF-8, not a table
            raise StudyError(f"study file {str(path)!r} {exc}") from None
        _refuse_scene_file(data, repr(str(path)))
        return Study.from_dict(data, base_dir=path.parent, default_name=path.stem)
    raise TypeError(f"`study` must be a path, a dict or a Study; got {type(study).__name__}.")


# ------------------------------------------------------------------------------------------------
# execution of one case (on the driver or on a Dask worker)

_PROVENANCE: dict = {}


def _git_commit() -> str | None:
    root = Path(__file__).resolve().parents[1]
    try:
        r = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        if r.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return r.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


def _provenance() -> dict:
    """Code and machine facts of this process (computed once per process)."""
    if not _PROVENANCE:
        import numba
        import scipy

        from .store import _vcpm_version

        _PROVENANCE.update({
            "vcpm_version": _vcpm_version(), "git_commit": _git_commit(), "python_version": platform.python_version(),
            "numpy_version": np.__version__, "scipy_version": scipy.__version__, "numba_version": numba.__version__,
            "host": socket.gethostname(), "platform": platform.platform(terse=True), "cpu_count": os.cpu_count(),
        })
    import numba

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    # the 1-minute load average when the case ended: timings on a shared machine need it beside them
    return {**_PROVENANCE, "numba_threads": numba.get_num_threads(), "pid": os.getpid(), "load_avg_1min": load}


def _reset_peak_rss() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")  # resets VmHWM, the resident high-water mark (Linux >= 4.0)
        return True
    except OSError:
        return False


def _peak_rss_mib(reset_ok: bool) -> float:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    if not reset_ok:  # the process high-water mark: an upper bound for this case
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return float("nan")  # pragma: no cover


def _solver_columns(diag: list[dict]) -> dict:
    if not diag:
        return {"solver_method": None, "solver_preconditioner": None, "solver_iterations": None,
                "solver_residual": None, "solver_converged": None}
    return {
        "solver_method": ",".join(sorted({d["method"] for d in diag})),
        "solver_preconditioner": ",".join(sorted({d["preconditioner"] for d in diag})),
        "solver_iterations": int(sum(d["iterations"] for d in diag)),
        "solver_residual": float(max(d["residual"] for d in diag)),
        "solver_converged": bool(all(d["converged"] for d in diag)),
    }


_WARM: set = set()


def _warm_up(case: Case) -> float:
    """Compile (or load from numba's cache) the kernels of this lattice and solver once per process.

    Without it the first case of every process would carry seconds of JIT time in its
    ``wall_s``; the warm-up homogenizes a 4-cell homogeneous block with the case's structure and
    solver options and returns its duration (stored as ``warmup_s``, not part of ``wall_s``).
    """
    sig = (case.lattice.structure, case.solve.method, case.solve.preconditioner)
    if sig in _WARM:
        return 0.0
    _WARM.add(sig)
    import lattice
    import rve
    import solvers

    t0 = time.perf_counter()
    dim = 2 if case.lattice.structure in ("hex", "square") else 3
    model = lattice.discretize(rve.homogeneous(rve.Isotropic(70e9, 0.3), dim=dim), case.lattice.structure, cells=4)
    opts = {**case.solve.kwargs(), "rtol": 1e-3, "maxiter": None}
    if opts["method"] == "auto":
        opts["method"] = "cg"  # the path of every model above a few thousand particles
    for only in (None, "KG"):
        solvers.homogenize(model, only=only, **opts)
    return time.perf_counter() - t0


def _short_traceback(err: BaseException, frames: int = 6) -> str:
    lines = traceback.format_exception(err)
    return "".join(lines[:1] + (["  ...\n"] if len(lines) > frames + 1 else []) + lines[1:][-frames:])


def _check_result(name: str, out) -> None:
    """Refuse a computation result the store could not give back exactly (the case then fails)."""
    if not isinstance(out, Mapping):
        raise TypeError(f"computation {name!r} must return a dict; got {type(out).__name__}.")
    for k, v in out.items():
        if not isinstance(k, str) or not k:
            raise TypeError(f"computation {name!r} must return a dict with non-empty string keys; got key {k!r}.")
        try:
            check_value(k, v)
        except TypeError as exc:
            raise TypeError(f"computation {name!r} returned an unstorable value: {exc}") from None


def _error_columns(err: BaseException) -> dict:
    return {"status": "failed", "error_type": type(err).__name__, "error_message": str(err) or repr(err),
            "error_traceback": _short_traceback(err)}


def _same_value(a, b) -> bool:
    try:
        return bool(np.all(np.asarray(a) == np.asarray(b)))
    except Exception:  # noqa: BLE001 - values that cannot be compared are not the same
        return False


def execute_case(case: Case, comps: tuple) -> dict:
    """Run every computation of ``case``; a flat record (never raises for a failing case).

    The record holds the axis values, the results, ``status`` ('ok' or 'failed' with
    ``error_type``, ``error_message``, ``error_traceback``), timings, peak memory, solver
    diagnostics, warnings raised during the case and the provenance columns.

    ``peak_rss_MiB`` is the resident high-water mark of the process during the case (Linux:
    ``VmHWM`` after resetting it through ``/proc/self/clear_refs``; elsewhere the process
    maximum so far). It is per process: on a Dask worker with several threads, cases running at
    the same time share it (``workers=N`` starts one thread per worker process for this reason).
    """
    try:
        warmup = _warm_up(case)
    except Exception:  # noqa: BLE001 - best effort: the case itself reports any real problem
        warmup = float("nan")
    reset = _reset_peak_rss()
    started = time.time()
    t0 = time.perf_counter()
    ctx = CaseContext(case)
    results: dict = {}
    origin: dict = {}
    err = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            for comp, (name, _, opts) in zip(comps, case.compute):
                out = comp.func(ctx, **json.loads(opts))
                _check_result(name, out)
                clash = sorted(set(out) & set(results))
                if clash:
                    raise StudyError(f"computations {origin[clash[0]]!r} and {name!r} both return {clash}.")
                results.update(out)
                origin.update(dict.fromkeys(out, name))
        except (KeyboardInterrupt, SystemExit):
            raise
        except BaseException as exc:  # a failing case is recorded, the sweep goes on
            err = exc
    head = {"case_index": case.index, "study": case.study, **dict(case.values)}
    ok = {"status": "ok", "error_type": None, "error_message": None, "error_traceback": None}
    tail = {
        "wall_s": time.perf_counter() - t0, "scene_s": ctx.timings["scene_s"], "build_s": ctx.timings["build_s"],
        "solve_s": ctx.timings["solve_s"], "warmup_s": warmup, "peak_rss_MiB": _peak_rss_mib(reset),
        "warnings": "; ".join(sorted({f"{w.category.__name__}: {w.message}" for w in caught})) or None,
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(started)),
        "params_json": _canonical_json(case.params()),
        **_solver_columns(ctx.diagnostics), **_provenance(),
    }
    clash = sorted(set(results) & {"case_index", "study", *ok, *tail, "key"}) if err is None else []
    if clash:
        err = StudyError(f"computation {origin[clash[0]]!r} returns {clash}, column(s) the runner writes itself; "
                         "rename them.")
    # a result named like an axis column may repeat its value (`estimates` gives `n_grains` again), never change it
    axes = dict(case.values)
    changed = sorted(k for k in set(results) & set(axes) if not _same_value(results[k], axes[k])) if err is None else []
    if changed:
        err = StudyError(f"computation {origin[changed[0]]!r} returns {changed}, the column(s) of an axis, with another "
                         f"value ({results[changed[0]]!r} against the axis value {axes[changed[0]]!r}); rename the "
                         "result.")
    rec = {**head, **results, **ok} if err is None else {**head, **_error_columns(err)}
    rec.update(tail)
    return rec


# ------------------------------------------------------------------------------------------------
# driver


def _failure_record(case: Case, exc: BaseException) -> dict:
    """Record for a case whose task died outside :func:`execute_case` (e.g. a Dask KilledWorker)."""
    return {"case_index": case.index, "study": case.study, **dict(case.values), "status": "failed",
            "error_type": type(exc).__name__, "error_message": str(exc) or repr(exc), "error_traceback": None,
            "params_json": _canonical_json(case.params()), **_provenance()}


def _store_case(st: Store, case: Case, rec: dict) -> dict:
    """Write ``rec``; a record the store refuses (a value :func:`execute_case` did not see, e.g.
    from a replaced computation wrapper) is stored as the failure it is. Returns what was stored."""
    try:
        st.write_case(case.key, rec)
    except TypeError as exc:
        keep = {k: rec[k] for k in ("wall_s", "peak_rss_MiB", "started_utc") if k in rec}
        rec = {**_failure_record(case, exc), **keep, "error_traceback": _short_traceback(exc)}
        st.write_case(case.key, rec)
    return rec


class _Progress:
    def __init__(self, total: int, initial: int, enabled: bool, workers: int):
        self.done = self.failed = 0
        self.workers = workers
        self.todo = total - initial
        self.bar = None
        if enabled:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, initial=initial, unit="case", desc="cases", dynamic_ncols=True,
                            file=sys.stderr)
            self._postfix()

    def _postfix(self):
        running = min(self.workers, self.todo - self.done)
        self.bar.set_postfix_str(f"failed={self.failed} running={running}")

    def update(self, rec: dict):
        self.done += 1
        self.failed += rec["status"] == "failed"
        if self.bar is not None:
            self._postfix()
            self.bar.update(1)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _check_run_options(client, scheduler, workers, connect_timeout) -> None:
    """Refuse bad runner options before the store is touched."""
    given = [n for n, v in (("client", client), ("scheduler", scheduler), ("workers", workers)) if v is not None]
    if len(given) > 1:
        raise StudyError(f"give at most one of `client`, `scheduler` and `workers`; got {given}.")
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler):
        raise StudyError(f"`scheduler` must be an address such as 'tcp://host:8786'; got {scheduler!r}.")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, numbers.Integral) or workers < 1):
        raise StudyError(f"`workers` must be a positive integer; got {workers!r}.")
    t = connect_timeout
    if isinstance(t, bool) or not isinstance(t, numbers.Real) or not (math.isfinite(t) and t > 0):
        raise StudyError(f"`connect_timeout` must be a positive number of seconds; got {t!r}.")


def _connect(client, scheduler, workers, connect_timeout):
    """(client, owned objects to close) for the Dask options, or (None, []) for a serial run."""
    if client is not None:
        return client, []
    if scheduler is None and workers is None:
        return None, []
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - dask is a dependency
        raise SchedulerError("running on Dask needs `dask[distributed]`: pip install 'dask[distributed]'.") from None
    if scheduler is not None:
        try:
            c = Client(scheduler, timeout=connect_timeout)
        except (OSError, TimeoutError) as exc:
            raise SchedulerError(f"cannot reach the Dask scheduler at {scheduler!r} within {connect_timeout} s "
                                 f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}).") from None
        return c, [c]
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0")
    c = Client(cluster)
    return c, [c, cluster]


def run_study(study, store, *, client=None, scheduler: str | None = None, workers: int | None = None,
              retry_failed: bool = False, progress: bool = True, log: Callable[[str], None] | None = None,
              connect_timeout: float = 10.0):
    """Run the cases of ``study`` that ``store`` does not hold yet; return the study's table.

    Parameters
    ----------
    study : path, dict or Study
        A study file (TOML/JSON), its dict, or a :class:`Study`.
    store : path-like
        Store directory (created if missing; see :mod:`studies.store`).
    client : dask.distributed.Client, optional
        Run cases on this cluster.
    scheduler : str, optional
        Address of a Dask scheduler to connect to (``tcp://host:8786``).
    workers : int, optional
        Start a local Dask cluster with this many worker processes (one thread each).
    retry_failed : bool
        Rerun cases recorded as failed (otherwise they are kept and skipped).
    progress : bool
        Show a tqdm bar (cases done, failed, running, ETA) on stderr.
    log : callable, optional
        Receives one-line summaries (cases to run, reused, the end result); e.g. ``print``.
    connect_timeout : float
        Seconds to wait for ``scheduler``.

    Returns
    -------
    pandas.DataFrame
        One row per case of the study, in case order (see :func:`studies.store.load`).

    Raises
    ------
    StudyError
        Invalid study or runner options (before the store is touched and any case runs).
    SchedulerError
        ``scheduler`` cannot be reached.
    studies.store.StoreError
        A store file is damaged, the store has another format or another run holds it.

    Notes
    -----
    Only the driver writes the store, each case as soon as it finishes, so results are identical
    whether the cases ran serially or on Dask. A Dask worker that dies loses only its case,
    which the scheduler reruns on another worker (a case that kills workers repeatedly is recorded
    as failed with ``KilledWorker``).
    """
    _check_run_options(client, scheduler, workers, connect_timeout)
    study = load_study(study)
    say = log or (lambda s: None)
    cases = study.cases()
    comps = tuple(_REGISTRY[n] for n, _ in study.compute)
    st = Store(store, create=True)
    with st.writing():
        st.write_study(study.to_json())
        status = st.status()
        corrupt = []
        for c in cases:  # a damaged file of this study is reported, never recomputed silently
            if c.key in status:
                try:
                    st.read_case(c.key)
                except StoreCorruptError as exc:
                    corrupt.append(str(exc))
        if corrupt:
            raise StoreCorruptError(corrupt[0] + (f" ({len(corrupt) - 1} more damaged files)" if len(corrupt) > 1 else ""))
        todo = [c for c in cases if status.get(c.key) is None or (retry_failed and status[c.key] == "failed")]
        n_ok = sum(status.get(c.key) == "ok" for c in cases)
        n_failed_kept = sum(status.get(c.key) == "failed" for c in cases) - (
            sum(status.get(c.key) == "failed" for c in todo))
        say(f"study {study.name!r}: {len(cases)} cases; {n_ok} already in {st.path}"
            + (f", {n_failed_kept} failed kept (--retry-failed reruns them)" if n_failed_kept else "")
            + f"; {len(todo)} to run")
        t0 = time.perf_counter()
        dask_client, owned = _connect(client, scheduler, workers, connect_timeout) if todo else (None, [])
        try:
            nw = 1 if dask_client is None else max(1, sum(dask_client.nthreads().values()))
            if dask_client is not None:
                say(f"running on Dask: {dask_client.scheduler.address if hasattr(dask_client, 'scheduler') else ''} "
                    f"({nw} worker threads)")
            bar = _Progress(len(cases), len(cases) - len(todo), progress and bool(todo), nw)
            try:
                if dask_client is None:
                    for c in todo:
                        rec = _store_case(st, c, execute_case(c, comps))
                        bar.update(rec)
                else:
                    _run_dask(dask_client, todo, comps, st, bar)
            finally:
                bar.close()
        finally:
            for o in owned:
                o.close()
        df = st.load([c.key for c in cases])
    n_fail = int((df["status"] == "failed").sum()) if len(df) else 0
    say(f"done in {time.perf_counter() - t0:.1f} s: {len(todo)} computed, {n_fail} failed, "
        f"{len(cases) - len(todo)} reused; {len(df)} rows in {st.path}")
    return df


def _run_dask(client, todo, comps, st: Store, bar: _Progress) -> None:
    from dask.distributed import as_completed

    futures = {}
    for c in todo:
        fut = client.submit(execute_case, c, comps, pure=False, key=f"vcpm-case-{c.key}-{os.getpid()}-{time.time_ns()}")
        futures[fut] = c
    try:
        for fut in as_completed(futures):
            c = futures[fut]
            try:
                rec = fut.result()
            except (KeyboardInterrupt, SystemExit):
                raise
            except BaseException as exc:  # the task itself died (KilledWorker, a lost connection)
                rec = _failure_record(c, exc)
            bar.update(_store_case(st, c, rec))
    finally:
        client.cancel(list(futures))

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
    reference = [{ label = "FFT 128^3", wall_time_s = 40.0, K_Pa = 81.6e9 }]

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
sphere and ellipsoid packings, polycrystals and label images are checked without generating them, see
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
options, the vcpm version and the store format; for a microstructure-file scene (``[scene] type =
"file"``) also the SHA-256 of every file it reads (``inputs``), so an edited file is a new case.
The git commit is recorded in every row but is
not part of the key, so editing code between runs of a study does not recompute finished cases
(bump the package version or a computation's ``version`` to do so). Options and behaviours added
after the first stores keep or change the keys of stored cases through the versioned table of
:mod:`studies.migrations`.

Computations
------------
``compute`` names entries of the registry of :mod:`studies.computations` (``C``, ``KG``,
``bounds``, ``estimates``, ``s2``, and what :func:`studies.computations.register_computation`
adds); the runners are in :mod:`studies.runners`.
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
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import lattice
import lattice.structures
import solvers
from rve.errors import InputError

from ._scenecheck import check_scene_values
from .computations import EXCLUSIVE, RESULT_NAMES, computations
from .migrations import migrate
from .provenance import vcpm_version
from .scenefile import FILE_SCENE, SECTIONS, _read, check_scene_data, input_digests, rebase_inputs
from .store import STORE_FORMAT_VERSION
from .strengthfile import strength_from_dict
from .units import si_name

__all__ = ["Study", "Axis", "Case", "LatticeOptions", "SolverOptions", "StudyError", "load_study",
           "case_key", "canonical_json"]


class StudyError(InputError):
    """A study file or study dict is not valid (the message names the key and the valid ones)."""


def _refuse_unknown(got, valid, where: str) -> None:
    unknown = sorted(set(got) - set(valid))
    if unknown:
        raise StudyError(f"{where} has unknown keys {unknown}; valid keys are {sorted(valid)}.")


# ------------------------------------------------------------------------------------------------
# typed options


def _default(func, name: str):
    """The default of parameter ``name`` of ``func``: the options below take the defaults of the
    functions they feed, so each default is defined once, in the layer that uses it."""
    return inspect.signature(func).parameters[name].default


@dataclass(frozen=True, slots=True)
class LatticeOptions:
    """Arguments of ``lattice.discretize`` (every default explicit, so case keys are canonical).

    ``boundaries`` holds the grain-boundary options of a polycrystal as a dict of
    ``lattice.GrainBoundaries`` fields (all of them, filled in from the defaults).
    """

    structure: str = _default(lattice.discretize, "structure")
    cells: int | None = _default(lattice.discretize, "cells")
    shells: int | None = _default(lattice.discretize, "shells")
    interface: str | None = _default(lattice.discretize, "interface")
    boundaries: dict | None = _default(lattice.discretize, "boundaries")
    check_stability: bool = _default(lattice.discretize, "check_stability")
    # a resource limit, not a parameter: not compared, not in the case key
    max_memory: float | None = field(default=_default(lattice.discretize, "max_memory"), compare=False)

    def __post_init__(self) -> None:
        from lattice import GrainBoundaries
        from lattice.options import INTERFACE_RULES
        from lattice.structures import STRUCTURES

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
            try:
                lattice.structures.get_structure(self.structure, self.shells)  # the lattice's own check (cached, cheap)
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
            d["boundaries"] = lattice.GrainBoundaries(**d["boundaries"])
        return d

    def params(self) -> dict:
        """Every field but ``max_memory`` (the parameters of a case key, before migration)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "max_memory"}

    def canonical(self) -> dict:
        """What the case key hashes of these options, in the current case-key form
        (``studies.migrations``)."""
        return migrate({"lattice": self.params()})["lattice"]


@dataclass(frozen=True, slots=True)
class SolverOptions:
    """Arguments of ``solvers.homogenize`` except ``only`` (chosen by the computation)."""

    bc: str = _default(solvers.homogenize, "bc")
    method: str = _default(solvers.homogenize, "method")
    preconditioner: str = _default(solvers.homogenize, "preconditioner")
    rtol: float = _default(solvers.homogenize, "rtol")
    maxiter: int | None = _default(solvers.homogenize, "maxiter")
    strain: float = _default(solvers.homogenize, "strain")
    boundary_correction: bool = _default(solvers.homogenize, "boundary_correction")

    def __post_init__(self) -> None:
        from solvers.constraints import BOUNDARY_CONDITIONS
        from solvers.options import METHODS, PRECONDITIONERS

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
        """What the case key hashes of these options, in the current case-key form
        (``studies.migrations``: ``boundary_correction`` only when it is off)."""
        return migrate({"solve": self.kwargs()})["solve"]


def case_key(params: dict, code: dict) -> str:
    """The key of a case: SHA-256 (first 20 hex digits) of the canonical JSON of its parameters
    (``{"scene", "lattice", "solve", "compute"}``, options with every field) in the current form
    (:func:`studies.migrations.migrate`) and the ``code`` versions (vcpm, store format)."""
    src = canonical_json({**migrate(params), "code": code})
    return hashlib.sha256(src.encode()).hexdigest()[:20]


def _options(cls, spec: dict, where: str, extra_hint: str = ""):
    valid = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(spec) - set(valid))
    if unknown:
        raise StudyError(f"{where} has unknown keys {unknown}; valid keys are {valid}.{extra_hint}")
    return cls(**spec)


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
    inputs: tuple = ()  # ((file name, SHA-256 of its content), ...) of a file scene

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
        params = {"scene": self.scene_data(), "lattice": self.lattice.canonical(), "solve": self.solve.canonical(),
                  "compute": [list(c) for c in self.compute]}
        if self.inputs:  # only file scenes: the keys of every other case stay as they were
            params["inputs"] = dict(self.inputs)
        return params


_ALIASES = {"seeds": "scene.seed", "resolutions": "lattice.cells"}
_STUDY_KEYS = ("study", "axes", "compute", "report") + SECTIONS
_AXES_KEYS = ("grid", "zip", "seeds", "resolutions")
_REPORT_KEYS = ("method", "reference", "quantities")
_REFERENCE_KEYS = ("label", "wall_time_s", "K_Pa", "G_Pa", "K_err_pct", "G_err_pct", "note")
#: Names of the report settings before SI columns, read as the SI ones with a deprecation warning.
_GPA_REFERENCE_KEYS = ("K_GPa", "G_GPa")


def _si_column(name: str, where: str) -> str:
    """A column name of the [report] settings in SI: a GPa/MPa name (``K_GPa``, the name before
    SI columns) is read as its SI column (``K_Pa``) with a deprecation warning."""
    si, factor = si_name(name)
    if factor != 1.0:
        warnings.warn(f"{where}: {name!r} is the name of a column before SI columns; it reads as {si!r} "
                      f"(give {si!r}; the report still shows {name!r}).", FutureWarning, stacklevel=4)
    return si


def _reference(i: int, r) -> dict:
    """Reference entry ``i`` of [report] `reference`, checked, with values in SI (``K_Pa``, ``G_Pa``;
    the older ``K_GPa``, ``G_GPa`` are converted, with a deprecation warning)."""
    where = f"[report] `reference` entry {i}"
    if not isinstance(r, Mapping):
        raise StudyError(f"{where} must be a table; got {r!r}.")
    _refuse_unknown(r, _REFERENCE_KEYS + _GPA_REFERENCE_KEYS, where)
    for req in ("label", "wall_time_s"):
        if req not in r:
            raise StudyError(f"{where} needs `{req}`.")
    if not set(r) & {"K_Pa", "G_Pa", "K_GPa", "G_GPa", "K_err_pct", "G_err_pct"}:
        raise StudyError(f"{where} needs a value (K_Pa, G_Pa) or an error (K_err_pct, G_err_pct).")
    out = {}
    for k, v in r.items():
        si = _si_column(k, where) if k in _GPA_REFERENCE_KEYS else k
        if si in out:
            raise StudyError(f"{where} gives {si!r} twice (as {si!r} and {k!r}); give {si!r} only.")
        out[si] = v * si_name(k)[1] if k in _GPA_REFERENCE_KEYS and isinstance(v, numbers.Real) else v
    return out


def canonical_json(obj) -> str:
    """Sorted, compact JSON: the form case keys and stored parameters are hashed in."""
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
    if len({canonical_json(v) for v in vals}) != len(vals):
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


def _check_kind(ax: Axis, value, template: dict) -> None:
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


def _axis_name(ax: Axis) -> str:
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
    def from_dict(cls, data: Mapping, base_dir=".", default_name: str = "study") -> Study:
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
            sf = (base / head["scene_file"]).resolve()
            if not sf.exists():
                raise StudyError(f"[study] `scene_file` {str(sf)!r} does not exist.")
            template = {**rebase_inputs(_read(sf), sf.parent, base), **template}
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
        registry = computations()
        if spec is None:
            raise StudyError(f"study needs `compute`: a list of computations from {sorted(registry)}.")
        if isinstance(spec, (list, tuple)):
            if not all(isinstance(s, str) for s in spec):
                raise StudyError(f"`compute` must be a list of names; got {spec!r}.")
            spec = {s: {} for s in spec}
        if not isinstance(spec, Mapping) or not spec:
            raise StudyError(f"`compute` must name at least one computation from {sorted(registry)}; got {spec!r}.")
        unknown = sorted(set(spec) - set(registry))
        if unknown:
            raise StudyError(f"`compute` has unknown computations {unknown}; registered: {sorted(registry)}.")
        for pair, why in EXCLUSIVE.items():
            if pair <= set(spec):
                raise StudyError(f"`compute` lists both {sorted(pair)}: {why}")
        out = []
        for name, opts in spec.items():
            if not isinstance(opts, Mapping):
                raise StudyError(f"options of computation {name!r} must be a table; got {opts!r}.")
            valid = registry[name].option_names()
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
        refs = [_reference(i, r) for i, r in enumerate(refs)]
        column = next((a.column for a in axes if method in (a.path, a.column)), None)
        quantities = spec.get("quantities")
        names = isinstance(quantities, list) and all(isinstance(q, str) for q in quantities)
        if quantities is not None and not names:
            raise StudyError(f"[report] `quantities` must be a list of column names; got {quantities!r}.")
        if quantities is not None:
            quantities = [_si_column(q, "[report] `quantities`") for q in quantities]
        return {"method": column, "reference": refs, "quantities": quantities}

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
        code = {"vcpm": vcpm_version(), "store_format": STORE_FORMAT_VERSION}
        registry = computations()
        comp = tuple((n, registry[n].version, canonical_json(o)) for n, o in self.compute)
        out = [self._case(i, vals, comp, code) for i, vals in enumerate(self._combinations())]
        keys = [c.key for c in out]
        if len(set(keys)) != len(keys):  # pragma: no cover - distinct axis values give distinct keys
            raise StudyError("two cases of the study have the same parameters.")
        return out

    def _case(self, i: int, vals, comp: tuple, code: dict) -> Case:
        """Case ``i`` with axis values ``vals``: resolved, checked and keyed."""
        data = copy.deepcopy(self.template)
        for ax, v in vals:
            _set_path(data, ax.path, v)
        where = f"case {i} ({', '.join(f'{ax.column}={v!r}' for ax, v in vals)})"
        scene_part = {k: data[k] for k in ("materials", "scene", "strength") if k in data}
        try:
            lat, sol = self._check_case(data, vals)
            inputs = tuple(sorted(input_digests(data["scene"], self.base_dir).items()))
        except (ValueError, TypeError) as exc:  # InputError, and what the option classes raise
            raise StudyError(_case_error(where, vals, exc)) from None
        if lat.cells is None:
            raise StudyError(f"{where}: give the lattice resolution, [lattice] `cells` or [axes] `resolutions`.")
        if any(name == "strength" for name, _, _ in comp):  # the strength lattice (lattice.structures)
            shells = lattice.structures.strength_shells(
                lat.structure, lat.shells, dim=2 if lat.structure in ("hex", "square") else 3,
                polycrystal=data["scene"].get("type") in ("polycrystal", FILE_SCENE))
            lat = dataclasses.replace(lat, shells=shells)
        scene_json = canonical_json(scene_part)  # [strength] only when given: other keys stay as they were
        params = {"scene": json.loads(scene_json), "lattice": lat.params(), "solve": sol.kwargs(),
                  "compute": [list(c) for c in comp]}
        if inputs:  # the content of a file scene's files: an edited file is a new case
            params["inputs"] = dict(inputs)
        return Case(index=i, key=case_key(params, code), values=tuple((ax.column, v) for ax, v in vals),
                    template_json=scene_json, lattice=lat, solve=sol, compute=comp, base_dir=self.base_dir,
                    study=self.name, inputs=inputs)

    def _check_case(self, data: dict, vals) -> tuple:
        """Every value of one resolved case, as a scene file would be checked, without generating
        a geometry (``studies._scenecheck``); returns the lattice and solver options."""
        scene_data = {k: data[k] for k in ("materials", "scene")}
        materials = check_scene_data(scene_data)
        for ax, v in vals:
            _check_kind(ax, v, self.template)
        check_scene_values(scene_data, self.base_dir)
        if "strength" in data:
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
        try:
            data = _read(path)
        except ValueError as exc:  # syntax errors, not UTF-8, not a table
            raise StudyError(f"study file {str(path)!r} {exc}") from None
        _refuse_scene_file(data, repr(str(path)))
        return Study.from_dict(data, base_dir=path.parent, default_name=path.stem)
    raise TypeError(f"`study` must be a path, a dict or a Study; got {type(study).__name__}.")


"""Dynamics files (TOML or JSON): a finite specimen, its loads and the run settings of ``vcpm dynamics``.

Format (TOML; JSON has the same structure)::

    [materials]                    # as in scene files (studies.scenefile), with a density [kg/m^3]
    glass = { type = "isotropic", E = 69e9, nu = 0.3, density = 2700.0 }

    [specimen]                     # lattice.specimen.specimen
    material = "glass"
    structure = "hex"              # hex | square (2D), sc | bcc | fcc (3D)
    shells = 2                     # optional (the structure's default)
    size = [0.04, 0.02]            # box edges [m]
    spacing = 0.5e-3               # conventional cell edge a [m]
    rotation = 15.0                # optional lattice rotation [degrees]; 3D: Bunge [phi1, Phi, phi2]
    plane = "stress"               # 2D only: "stress" or "strain" (default "strain")
    thickness = 1.0                # 2D only [m]
    cracks = [{ origin = [0.0, 0.01], edges = [[0.01, 0.0]] }]   # a segment (2D) or a rectangle (3D)
    holes = [{ lo = [0.0, 0.0095], hi = [0.01, 0.0105] }, { center = [0.02, 0.005], radius = 1e-3 }]

    [failure]                      # one of sigma_t (TensileStrength), alpha (CriticalStretch), force (CriticalForce)
    sigma_t = 200e6                # [Pa]; `direction` optional with it
    stretch = "linear"             # "linear" | "finite" (solvers.dynamics)

    [[loads]]                      # solvers.dynamics.Load, one table per load
    name = "top"
    region = { lo = [-inf, 0.019], hi = [inf, inf] }   # a box, or { center = [...], radius = ... }
    kind = "velocity"              # velocity [m/s] | displacement [m] | force [N]
    component = "y"                # x | y | z
    value = 0.6
    ramp = 5e-6                    # optional: the value grows linearly from 0 over this time [s]

    [run]
    duration = 40e-6               # simulated time [s]
    dt_fraction = 0.9              # dt = this x solvers.explicit.stable_time_step (or give `dt` [s])
    records = 40                   # rows of the time series (every = steps // records)
    damping = 0.0                  # mass-proportional damping [1/s]
    crack_direction = [1.0, 0.0]   # optional: track the crack tip along this direction
    crack_origin = [0.01, 0.01]    # optional: the pre-crack tip (only the crack grown from it counts)
    crack_region = { lo = [0.009, 0.002], hi = [0.04, 0.018] }   # optional
    threads = 1                    # numba threads ("auto" or an integer)

Every section but ``[failure]`` is required (without it bonds never break), and at least one load
is. Values are checked as the ``[strength]`` section's are (``studies.strengthfile``): numbers are
ints or floats, never bools or strings, finite unless stated (the bounds of a box may be ``inf``);
vectors have one entry per axis of the structure. Unknown sections and keys are refused with a
one-line :class:`DynamicsFileError` (a ``ValueError``) that names the key, the valid ones and a
close match; so is a key the specimen cannot use (``plane`` and ``thickness`` in 3D, ``direction``
without ``sigma_t``, ``dt`` with ``dt_fraction``).

:func:`read_dynamics_file` returns a :class:`DynamicsSpec`; ``spec.build()`` makes the
``lattice.specimen.Specimen``, ``spec.loads()`` the ``solvers.dynamics.Load`` objects,
``spec.criteria()`` the failure criteria, and ``spec.fingerprint`` identifies the file's content
(a checkpoint of ``vcpm dynamics`` is resumed only by the same content).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

from rve.errors import InputError

from .scenefile import SceneFileError, _materials, _read, _unknown
from .strengthfile import StrengthFileError, _choice, _fail, _integer, _real, _reals, _shown

__all__ = ["DynamicsFileError", "DynamicsSpec", "read_dynamics_file", "dynamics_from_dict", "SECTIONS",
           "SPECIMEN_KEYS", "FAILURE_KEYS", "LOAD_KEYS", "RUN_KEYS", "run_plan"]


class DynamicsFileError(InputError):
    """The dynamics file is malformed; the message names the section and key."""


SECTIONS = ("materials", "specimen", "failure", "loads", "run")
SPECIMEN_KEYS = ("material", "structure", "shells", "size", "spacing", "rotation", "plane", "thickness", "cracks",
                 "holes")
FAILURE_KEYS = ("sigma_t", "alpha", "force", "direction", "stretch")
LOAD_KEYS = ("name", "region", "kind", "component", "value", "ramp")
RUN_KEYS = ("duration", "dt", "dt_fraction", "records", "damping", "crack_direction", "crack_origin", "crack_region",
            "threads")
_AXES = {"x": 0, "y": 1, "z": 2}
_BOX_KEYS, _BALL_KEYS, _CRACK_KEYS = ("lo", "hi"), ("center", "radius"), ("origin", "edges")
_STRUCTURES = {"hex": 2, "square": 2, "sc": 3, "bcc": 3, "fcc": 3}


def _check(where: str, table, valid, example: str) -> dict:
    """``table`` is a table without nulls whose keys are all in ``valid``."""
    if not isinstance(table, dict):
        raise DynamicsFileError(f"{where} must be a table such as {example}; got {_shown(table)}.")
    try:
        _unknown(where, table, valid)
    except SceneFileError as exc:
        raise DynamicsFileError(str(exc)) from None
    for k, v in table.items():
        if v is None:
            raise DynamicsFileError(f"{where}: `{k}` is null; leave the key out to use its default.")
    return table


def _point(where: str, key: str, value, dim: int, *, infinite: bool = False) -> tuple:
    """A vector of ``dim`` numbers (finite, or with ``infinite`` also +-inf, never NaN)."""
    what = f"be a list of {dim} {'numbers (inf allowed)' if infinite else 'finite numbers'}"
    if (not isinstance(value, (list, tuple)) or len(value) != dim
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)
            or any(math.isnan(v) or (not infinite and math.isinf(v)) for v in value)):
        _fail(where, key, what, value)
    return tuple(float(v) for v in value)


def _region(where: str, value, dim: int):
    """A ``lattice.specimen.Box`` ({lo, hi}) or ``Ball`` ({center, radius})."""
    from lattice.specimen import Ball, Box

    example = "{ lo = [0, 0], hi = [1e-3, inf] } or { center = [0, 0], radius = 1e-3 }"
    if not isinstance(value, dict) or not (set(value) <= set(_BOX_KEYS) or set(value) <= set(_BALL_KEYS)):
        keys = f" (keys {sorted(value)})" if isinstance(value, dict) else ""
        raise DynamicsFileError(f"{where} must be a box or a ball such as {example}; got {_shown(value)}{keys}.")
    given = _BOX_KEYS if set(value) <= set(_BOX_KEYS) else _BALL_KEYS
    missing = [k for k in given if k not in value]
    if missing or not value:
        raise DynamicsFileError(f"{where} needs {' and '.join(f'`{k}`' for k in given)}; missing "
                                f"{', '.join(f'`{k}`' for k in missing or given)}.")
    try:
        if given == _BOX_KEYS:
            return Box(_point(where, "lo", value["lo"], dim, infinite=True),
                       _point(where, "hi", value["hi"], dim, infinite=True))
        return Ball(_point(where, "center", value["center"], dim), _real(where, "radius", value["radius"],
                                                                        positive=True))
    except InputError as exc:
        if isinstance(exc, DynamicsFileError):
            raise
        raise DynamicsFileError(f"{where}: {exc}") from None


def _list_of_tables(where: str, value) -> list:
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise DynamicsFileError(f"{where} must be a list of tables; got {_shown(value)}.")
    return value


def _crack(where: str, value, dim: int):
    from lattice.specimen import Crack

    _check(where, value, _CRACK_KEYS, "{ origin = [0, 0.01], edges = [[0.01, 0]] }")
    if any(k not in value for k in _CRACK_KEYS):
        raise DynamicsFileError(f"{where} needs `origin` and `edges`.")
    edges = value["edges"]
    if not isinstance(edges, list) or len(edges) != dim - 1:
        _fail(where, "edges", f"be a list of {dim - 1} vector(s) (a segment in 2D, two edges of a rectangle in 3D)",
              edges)
    try:
        return Crack(_point(where, "origin", value["origin"], dim), [_point(where, "edges", e, dim) for e in edges])
    except InputError as exc:
        if isinstance(exc, DynamicsFileError):
            raise
        raise DynamicsFileError(f"{where}: {exc}") from None


def _rotation(where: str, value, dim: int):
    """The specimen's ``orientation`` from ``rotation`` in degrees (2D: a number; 3D: three Bunge angles)."""
    if value is None:
        return None
    if dim == 2:
        return math.radians(_real(where, "rotation", value))
    return tuple(math.radians(a) for a in _reals(where, "rotation", value, lengths=(3,)))


def _specimen(sec, materials: dict) -> dict:
    """The keyword arguments of ``lattice.specimen.specimen`` (with the material object)."""
    where = "[specimen]"
    _check(where, sec, SPECIMEN_KEYS, '{ material = "glass", structure = "hex", size = [0.04, 0.02], spacing = 5e-4 }')
    missing = [k for k in ("material", "structure", "size", "spacing") if k not in sec]
    if missing:
        raise DynamicsFileError(f"{where} needs `material`, `structure`, `size` and `spacing`; missing "
                                f"{', '.join(f'`{k}`' for k in missing)}.")
    name = sec["material"]
    if not isinstance(name, str) or name not in materials:
        _fail(where, "material", f"name a material of [materials] ({', '.join(materials)})", name)
    structure = _choice(where, "structure", sec["structure"], tuple(_STRUCTURES))
    dim = _STRUCTURES[structure]
    kw = dict(material=materials[name], structure=structure, size=_point(where, "size", sec["size"], dim),
              spacing=_real(where, "spacing", sec["spacing"], positive=True))
    if any(s <= 0 for s in kw["size"]):
        _fail(where, "size", f"be a list of {dim} positive numbers [m]", sec["size"])
    if "shells" in sec:
        kw["shells"] = _integer(where, "shells", sec["shells"], 1)
    kw["orientation"] = _rotation(where, sec.get("rotation"), dim)
    for key in ("plane", "thickness"):
        if key in sec and dim == 3:
            raise DynamicsFileError(f"{where}: `{key}` applies to 2D specimens only; a {structure} specimen is 3D. "
                                    "Remove it.")
    if "plane" in sec:
        kw["plane"] = _choice(where, "plane", sec["plane"], ("stress", "strain"))
    if "thickness" in sec:
        kw["thickness"] = _real(where, "thickness", sec["thickness"], positive=True)
    kw["cracks"] = [_crack(f"{where} `cracks[{i}]`", c, dim)
                    for i, c in enumerate(_list_of_tables(f"{where} `cracks`", sec.get("cracks", [])))]
    kw["holes"] = [_region(f"{where} `holes[{i}]`", h, dim)
                   for i, h in enumerate(_list_of_tables(f"{where} `holes`", sec.get("holes", [])))]
    return kw


def _failure(sec, dim: int):
    """(criterion, stretch) of the [failure] table."""
    from lattice.failure import CriticalForce, CriticalStretch, TensileStrength

    where = "[failure]"
    _check(where, sec, FAILURE_KEYS, "{ sigma_t = 200e6 }")
    given = [k for k in ("sigma_t", "alpha", "force") if k in sec]
    if len(given) != 1:
        raise DynamicsFileError(f"{where} needs exactly one of `sigma_t` (a tensile strength [Pa]), `alpha` (a "
                                f"critical stretch), `force` (a critical bond force [N]); got {given or 'none'}.")
    key = given[0]
    value = _real(where, key, sec[key], positive=True)
    if "direction" in sec and key != "sigma_t":
        raise DynamicsFileError(f"{where}: `direction` goes with `sigma_t` only (it would be ignored with `{key}`); "
                                "remove it.")
    stretch = _choice(where, "stretch", sec.get("stretch", "linear"), ("linear", "finite"))
    if stretch == "finite" and key == "force":
        raise DynamicsFileError(f"{where}: stretch = 'finite' measures a stretch; a `force` criterion does not use "
                                "it. Remove `stretch` or give `alpha` / `sigma_t`.")
    try:
        if key == "alpha":
            return CriticalStretch(value), stretch
        if key == "force":
            return CriticalForce(value), stretch
        direction = _point(where, "direction", sec["direction"], dim) if "direction" in sec else None
        return TensileStrength(value, direction=direction), stretch
    except InputError as exc:
        if isinstance(exc, DynamicsFileError):
            raise
        raise DynamicsFileError(f"{where}: {exc}") from None


def _load_value(value: float, ramp: float | None):
    """The value of a load: a constant, or a linear ramp from 0 to ``value`` over ``ramp`` seconds."""
    if ramp is None:
        return value
    return lambda t: value * min(t / ramp, 1.0)


def _load(i: int, sec, dim: int) -> dict:
    """The checked fields of one [[loads]] table (``solvers.dynamics.Load`` arguments and ``ramp``)."""
    from solvers.dynamics import LOAD_KINDS

    where = f"[[loads]] #{i + 1}"
    _check(where, sec, LOAD_KEYS, '{ name = "top", region = { lo = [..], hi = [..] }, kind = "velocity", '
                                  'component = "y", value = 0.6 }')
    missing = [k for k in ("name", "region", "kind", "component", "value") if k not in sec]
    if missing:
        raise DynamicsFileError(f"{where} needs `name`, `region`, `kind`, `component` and `value`; missing "
                                f"{', '.join(f'`{k}`' for k in missing)}.")
    name = sec["name"]
    if not isinstance(name, str) or not name.isidentifier():
        _fail(where, "name", "be an identifier-like string (a column label such as \"top\")", name)
    axes = tuple(_AXES)[:dim]
    return dict(name=name, region=_region(f"{where} `region`", sec["region"], dim),
                kind=_choice(where, "kind", sec["kind"], LOAD_KINDS),
                component=_AXES[_choice(where, "component", sec["component"], axes)],
                value=_real(where, "value", sec["value"]),
                ramp=_real(where, "ramp", sec["ramp"], positive=True) if "ramp" in sec else None)


def _run(sec, dim: int) -> dict:
    """The checked [run] table."""
    where = "[run]"
    _check(where, sec, RUN_KEYS, "{ duration = 40e-6, records = 40 }")
    if "duration" not in sec:
        raise DynamicsFileError(f"{where} needs `duration` (the simulated time [s]).")
    if "dt" in sec and "dt_fraction" in sec:
        raise DynamicsFileError(f"{where}: give `dt` [s] or `dt_fraction` (of the stable time step), not both.")
    out = dict(duration=_real(where, "duration", sec["duration"], positive=True),
               dt=_real(where, "dt", sec["dt"], positive=True) if "dt" in sec else None,
               dt_fraction=_real(where, "dt_fraction", sec.get("dt_fraction", 0.9), positive=True),
               records=_integer(where, "records", sec.get("records", 50), 1),
               damping=_real(where, "damping", sec.get("damping", 0.0)))
    if out["dt_fraction"] > 1:
        _fail(where, "dt_fraction", "be in (0, 1] (a fraction of the stable time step)", sec["dt_fraction"])
    if out["damping"] < 0:
        _fail(where, "damping", "be >= 0 [1/s]", sec["damping"])
    for key in ("crack_direction", "crack_origin"):
        out[key] = _point(where, key, sec[key], dim) if key in sec else None
    if out["crack_direction"] is not None and not any(out["crack_direction"]):
        _fail(where, "crack_direction", "be a nonzero vector", sec["crack_direction"])
    if out["crack_direction"] is None and ("crack_origin" in sec or "crack_region" in sec):
        raise DynamicsFileError(f"{where}: `crack_origin` and `crack_region` set the crack-tip tracking, which needs "
                                "`crack_direction`; add it or remove them.")
    out["crack_region"] = _region(f"{where} `crack_region`", sec["crack_region"], dim) if "crack_region" in sec \
        else None
    threads = sec.get("threads", 1)
    if threads != "auto" and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
        _fail(where, "threads", 'be "auto" or an integer >= 1', threads)
    out["threads"] = threads
    return out


@dataclass(frozen=True)
class DynamicsSpec:
    """What a dynamics file says (module docstring): the specimen's arguments, the failure
    criterion, the loads, the run settings, and a ``fingerprint`` of the file's content."""

    specimen_args: dict
    criterion: object
    stretch: str
    load_args: tuple
    run: dict
    fingerprint: str

    @property
    def dim(self) -> int:
        return _STRUCTURES[self.specimen_args["structure"]]

    def build(self):
        """The ``lattice.specimen.Specimen`` (a bad combination of values raises a DynamicsFileError)."""
        from lattice.specimen import specimen

        kw = dict(self.specimen_args)
        try:
            return specimen(kw.pop("material"), kw.pop("structure"), kw.pop("size"), kw.pop("spacing"), **kw)
        except InputError as exc:
            raise DynamicsFileError(f"[specimen]: {exc}") from None

    def criteria(self):
        """``lattice.FailureCriteria`` of the file, or None without a [failure] section."""
        from lattice.failure import FailureCriteria

        return None if self.criterion is None else FailureCriteria(self.criterion)

    def loads(self) -> list:
        """The ``solvers.dynamics.Load`` objects of the [[loads]] tables."""
        from solvers.dynamics import Load

        return [Load(a["name"], a["region"], a["kind"], a["component"], _load_value(a["value"], a["ramp"]))
                for a in self.load_args]


def _loads(value, dim: int) -> tuple:
    tables = _list_of_tables("[[loads]]", value)
    if not tables:
        raise DynamicsFileError("[[loads]] is empty; give at least one load (a prescribed velocity, displacement or "
                                "force on a region).")
    loads = tuple(_load(i, t, dim) for i, t in enumerate(tables))
    names = [a["name"] for a in loads]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise DynamicsFileError(f"[[loads]]: the name {dup[0]!r} is given twice; give every load its own name.")
    return loads


def dynamics_from_dict(data: dict) -> DynamicsSpec:
    """Parse the already-read dynamics file ``data`` (module docstring); raises DynamicsFileError."""
    try:
        return _parse(data)
    except StrengthFileError as exc:  # the value checks shared with studies.strengthfile
        raise DynamicsFileError(str(exc)) from None


def _parse(data: dict) -> DynamicsSpec:
    if not isinstance(data, dict):
        raise DynamicsFileError(f"a dynamics file must hold a table of sections; got {_shown(data)}.")
    try:
        _unknown("top level", data, SECTIONS, "section")
    except SceneFileError as exc:
        raise DynamicsFileError(str(exc)) from None
    missing = [s for s in ("materials", "specimen", "loads", "run") if s not in data]
    if missing:
        raise DynamicsFileError(f"needs the sections {', '.join(f'[{s}]' for s in missing)} (see "
                                "studies.dynamicsfile; [failure] is optional).")
    try:
        materials = _materials(data["materials"])
    except SceneFileError as exc:
        raise DynamicsFileError(str(exc)) from None
    kw = _specimen(data["specimen"], materials)
    dim = _STRUCTURES[kw["structure"]]
    mat = kw["material"]
    if getattr(mat, "density", None) is None:
        raise DynamicsFileError(f"[materials] `{data['specimen']['material']}` needs a `density` [kg/m^3] for "
                                "dynamics.")
    criterion, stretch = _failure(data["failure"], dim) if "failure" in data else (None, "linear")
    canonical = json.dumps(data, sort_keys=True, default=str, allow_nan=True)
    return DynamicsSpec(kw, criterion, stretch, _loads(data["loads"], dim), _run(data["run"], dim),
                        hashlib.sha256(canonical.encode()).hexdigest()[:16])


def read_dynamics_file(path) -> DynamicsSpec:
    """Read and check the dynamics file ``path`` (.toml or .json); errors name the file."""
    path = Path(path)
    if not path.is_file():
        raise DynamicsFileError(f"{path}: no such file.")
    try:
        return dynamics_from_dict(_read(path))
    except (SceneFileError, DynamicsFileError) as exc:
        raise DynamicsFileError(f"{path}: {exc}") from None


def run_plan(spec: DynamicsSpec, stable_dt: float) -> tuple[float, int, int]:
    """(dt, steps, every) of the run: ``dt`` from the file or its fraction of ``stable_dt``."""
    r = spec.run
    dt = r["dt"] if r["dt"] is not None else r["dt_fraction"] * stable_dt
    if dt > stable_dt:
        raise DynamicsFileError(f"[run] `dt` = {dt:.6g} s is above the stable time step {stable_dt:.6g} s of this "
                                "specimen; lower it or give `dt_fraction`.")
    steps = max(1, int(math.ceil(r["duration"] / dt - 1e-9)))
    return dt, steps, max(1, steps // r["records"])

"""The ``[strength]`` section of a scene file: failure criteria, load path and fracture-solver options.

Format (TOML; JSON has the same structure)::

    [strength]
    measure = "stretch"            # "stretch" (critical bond strain) or "force" (critical bond force [N])
    interface = "arithmetic"       # "arithmetic" | "harmonic" | "weaker" | a number (explicit threshold)
    grain_boundary = 1e-4          # polycrystals only: threshold of grain-boundary bonds (default: the interface rule)
    load = "uniaxial-stress"       # "uniaxial-stress" | "uniaxial-strain" | "shear" | "hydrostatic"
    direction = [1, 0, 0]          # uniaxial loads only: loading direction (one entry per axis of the scene)
    plane = [1, 3]                 # shear only: the axes i, j of the engineering shear gamma_ij (default [1, 2])
    compression = false            # uniaxial and hydrostatic loads only
    stop_ratio = 0.01              # complete failure below this fraction of the peak stress
    max_events = 100000
    max_load = 0.1                 # optional limit of the path strain
    method = "auto"                # "auto" | "direct" | "cg"
    preconditioner = "auto"        # CG only (not with method = "direct")
    rtol = 1e-8                    # CG only (not with method = "direct")
    tie_tol = 1e-6

    [strength.materials]           # one entry per material of [materials] that the scene uses
    matrix = { alpha = 4e-4 }                                  # critical stretch (one value or one per group)
    sphere = { sigma_t = 400e6, direction = [1, 0, 0] }        # calibrated from a tensile strength
    # or { force = 2.5 } (with measure = "force"), or { sigma_t = ..., ratios = [...] }

    [strength.disorder]            # optional quenched disorder of every threshold
    weibull = 6.0
    seed = 1

Load paths (``solvers.loading``): ``uniaxial-stress`` and ``uniaxial-strain`` along ``direction``
(default the first axis), in tension or, with ``compression = true``, in compression; ``shear``
is the engineering shear strain ``gamma_ij`` of the ``plane = [i, j]`` (axes numbered from 1, in
either order; in 2D only ``[1, 2]``); ``hydrostatic`` is the equal strain of every axis (or its
compression). A key that the chosen load does not use is refused instead of ignored:
``direction`` with ``shear`` or ``hydrostatic``, ``plane`` with any load but ``shear``,
``compression`` with ``shear``. The command line (``vcpm strength --load/--direction/--plane``)
overrides the file's values and is checked by the same rules.

Values are checked strictly: a number is an integer or a float, never a bool or a string, and it
must be finite (``max_events`` and ``seed`` are integers); ``compression`` is a bool (``"false"``
is refused, not read as true); names are strings; lists have the stated length and hold numbers
only. JSON ``null`` is refused anywhere in the section (leave the key out for its default).
Unknown keys are refused with the valid ones listed. Keys that the scene cannot use are refused:
``grain_boundary`` unless the scene is a polycrystal (only it has grain-boundary bonds),
``interface`` for a homogeneous scene (no bonds between phases) and for a polycrystal that also
gives ``grain_boundary`` (a polycrystal has no bonds between phases, so the interface rule only
serves its grain boundaries when ``grain_boundary`` is left out); ``preconditioner`` and ``rtol``
with ``method = "direct"`` (they set the CG solver). Entries of ``[strength.materials]`` for
materials of ``[materials]`` that the scene does not use are allowed, as unused ``[materials]``
are (so that a study can vary the scene's materials); a material the scene uses without an entry
is an error. Every problem raises one :class:`StrengthFileError` (a ``ValueError``) whose message
names the section and key (the scene-file reader adds the file name).

:func:`strength_from_dict` takes the already-parsed file (the whole dict, or its ``"strength"``
table) and the ``{name: Material}`` dict of ``[materials]``, and returns a :class:`StrengthSpec`;
:meth:`StrengthSpec.criteria_for` maps the per-material criteria onto the scene's phases (a phase
takes the criterion of the material it is made of); :meth:`StrengthSpec.override` applies the
command-line options and :meth:`StrengthSpec.path` builds the load path for the scene's dimension.
"""

from __future__ import annotations

import difflib
import math
import numbers
from dataclasses import dataclass, field, replace

from lattice.failure import (
    INTERFACE_RULES,
    MEASURES,
    CriticalForce,
    CriticalStretch,
    FailureCriteria,
    TensileStrength,
    Weibull,
)
from rve.errors import InputError
from solvers.fracture import FractureSettings
from solvers.loading import LOADS, load_path, shear
from solvers.options import METHODS, PRECONDITIONERS

__all__ = ["StrengthSpec", "strength_from_dict", "StrengthFileError", "STRENGTH_KEYS", "LOAD_PATH_KEYS"]


class StrengthFileError(InputError):
    """The [strength] section is malformed; the message names the key."""


STRENGTH_KEYS = ("measure", "interface", "grain_boundary", "load", "direction", "plane", "compression", "stop_ratio",
                 "max_events", "max_load", "method", "preconditioner", "rtol", "tie_tol", "materials", "disorder")
_UNIAXIAL = ("uniaxial-stress", "uniaxial-strain")
#: The load-path keys and the loads that use them (any other load refuses them).
LOAD_PATH_KEYS = {"direction": _UNIAXIAL, "plane": ("shear",), "compression": (*_UNIAXIAL, "hydrostatic")}
_MATERIAL_KEYS = ("alpha", "force", "sigma_t", "direction", "ratios")
_DISORDER_KEYS = ("weibull", "seed")
_CG_ONLY = ("preconditioner", "rtol")
_SECTION = "[strength]"


# -- strict value checks: each names where the value sits and what it must be -----------------------

def _shown(value) -> str:
    return f"{type(value).__name__} {value!r}"


def _fail(where: str, key: str, requirement: str, value) -> None:
    """Raise "{where}: `{key}` must {requirement}; got {value}." (without ``where``: "`{key}` must ...")."""
    raise StrengthFileError(f"{where + ': ' if where else ''}`{key}` must {requirement}; got {_shown(value)}.")


def _finite(value) -> bool:
    try:
        return math.isfinite(float(value))
    except OverflowError:  # an integer beyond the float range
        return False


def _is_number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _real(where: str, key: str, value, *, positive: bool = False) -> float:
    """A finite number (int or float, not a bool or a string); with ``positive``, > 0."""
    what = "be a positive finite number" if positive else "be a finite number"
    if not _is_number(value) or not _finite(value) or (positive and not value > 0):
        _fail(where, key, what, value)
    return float(value)


def _integer(where: str, key: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        _fail(where, key, f"be an integer >= {minimum}", value)
    return int(value)


def _choice(where: str, key: str, value, choices) -> str:
    if not isinstance(value, str) or value not in choices:
        close = difflib.get_close_matches(value, list(choices), n=1) if isinstance(value, str) else []
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        _fail(where, key, f"be one of {', '.join(map(repr, choices))}{hint}", value)
    return value


def _flag(where: str, key: str, value) -> bool:
    if not isinstance(value, bool):
        _fail(where, key, "be true or false (a boolean, not a string or a number)", value)
    return value


def _reals(where: str, key: str, value, *, lengths=None, positive: bool = False) -> tuple:
    """A list of finite numbers (``lengths``: the allowed lengths; else any nonzero length)."""
    count = "a list of " + (" or ".join(map(str, lengths)) if lengths else "one or more")
    what = f"be {count} {'positive ' if positive else ''}finite numbers"
    if not isinstance(value, (list, tuple)) or not value or (lengths and len(value) not in lengths):
        _fail(where, key, what, value)
    for v in value:
        if not _is_number(v) or not _finite(v) or (positive and not v > 0):
            _fail(where, key, what, value)
    return tuple(float(v) for v in value)


def _vector(where: str, key: str, value) -> tuple:
    """A nonzero direction of 2 or 3 finite numbers."""
    v = _reals(where, key, value, lengths=(2, 3))
    if not any(v):
        _fail(where, key, "be a nonzero vector", value)
    return v


def _plane(where: str, key: str, value) -> tuple:
    """Two distinct axes numbered from 1 (``[1, 3]`` for gamma_13), returned sorted."""
    what = "be two different axes 1, 2 or 3, e.g. [1, 3] for gamma_13"
    if (not isinstance(value, (list, tuple)) or len(value) != 2
            or any(isinstance(a, bool) or not isinstance(a, numbers.Integral) or a not in (1, 2, 3) for a in value)
            or value[0] == value[1]):
        _fail(where, key, what, value)
    return tuple(sorted(int(a) for a in value))


def _threshold(where: str, key: str, value):
    """One positive number, or a list of them (one per direction group)."""
    if isinstance(value, (list, tuple)):
        return _reals(where, key, value, positive=True)
    if not _is_number(value):
        _fail(where, key, "be a positive finite number or a list of them (one per direction group)", value)
    return _real(where, key, value, positive=True)


def _refuse_nulls(where: str, value, key: str | None = None) -> None:
    """JSON null anywhere in ``value`` (tables, lists) is refused, naming the key that holds it."""
    if isinstance(value, dict):
        for k, v in value.items():
            if v is None:
                raise StrengthFileError(f"{where}: `{k}` is null; leave the key out to use its default.")
            if isinstance(v, dict):
                _refuse_nulls(f"{where} `{k}`" if where != _SECTION else f"[strength.{k}]", v)
            elif isinstance(v, list):
                _refuse_nulls(where, v, k)
    elif isinstance(value, list):
        for v in value:
            if v is None:
                raise StrengthFileError(f"{where}: `{key}` holds a null ({value!r}); give numbers only.")
            if isinstance(v, list):
                _refuse_nulls(where, v, key)


def _refuse_unknown(table: dict, valid, where: str) -> None:
    extra = [k for k in table if k not in valid]
    if extra:
        close = difflib.get_close_matches(str(extra[0]), list(valid), n=1)
        hint = f" Did you mean `{close[0]}`?" if close else ""
        raise StrengthFileError(f"{where}: unknown key `{extra[0]}`.{hint} Valid keys: {', '.join(valid)}.")


def _table(where: str, value, example: str) -> dict:
    if not isinstance(value, dict):
        raise StrengthFileError(f"{where} must be a table such as {example}; got {_shown(value)}.")
    return value


# -- the parts of the section ------------------------------------------------------------------------

def _criterion(name: str, spec, measure: str):
    where = f"[strength.materials] `{name}`"
    _table(where, spec, "{ alpha = 4e-4 }")
    _refuse_unknown(spec, _MATERIAL_KEYS, where)
    given = [k for k in ("alpha", "force", "sigma_t") if k in spec]
    if len(given) != 1:
        raise StrengthFileError(f"{where} needs exactly one of `alpha`, `force`, `sigma_t`; got {given or 'none'}.")
    key = given[0]
    if key != "sigma_t" and ("direction" in spec or "ratios" in spec):
        extra = "`direction`" if "direction" in spec else "`ratios`"
        raise StrengthFileError(f"{where}: {extra} goes with `sigma_t` only (it would be ignored with `{key}`); "
                                "remove it.")
    try:
        if key == "alpha":
            c = CriticalStretch(_threshold(where, "alpha", spec["alpha"]))
        elif key == "force":
            c = CriticalForce(_threshold(where, "force", spec["force"]))
        else:
            direction = _vector(where, "direction", spec["direction"]) if "direction" in spec else None
            ratios = _reals(where, "ratios", spec["ratios"], positive=True) if "ratios" in spec else None
            c = TensileStrength(_real(where, "sigma_t", spec["sigma_t"], positive=True), direction=direction,
                                measure=measure, ratios=ratios)
    except (TypeError, InputError) as exc:
        if isinstance(exc, StrengthFileError):
            raise
        raise StrengthFileError(f"{where}: {exc}") from None
    if c.measure != measure:
        raise StrengthFileError(f"{where} gives `{key}` (a {c.measure} criterion) but [strength] `measure` is "
                                f"{measure!r}; use `{'alpha' if measure == 'stretch' else 'force'}` or change "
                                "`measure`.")
    return c


def _explicit(key: str, value, measure: str):
    unit = "a critical bond strain" if measure == "stretch" else "a critical bond force [N]"
    if not _is_number(value):
        _fail(_SECTION, key, f"be a positive finite number ({unit})" +
              (f" or one of {', '.join(map(repr, INTERFACE_RULES))}" if key == "interface" else ""), value)
    v = _real(_SECTION, key, value, positive=True)
    return CriticalStretch(v) if measure == "stretch" else CriticalForce(v)


def _disorder(value):
    where = "[strength.disorder]"
    _table(where, value, "{ weibull = 6.0, seed = 1 }")
    _refuse_unknown(value, _DISORDER_KEYS, where)
    missing = [k for k in _DISORDER_KEYS if k not in value]
    if missing:
        raise StrengthFileError(f"{where} needs `weibull` (the modulus) and an explicit `seed`; missing "
                                f"{', '.join(f'`{k}`' for k in missing)}.")
    modulus = _real(where, "weibull", value["weibull"], positive=True)
    return Weibull(modulus, seed=_integer(where, "seed", value["seed"], 0))


def _settings(sec: dict) -> FractureSettings:
    kw = {}
    for key in ("stop_ratio", "rtol", "tie_tol"):
        if key in sec:
            kw[key] = _real(_SECTION, key, sec[key])
    if "max_load" in sec:
        kw["max_load"] = _real(_SECTION, "max_load", sec["max_load"], positive=True)
    if "max_events" in sec:
        kw["max_events"] = _integer(_SECTION, "max_events", sec["max_events"], 1)
    if "method" in sec:
        kw["method"] = _choice(_SECTION, "method", sec["method"], METHODS)
    if "preconditioner" in sec:
        kw["preconditioner"] = _choice(_SECTION, "preconditioner", sec["preconditioner"], PRECONDITIONERS)
    if kw.get("method") == "direct":
        for key in _CG_ONLY:
            if key in sec:
                raise StrengthFileError(f"{_SECTION}: `{key}` sets the CG solver, which method = 'direct' does not "
                                        "use; remove it or use method = 'cg' or 'auto'.")
    try:
        return FractureSettings(**kw)
    except (TypeError, InputError) as exc:
        raise StrengthFileError(f"{_SECTION}: {exc}") from None


def _check_path_keys(load: str, sources: dict, load_source: str | None = None) -> None:
    """Refuse a load-path key (``sources``: key -> how it was given) that ``load`` does not use."""
    given = f" (from {load_source})" if load_source else ""
    for key, label in sources.items():
        users = LOAD_PATH_KEYS[key]
        if load not in users:
            hint = f", or give the shear plane with {label.replace('direction', 'plane')}" \
                if load == "shear" and key == "direction" else ""
            names = [repr(u) for u in users]
            names = " and ".join([", ".join(names[:-1]), names[-1]] if len(names) > 1 else names)
            raise StrengthFileError(f"{label} applies only to the {names} load{'s' if len(users) > 1 else ''}, not to "
                                    f"{load!r}{given}; remove it{hint}.")


def _check_scene_kind(kind: str, given) -> None:
    """Refuse ``grain_boundary`` / ``interface`` for a scene that has no such bonds (``given``: the keys given)."""
    if kind == "file":  # a microstructure file (studies.scenefile.FILE_SCENE) is a polycrystal
        kind = "polycrystal"
    if "grain_boundary" in given and kind != "polycrystal":
        raise StrengthFileError(f"{_SECTION}: `grain_boundary` applies to polycrystals only; a {kind} scene has no "
                                "grain boundaries, so it would be ignored. Remove it.")
    if "interface" in given and kind == "homogeneous":
        raise StrengthFileError(f"{_SECTION}: `interface` sets bonds between phases; a homogeneous scene has none, "
                                "so it would be ignored. Remove it.")
    if "interface" in given and "grain_boundary" in given and kind == "polycrystal":
        raise StrengthFileError(f"{_SECTION}: `interface` would be ignored: a polycrystal has no bonds between phases, "
                                "and `grain_boundary` sets its grain-boundary bonds. Remove `interface` (without "
                                "`grain_boundary` the interface rule is the grain-boundary rule).")


def _scene_table(data: dict):
    scene = data.get("scene")
    return scene if isinstance(data.get("strength"), dict) and isinstance(scene, dict) else None


@dataclass(frozen=True)
class StrengthSpec:
    """What a [strength] section says: per-material criteria, interface/GB rules, disorder, path, settings.

    ``plane`` is the shear plane (two axes from 1, sorted; None: (1, 2)); ``given`` the keys the
    section gave; ``sources`` says, for each load-path key that was given, where it came from (for
    messages: "[strength] `direction`" or "`--direction`").
    """

    materials: dict
    criteria_by_material: dict
    interface: object
    grain_boundary: object
    disorder: Weibull | None
    load: str
    direction: tuple | None
    compression: bool
    settings: FractureSettings
    info: dict = field(default_factory=dict)
    plane: tuple | None = None
    given: frozenset = frozenset()
    sources: dict = field(default_factory=dict)

    def criteria_for(self, scene) -> FailureCriteria:
        """The scene's FailureCriteria: each phase takes the criterion of its material."""
        if isinstance(getattr(scene, "kind", None), str):
            _check_scene_kind(scene.kind, self.given)
        phases = []
        for i, ph in enumerate(scene.phases):
            if ph is None:
                phases.append(None)
                continue
            # the very material object of the file (scene files build the scene from the same
            # objects); elastic equality only for scenes built elsewhere
            names = [n for n, m in self.materials.items() if m is ph.material] or \
                [n for n, m in self.materials.items() if m == ph.material]
            named = [n for n in names if n in self.criteria_by_material]
            if not named:
                raise StrengthFileError(f"phase {i} ({ph.name or ph.material!r}) is made of material "
                                        f"{names[0] if names else '?'!r}, which has no entry in [strength.materials] "
                                        f"(entries: {', '.join(self.criteria_by_material) or 'none'}).")
            crits = {self.criteria_by_material[n] for n in named}
            if len(crits) > 1:
                raise StrengthFileError(f"phase {i}: materials {named} have the same elastic constants but different "
                                        "strengths, so the scene cannot tell them apart; give them distinct constants.")
            phases.append(crits.pop())
        return FailureCriteria(tuple(phases), interface=self.interface, grain_boundary=self.grain_boundary,
                               disorder=self.disorder)

    def override(self, *, load: str | None = None, direction=None, plane=None, max_events: int | None = None,
                 option=lambda key: "--" + key.replace("_", "-")) -> StrengthSpec:
        """A copy with the given values replacing the file's (the command line's ``--load`` etc.).

        ``option(key)`` names an overriding value in messages. The combination is checked as the
        file's is: a path key the resulting load does not use is refused, whichever side gave it.
        """
        sources = dict(self.sources)
        changes = {}
        if load is not None:
            changes["load"] = _choice("", option("load"), load, LOADS)
        if direction is not None:
            changes["direction"] = _vector("", option("direction"), list(direction))
            sources["direction"] = f"`{option('direction')}`"
        if plane is not None:
            changes["plane"] = _plane("", option("plane"), list(plane))
            sources["plane"] = f"`{option('plane')}`"
        _check_path_keys(changes.get("load", self.load), sources, f"`{option('load')}`" if load is not None else None)
        if max_events is not None:
            try:
                changes["settings"] = replace(self.settings, max_events=max_events)
            except (TypeError, InputError) as exc:
                raise StrengthFileError(f"`{option('max_events')}`: {exc}") from None
        return replace(self, sources=sources, **changes)

    def path(self, dim: int):
        """The load path of a ``dim``-dimensional scene (``solvers.loading``)."""
        if self.direction is not None and len(self.direction) != dim:
            raise StrengthFileError(f"{self.sources.get('direction', '[strength] `direction`')} must have {dim} "
                                    f"entries for this {dim}D scene; got {list(self.direction)}.")
        if self.load == "shear":
            i, j = self.plane or (1, 2)
            if j > dim:
                raise StrengthFileError(f"{self.sources.get('plane', '[strength] `plane`')} must be [1, 2] for a 2D "
                                        f"scene (the only shear plane); got {[i, j]}.")
            return shear(i - 1, j - 1, dim)
        return load_path(self.load, dim, self.direction, compression=self.compression)


def _material_criteria(sec: dict, materials: dict, measure: str) -> dict:
    """The failure criterion of each material of ``[strength.materials]`` (all named in [materials])."""
    if "materials" not in sec:
        raise StrengthFileError("[strength] needs a [strength.materials] table with one entry per material.")
    mats = _table("[strength.materials]", sec["materials"], "{ matrix = { alpha = 4e-4 } }")
    if not mats:
        raise StrengthFileError("[strength.materials] is empty; give one entry per material of the scene.")
    unknown = [n for n in mats if n not in materials]
    if unknown:
        raise StrengthFileError(f"[strength.materials] names `{unknown[0]}`, which is not in [materials] "
                                f"({', '.join(materials)}).")
    return {n: _criterion(n, v, measure) for n, v in mats.items()}


def strength_from_dict(data: dict, materials: dict) -> StrengthSpec:
    """Parse the [strength] section (see the module docstring).

    Parameters
    ----------
    data : the parsed scene file (with a ``"strength"`` table) or the ``"strength"`` table itself.
        With the whole file, the keys are also checked against its ``[scene]`` (type, ``dim``).
    materials : ``{name: Material}`` of the file's [materials].

    Raises
    ------
    StrengthFileError
        A missing section, an unknown key (the valid ones are listed), a value of the wrong type
        or range, a null, a key that the load or the scene would ignore.
    """
    if not isinstance(data, dict):
        raise StrengthFileError(f"the scene file must be a table; got {type(data).__name__}.")
    sec = data.get("strength", data if "materials" in data and not isinstance(data.get("scene"), dict) else None)
    if not isinstance(sec, dict):
        raise StrengthFileError("the scene file needs a [strength] section (a table) with a [strength.materials] "
                                f"table; got {_shown(sec)}.")
    _refuse_nulls(_SECTION, sec)
    _refuse_unknown(sec, STRENGTH_KEYS, _SECTION)
    measure = _choice(_SECTION, "measure", sec.get("measure", "stretch"), MEASURES)
    crit = _material_criteria(sec, materials, measure)
    iface = sec.get("interface", "arithmetic")
    if isinstance(iface, str):
        iface = _choice(_SECTION, "interface", iface, INTERFACE_RULES)
    else:
        iface = _explicit("interface", iface, measure)
    gb = _explicit("grain_boundary", sec["grain_boundary"], measure) if "grain_boundary" in sec else None
    disorder = _disorder(sec["disorder"]) if "disorder" in sec else None
    load = _choice(_SECTION, "load", sec.get("load", "uniaxial-stress"), LOADS)
    direction = _vector(_SECTION, "direction", sec["direction"]) if "direction" in sec else None
    plane = _plane(_SECTION, "plane", sec["plane"]) if "plane" in sec else None
    compression = _flag(_SECTION, "compression", sec["compression"]) if "compression" in sec else False
    sources = {k: f"{_SECTION} `{k}`" for k in LOAD_PATH_KEYS if k in sec}
    _check_path_keys(load, sources)
    settings = _settings(sec)
    scene = _scene_table(data)
    kind = scene.get("type") if scene is not None else None
    if isinstance(kind, str):
        _check_scene_kind(kind, sec)
    try:  # fail early on criteria that do not fit together (e.g. mixed measures)
        FailureCriteria(next(iter(crit.values())), interface=iface, grain_boundary=gb, disorder=disorder)
    except (TypeError, InputError) as exc:
        raise StrengthFileError(f"{_SECTION}: {exc}") from None
    spec = StrengthSpec(dict(materials), crit, iface, gb, disorder, load, direction, compression, settings,
                        plane=plane, given=frozenset(sec), sources=sources)
    dim = scene.get("dim") if scene is not None else None
    if isinstance(dim, int) and not isinstance(dim, bool) and dim in (2, 3):
        spec.path(dim)  # a direction or plane that does not fit the scene's dimension
    return spec

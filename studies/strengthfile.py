"""The ``[strength]`` section of a scene file: failure criteria, load path and fracture-solver options.

Format (TOML; JSON has the same structure)::

    [strength]
    measure = "stretch"            # "stretch" (critical bond strain) or "force" (critical bond force [N])
    interface = "arithmetic"       # "arithmetic" | "harmonic" | "weaker" | a number (explicit threshold)
    grain_boundary = 1e-4          # optional threshold of grain-boundary bonds (default: the interface rule)
    load = "uniaxial-stress"       # "uniaxial-stress" | "uniaxial-strain" | "shear" | "hydrostatic"
    direction = [1, 0, 0]          # loading direction (uniaxial loads)
    compression = false
    stop_ratio = 0.01              # complete failure below this fraction of the peak stress
    max_events = 100000
    max_load = 0.1                 # optional limit of the path strain
    method = "auto"                # "auto" | "direct" | "cg"
    preconditioner = "auto"
    rtol = 1e-8
    tie_tol = 1e-6

    [strength.materials]           # one entry per material of [materials] that the scene uses
    matrix = { alpha = 4e-4 }                                  # critical stretch (one value or one per group)
    sphere = { sigma_t = 400e6, direction = [1, 0, 0] }        # calibrated from a tensile strength
    # or { force = 2.5 } (with measure = "force"), or { sigma_t = ..., ratios = [...] }

    [strength.disorder]            # optional quenched disorder of every threshold
    weibull = 6.0
    seed = 1

:func:`strength_from_dict` takes the already-parsed file (the whole dict, or its ``"strength"``
table) and the ``{name: Material}`` dict of ``[materials]``, and returns a :class:`StrengthSpec`;
:meth:`StrengthSpec.criteria_for` maps the per-material criteria onto the scene's phases (a phase
takes the criterion of the material it is made of). Unknown keys are refused with the valid ones
listed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lattice.failure import CriticalForce, CriticalStretch, FailureCriteria, TensileStrength, Weibull
from rve.errors import InputError
from solvers.fracture import FractureSettings
from solvers.loading import LOADS, load_path

__all__ = ["StrengthSpec", "strength_from_dict", "StrengthFileError", "STRENGTH_KEYS"]


class StrengthFileError(InputError):
    """The [strength] section is malformed; the message names the key."""


STRENGTH_KEYS = ("measure", "interface", "grain_boundary", "load", "direction", "compression", "stop_ratio",
                 "max_events", "max_load", "method", "preconditioner", "rtol", "tie_tol", "materials", "disorder")
_MATERIAL_KEYS = {"alpha": "a critical bond strain", "force": "a critical bond force [N]",
                  "sigma_t": "a tensile strength [Pa]", "direction": "direction of sigma_t (material frame)",
                  "ratios": "relative thresholds of the direction groups (with sigma_t)"}
_SETTINGS = ("stop_ratio", "max_events", "max_load", "method", "preconditioner", "rtol", "tie_tol")


def _refuse_unknown(table: dict, valid, where: str) -> None:
    extra = [k for k in table if k not in valid]
    if extra:
        raise StrengthFileError(f"{where}: unknown key(s) {extra}; valid keys: {', '.join(valid)}.")


def _criterion(name: str, spec, measure: str):
    if not isinstance(spec, dict):
        raise StrengthFileError(f"[strength.materials] `{name}` must be a table such as {{ alpha = 4e-4 }}; got {spec!r}.")
    _refuse_unknown(spec, tuple(_MATERIAL_KEYS), f"[strength.materials] `{name}`")
    given = [k for k in ("alpha", "force", "sigma_t") if k in spec]
    if len(given) != 1:
        raise StrengthFileError(f"[strength.materials] `{name}` needs exactly one of `alpha`, `force`, `sigma_t`; "
                                f"got {given or 'none'}.")
    key = given[0]
    if key != "sigma_t" and ("direction" in spec or "ratios" in spec):
        raise StrengthFileError(f"[strength.materials] `{name}`: `direction` and `ratios` go with `sigma_t` only.")
    try:
        if key == "alpha":
            c = CriticalStretch(spec["alpha"])
        elif key == "force":
            c = CriticalForce(spec["force"])
        else:
            c = TensileStrength(spec["sigma_t"], direction=spec.get("direction"), measure=measure,
                                ratios=spec.get("ratios"))
    except (TypeError, InputError) as exc:
        raise StrengthFileError(f"[strength.materials] `{name}`: {exc}") from None
    if c.measure != measure:
        raise StrengthFileError(f"[strength.materials] `{name}` gives `{key}` ({c.measure}) but `measure` is {measure!r}.")
    return c


def _explicit(key: str, value, measure: str):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise StrengthFileError(f"[strength] `{key}` must be a number (a {measure} threshold); got {value!r}.")
    return CriticalStretch(value) if measure == "stretch" else CriticalForce(value)


@dataclass(frozen=True)
class StrengthSpec:
    """What a [strength] section says: per-material criteria, interface/GB rules, disorder, path, settings."""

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

    def criteria_for(self, scene) -> FailureCriteria:
        """The scene's FailureCriteria: each phase takes the criterion of its material."""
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

    def path(self, dim: int):
        return load_path(self.load, dim, self.direction, compression=self.compression)


def strength_from_dict(data: dict, materials: dict) -> StrengthSpec:
    """Parse the [strength] section (see the module docstring).

    Parameters
    ----------
    data : the parsed scene file (with a ``"strength"`` table) or the ``"strength"`` table itself.
    materials : ``{name: Material}`` of the file's [materials].

    Raises
    ------
    StrengthFileError
        A missing section, an unknown key (the valid ones are listed), a bad value.
    """
    if not isinstance(data, dict):
        raise StrengthFileError(f"the scene file must be a table; got {type(data).__name__}.")
    sec = data.get("strength", data if "materials" in data and not isinstance(data.get("scene"), dict) else None)
    if not isinstance(sec, dict):
        raise StrengthFileError("the scene file needs a [strength] section with a [strength.materials] table.")
    _refuse_unknown(sec, STRENGTH_KEYS, "[strength]")
    measure = sec.get("measure", "stretch")
    if measure not in ("stretch", "force"):
        raise StrengthFileError(f"[strength] `measure` must be 'stretch' or 'force'; got {measure!r}.")
    mats = sec.get("materials")
    if not isinstance(mats, dict) or not mats:
        raise StrengthFileError("[strength] needs a [strength.materials] table with one entry per material.")
    unknown = [n for n in mats if n not in materials]
    if unknown:
        raise StrengthFileError(f"[strength.materials] names {unknown}, which are not in [materials] "
                                f"({', '.join(materials)}).")
    crit = {n: _criterion(n, v, measure) for n, v in mats.items()}
    iface = sec.get("interface", "arithmetic")
    if not isinstance(iface, str):
        iface = _explicit("interface", iface, measure)
    gb = sec.get("grain_boundary")
    gb = None if gb is None else _explicit("grain_boundary", gb, measure)
    dis = sec.get("disorder")
    disorder = None
    if dis is not None:
        if not isinstance(dis, dict):
            raise StrengthFileError(f"[strength.disorder] must be a table {{ weibull = ..., seed = ... }}; got {dis!r}.")
        _refuse_unknown(dis, ("weibull", "seed"), "[strength.disorder]")
        if "weibull" not in dis or "seed" not in dis:
            raise StrengthFileError("[strength.disorder] needs `weibull` (the modulus) and an explicit `seed`.")
        try:
            disorder = Weibull(dis["weibull"], seed=dis["seed"])
        except (TypeError, InputError) as exc:
            raise StrengthFileError(f"[strength.disorder]: {exc}") from None
    load = sec.get("load", "uniaxial-stress")
    if load not in LOADS:
        raise StrengthFileError(f"[strength] `load` must be one of {', '.join(LOADS)}; got {load!r}.")
    direction = sec.get("direction")
    if direction is not None and (not isinstance(direction, list) or len(direction) not in (2, 3)):
        raise StrengthFileError(f"[strength] `direction` must be a list of 2 or 3 numbers; got {direction!r}.")
    try:
        settings = FractureSettings(**{k: sec[k] for k in _SETTINGS if k in sec})
    except (TypeError, InputError) as exc:
        raise StrengthFileError(f"[strength]: {exc}") from None
    # fail early on an unusable interface rule
    try:
        FailureCriteria(next(iter(crit.values())), interface=iface, grain_boundary=gb, disorder=disorder)
    except (TypeError, InputError) as exc:
        raise StrengthFileError(f"[strength]: {exc}") from None
    return StrengthSpec(dict(materials), crit, iface, gb, disorder, load,
                        None if direction is None else tuple(float(x) for x in direction),
                        bool(sec.get("compression", False)), settings)

"""Property-based tests of the ``[strength]`` section (hypothesis; derandomized, so CI is deterministic).

(a) Random valid sections parse into the spec they describe (criteria, rules, disorder, load path,
    solver settings), through ``strength_from_dict`` and through the scene-file reader; a few run
    on a tiny model (2D hex, 4 cells) for some events.
(b) Random corruption of one key (wrong type, a bool for a number, a string for a bool, NaN,
    infinities, negative numbers, null, an unknown or misspelled key, a list of the wrong length)
    raises exactly one StrengthFileError (a ValueError) whose message names the key.
"""

from __future__ import annotations

import copy
import json
import math
import tempfile
import warnings
from dataclasses import replace
from pathlib import Path

import hypothesis.strategies as st
import pytest
from hypothesis import HealthCheck, given, settings

import lattice
import rve
from lattice.failure import INTERFACE_RULES, CriticalForce, CriticalStretch, TensileStrength
from solvers import fracture
from solvers.loading import LOADS
from solvers.options import METHODS, PRECONDITIONERS
from studies.scenefile import read_scene_file
from studies.strengthfile import STRENGTH_KEYS, StrengthFileError, strength_from_dict

from .. import corruptions as bad

FAST = settings(max_examples=150, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow])
A = rve.Isotropic(E=70e9, nu=0.3)
B = rve.Isotropic(E=450e9, nu=0.17)
W = rve.Cubic(C11=522.4e9, C12=204.4e9, C44=160.6e9)
MATERIALS = {"spheres": {"a": A, "b": B}, "polycrystal": {"w": W}}
SCENES = {"spheres": {"type": "spheres", "dim": 3, "volume_fraction": 0.2, "n": 2, "matrix": "a", "inclusion": "b"},
          "polycrystal": {"type": "polycrystal", "dim": 3, "n_grains": 3, "crystal": "w"}}
PLANES = {2: [[1, 2], [2, 1]], 3: [[1, 2], [1, 3], [2, 3], [3, 1], [3, 2], [2, 1]]}


# ----------------------------------------------------------------------------------------------
# (a) valid sections


def _vector(dim: int):
    return st.lists(st.sampled_from([-2, -1, 0, 1, 2, 0.5, -0.25]), min_size=dim, max_size=dim).filter(any)


@st.composite
def sections(draw, kind: str = "spheres", dim: int = 3, runnable: bool = False):
    """A valid [strength] table for a ``kind`` scene of dimension ``dim`` (``runnable``: only what a
    tiny model of unknown direction groups can run: scalar thresholds, no ratios, few events)."""
    sec = {}
    measure = draw(st.sampled_from([None, "stretch", "force"]))
    if measure is not None:
        sec["measure"] = measure
    m = measure or "stretch"
    value = st.floats(1e-5, 1e-2) if m == "stretch" else st.floats(1e-3, 10.0)
    threshold = value if runnable else st.one_of(value, st.lists(value, min_size=1, max_size=6))
    mats = {}
    for name in MATERIALS[kind]:
        if draw(st.booleans()):
            mats[name] = {"alpha" if m == "stretch" else "force": draw(threshold)}
        else:
            entry = {"sigma_t": draw(st.floats(1e6, 1e9))}
            if draw(st.booleans()):
                entry["direction"] = draw(_vector(dim))
            if not runnable and draw(st.booleans()):
                entry["ratios"] = draw(st.lists(st.floats(0.5, 2.0), min_size=1, max_size=6))
            mats[name] = entry
    sec["materials"] = mats
    if kind == "polycrystal" and draw(st.booleans()):
        sec["grain_boundary"] = draw(value)
    elif draw(st.booleans()):
        sec["interface"] = draw(st.one_of(st.sampled_from(INTERFACE_RULES), value))
    load = draw(st.sampled_from([None, *LOADS]))
    if load is not None:
        sec["load"] = load
    load = load or "uniaxial-stress"
    if load.startswith("uniaxial") and draw(st.booleans()):
        sec["direction"] = draw(_vector(dim))
    if load == "shear" and draw(st.booleans()):
        sec["plane"] = draw(st.sampled_from(PLANES[dim]))
    if load != "shear" and draw(st.booleans()):
        sec["compression"] = draw(st.booleans())
    optional = {
        "stop_ratio": st.floats(1e-3, 0.5),
        "max_events": st.integers(1, 4) if runnable else st.integers(1, 10**6),
        "max_load": st.floats(1e-4, 1.0),
        "method": st.sampled_from(METHODS),
        "tie_tol": st.floats(1e-9, 0.1),
    }
    for key, strategy in optional.items():
        if draw(st.booleans()):
            sec[key] = draw(strategy)
    # a runnable section is a 2D model of a few DOFs, where method 'auto' is the direct solver, which
    # refuses CG options at init
    if sec.get("method") == "cg" or (sec.get("method") != "direct" and not runnable):
        if draw(st.booleans()):
            sec["preconditioner"] = draw(st.sampled_from(("auto", "grain-amg", "jacobi") if runnable else PRECONDITIONERS))
        if draw(st.booleans()):
            sec["rtol"] = draw(st.floats(1e-10, 1e-6) if runnable else st.floats(1e-12, 1e-3))
    if draw(st.booleans()):
        sec["disorder"] = {"weibull": draw(st.floats(1.0, 20.0)), "seed": draw(st.integers(0, 2**31))}
    return sec


def _file(kind: str, sec: dict) -> dict:
    return {"materials": {}, "scene": dict(SCENES[kind]), "strength": sec}


def _criterion_matches(c, entry: dict) -> bool:
    def same(x, y):
        return tuple(x) == tuple(map(float, y)) if isinstance(y, list) else x == float(y)

    if "alpha" in entry:
        return isinstance(c, CriticalStretch) and same(c.alpha, entry["alpha"])
    if "force" in entry:
        return isinstance(c, CriticalForce) and same(c.force, entry["force"])
    ok = isinstance(c, TensileStrength) and c.sigma_t == entry["sigma_t"]
    if "direction" in entry:
        n = math.sqrt(sum(x * x for x in entry["direction"]))
        ok = ok and all(math.isclose(a, b / n, abs_tol=1e-15) for a, b in zip(c.direction, entry["direction"]))
    return ok and (c.ratios is None) == ("ratios" not in entry)


def _check_spec(spec, sec: dict) -> None:
    defaults = fracture.FractureSettings()
    for key in ("stop_ratio", "max_events", "max_load", "method", "preconditioner", "rtol", "tie_tol"):
        assert getattr(spec.settings, key) == sec.get(key, getattr(defaults, key)), key
    assert spec.load == sec.get("load", "uniaxial-stress")
    assert spec.direction == (tuple(map(float, sec["direction"])) if "direction" in sec else None)
    assert spec.plane == (tuple(sorted(sec["plane"])) if "plane" in sec else None)
    assert spec.compression is sec.get("compression", False)
    for name, entry in sec["materials"].items():
        assert _criterion_matches(spec.criteria_by_material[name], entry), (name, entry)
    iface = sec.get("interface", "arithmetic")
    assert spec.interface == iface if isinstance(iface, str) else spec.interface.values_scalar() == iface
    assert (spec.grain_boundary is None) == ("grain_boundary" not in sec)
    assert (spec.disorder is None) == ("disorder" not in sec)
    if "disorder" in sec:
        assert spec.disorder.modulus == sec["disorder"]["weibull"] and spec.disorder.seed == sec["disorder"]["seed"]
    assert spec.given == frozenset(sec)


@pytest.mark.slow
@FAST
@given(kind=st.sampled_from(list(MATERIALS)), data=st.data())
def test_valid_sections_parse_into_their_spec(kind, data):
    sec = data.draw(sections(kind))
    spec = strength_from_dict(_file(kind, copy.deepcopy(sec)), MATERIALS[kind])
    _check_spec(spec, sec)
    path = spec.path(3)
    if spec.load == "shear":
        i, j = spec.plane or (1, 2)
        assert path.describe() == f"shear gamma_{i}{j}"
    # the table alone (without the file around it) gives the same spec
    _check_spec(strength_from_dict(copy.deepcopy(sec), MATERIALS[kind]), sec)


SPHERES_FILE = {"materials": {"a": {"type": "isotropic", "E": 70e9, "nu": 0.3},
                             "b": {"type": "isotropic", "E": 450e9, "nu": 0.17}},
                "scene": {"type": "spheres", "dim": 3, "centers": [[0.5, 0.5, 0.5]], "radii": [0.2], "matrix": "a",
                          "inclusion": "b"}}  # given centres: no packing


def _read(sec: dict, fmt: str):
    """The scene-file reader on a two-sphere file with [strength] ``sec`` (TOML or JSON)."""
    from .scenefiles import write_scene

    with tempfile.TemporaryDirectory() as d:
        return read_scene_file(write_scene(Path(d), {**SPHERES_FILE, "strength": sec}, fmt))


@pytest.mark.slow
@settings(FAST, max_examples=25)
@given(sec=sections("spheres"), fmt=st.sampled_from(["toml", "json"]))
def test_valid_sections_load_through_the_scene_file_reader(sec, fmt):
    f = _read(sec, fmt)
    _check_spec(f.strength, sec)
    assert f.strength.criteria_for(f.scene).phases[0] == f.strength.criteria_by_material["a"]


_TINY = {}


def _tiny():
    """A 2D composite of two disks on a 4-cell hex lattice (16 particles), built once."""
    if not _TINY:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # the disks span few cells: fine for this test
            scene = rve.spheres(0.2, n=2, matrix=A, inclusion=B, seed=0, dim=2, mc_sweeps=10)
            _TINY.update(scene=scene, model=lattice.discretize(scene, "hex", cells=4))
    return _TINY["scene"], _TINY["model"]


@pytest.mark.slow
@settings(FAST, max_examples=6)
@given(sec=sections("spheres", dim=2, runnable=True))
def test_random_valid_sections_run_on_a_tiny_model(sec):
    scene, model = _tiny()
    data = {"materials": {}, "scene": {**SCENES["spheres"], "dim": 2}, "strength": sec}
    spec = strength_from_dict(data, MATERIALS["spheres"])
    st_ = spec.settings if spec.settings.max_events is not None else replace(spec.settings, max_events=4)
    r = fracture.run(model, spec.criteria_for(scene), spec.path(2), materials=scene, settings=st_)
    assert r.status in fracture.STATUSES and r.info["events"] <= st_.max_events
    assert math.isfinite(r.strength) and r.strength >= 0


# ----------------------------------------------------------------------------------------------
# (b) one corrupted key


POSITIVE = bad.real(lo=0.0, lo_open=True, huge_ok=True)
THRESHOLD = st.one_of(bad.real(lo=0.0, lo_open=True, huge_ok=True, lists_ok=True),
                      st.just([]), st.lists(st.one_of(bad.NONFINITE, bad.TEXT, st.booleans(), st.floats(-1.0, 0.0)),
                                            min_size=1, max_size=3))
BOOL = st.one_of(st.sampled_from(["false", "true", "no", ""]), st.integers(0, 1), st.floats(0, 1), bad.TEXT,
                 st.lists(st.booleans(), min_size=1, max_size=2))
DIRECTION = st.one_of(
    st.integers(0, 6).filter(lambda k: k not in (3,)).flatmap(lambda k: st.lists(st.floats(0.5, 1), min_size=k, max_size=k)),
    st.tuples(st.floats(0.5, 1), st.one_of(bad.NONFINITE, bad.TEXT, st.booleans())).map(lambda t: [t[0], t[1], 0.0]),
    st.just([0, 0, 0]), st.just([0.0, 0.0, 0.0]), bad.TEXT, st.floats(-1, 1), st.booleans(),
)
PLANE = st.one_of(
    st.integers(0, 4).filter(lambda k: k != 2).flatmap(lambda k: st.lists(st.integers(1, 3), min_size=k, max_size=k)),
    st.sampled_from([[1, 1], [2, 2], [0, 1], [1, 4], [1.0, 2], [1, 2.0], [True, 2], ["1", "2"], [1, None]]),
    bad.TEXT, st.integers(1, 3), st.booleans(),
)
#: a material's `direction` (of sigma_t) may have 2 or 3 entries (the dimension of the scene is not checked there)
MATERIAL_DIRECTION = st.one_of(
    st.integers(0, 6).filter(lambda k: k not in (2, 3)).flatmap(lambda k: st.lists(st.floats(0.5, 1), min_size=k,
                                                                                   max_size=k)),
    st.tuples(st.floats(0.5, 1), st.one_of(bad.NONFINITE, bad.TEXT, st.booleans())).map(lambda t: [t[0], t[1], 0.0]),
    st.just([0, 0]), bad.TEXT, st.floats(-1, 1), st.booleans(),
)
RATIOS = st.one_of(st.just([]), st.lists(st.one_of(bad.NONFINITE, bad.TEXT, st.booleans(), st.floats(-1.0, 0.0)),
                                         min_size=1, max_size=3), bad.TEXT, st.floats(0.5, 2.0), st.booleans())
INTERFACE = st.one_of(bad.TEXT.filter(lambda s: s not in INTERFACE_RULES), st.booleans(), bad.NONFINITE,
                      st.floats(max_value=0.0), st.lists(st.floats(0.1, 1), min_size=1, max_size=2),
                      st.dictionaries(st.just("a"), st.integers(), min_size=1))
BAD = {
    "measure": bad.choice(("stretch", "force")), "interface": INTERFACE, "grain_boundary": POSITIVE,
    "load": bad.choice(LOADS), "direction": DIRECTION, "plane": PLANE, "compression": BOOL,
    "stop_ratio": bad.real(lo=0.0, hi=1.0, lo_open=True, hi_open=True), "max_events": bad.integer(lo=1),
    "max_load": POSITIVE, "method": bad.choice(METHODS), "preconditioner": bad.choice(PRECONDITIONERS),
    "rtol": bad.real(lo=0.0, hi=1e-2, lo_open=True, hi_open=True),
    "tie_tol": bad.real(lo=0.0, hi=0.5, lo_open=True, hi_open=True),
    "alpha": THRESHOLD, "force": THRESHOLD, "sigma_t": st.one_of(POSITIVE, st.lists(st.floats(1e6, 1e8), min_size=1)),
    "ratios": RATIOS, "weibull": POSITIVE, "seed": bad.integer(lo=0),
}
assert set(STRENGTH_KEYS) - {"materials", "disorder"} <= set(BAD)


_TARGETS = ([("strength", k) for k in STRENGTH_KEYS if k in BAD]
            + [("material", k) for k in ("alpha", "force", "sigma_t", "direction", "ratios")]
            + [("disorder", k) for k in ("weibull", "seed")])
_VALID = {"strength": STRENGTH_KEYS, "material": ("alpha", "force", "sigma_t", "direction", "ratios"),
          "disorder": ("weibull", "seed")}


def _typo(draw, key: str, valid) -> str:
    i = draw(st.integers(0, len(key) - 1))
    edit = draw(st.sampled_from(["drop", "double", "swap", "case"]))
    if edit == "drop":
        typo = key[:i] + key[i + 1:]
    elif edit == "double":
        typo = key[:i] + key[i] + key[i:]
    elif edit == "swap" and i + 1 < len(key):
        typo = key[:i] + key[i + 1] + key[i] + key[i + 2:]
    else:
        typo = key.upper()
    return typo if typo and typo not in valid and typo != key else key + "s"


@st.composite
def corrupted(draw, target=None):
    """(file data, materials, the key the error must name, what was done).

    The key is ``target`` (or drawn: every key equally often), then a valid section, then the corruption:
    a bad value, null, a misspelling of the key, or an unknown key beside it. A key the section
    lacks is added with the bad value (a path key with a load that does not use it, a CG option
    with the direct solver, ``grain_boundary`` for spheres: each is an error naming that key too).
    """
    where, key = target or draw(st.sampled_from(_TARGETS))
    kind = draw(st.sampled_from(list(MATERIALS)))
    sec = draw(sections(kind))
    if where == "strength":
        table = sec
    elif where == "material":
        table = sec["materials"][draw(st.sampled_from(sorted(sec["materials"])))]
    else:
        table = sec.setdefault("disorder", {"weibull": 6.0, "seed": 1})
    how = draw(st.sampled_from(["value", "value", "value", "null", "unknown", "misspelled"]))
    if how == "value":
        table[key] = draw(MATERIAL_DIRECTION if (where, key) == ("material", "direction") else BAD[key])
    elif how == "null":
        table[key] = None
    elif how == "unknown":
        key = draw(st.sampled_from(["colour", "alpha_gb", "seed2", "strength", "type", "Load"])
                   .filter(lambda k: k not in _VALID[where]))
        table[key] = draw(st.one_of(st.integers(), bad.TEXT, st.booleans()))
    else:
        typo = _typo(draw, key, _VALID[where])
        table[typo] = table.pop(key) if key in table else draw(st.one_of(st.integers(1, 3), bad.TEXT))
        key = typo
    return _file(kind, sec), MATERIALS[kind], key, f"{how} {where}"


@pytest.mark.parametrize("target", _TARGETS, ids=[f"{w}-{k}" for w, k in _TARGETS])
@settings(FAST, max_examples=20)
@given(data=st.data())
def test_one_corrupted_key_gives_one_error_naming_it(target, data):
    data_, materials, key, how = data.draw(corrupted(target))
    with pytest.raises(StrengthFileError) as info:
        strength_from_dict(data_, materials)
    assert isinstance(info.value, ValueError)
    assert bad.names_key(str(info.value), key), (how, key, str(info.value))


@pytest.mark.slow
@settings(FAST, max_examples=30)
@given(case=corrupted())
def test_the_scene_file_reader_reports_the_corrupted_key_with_the_file(case):
    data, _, key, how = case
    if data["scene"]["type"] != "spheres":  # the file of _read has the materials of the spheres scene
        return
    sec = json.loads(json.dumps(data["strength"]))  # what a JSON file holds (NaN and inf included)
    with pytest.raises(ValueError) as info:
        _read(sec, "json")
    msg = str(info.value)
    assert "scene.json" in msg and bad.names_key(msg, key), (how, key, msg)

"""Property-based tests of the scene-file reader (hypothesis; derandomized, so CI is deterministic).

(a) Random valid files of all five scene types, in TOML and JSON, load into the scene that the
    rve constructor builds from the same parameters.
(b) Random corruptions (wrong types, NaN, infinities, negative and huge numbers, empty lists,
    unknown names, missing and unknown keys and sections) always raise a ValueError or TypeError
    whose message names the offending key, never another exception.
"""

from __future__ import annotations

import copy
import math
import tempfile
import typing
from pathlib import Path
from types import NoneType

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

import lattice
import rve
import solvers
import solvers.options
from rve.packing import MAX_SPHERES
from rve.polycrystal import MAX_GRAINS
from studies.scenefile import lattice_keys, load_scene_file, scene_keys, solve_keys

from .. import corruptions as bad
from .scenefiles import ISO_A, ISO_B, SCENE_TYPES, W, labels_file, valid_scene, write_scene

# property tests over many random scene files (1.2-12 s per test in the full run on 2 shared cores)
pytestmark = pytest.mark.slow

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow])
FORMATS = st.sampled_from(["toml", "json"])
MATERIALS = {"a": rve.Isotropic(**{k: v for k, v in ISO_A.items() if k != "type"}),
             "b": rve.Isotropic(**{k: v for k, v in ISO_B.items() if k != "type"}),
             "W": rve.Cubic(**{k: v for k, v in W.items() if k != "type"})}


def _load(data: dict, fmt: str, labels: np.ndarray | None = None):
    with tempfile.TemporaryDirectory() as d:
        if labels is not None:
            np.save(Path(d) / "labels.npy", labels)
        else:
            labels_file(Path(d))
        return load_scene_file(write_scene(Path(d), data, fmt))


# ----------------------------------------------------------------------------------------------
# (a) valid files


angle = st.floats(-math.pi, math.pi)
material_name = st.sampled_from(["a", "b", "W"])
plane = st.sampled_from(["strain", "stress"])


@st.composite
def homogeneous_files(draw):
    dim = draw(st.sampled_from([2, 3]))
    scene = {"type": "homogeneous", "material": draw(material_name), "dim": dim, "plane": draw(plane),
             "box": draw(st.floats(0.1, 10.0))}
    if draw(st.booleans()):
        scene["orientation"] = draw(st.lists(angle, min_size=3, max_size=3)) if dim == 3 else draw(angle)
    kwargs = dict(scene, material=MATERIALS[scene["material"]])
    del kwargs["type"]
    return scene, lambda: rve.homogeneous(**kwargs)


@st.composite
def laminate_files(draw):
    k = draw(st.integers(1, 4))
    w = np.array(draw(st.lists(st.floats(0.1, 1.0), min_size=k, max_size=k)))
    fr = (w / w.sum()).tolist()
    names = draw(st.lists(material_name, min_size=k, max_size=k))
    ang = draw(st.lists(st.floats(-180.0, 180.0), min_size=k, max_size=k))
    normal = draw(st.sampled_from(["x", "y", "z"]))
    scene = {"type": "laminate", "plies": [[n, f, a] for n, f, a in zip(names, fr, ang)], "normal": normal}
    plies = [(MATERIALS[n], f, a) for n, f, a in zip(names, fr, ang)]

    def check(s):
        assert np.allclose(s.fractions, fr, rtol=1e-15, atol=0) and np.allclose(s.angles, np.deg2rad(ang), rtol=1e-15, atol=0)
        assert s.normal == "xyz".index(normal)
        assert [p.material for p in s.phases] == [MATERIALS[n] for n in names]

    return scene, lambda: rve.laminate(plies, normal=normal), check


@st.composite
def voxel_files(draw):
    dim = draw(st.sampled_from([2, 3]))
    shape = tuple(draw(st.lists(st.integers(1, 5), min_size=dim, max_size=dim)))
    m = draw(st.integers(1, 3))
    lab = np.array(draw(st.lists(st.integers(-1, m - 1), min_size=int(np.prod(shape)), max_size=int(np.prod(shape))))).reshape(shape)
    names = draw(st.lists(st.sampled_from(["a", "b", "W", "void"]), min_size=m, max_size=m))
    solid = [i for i, n in enumerate(names) if n != "void"]
    if not solid or not np.isin(lab, solid).any():  # make one voxel solid
        names[0] = "a"
        lab.flat[0] = 0
    vs = draw(st.floats(0.01, 2.0))
    scene = {"type": "voxels", "labels": "labels.npy", "materials": names, "voxel_size": vs, "plane": draw(plane)}
    mats = [None if n == "void" else MATERIALS[n] for n in names]

    def check(s):
        void = [i for i, n in enumerate(names) if n == "void"]
        assert np.array_equal(s.labels, np.where(np.isin(lab, void) | (lab < 0), -1, lab))
        assert np.allclose(s.box, vs * np.array(shape), rtol=1e-15, atol=0)

    return scene, lambda: rve.voxels(lab, mats, voxel_size=vs, plane=scene["plane"]), check, lab


@st.composite
def sphere_files(draw):
    dim = draw(st.sampled_from([2, 3]))
    phi = draw(st.floats(0.05, 0.3))
    n_min = math.ceil(phi / (0.06 if dim == 3 else 0.19))  # each sphere fits in half the box
    n = draw(st.integers(n_min, n_min + 5))
    inc = draw(st.one_of(st.sampled_from(["b", "void", "W"]) if dim == 3 else st.sampled_from(["b", "void"]),
                         st.lists(st.sampled_from(["b", "void"]), min_size=1, max_size=2)))
    scene = {"type": "spheres", "volume_fraction": phi, "n": n, "matrix": "a", "inclusion": inc,
             "seed": draw(st.integers(0, 2**40)), "mc_sweeps": draw(st.integers(0, 10)), "dim": dim}
    inclusion = [None if i == "void" else MATERIALS[i] for i in inc] if isinstance(inc, list) else (
        None if inc == "void" else MATERIALS[inc])
    kwargs = {k: v for k, v in scene.items() if k not in ("type", "matrix", "inclusion")}

    def check(s):
        assert s.n == n and s.dim == dim and abs(s.volume_fraction - phi) <= 1e-12
        incs = inc if isinstance(inc, list) else [inc]
        assert [p is None for p in s.phases[1:]] == [i == "void" for i in incs]

    return scene, lambda: rve.spheres(matrix=MATERIALS["a"], inclusion=inclusion, **kwargs), check


@st.composite
def polycrystal_files(draw):
    dim = draw(st.sampled_from([2, 3]))
    scene = {"type": "polycrystal", "n_grains": draw(st.integers(1, 5)), "crystal": draw(material_name), "dim": dim,
             "seed": draw(st.integers(0, 2**31)), "hard_core": draw(st.sampled_from([0.0, 0.2, 0.4])),
             "plane": draw(plane)}
    if draw(st.booleans()):
        scene["orientations"] = {"fraction": draw(st.floats(0.0, 1.0)), "spread_deg": draw(st.floats(0.0, 20.0)),
                                 "scatter": draw(st.sampled_from(["uniform", "normal"]))}
    kwargs = {k: v for k, v in scene.items() if k not in ("type", "crystal")}

    def check(s):
        assert s.n_grains == scene["n_grains"] and s.dim == dim and s.crystal == MATERIALS[scene["crystal"]]

    return scene, lambda: rve.polycrystal(crystal=MATERIALS[scene["crystal"]], **kwargs), check


def _same_scene(a, b):
    """Two scenes are the same microstructure: box, phases (material, rotation) and geometry arrays."""
    assert type(a) is type(b) and a.dim == b.dim and a.plane == b.plane
    assert np.array_equal(a.box, b.box) and len(a.phases) == len(b.phases)
    for p, q in zip(a.phases, b.phases):
        assert (p is None) == (q is None)
        if p is not None:
            assert p.material == q.material and np.array_equal(p.rotation, q.rotation)
    for name in ("labels", "centers", "radii", "sphere_phase", "angles", "volumes", "edges", "fractions"):
        if hasattr(a, name):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name


@st.composite
def lattice_and_solve(draw, dim):
    disc = {"structure": draw(st.sampled_from(["sc", "bcc", "fcc"] if dim == 3 else ["hex", "square"])),
            "cells": draw(st.integers(1, 64))}
    solve = {"only": draw(st.sampled_from(["full", "KG"])), "rtol": draw(st.floats(1e-12, 1e-3)),
             "method": draw(st.sampled_from(list(solvers.options.METHODS)))}
    return disc, solve


def _check_file(draw, scene, build, check, fmt, labels=None):
    data = {"materials": {"a": ISO_A, "b": ISO_B, "W": W}, "scene": scene}
    disc, solve = draw(lattice_and_solve(scene.get("dim", 3)))
    data["lattice"], data["solve"] = disc, solve
    got, got_disc, got_solve = _load(data, fmt, labels)
    _same_scene(got, build())
    if check is not None:
        check(got)
    assert got_disc == disc
    assert got_solve == dict(solve, only=None if solve["only"] == "full" else "KG")


@SETTINGS
@given(data=st.data(), fmt=FORMATS)
def test_valid_homogeneous_and_laminate_files_round_trip(data, fmt):
    scene, build = data.draw(homogeneous_files())
    _check_file(data.draw, scene, build, None, fmt)
    scene, build, check = data.draw(laminate_files())
    _check_file(data.draw, scene, build, check, fmt)


@SETTINGS
@given(data=st.data(), fmt=FORMATS)
def test_valid_voxel_files_round_trip(data, fmt):
    scene, build, check, lab = data.draw(voxel_files())
    _check_file(data.draw, scene, build, check, fmt, labels=lab)


@settings(SETTINGS, max_examples=30)
@given(data=st.data(), fmt=FORMATS)
def test_valid_sphere_and_polycrystal_files_round_trip(data, fmt):
    scene, build, check = data.draw(sphere_files())
    _check_file(data.draw, scene, build, check, fmt)
    scene, build, check = data.draw(polycrystal_files())
    _check_file(data.draw, scene, build, check, fmt)


# ----------------------------------------------------------------------------------------------
# (b) corruptions


def _wrong_type(hint):
    """Values whose type the annotation ``hint`` (of discretize / homogenize) does not allow."""
    args = {a for a in (typing.get_args(hint) or (hint,)) if a is not NoneType}
    out = [st.dictionaries(st.just("x"), st.integers(), max_size=1), st.lists(st.integers(), max_size=2)]
    if str not in args:
        out.append(bad.TEXT)
    if bool not in args:
        out.append(st.booleans())
    if not args & {int, float}:
        out.append(st.integers(-5, 5))
    if float not in args:
        out.append(st.floats(-5, 5).filter(lambda v: v != int(v)))
    return st.one_of(*out)


def _options_targets():
    out = []
    for section, keys, func in (("lattice", lattice_keys(), lattice.discretize), ("solve", solve_keys(), solvers.homogenize)):
        hints = typing.get_type_hints(func)
        out += [("homogeneous", (section, k), _wrong_type(hints[k])) for k in keys if k in hints]
    return out


ORIENTATIONS = st.one_of(bad.choice({"random"}), st.just({}), st.just({"bogus": 1}),
                         bad.real(lo=0.0, hi=1.0).map(lambda f: {"fraction": f}),
                         st.lists(st.lists(st.floats(0, 1), min_size=3, max_size=3), min_size=1, max_size=2))
LABELS = st.one_of(st.integers(), st.booleans(), st.just(""), st.just("missing.npy"), st.just("labels.csv"),
                   st.lists(st.integers(0, 1), max_size=3))
VOXEL_MATERIALS = st.one_of(st.integers(), st.just([]), st.lists(bad.name(["a", "b", "W"]), min_size=1, max_size=2),
                            st.just("a"), st.just({"a": 1}))

SCENE_TARGETS = [
    ("homogeneous", ("scene", "material"), bad.name(["a", "b", "W"])),
    ("homogeneous", ("scene", "dim"), bad.choice({2, 3}, ints_ok=True)),
    ("homogeneous", ("scene", "orientation"), bad.angles(3)),
    ("homogeneous", ("scene", "plane"), bad.choice({"strain", "stress"})),
    ("homogeneous", ("scene", "box"), bad.box(3)),
    ("laminate", ("scene", "plies"), bad.plies("a")),
    ("laminate", ("scene", "normal"), bad.choice({"x", "y", "z", 0, 1, 2}, ints_ok=True)),
    ("laminate", ("scene", "box"), bad.box(3)),
    ("voxels", ("scene", "labels"), LABELS),
    ("voxels", ("scene", "materials"), VOXEL_MATERIALS),
    ("voxels", ("scene", "voxel_size"), bad.box(3)),
    ("voxels", ("scene", "plane"), bad.choice({"strain", "stress"})),
    ("voxels", ("scene", "orientations"), st.one_of(st.integers(), bad.TEXT, st.just([[0.0, 0.0, 0.0]]),
                                                    st.just([[math.nan, 0.0, 0.0], [0.0, 0.0, 0.0]]))),
    ("spheres", ("scene", "volume_fraction"), bad.real(lo=0.0, lo_open=True, hi=0.64, hi_open=True)),
    ("spheres", ("scene", "n"), bad.integer(lo=1, hi=MAX_SPHERES)),
    ("spheres", ("scene", "matrix"), st.one_of(bad.name(["a", "b", "W"]), st.just("void"))),
    ("spheres", ("scene", "inclusion"), st.one_of(bad.name(["a", "b", "W"]), st.just([]))),
    ("spheres", ("scene", "seed"), bad.integer(lo=0)),
    ("spheres", ("scene", "mc_sweeps"), bad.integer(lo=0)),
    ("spheres", ("scene", "min_gap"), bad.real(lo=0.0)),
    ("spheres", ("scene", "box"), bad.box(3)),
    ("spheres", ("scene", "dim"), bad.choice({2, 3}, ints_ok=True)),
    ("spheres", ("scene", "plane"), bad.choice({"strain", "stress"})),
    ("polycrystal", ("scene", "n_grains"), bad.integer(lo=1, hi=MAX_GRAINS)),
    ("polycrystal", ("scene", "crystal"), st.one_of(bad.name(["a", "b", "W"]), st.just("void"))),
    ("polycrystal", ("scene", "seed"), bad.integer(lo=0)),
    ("polycrystal", ("scene", "hard_core"), bad.real(lo=0.0, hi=0.7405)),
    ("polycrystal", ("scene", "orientations"), ORIENTATIONS),
    ("polycrystal", ("scene", "box"), bad.box(3)),
    ("polycrystal", ("scene", "dim"), bad.choice({2, 3}, ints_ok=True)),
    ("polycrystal", ("scene", "laguerre"), st.one_of(st.integers(), bad.TEXT, st.floats(-1, 1),
                                                     st.lists(st.booleans(), max_size=2))),
    ("polycrystal", ("scene", "resolution"), st.one_of(bad.integer(lo=1), st.integers(600, 10**9),
                                                       st.lists(st.integers(1, 8), max_size=2))),
    ("polycrystal", ("scene", "points"), st.one_of(bad.TEXT, st.lists(st.floats(0, 1), min_size=1, max_size=2),
                                                   st.just([[0.1, 0.2, math.nan]] * 3))),
    ("homogeneous", ("materials", "a", "E"), bad.real(lo=0.0, lo_open=True)),
    ("homogeneous", ("materials", "a", "nu"), bad.real(lo=-1.0, lo_open=True, hi=0.5, hi_open=True)),
    ("homogeneous", ("materials", "a", "type"), bad.choice({"isotropic", "cubic", "orthotropic", "anisotropic"})),
    ("homogeneous", ("materials", "W", "C11"), bad.real(lo=204.4e9, lo_open=True)),
    ("homogeneous", ("materials", "W", "C12"), bad.real(lo=-261.2e9, lo_open=True, hi=522.4e9, hi_open=True)),
    ("homogeneous", ("materials", "W", "C44"), bad.real(lo=0.0, lo_open=True)),
]
TARGETS = SCENE_TARGETS + _options_targets()


def _expect_refusal(data: dict, fmt: str, key: str) -> None:
    with tempfile.TemporaryDirectory() as d:
        labels_file(Path(d))
        path = write_scene(Path(d), data, fmt)
        try:
            load_scene_file(path)
        except (ValueError, TypeError) as exc:
            msg = str(exc).replace(str(path), "<file>")
            assert bad.names_key(msg, key), f"message does not name `{key}`: {msg}"
            return
        except Exception as exc:  # noqa: BLE001 - the property is that nothing else escapes
            pytest.fail(f"{type(exc).__name__} (not a ValueError/TypeError) for `{key}`: {exc}")
    pytest.fail(f"a corrupted `{key}` was accepted: {data}")


@settings(SETTINGS, max_examples=400)
@given(data=st.data(), fmt=FORMATS)
def test_corrupted_values_are_refused_naming_the_key(data, fmt):
    kind, path, strategy = data.draw(st.sampled_from(TARGETS))
    value = data.draw(strategy)
    file = valid_scene(kind)
    table = file
    for p in path[:-1]:
        table = table[p]
    table[path[-1]] = value
    if fmt == "toml" and _has_null(value):  # pragma: no cover - the strategies draw no None
        return
    _expect_refusal(file, fmt, path[-1])


def _has_null(v) -> bool:
    return v is None or (isinstance(v, (list, tuple)) and any(map(_has_null, v))) or (
        isinstance(v, dict) and any(map(_has_null, v.values())))


def _required(kind):
    keys = [("scene", k) for k, p in scene_keys(kind).items() if p.default is p.empty]
    return keys + [("scene", "type"), ("materials", "a", "E"), ("materials", "W", "C44"), ("materials",), ("scene",)]


@settings(SETTINGS, max_examples=80)
@given(data=st.data(), fmt=FORMATS)
def test_missing_keys_and_sections_are_refused_naming_them(data, fmt):
    kind = data.draw(st.sampled_from(SCENE_TYPES))
    path = data.draw(st.sampled_from(_required(kind)))
    file = valid_scene(kind)
    table = file
    for p in path[:-1]:
        table = table[p]
    del table[path[-1]]
    _expect_refusal(file, fmt, path[-1])


@settings(SETTINGS, max_examples=80)
@given(data=st.data(), fmt=FORMATS,
       key=st.from_regex(r"[a-z][a-z_]{2,10}", fullmatch=True), value=st.one_of(st.integers(), bad.TEXT))
def test_unknown_keys_and_sections_are_refused_naming_them(data, fmt, key, value):
    kind = data.draw(st.sampled_from(SCENE_TYPES))
    file = valid_scene(kind)
    where = data.draw(st.sampled_from(["scene", "lattice", "solve", "material", "top"]))
    tables = {"scene": file["scene"], "lattice": file["lattice"], "solve": file["solve"], "material": file["materials"]["a"],
              "top": file}
    valid = {"scene": set(scene_keys(kind)) | {"type"}, "lattice": set(lattice_keys()), "solve": set(solve_keys()),
             "material": {"E", "nu", "type"}, "top": {"materials", "scene", "lattice", "solve"}}[where]
    if key in valid:
        return
    tables[where][key] = {"x": value} if where == "top" else value
    _expect_refusal(copy.deepcopy(file), fmt, key)

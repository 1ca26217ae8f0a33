"""Case-key migrations (studies.migrations): each entry, the order, and keys of stored studies."""

import copy
import inspect

import pytest

from studies.migrations import MIGRATIONS, Migration, migrate
from studies.spec import LatticeOptions, SolverOptions, Study, case_key


def _params(scene_type="spheres", boundaries=None, boundary_correction=True):
    lat = LatticeOptions(cells=4, boundaries=boundaries).params()
    return {"scene": {"materials": {}, "scene": {"type": scene_type}}, "lattice": lat,
            "solve": SolverOptions(boundary_correction=boundary_correction).kwargs(), "compute": [["KG", 1, "{}"]]}


def test_versions_increase_and_every_entry_is_described():
    versions = [m.version for m in MIGRATIONS]
    assert versions == sorted(versions) and len(set(versions)) == len(versions)
    assert all(m.description and callable(m.apply) for m in MIGRATIONS)


def test_migrate_refuses_versions_out_of_order():
    same = Migration(1, "identity", lambda p: p)
    with pytest.raises(ValueError, match="increasing versions"):
        migrate({}, (MIGRATIONS[1], same))


def test_migrate_does_not_change_its_input():
    p = _params("polycrystal", boundaries={"lattice": "global"}, boundary_correction=True)
    before = copy.deepcopy(p)
    migrate(p)
    assert p == before


@pytest.mark.parametrize(("version", "kwargs", "check"), [
    (1, {"boundaries": {"lattice": "rotated"}}, lambda p: "lattice" not in p["lattice"]["boundaries"]),
    (1, {"boundaries": {"lattice": "global"}}, lambda p: p["lattice"]["boundaries"]["lattice"] == "global"),
    (2, {"boundaries": {"lattice": "global"}}, lambda p: p["lattice"]["boundaries"]["boundary_lines"] == 1),
    (2, {"boundaries": {"lattice": "rotated"}}, lambda p: "boundary_lines" not in p["lattice"]["boundaries"]),
    (3, {}, lambda p: "boundary_correction" not in p["solve"]),
    (3, {"boundary_correction": False}, lambda p: p["solve"]["boundary_correction"] is False),
    (4, {"scene_type": "polycrystal"}, lambda p: p["lattice"]["grain_lattice"] == "auto"),
    (4, {"scene_type": "polycrystal", "boundaries": {"lattice": "auto"}}, lambda p: p["lattice"]["grain_lattice"] == "auto"),
    (4, {"scene_type": "polycrystal", "boundaries": {"lattice": "rotated"}}, lambda p: "grain_lattice" not in p["lattice"]),
    (4, {"scene_type": "spheres"}, lambda p: "grain_lattice" not in p["lattice"]),
])
def test_each_migration(version, kwargs, check):
    entry = next(m for m in MIGRATIONS if m.version == version)
    assert check(entry.apply(copy.deepcopy(_params(**kwargs))))


def test_sections_migrate_alone():
    """The options' canonical form is their section of the migrated parameters."""
    p = _params("polycrystal", boundaries={"lattice": "global"}, boundary_correction=True)
    lat = LatticeOptions(cells=4, boundaries={"lattice": "global"})
    assert lat.canonical() == {k: v for k, v in migrate(p)["lattice"].items() if k != "grain_lattice"}
    assert SolverOptions().canonical() == migrate(p)["solve"]
    assert migrate({}) == {}


def test_case_key_hashes_the_migrated_parameters():
    code = {"vcpm": "0", "store_format": 1}
    p = _params("polycrystal", boundaries={"lattice": "rotated"})
    spelled = copy.deepcopy(p)
    del spelled["lattice"]["boundaries"]["lattice"]  # what a store written before entry 1 hashed
    assert case_key(p, code) == case_key(migrate(spelled), code)
    assert case_key(p, code) != case_key(_params("polycrystal", boundaries={"lattice": "global"}), code)
    assert len(case_key(p, code)) == 20


def test_study_keys_go_through_the_migrations(monkeypatch):
    """A study's case keys use ``migrate``: an added entry changes the keys it marks."""
    import studies.spec as spec
    from tests.studies.study_helpers import tiny_study

    before = [c.key for c in Study.from_dict(tiny_study()).cases()]
    extra = MIGRATIONS + (Migration(MIGRATIONS[-1].version + 1, "test", lambda p: {**p, "x": 1}),)
    monkeypatch.setattr(spec, "migrate", lambda p: migrate(p, extra))
    after = [c.key for c in Study.from_dict(tiny_study()).cases()]
    assert len(after) == len(before) and not set(after) & set(before)


def test_option_defaults_are_those_of_the_functions_they_feed():
    import lattice
    import solvers

    for cls, func in ((LatticeOptions, lattice.discretize), (SolverOptions, solvers.homogenize)):
        params = inspect.signature(func).parameters
        for name, value in cls().__class__.__dataclass_fields__.items():
            assert value.default == params[name].default, (cls.__name__, name)

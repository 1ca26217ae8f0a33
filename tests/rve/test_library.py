"""rve.library (named materials with sources) and the optional density of every material."""

import dataclasses

import numpy as np
import pytest

import rve
from rve import Anisotropic, Cubic, Isotropic, Orthotropic, library, material
from rve.errors import InputError
from rve.materials import MaterialError

GPa = 1e9

# Chen (2015), Table 3.5.3 (GPa), transcribed from the dissertation: an independent source that
# rounds or differs slightly from the library values.
TABLE_3_5_3 = {"Al": (108, 62, 28.3), "Cu": (169, 122, 75.3), "W": (521, 202, 160.4), "Fe": (230, 135, 117)}


def test_every_name_has_a_material_and_a_source():
    assert set(library.MATERIALS) == set(library.SOURCES)
    for name, mat in library.MATERIALS.items():
        assert material(name) is mat
        assert len(library.SOURCES[name]) > 20


@pytest.mark.parametrize("name", sorted(TABLE_3_5_3))
def test_cubic_metals_agree_with_table_3_5_3(name):
    m = material(name)
    assert isinstance(m, Cubic)
    for value, ref in zip((m.C11, m.C12, m.C44), TABLE_3_5_3[name]):
        assert value == pytest.approx(ref * GPa, rel=0.015)


def test_library_constants_are_the_ones_the_project_used():
    # bitwise the literals of the former definitions (tests/conftest.py, studies/polycrystal.py)
    assert material("Cu") == Cubic(C11=168.4e9, C12=121.4e9, C44=75.4e9, density=8960.0)
    assert material("Al") == Cubic(C11=108.2e9, C12=61.3e9, C44=28.5e9, density=2700.0)
    assert material("Fe") == Cubic(C11=231.4e9, C12=134.7e9, C44=116.4e9, density=7874.0)
    assert material("W") == Cubic(C11=522.4e9, C12=204.4e9, C44=160.6e9, density=19300.0)
    al2 = np.array([[108.24, 62.16, 0.0], [62.16, 108.24, 0.0], [0.0, 0.0, 28.41]]) * 1e9  # eq. 3.3.14
    assert material("Al_2D").stiffness.tobytes() == al2.tobytes() and material("Al_2D").dim == 2
    assert material("composite_matrix") == Isotropic(E=70e9, nu=0.3)  # Table 4.5.1
    assert material("composite_particle") == Isotropic(E=450e9, nu=0.17)
    ply = material("carbon_epoxy_ply")
    assert isinstance(ply, Orthotropic) and (ply.E1, ply.E2, ply.G23, ply.nu23) == (140e9, 10e9, 3.4e9, 0.45)


def test_zener8_crystal_has_anisotropy_ratio_8():
    assert material("Zener8").zener_ratio == pytest.approx(8.0, rel=1e-14)


def test_densities_where_the_source_gives_them():
    want = {"Cu": 8960.0, "Al": 2700.0, "Fe": 7874.0, "W": 19300.0, "Al_2D": 2700.0}
    for name, mat in library.MATERIALS.items():
        assert mat.density == want.get(name)


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(InputError, match=r"`name` must be one of 'Cu', 'Al', .*'carbon_epoxy_ply'; got 'copper'"):
        material("copper")
    with pytest.raises(ValueError):  # InputError is a ValueError
        material("cu")
    with pytest.raises(TypeError, match="`name` must be a string"):
        material(3)


def test_library_is_read_only():
    with pytest.raises(TypeError):
        library.MATERIALS["Cu"] = Isotropic(1e9, 0.2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        material("Cu").density = 1.0


# ---------------------------------------------------------------------------------------------
# density on every material class


MATERIAL_FACTORIES = {
    "Isotropic": lambda **kw: Isotropic(70e9, 0.3, **kw),
    "Cubic": lambda **kw: Cubic(168.4e9, 121.4e9, 75.4e9, **kw),
    "Orthotropic": lambda **kw: Orthotropic(140e9, 10e9, 10e9, 0.3, 0.3, 0.45, 5e9, 5e9, 3.4e9, **kw),
    "Anisotropic": lambda **kw: Anisotropic(np.diag([2.0, 2.0, 1.0]) * GPa, **kw),
}


@pytest.mark.parametrize("kind", sorted(MATERIAL_FACTORIES))
def test_density_is_optional_validated_and_shown(kind):
    make = MATERIAL_FACTORIES[kind]
    assert make().density is None
    m = make(density=2700)
    assert m.density == 2700.0 and isinstance(m.density, float)
    assert "density=2700.0" in repr(m)
    assert m != make() and m == make(density=2700.0) and hash(m) == hash(make(density=2700.0))
    assert dataclasses.replace(make(), density=1200.0).density == 1200.0
    np.testing.assert_array_equal(m.stiffness, make().stiffness)  # statics ignore it
    for bad in (0.0, -1.0, np.nan, np.inf):
        with pytest.raises(MaterialError, match="`density` must be finite and > 0 kg/m"):
            make(density=bad)
    for bad in ("2700", True, [2700.0]):
        with pytest.raises(TypeError, match="`density` must be a real number in kg/m"):
            make(density=bad)


def test_density_is_keyword_only():
    with pytest.raises(TypeError):
        Isotropic(70e9, 0.3, 2700.0)


def test_density_travels_with_the_phases_of_a_scene():
    cu = material("Cu")
    p = rve.polycrystal(4, cu, seed=0, resolution=16)
    assert p.crystal.density == 8960.0 and all(ph.material.density == 8960.0 for ph in p.phases)
    p2 = rve.polycrystal(4, cu, dim=2, seed=0, plane="stress", resolution=32)  # plane reduction
    assert all(ph.material.density == 8960.0 for ph in p2.phases)
    mat = dataclasses.replace(material("composite_matrix"), density=2700.0)
    s = rve.spheres(0.2, n=8, matrix=mat, inclusion=material("composite_particle"), seed=0, mc_sweeps=10)
    assert s.phases[0].material.density == 2700.0 and s.phases[1].material.density is None

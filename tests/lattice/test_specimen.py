"""Finite specimens (lattice.specimen): free surfaces, periodic axes, rotation, cracks, holes, regions."""

import numpy as np
import pytest

import lattice
import rve
import solvers
from lattice.specimen import Ball, Box, Crack, specimen
from lattice.structures import get_structure
from rve.errors import InputError

MAT = rve.Isotropic(E=70e9, nu=0.3, density=2700.0)
A = 1e-3


def _coordination(model):
    return np.bincount(model.bonds.ravel(), minlength=model.n_particles)


@pytest.mark.parametrize("structure,shells", [("hex", 1), ("hex", 2), ("square", 2), ("sc", 2), ("bcc", 2),
                                              ("fcc", 2), ("bcc", 4)])
def test_whole_cells_give_the_full_lattice_with_free_surfaces(structure, shells):
    st = get_structure(structure, shells)
    cells = np.full(st.dim, 5)
    size = cells * np.diag(st.cell) * A
    sp = specimen(MAT, structure, size, A, shells=shells)
    m = sp.model
    assert m.n_particles == np.prod(cells) * st.n_basis
    z = _coordination(m)
    assert z.max() == len(st.vectors)  # interior particles keep every neighbour
    assert z.min() < len(st.vectors)  # surface particles lose some
    far = np.all((m.positions > st.max_bond_length * A) & (m.positions < size - st.max_bond_length * A), axis=1)
    assert np.all(z[far] == len(st.vectors))
    assert not np.any(m.shifts)  # no bond wraps
    params = lattice.calibrate(MAT, structure, shells=shells, spacing=A)
    np.testing.assert_allclose(m.k, params.k[m.group], rtol=1e-12)


def test_fully_periodic_specimen_has_the_stiffness_of_the_periodic_rve():
    st = get_structure("hex", 1)
    size = np.array([4, 3]) * np.diag(st.cell) * A
    sp = specimen(MAT, "hex", size, A, periodic=(True, True))
    C = solvers.homogenize(sp.model).C
    C_ref = solvers.homogenize(lattice.discretize(rve.homogeneous(MAT, dim=2), "hex", cells=3)).C
    np.testing.assert_allclose(C, C_ref, rtol=1e-8, atol=1e-8 * np.abs(C_ref).max())


def test_thickness_scales_the_springs_not_the_moduli():
    st = get_structure("hex", 2)
    size = np.array([4, 3]) * np.diag(st.cell) * A
    labels = np.zeros((2, 2), dtype=np.int64)
    labels[0, 0] = 1
    scene = rve.voxels(labels, [MAT, rve.Isotropic(E=300e9, nu=0.2)], voxel_size=size / 2, plane="stress")
    C1, Ct = (solvers.homogenize(specimen(scene, "hex", size, A, shells=2, periodic=(True, True),
                                          thickness=t).model).C for t in (1.0, 5e-3))
    np.testing.assert_allclose(Ct, C1, rtol=1e-8)


def test_rotation_turns_every_bond_and_keeps_the_interior_complete():
    theta = 0.3
    sp = specimen(MAT, "hex", (20 * A, 12 * A), A, orientation=theta)
    m = sp.model
    ang = np.mod(np.degrees(np.arctan2(m.vectors[:, 1], m.vectors[:, 0])), 180.0)
    expected = np.mod(np.degrees(theta) + np.array([0.0, 60.0, 120.0]), 180.0)
    assert np.all(np.min(np.abs(ang[:, None] - expected[None, :]), axis=1) < 1e-9)
    assert np.all((m.positions >= 0) & (m.positions < [20 * A, 12 * A]))
    z = _coordination(m)
    far = np.all((m.positions > 1.5 * A) & (m.positions < [18.5 * A, 10.5 * A]), axis=1)
    assert np.all(z[far] == 6)
    np.testing.assert_allclose(m.n_particles, 20 * 12 / (np.sqrt(3) / 2), rtol=0.08)  # the plate's area / site area


def _segments_cross(p, q, a, b):
    """Naive proper-intersection test of segments pq and ab (orientation signs)."""
    def orient(u, v, w):
        return np.sign((v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1]) - (v[..., 1] - u[..., 1]) * (w[..., 0] - u[..., 0]))
    return (orient(a, b, p) != orient(a, b, q)) & (orient(p, q, a) != orient(p, q, b))


def test_crack_cuts_exactly_the_bonds_that_cross_the_segment():
    whole = specimen(MAT, "hex", (20 * A, 10 * A), A, shells=2, orientation=0.2)
    a, b = np.array([0.0, 5.1 * A]), np.array([8.3 * A, 6.2 * A])
    cracked = specimen(MAT, "hex", (20 * A, 10 * A), A, shells=2, orientation=0.2, cracks=[Crack(a, b - a)])
    m = whole.model
    xi = m.positions[m.bonds[:, 0]]
    naive = _segments_cross(xi, xi + m.vectors, a, b)
    assert cracked.cut_bonds == int(naive.sum()) > 0
    assert cracked.model.n_bonds == m.n_bonds - cracked.cut_bonds
    assert cracked.model.n_particles == m.n_particles


def test_a_rectangular_crack_in_3d_cuts_the_bonds_through_it():
    size = (6 * A, 6 * A, 4 * A)
    whole = specimen(MAT, "bcc", size, A, shells=2)
    crack = Crack((0.0, 3.1 * A, -1.0), ((2.5 * A, 0.0, 0.0), (0.0, 0.0, 3.0)))
    cracked = specimen(MAT, "bcc", size, A, shells=2, cracks=[crack])
    m = whole.model
    xi = m.positions[m.bonds[:, 0]]
    xj = xi + m.vectors
    y0 = 3.1 * A
    cross = (xi[:, 1] - y0) * (xj[:, 1] - y0) < 0
    t = (y0 - xi[:, 1]) / np.where(cross, xj[:, 1] - xi[:, 1], 1.0)
    x_hit = xi[:, 0] + t * (xj[:, 0] - xi[:, 0])
    naive = cross & (x_hit >= 0) & (x_hit <= 2.5 * A)
    assert cracked.cut_bonds == int(naive.sum()) > 0


def test_holes_and_notches_remove_their_particles_and_regions_select():
    hole = Ball((10 * A, 5 * A), 2 * A)
    notch = Box((-1.0, 4.9 * A), (5 * A, 5.1 * A))
    sp = specimen(MAT, "hex", (20 * A, 10 * A), A, holes=[hole, notch])
    x = sp.model.positions
    assert not hole.contains(x).any() and not notch.contains(x).any()
    assert sp.removed_holes > 0
    top = sp.select(Box((-np.inf, 9 * A), (np.inf, np.inf)))
    np.testing.assert_array_equal(top, np.flatnonzero(x[:, 1] >= 9 * A))


def test_a_scene_is_tiled_over_the_specimen():
    labels = np.zeros((4, 4), dtype=np.int64)
    labels[:2] = 1
    scene = rve.voxels(labels, [MAT, rve.Isotropic(E=700e9, nu=0.2, density=5000.0)], voxel_size=2 * A)
    sp = specimen(scene, "hex", (16 * A, 8 * A), A)
    x = sp.model.positions
    expected = np.where(np.mod(x[:, 0], 8 * A) < 4 * A, 1, 0)
    np.testing.assert_array_equal(sp.model.phase, expected)
    assert sp.model.info["interface_bonds"] > 0
    np.testing.assert_allclose(sp.densities(), [2700.0, 5000.0])


@pytest.mark.parametrize("kwargs,match", [
    (dict(size=(0.5 * A, 10 * A)), "at least the longest bond"),
    (dict(size=(10.5 * A, 10 * A), periodic=(True, False)), "whole number of hex cells"),
    (dict(periodic=(True, False), orientation=0.1), "unrotated lattice"),
    (dict(periodic=(True,)), "2 booleans"),
    (dict(spacing=-1.0), "must be > 0"),
    (dict(size=(10 * A, 10 * A, 10 * A)), "vector of 2 entries"),
    (dict(cracks=[Crack((0, 0, 0), ((1, 0, 0), (0, 1, 0)))]), "is 3D but the specimen is 2D"),
])
def test_bad_input_is_refused_with_a_message(kwargs, match):
    args = dict(material=MAT, structure="hex", size=(10 * A, 10 * A), spacing=A)
    args.update(kwargs)
    with pytest.raises(InputError, match=match):
        specimen(**args)


def test_degenerate_crack_is_refused():
    with pytest.raises(InputError, match="must span a segment"):
        Crack((0.0, 0.0), (0.0, 0.0))
    with pytest.raises(InputError, match="must span a rectangle"):
        Crack((0.0, 0.0, 0.0), ((1.0, 0.0, 0.0), (2.0, 0.0, 0.0)))


def test_wrong_types_are_refused():
    with pytest.raises(TypeError, match="rve Material or an rve scene"):
        specimen("steel", "hex", (10 * A, 10 * A), A)
    with pytest.raises(TypeError, match=r"holes\[0\]"):
        specimen(MAT, "hex", (10 * A, 10 * A), A, holes=[Crack((0, 0), (1, 0))])
    with pytest.raises(TypeError, match="Box or Ball"):
        lattice.specimen.select(specimen(MAT, "hex", (10 * A, 10 * A), A).model, (0, 1))

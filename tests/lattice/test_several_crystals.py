"""Polycrystals of several crystals (one per phase) on rotated lattices, in 3D and in 2D.

Independent routes: the exact laminate stiffness (``rve.estimates.laminate_exact``, a closed
form) of two different cubic crystals, which the rotated-lattice build must approach at first
order in 1 / (cells per layer), inside the Voigt/Reuss bounds of the scene; and a one-grain image
of either phase, which must give that crystal's single-crystal C rotated by hand-built Bunge
matrices. The grains of the laminates are unrotated, so both grains' lattices share their sites
(no overlap, no gap) and the only error left is the boundary's, which is of first order.
"""

from __future__ import annotations

import numpy as np
import pytest

import lattice
import rve
import solvers
from rve.errors import InputError
from rve.labels import polycrystal_from_labels
from tests.rve.test_labels import rotated_by_hand  # the rotation written out by hand

CU, AL = rve.material("Cu"), rve.material("Al")


def laminate(dim, cells_per_layer, width):
    """Cu | Al layers normal to the last axis, one voxel each, ``width`` x ... x 2 k lattice cells of a = 1 m."""
    shape = (1,) * (dim - 1) + (2,)
    angles = np.zeros((2, 3)) if dim == 3 else np.zeros(2)
    return polycrystal_from_labels(np.array([0, 1]).reshape(shape), angles, [CU, AL], phases=[0, 1],
                                   voxel_size=[float(width)] * (dim - 1) + [float(cells_per_layer)])


def exact(dim):
    Cs = [m.stiffness_for(dim, "strain") for m in (CU, AL)]
    return rve.estimates.laminate_exact(Cs, [0.5, 0.5], normal=dim - 1)


def assert_inside_bounds(scene, h):
    b = rve.bounds(scene)
    for key in ("K", "G"):
        assert b[f"{key}_reuss"] <= getattr(h, key) <= b[f"{key}_voigt"], key


@pytest.mark.parametrize(("dim", "structure", "width", "layers"), [
    pytest.param(3, "bcc", 5, (4, 8), marks=pytest.mark.slow),
    (2, "square", 8, (8, 16)),
])
def test_two_crystal_laminate_on_rotated_lattices_converges_at_first_order_to_the_exact_C(dim, structure, width,
                                                                                           layers):
    C_ex = exact(dim)
    err, C = {}, {}
    for k in layers:
        p = laminate(dim, k, width)
        assert p.crystal is None  # several crystals
        m = lattice.discretize(p, structure, width, boundaries={"lattice": "rotated"})
        assert m.report.compensation == "none" and m.report.removed_overlaps == 0
        assert m.n_particles == 2 * k * width ** (dim - 1) * (2 if structure == "bcc" else 1)  # every site, once
        h = solvers.homogenize(m)
        assert_inside_bounds(p, h)
        C[k], err[k] = h.C, np.abs(h.C - C_ex).max() / np.abs(C_ex).max()
    k1, k2 = layers
    assert 1.8 < err[k1] / err[k2] < 2.2  # first order in 1 / cells per layer
    assert err[k2] < 5e-3
    richardson = np.abs(2 * C[k2] - C[k1] - C_ex).max() / np.abs(C_ex).max()
    assert richardson < 0.1 * err[k2]  # the first-order term is the error


@pytest.mark.parametrize(("phase", "mode"), [(0, "rotated"), (1, "global")])
def test_a_one_grain_image_of_either_phase_gives_that_crystal_rotated_in_3d(phase, mode):
    angles = np.array([[0.4, 0.9, 1.3], [2.1, 0.3, 0.7]])
    p = polycrystal_from_labels(np.full((3, 3, 3), phase), angles, [CU, AL], phases=[0, 1], voxel_size=1e-6)
    C_ref = rotated_by_hand((CU, AL)[phase].stiffness_for(3, "strain"), angles[phase])
    h = solvers.homogenize(lattice.discretize(p, "bcc", 5, boundaries={"lattice": mode}))
    assert np.abs(h.C - C_ref).max() <= 1e-9 * np.abs(C_ref).max()


@pytest.mark.parametrize("phase", [0, 1])
def test_a_one_grain_image_of_either_phase_gives_that_crystal_rotated_in_2d(phase):
    theta = np.array([0.35, 1.2])
    p = polycrystal_from_labels(np.full((3, 3), phase), theta, [CU, AL], phases=[0, 1], voxel_size=1e-6)
    C3 = rotated_by_hand((CU, AL)[phase].stiffness_for(3, "strain"), [theta[phase], 0.0, 0.0])
    C_ref = C3[np.ix_([0, 1, 5], [0, 1, 5])]  # plane strain of the crystal rotated about z
    h = solvers.homogenize(lattice.discretize(p, "square", 6))
    assert np.abs(h.C - C_ref).max() <= 1e-9 * np.abs(C_ref).max()


def test_each_grain_gets_its_own_crystal_springs_and_the_boundary_their_mean():
    p = laminate(2, 4, 4)
    m = lattice.discretize(p, "square", 4)
    bps = [lattice.calibrate(c, "square", spacing=1.0) for c in (CU, AL)]
    gi, gj = m.phase[m.bonds[:, 0]], m.phase[m.bonds[:, 1]]
    groups = m.group
    for g in (0, 1):
        inside = (gi == g) & (gj == g)
        assert np.allclose(m.k[inside], bps[g].k[groups[inside]], rtol=1e-12, atol=0)
    cross = gi != gj
    assert cross.any()
    assert np.allclose(m.k[cross], 0.5 * (bps[0].k[groups[cross]] + bps[1].k[groups[cross]]), rtol=1e-12, atol=0)
    assert set(m.report.schemes) == {bps[0].scheme, bps[1].scheme}


@pytest.mark.parametrize("compensation", ["balance", "affine", "energy"])
def test_balancing_several_crystals_is_refused_before_the_build(compensation):
    with pytest.raises(InputError, match="compensation='auto' or 'none'"):
        lattice.discretize(laminate(2, 4, 4), "square", 4, boundaries={"compensation": compensation})

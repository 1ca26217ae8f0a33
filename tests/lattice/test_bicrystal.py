"""Periodic Cu bicrystals against the exact laminate of their two rotated crystals (issue 12).

Two seeds on the z axis, (1/2, 1/2, 1/4 + s) and (1/2, 1/2, 3/4 + s), give two slabs of equal
thickness with planar boundaries at z = s and z = 1/2 + s: a periodic laminate whose exact
stiffness is ``rve.estimates.laminate_exact`` of the two rotated crystals (normal 2). The
orientations are rotations by T = atan(3/4) = 36.87 deg (cos T = 4/5, sin T = 3/5) about a cube
axis, so a box of 5k cells is a period of every grain's lattice: each grain alone is the perfect
crystal (no seam), and the only defects of the model are the two grain boundaries. The shift is
s = 0.13 a (a = 1 / cells; no lattice plane of the unrotated grain on a boundary), and the cells
are multiples of 10, so both planes cut both lattices at the same place in lattice units at every
resolution: the models at 10, 20, 30 cells have the same boundary structure, in slabs 5, 10, 15
cells thick, and the boundary error must fall exactly as 1 / cells (a fixed excess compliance
per boundary area over a slab thickness that grows). Cases (misorientation angle and axis;
boundary inclination):

* ``tilt36.87``: grains 0 and T about x: 36.87 deg [100], asymmetric tilt (plane (001) of grain 1).
* ``twist36.87``: grains 0 and T about z: the same misorientation (36.87 deg about a cube axis),
  the other inclination (the axis along the boundary normal: a twist boundary, (001) on both sides).
* ``tilt73.74``: grains -T and +T about x: 73.74 deg [100] (16.26 deg with the cubic symmetry),
  the symmetric tilt.
* ``mixed``: grains T about z and T about x: 51.68 deg about a general axis.
"""

import warnings

import numpy as np
import pytest

import lattice
import solvers
from rve.estimates import laminate_exact
from rve.polycrystal import polycrystal
from rve.tensors import rotate_stiffness
from solvers.grain_preconditioner import GrainAMGPreconditioner
from tests.conftest import METALS, discretize_rotated

CU = METALS["Cu"]
T = float(np.arctan2(3.0, 4.0))
SHIFT = 0.13  # boundary planes at z = SHIFT a and 1/2 + SHIFT a
CASES = {
    "tilt36.87": [(0.0, 0.0, 0.0), (0.0, T, 0.0)],
    "twist36.87": [(0.0, 0.0, 0.0), (T, 0.0, 0.0)],
    "tilt73.74": [(0.0, -T, 0.0), (0.0, T, 0.0)],
    "mixed": [(T, 0.0, 0.0), (0.0, T, 0.0)],
}
#: Measured max |C - C_laminate| / max |C_laminate| [%] at 10 / 20 cells ('auto' = 'balance');
#: 30 cells: 1.54 / 1.20 / 2.13 / 1.43 % (error x cells 46 / 36 / 64 / 43 %, against 43 / 34 / 57 / 39
#: at 10 cells).
MEASURED = {"tilt36.87": (4.29, 2.27), "twist36.87": (3.39, 1.77), "tilt73.74": (5.72, 3.11), "mixed": (3.93, 2.09)}


#: In-plane cells of the convergence test's box: 5 cells are an in-plane period of both grains' lattices
#: (the construction above), so a column of THIN x THIN x cells cells is the full box's laminate per cell
#: and gives its C (the recorded MEASURED, which are the full box's, to their tolerance).
THIN = 5


def _bicrystal(case, cells, width=None):
    """The bicrystal at ``cells`` cells along z; ``width`` cells in x and y (default: the cube)."""
    s = SHIFT / cells
    w = 1.0 if width is None else width / cells
    seeds = np.array([[0.5 * w, 0.5 * w, 0.25 + s], [0.5 * w, 0.5 * w, 0.75 + s]])
    return polycrystal(2, CU, points=seeds, orientations=np.array(CASES[case]), box=(w, w, 1.0))


def _laminate(p):
    return laminate_exact([rotate_stiffness(CU.stiffness, R) for R in p.rotations], [0.5, 0.5], normal=2)


def _C(m, direct=False):
    if direct:
        return solvers.homogenize(m, method="direct").C
    return solvers.homogenize(m, method="cg", preconditioner=GrainAMGPreconditioner(m), rtol=1e-9).C


def _build(p, cells, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("error", lattice.gb_balance.BoundaryBalanceWarning)  # every case balances
        return discretize_rotated(p, "bcc", cells, **kw)


@pytest.mark.parametrize("angles", sorted({a for v in CASES.values() for a in v if a != (0.0, 0.0, 0.0)}))
def test_each_grain_alone_is_the_perfect_periodic_crystal(angles):
    """The construction: with these rotations a box of 5 cells is a lattice period (no seam)."""
    p = polycrystal(1, CU, orientations=np.array([angles]))
    m = _build(p, 5)
    assert m.info["irregular_particles"] == 0 and m.n_particles == 2 * 5**3
    C = _C(m, direct=True)
    C0 = rotate_stiffness(CU.stiffness, p.rotations[0])
    assert np.abs(C - C0).max() < 1e-9 * np.abs(C0).max()


@pytest.mark.slow
def test_bicrystal_is_two_slabs_with_planar_boundaries():
    p = _bicrystal("mixed", 10)
    m = _build(p, 10)
    z = (m.positions[:, 2] - SHIFT / 10) % 1.0
    assert np.array_equal(m.phase, (z >= 0.5).astype(m.phase.dtype))  # grain 0 below z = 1/2 + s
    cross = m.phase[m.bonds[:, 0]] != m.phase[m.bonds[:, 1]]
    assert cross.any()
    # every boundary bond straddles one of the two planes
    zi = z[m.bonds[cross, 0]]
    near = np.minimum(np.minimum(zi, 1 - zi), np.abs(zi - 0.5))
    assert near.max() < 1.21 / 10  # within the bond cutoff (1.207 a) of a plane


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_bicrystal_converges_to_the_exact_laminate(case):
    """Same boundaries, slabs twice as thick (in a column of THIN cells): the error halves (measured ratio 0.52 to 0.54, the
    rest is the interaction of the two boundaries across a 5-cell slab; asserted in [0.45, 0.6]).
    The largest part is the shear on the boundary plane, C55: -10.7 / -15.9 / -8.6 / -11.1 % at
    10 cells. The raw boundaries ('none') are 3.7 to 19 % off at 10 cells."""
    err = []
    for cells in (10, 20):
        p = _bicrystal(case, cells, THIN)
        C_lam = _laminate(p)
        m = _build(p, THIN)  # THIN cells along x; a = 1 / cells
        assert m.info["gb_compensation"] == "balance"
        err.append(float(np.abs(_C(m, direct=True) - C_lam).max() / np.abs(C_lam).max()))
    print(f"{case}: max C error against the exact laminate at 10 / 20 cells: {100 * err[0]:.2f} / {100 * err[1]:.2f} %")
    assert np.allclose(100 * np.array(err), MEASURED[case], atol=0.05)  # deterministic: the recorded numbers
    assert 0.45 * err[0] < err[1] < 0.6 * err[0]
    assert err[1] < 0.032

"""The build pipeline: its named steps, the memory guard, options that apply, the typed report."""

import json
import math
import warnings

import numpy as np
import pytest

import lattice
import lattice.model
import lattice.one_lattice
import lattice.options
import lattice.report
import rve
from lattice import GrainBoundaries, estimate_memory
from lattice.graph import remove_floating
from lattice.interfaces import RULES
from lattice.memory import ModelTooLargeError
from lattice.one_lattice import lattice_plan
from lattice.steps import lattice_graph
from lattice.structures import get_structure
from tests.conftest import METALS, PLY, discretize_rotated, two_phase_labels

MATS = [rve.Isotropic(E=70e9, nu=0.3), rve.Isotropic(E=450e9, nu=0.17)]


# -- the memory guard (issue 9 defect 2) ------------------------------------------------------------


@pytest.mark.parametrize("cells", [2**21, 10**9])
@pytest.mark.parametrize("scene", ["spheres", "voxels", "homogeneous"])
def test_absurd_resolutions_are_refused_by_the_memory_guard(scene, cells):
    sc = {"spheres": lambda: rve.spheres(0.2, n=4, matrix=MATS[0], inclusion=MATS[1], seed=0),
          "voxels": lambda: rve.voxels(two_phase_labels((4, 4, 4)), MATS),
          "homogeneous": lambda: rve.homogeneous(MATS[0])}[scene]()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ModelTooLargeError, match="GiB"):
            lattice.discretize(sc, "bcc", cells=cells)


def test_memory_estimate_is_exact_integer_arithmetic():
    """No int64 overflow: the estimate of 2**21 cells per axis equals the formula in Python integers."""
    est = estimate_memory("bcc", (2**21,) * 3)
    n = 2 * (2**21) ** 3
    assert est["particles"] == n and est["bonds"] == 7 * n
    assert est["bytes"] > 2**63 and isinstance(est["bytes"], int)  # beyond int64
    small = estimate_memory("bcc", (16, 16, 16))
    assert small["particles"] == 8192 and 0 < small["bytes"] < 2**31


@pytest.mark.parametrize("bad, err", [(float("nan"), ValueError), (-1.0, ValueError), (0, ValueError),
                                      ("8GB", ValueError), (True, ValueError)])
def test_max_memory_must_be_a_positive_number(bad, err):
    with pytest.raises(err, match="`max_memory` must be None"):
        lattice.discretize(rve.homogeneous(MATS[0]), "bcc", cells=2, max_memory=bad)


def test_spheres_resolved_by_few_cells_warn():
    scene = rve.spheres(0.3, n=30, matrix=MATS[0], inclusion=MATS[1], seed=0)
    with pytest.warns(UserWarning, match=r"spans only 2\.\d lattice cells across \(cells = 8\)"):
        lattice.discretize(scene, "bcc", cells=8)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lattice.discretize(scene, "bcc", cells=16)  # 4.3 cells per diameter: no warning


# -- options that apply, and only those --------------------------------------------------------------------


def test_grain_boundary_options_validate_themselves():
    assert GrainBoundaries() == GrainBoundaries(1.2, "mean", "auto", None)
    with pytest.raises(ValueError, match="`compensation` must be one of"):
        GrainBoundaries(compensation="balanced")
    with pytest.raises(TypeError, match="`fill_gaps`"):
        GrainBoundaries(fill_gaps=1)
    with pytest.raises(ValueError, match="did you mean 'threshold'"):
        lattice.discretize(rve.polycrystal(2, METALS["Cu"], seed=0), "bcc", 6, boundaries={"treshold": 1.0})


def test_interface_rule_is_checked_and_refused_where_it_does_not_apply():
    lam = rve.laminate([(MATS[0], 0.5, 0.0), (MATS[1], 0.5, 0.0)])
    with pytest.raises(ValueError, match="`interface` must be one of 'series', 'particle', 'arithmetic', 'harmonic'"):
        lattice.discretize(lam, "bcc", 4, interface="geometric")
    with pytest.raises(ValueError, match="does not apply to a homogeneous scene"):
        lattice.discretize(rve.homogeneous(MATS[0]), "bcc", 2, interface="harmonic")
    assert tuple(RULES) == lattice.options.INTERFACE_RULES


# -- the steps ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("structure, shells", [("sc", 2), ("bcc", 2), ("fcc", 2), ("hex", 3), ("square", 2)])
def test_lattice_graph_step_builds_every_bond_once_with_consistent_shifts(structure, shells):
    st = get_structure(structure, shells)
    grid = np.full(st.dim, 5)
    g = lattice_graph(st, grid, spacing=0.1)
    n = g.n_particles
    assert n == 5**st.dim * st.n_basis and g.n_bonds == n * st.n_groups
    deg = np.bincount(np.r_[g.i, g.j], minlength=n)
    assert np.all(deg == st.vectors.shape[0])  # every site sees its full neighbourhood
    d = g.positions[g.j] + g.shifts * g.box - g.positions[g.i]
    np.testing.assert_allclose(d, g.vectors, atol=1e-12)
    pairs = {(min(a, b), max(a, b), tuple(s)) for a, b, s in zip(g.i, g.j, g.shifts * np.sign(g.j - g.i)[:, None])}
    assert len(pairs) == g.n_bonds  # no bond twice


def test_lattice_plan_depends_on_the_scene_type():
    st = get_structure("sc")
    cu = rve.homogeneous(METALS["Cu"], orientation=(0.1, 0.2, 0.3))
    p = lattice_plan(cu, st, 3)
    assert p.grid.tolist() == [3, 3, 3] and not p.hetero.any()
    np.testing.assert_allclose(p.rotation, cu.phases[0].rotation)
    lam = lattice_plan(rve.laminate([(PLY, 0.5, 0), (PLY, 0.5, 90)], normal="y"), st, 8)
    assert lam.grid.tolist() == [1, 8, 1] and lam.hetero.tolist() == [False, True, False]
    vox = lattice_plan(rve.voxels(np.zeros((4, 8, 2), int), [MATS[0]]), st, 4)
    assert vox.grid.tolist() == [4, 8, 2] and vox.hetero.all() and np.array_equal(vox.rotation, np.eye(3))


def test_keep_particles_keeps_every_per_bond_array_in_step():
    st = get_structure("bcc")
    g = lattice_graph(st, (3, 3, 3), 1.0)
    g.k = np.arange(g.n_bonds, dtype=float)
    drop = np.zeros(g.n_particles, dtype=bool)
    drop[[0, 7]] = True
    i0, j0, k0 = g.i.copy(), g.j.copy(), g.k.copy()
    g.keep_particles(~drop)
    kept = ~(drop[i0] | drop[j0])
    assert g.n_particles == 52 and g.n_bonds == kept.sum()
    np.testing.assert_array_equal(g.k, k0[kept])
    old = np.flatnonzero(~drop)  # new index -> old index
    np.testing.assert_array_equal(old[g.i], i0[kept])
    np.testing.assert_array_equal(old[g.j], j0[kept])
    assert g.site.tolist() == old.tolist()


def test_connectivity_step_removes_an_island_and_says_so():
    st = get_structure("sc", 1)
    g = lattice_graph(st, (6, 6, 6), 1.0)
    inside = np.all((g.positions > 0.9) & (g.positions < 3.1), axis=1)  # a 3 x 3 x 3 island
    g.keep_bonds(inside[g.i] == inside[g.j])
    with pytest.warns(UserWarning, match="removed 27 particle"):
        comp, pinned = remove_floating(g, stacklevel=2)
    assert g.n_particles == 6**3 - 27 and g.counts["removed_floating"] == 27 and comp.max() == 0
    assert pinned.tolist() == [0]


def test_interface_bonds_are_marked_and_get_the_rule():
    """Arithmetic rule on a two-phase laminate: bonds across the ply boundary have the mean spring
    of the two phases; bulk bonds keep their phase's spring."""
    lam = rve.laminate([(MATS[0], 0.5, 0.0), (MATS[1], 0.5, 0.0)])
    m = lattice.discretize(lam, "sc", 8, interface="arithmetic")
    k0 = lattice.calibrate(MATS[0], "sc", spacing=m.spacing).k
    k1 = lattice.calibrate(MATS[1], "sc", spacing=m.spacing).k
    pi, pj = m.phase[m.bonds[:, 0]], m.phase[m.bonds[:, 1]]
    iface = m.kind == lattice.model.BOND_INTERFACE
    assert np.array_equal(iface, pi != pj) and iface.any()
    np.testing.assert_allclose(m.k[iface], 0.5 * (k0 + k1)[m.group[iface]], rtol=1e-13)
    np.testing.assert_allclose(m.k[~iface & (pi == 0)], k0[m.group[~iface & (pi == 0)]], rtol=1e-13)
    assert m.info["interface_bonds"] == iface.sum() and m.report.interface.rule == "arithmetic"
    assert lattice.discretize(rve.homogeneous(MATS[0]), "sc", 2).report.interface is None  # no phases meet


def test_end_groups_follow_each_ply_frame():
    m = lattice.discretize(rve.laminate([(PLY, 0.5, 0), (PLY, 0.5, 90)]), "sc", cells=4)
    st = get_structure("sc")
    x = st.vectors[st.half][m.group]  # lattice-frame bond directions
    ply = m.phase[m.bonds[:, 0]]
    same = m.phase[m.bonds[:, 0]] == m.phase[m.bonds[:, 1]]
    along_x = (np.abs(x[:, 0]) == 1) & (x[:, 1] == 0) & (x[:, 2] == 0)
    sel = same & along_x
    # in the 90-degree ply a lattice x bond is a crystal y bond: group of (0, 1, 0)
    gy = st.group_of_directions(np.array([[0.0, 1.0, 0.0]]))[0]
    gx = st.group_of_directions(np.array([[1.0, 0.0, 0.0]]))[0]
    assert set(m.end_groups[sel & (ply == 0), 0]) == {gx} and set(m.end_groups[sel & (ply == 1), 0]) == {gy}


def test_report_is_typed_read_only_and_json_safe():
    comp = lattice.discretize(rve.spheres(0.2, n=4, matrix=MATS[0], inclusion=MATS[1], seed=0), "bcc", 12)
    poly = discretize_rotated(rve.polycrystal(3, METALS["Cu"], seed=1), "bcc", 6)
    for m in (comp, poly):
        assert m.report.particles == m.n_particles and m.report.bonds == m.n_bonds
        json.dumps(m.report.scalars())
        with pytest.raises(TypeError):
            m.info["particles"] = 0
    gb = poly.report
    assert isinstance(comp.report, lattice.report.LatticeReport) and isinstance(gb, lattice.report.RotatedGrainsReport)
    assert isinstance(comp.report, lattice.report.BuildReport) and isinstance(gb, lattice.report.BuildReport)
    assert comp.info["method"] == "lattice" and poly.info["method"] == "rotated grains"
    assert gb.gb_bonds == int((poly.kind == lattice.model.BOND_GRAIN_BOUNDARY).sum()) == poly.info["gb_bonds"]
    assert math.isclose(gb.gb_fraction, poly.info["gb_fraction"]) and gb.gb_mask.shape == (poly.n_particles,)
    assert np.array_equal(poly.kind == lattice.model.BOND_GRAIN_BOUNDARY,
                          poly.phase[poly.bonds[:, 0]] != poly.phase[poly.bonds[:, 1]])
    assert comp.embedding is not None and poly.embedding is None and comp.on_lattice and not poly.on_lattice


# -- a box that is not a whole number of cells (issue 18 defect 4) --------------------------------------------


def _spheres_2d(box=1.0):
    return rve.spheres(0.3, n=5, matrix=MATS[0], inclusion=MATS[1], seed=0, dim=2, mc_sweeps=20, box=box)


def test_a_scene_stretched_onto_whole_cells_warns_at_the_call_with_the_amount_and_the_remedy():
    """16 hex cells along x of a square box leave 9.24 cells along y; the model has 9, so the scene
    is squeezed by 2.57 % in y. The warning says so, points at this line, and offers cells and a box
    that fit."""
    with pytest.warns(lattice.BoxStretchWarning) as record:
        m = lattice.discretize(_spheres_2d(), "hex", 16)
    (w,) = [r for r in record if r.category is lattice.BoxStretchWarning]
    assert w.filename == __file__
    msg = str(w.message)
    assert "2.57 % shorter along y (9.24 cells in the scene, 9 in the model)" in msg
    assert "use cells=19 (0.28 %), or a box of 1 x 0.9743 m (whole cells)" in msg
    assert m.info["box_scale"][1] == pytest.approx(16 / (9 * math.sqrt(3)), rel=1e-12)
    assert m.volume == pytest.approx(9 * math.sqrt(3) / 16, rel=1e-12)  # per-volume results use the model box


@pytest.mark.parametrize("box, cells", [((1.0, 9 * math.sqrt(3) / 16), 16), (1.0, 26)])
def test_a_box_of_whole_cells_or_a_fitting_cells_value_does_not_warn(box, cells):
    with warnings.catch_warnings():
        warnings.simplefilter("error", lattice.BoxStretchWarning)
        m = lattice.discretize(_spheres_2d(box), "hex", cells)
    assert abs(m.info["box_scale"][1] - 1) <= lattice.one_lattice.MAX_BOX_STRETCH


def test_homogeneous_axes_are_not_stretched_geometry():
    """A homogeneous block or a laminate's in-plane axes have no geometry: no warning there."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", lattice.BoxStretchWarning)
        lattice.discretize(rve.homogeneous(MATS[0], dim=2), "hex", 4)
        lattice.discretize(rve.laminate([(MATS[0], 0.5, 0.0), (MATS[1], 0.5, 0.0)], box=(1.0, 1.3, 1.0)), "bcc", 4)

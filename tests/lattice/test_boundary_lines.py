"""The boundary-line energy correction of global-lattice polycrystals (``lattice.model.BoundaryLines``,
``solvers.homogenize``; issue 12).

References: the exact laminate of a bicrystal and its piecewise-affine field (the continuum energy
of the two crystals, computed here from the laminate's strains), uniform strains (no correction),
the continuum limit of 40-grain polycrystals (FFT-Galerkin, ``benchmarks/results``), the two
loadings of eq. 4.5.4 against the full C.
"""

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import lattice
import solvers
from lattice.energy import Evaluator, boundary_line_form
from lattice.model import BoundaryLines
from lattice.references import BoundsWarning
from lattice.state import BondState
from rve.estimates import laminate_exact
from rve.polycrystal import polycrystal
from rve.tensors import rotate_stiffness, strain_tensor_from_voigt, tensor_from_voigt
from tests.conftest import METALS
from tests.lattice.test_global_grains import EXACT, THIN, _bicrystal

LIMITS = json.loads((Path(__file__).parents[2] / "benchmarks/results/polycrystal_continuum.json").read_text())["limits"]


def _global(scene, cells, **opts):
    with warnings.catch_warnings():
        warnings.simplefilter("error", lattice.BoundaryBalanceWarning)
        return lattice.discretize(scene, "bcc", cells, boundaries={"lattice": "global", **opts})


def _laminate_fields(model, scene, cells, stiffnesses, eps0=1e-3):
    """Fluctuations (6, n, 3) of the exact laminate field of the bicrystal of ``_bicrystal`` for the
    six unit strains: affine in each slab, strain jump sym(a x n) with traction continuity."""
    H = model.cell[2, 2]
    z0, z1 = 0.13 / cells * H, (0.5 + 0.13 / cells) * H
    z = (model.positions[:, 2] - z0) % H
    in_a = z < z1 - z0
    CA, CB = (tensor_from_voigt(C) for C in stiffnesses)
    n = np.array([0.0, 0.0, 1.0])
    mean = 0.5 * (CA + CB)
    M = np.einsum("ijkl,l,j->ik", mean, n, n)  # (wB CA + wA CB) : sym(a x n) . n = M a
    out = []
    for c in range(6):
        e = np.zeros(6)
        e[c] = eps0
        a = np.linalg.solve(M, np.einsum("ijkl,kl,j->i", CA - CB, strain_tensor_from_voigt(e), n))
        g = np.where(in_a, -0.5 * z, -0.25 * H + 0.5 * (z - 0.5 * H))  # slope -wB in A, +wA in B
        out.append(g[:, None] * a[None, :])
    return np.array(out), np.eye(6) * eps0


def _stiffness_of(model, dl, Q, eps0=1e-3):
    """C of the fields with half elongations dl (energy polarization), plus the correction Q."""
    ev = Evaluator(model)
    V = model.volume
    U = ev.energy_of(dl)
    C = np.diag(2 * U)
    for a in range(6):
        for b in range(a + 1, 6):
            C[a, b] = C[b, a] = ev.energy_of((dl[a] + dl[b])[None])[0] - U[a] - U[b]
    C = C / (V * eps0**2)
    return C, C + 2 * Q / (V * eps0**2)


@pytest.mark.slow
@pytest.mark.parametrize("name,case", [("Cu", "tilt36.87"), ("Fe", "general")])
def test_the_exact_laminate_field_gets_the_continuum_energy(name, case):
    """The field of the exact laminate, put on the lattice: its lattice energy misses the energy of
    the bonds that cross the boundaries (one spring under the mean strain of two crystals); with the
    boundary lines it is the continuum energy up to the volumetric sums of the boundary particles.
    Measured at 16 cells (no balance, so the boundary springs are the length-weighted means the
    correction is derived for): Cu tilt 0.52 % -> 0.035 %, Fe general see the assertion."""
    cells = 16
    p = _bicrystal(name, case, cells)
    Cs = [rotate_stiffness(METALS[name].stiffness, R) for R in p.rotations]
    C_lam = laminate_exact(Cs, [0.5, 0.5], normal=2)
    m = _global(p, THIN, compensation="none")  # a column of THIN x THIN x cells cells (the laminate's period)
    u, e = _laminate_fields(m, p, cells, Cs)
    dl = Evaluator(m).half_elongations(u, e)
    C_lat, C_corr = _stiffness_of(m, dl, boundary_line_form(m, dl))
    err_lat, err_corr = (float(np.abs(C - C_lam).max() / np.abs(C_lam).max()) for C in (C_lat, C_corr))
    print(f"{name} {case}: lattice energy of the laminate field {100 * err_lat:.3f} %, corrected {100 * err_corr:.3f} %")
    assert err_lat > 0.002
    assert err_corr < err_lat / 5 and err_corr < 4e-4


@pytest.mark.slow
def test_uniform_strains_get_no_correction():
    m = _global(polycrystal(8, METALS["Cu"], seed=1, hard_core=0.3), 8)
    ev = Evaluator(m)
    dl = ev.half_elongations(np.zeros((6, m.n_particles, 3)), np.eye(6) * 1e-3)
    Q = boundary_line_form(m, dl)
    assert m.boundary_lines.n_lines > 0
    assert np.abs(Q).max() < 1e-12 * ev.energy_of(dl).max()


@pytest.fixture(scope="module")
def fe8():
    """The 8-grain Fe model the two tests below read (neither changes it)."""
    return _global(polycrystal(8, METALS["Fe"], seed=1, hard_core=0.3), 8)


@pytest.mark.slow
def test_homogenize_reports_the_correction_and_leaves_it_out_on_request(fe8):
    m = fe8
    h = solvers.homogenize(m, **EXACT)
    h0 = solvers.homogenize(m, **EXACT, boundary_correction=False)
    assert np.allclose(h.C_lattice, h0.C, rtol=0, atol=1e-9 * np.abs(h0.C).max())
    assert np.allclose(h0.C_lattice, h0.C) and "boundary_correction" not in h0.info
    assert h.info["boundary_lines"] == m.boundary_lines.n_lines
    rel = np.abs(h.C - h.C_lattice).max() / np.abs(h.C_lattice).max()
    assert h.info["boundary_correction"] == pytest.approx(rel, rel=1e-12) and rel > 1e-3
    assert np.allclose(h.C, h.C.T, rtol=0, atol=1e-12 * np.abs(h.C).max())
    assert h.info["G_lattice"] == pytest.approx(h0.G, rel=1e-9) and h.info["K_lattice"] == pytest.approx(h0.K, rel=1e-9)
    # no correction under a uniform strain: the hydrostatic field is affine up to the balance's tolerance
    assert h.K == pytest.approx(h0.K, rel=1e-6)
    assert h.info["virial_mismatch"] < 1e-6  # the virial route is compared with the lattice's own C
    # the two loadings of eq. 4.5.4 see the same correction as the full C
    kg = solvers.homogenize(m, only="KG", **EXACT)
    e1, e2 = np.array([1.0, 1, 1, 0, 0, 0]), np.array([-1.0, 1, 1, 0, 0, 0])
    assert kg.K == pytest.approx(e1 @ h.C @ e1 / 9, rel=1e-8)
    assert kg.G == pytest.approx((9 * e2 @ h.C @ e2 - e1 @ h.C @ e1) / 48, rel=1e-8)
    assert kg.info["G_lattice"] == pytest.approx((9 * e2 @ h0.C @ e2 - e1 @ h0.C @ e1) / 48, rel=1e-8)


@pytest.mark.slow
def test_broken_bonds_drop_their_lines(fe8):
    m = fe8
    lines = m.boundary_lines.bonds
    cut = np.unique(lines[:5].ravel())
    bonds = BondState.intact_all(m).with_broken(cut)
    h = solvers.homogenize(m, **EXACT, bonds=bonds)
    expected = int(np.sum(~np.isin(lines, cut).any(axis=1)))
    assert expected < m.boundary_lines.n_lines
    dl = Evaluator(m, bonds).half_elongations(np.zeros((1, m.n_particles, 3)), np.eye(6)[:1] * 1e-3)
    assert boundary_line_form(m, dl, bonds).shape == (1, 1) and h.C is not None


@pytest.mark.slow
def test_isotropic_grains_and_one_grain_need_no_correction():
    p1 = polycrystal(1, METALS["Cu"], orientations=np.array([[0.3, 0.9, 1.7]]))
    assert _global(p1, 6).boundary_lines.n_lines == 0
    from rve.materials import Isotropic

    iso = polycrystal(6, Isotropic(200e9, 0.3), seed=2)
    m = _global(iso, 8)
    h = solvers.homogenize(m, **EXACT)
    assert np.abs(m.boundary_lines.c).max() < 1e-9 * np.abs(m.k).max()
    assert np.abs(h.C - h.C_lattice).max() < 1e-9 * np.abs(h.C).max()


@pytest.mark.slow
@pytest.mark.parametrize("name,structure,cells,corrected,uncorrected", [
    ("Cu", "bcc", 16, 0.719, 2.215), ("Fe", "bcc", 16, 0.534, 1.425),
    pytest.param("Cu", "bcc", 20, 0.311, 1.774, marks=pytest.mark.slow),  # 24 cells: 0.123 / 1.483
    pytest.param("Cu", "fcc", 16, 0.143, 1.585, marks=pytest.mark.slow),
])
def test_polycrystal_g_against_the_continuum_limit(name, structure, cells, corrected, uncorrected):
    """40 grains (the benchmark's seed 0) against the continuum limit of the same grains: measured
    G errors [%] with and without the correction (BENCHMARKS.md "Global lattice": 32 bcc cells Cu
    -0.05 %, Fe +0.00 %). K stays exact. Built with the defaults, which are the global lattice for a
    3D cubic polycrystal, and inside its bounds with no warning (issue 18: Fe had G below the HS
    lower bound up to 48 cells on rotated lattices; tests/lattice/test_references.py has that
    side)."""
    scene = polycrystal(40, METALS[name], seed=0, hard_core=0.3)
    with warnings.catch_warnings():
        warnings.simplefilter("error", lattice.BoundaryBalanceWarning)
        warnings.simplefilter("error", BoundsWarning)
        model = lattice.discretize(scene, structure, cells)
        assert model.boundary_lines is not None  # the default: one global lattice
        h = solvers.homogenize(model, rtol=1e-8)
    assert h.info["bounds_violation"] == ""
    ref = LIMITS[f"{name}/0"]
    dG, dG0 = (100 * (G / (1e9 * ref["G"]) - 1) for G in (h.G, h.info["G_lattice"]))
    print(f"{name} {structure} {cells}: G {dG:+.3f} % (uncorrected {dG0:+.3f} %)")
    assert (dG, dG0) == pytest.approx((corrected, uncorrected), abs=5e-3)
    assert abs(dG) < abs(dG0) / 2
    assert h.K / (1e9 * ref["K"]) - 1 == pytest.approx(0, abs=2e-5)


@pytest.mark.slow
def test_the_command_line_says_the_correction_and_records_it(tmp_path, capsys):
    from studies.cli import main

    out = tmp_path / "r.json"
    assert main(["homogenize", "examples/polycrystal_global.toml", "--cells", "8", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "with the boundary-line correction" in text and "the lattice energy alone gives" in text
    rec = json.loads(out.read_text())
    assert 0 < rec["solver"]["boundary_correction"] < 0.05


@settings(max_examples=40, deadline=None)
@given(n=st.integers(0, 6), extra=st.integers(-1, 1), cols=st.sampled_from([2, 3, 4]))
def test_boundary_lines_refuse_inconsistent_arrays(n, extra, cols):
    bonds = np.zeros((n, cols), dtype=np.int64)
    c, q = np.zeros(n), np.zeros(max(n + extra, 0))
    if cols == 3 and len(q) == n:
        assert BoundaryLines(bonds, c, q).n_lines == n
    else:
        with pytest.raises(ValueError, match="must have shape"):
            BoundaryLines(bonds, c, q)


def test_a_model_refuses_lines_that_name_missing_bonds():
    import dataclasses

    m = _global(polycrystal(4, METALS["Fe"], seed=1), 6)
    bad = BoundaryLines(np.array([[0, 1, m.n_bonds]]), np.zeros(1), np.zeros(1))
    with pytest.raises(ValueError, match="boundary_lines.bonds"):
        dataclasses.replace(m, boundary_lines=bad)

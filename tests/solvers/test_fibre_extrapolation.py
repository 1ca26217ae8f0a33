"""Aligned fibres through ``solvers.homogenize_extrapolated``: the first-order limit of two
resolutions is transversely isotropic, within 2 % of Mori-Tanaka at phi = 0.05 and inside the
Hashin-Shtrikman-Willis bounds at phi = 0.2, where the finer run alone is below the lower one; and
the limit gets the bound check each run gets.

Aligned prolate spheroids of aspect 5 (``composite_matrix`` / ``composite_particle``), bcc, the
default 'series' rule, full C. The measured values in the docstrings are from
``python benchmarks/bench_fibre_extrapolation.py --cells 12 16 24 32`` (seeds 0, 1, 2; BENCHMARKS.md
"Ellipsoid and fibre composites"). The references are independent of the lattice: Mori-Tanaka with
the spheroid's Eshelby tensor (``rve.estimates.mori_tanaka``, = the lower HS-Willis bound of
``rve.bounds``, tested in tests/rve/test_ellipsoid_bounds_tensor.py), and the quadratic-form order
computed here from the eigenvalues of the Mandel form, not by the library's check.
"""

import math
import warnings

import numpy as np
import pytest

import lattice
import rve
import solvers
from lattice.references import BoundsWarning
from rve.estimates import mori_tanaka
from rve.estimates import transversely_isotropic_constants as ti
from solvers.extrapolate import extrapolate

MATRIX = rve.material("composite_matrix")
FIBRE = rve.material("composite_particle")
KEYS = ("C11", "C12", "C13", "C33", "C44")
#: TI residual about the fibre axis (Frobenius norm of C minus its average over rotations about z,
#: over |C|, Mandel) allowed for the limit. Measured: 0.0025-0.0050 (phi 0.05, 12 -> 16 cells) and
#: 0.0039-0.0052 (phi 0.2, 16 -> 24), seeds 0-2; the single runs 0.0007-0.0055 (20 and 100 fibres
#: are isotropic in the transverse plane only up to their number). 1.5 times the largest; a third of
#: the residual of exactly-TI Mori-Tanaka about a transverse axis at phi 0.05 (0.0245), a tenth at 0.2 (0.080).
TI_TOL = 0.0075
#: The limit's residual about a transverse axis (x) against Mori-Tanaka's, relative: measured +5 to
#: +11 % (phi 0.05) and -4 to +4 % (phi 0.2).
ANISOTROPY_RTOL = 0.15
#: How far the limit may fail C >= C_lower, C_upper >= C as quadratic forms, relative to the bound:
#: the library's HS tolerance (lattice.references.HS_RTOL). Measured at phi 0.2, 16 -> 24: C - C_lower
#: has smallest eigenvalue +0.26, +0.02, +0.15 % of |C_lower| (inside for all three seeds); the same
#: margin from the other pairs (12 -> 24, 12 -> 32, 16 -> 32, 24 -> 32) scatters by 0.14-0.29 % per
#: seed (seed 2: -0.03 to +0.27 %), so the limit is known to about that, above this tolerance.
QF_TOL = 1e-3


def _scene(phi: float, seed: int):
    n = {0.05: 20, 0.2: 100}[phi]
    return rve.ellipsoids(phi, n, 5.0, matrix=MATRIX, inclusion=FIBRE, orientation="aligned", seed=seed)


def _mandel(C):
    w = np.array([1.0, 1.0, 1.0, math.sqrt(2), math.sqrt(2), math.sqrt(2)])
    return C * np.outer(w, w)


def _below(C, C_ref) -> float:
    """How far ``C >= C_ref`` fails as a quadratic form: -lambda_min(C - C_ref) / |C_ref| (Mandel)."""
    D = _mandel(np.asarray(C) - C_ref)
    return float(-np.linalg.eigvalsh(0.5 * (D + D.T)).min() / np.linalg.norm(_mandel(C_ref), 2))


def _extrapolated(s, coarse: int, cells: int):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BoundsWarning)  # each run is below the lower bound (asserted below)
        return solvers.homogenize_extrapolated(s, "bcc", cells=cells, coarse=coarse)


def _assert_transversely_isotropic(C, mt) -> None:
    res_z, res_x, mt_x = ti(C)["residual"], ti(C, axis=0)["residual"], ti(mt, axis=0)["residual"]
    print(f"TI residual about z {res_z:.4f} (tolerance {TI_TOL}); about x {res_x:.4f}, Mori-Tanaka's {mt_x:.4f}")
    assert res_z < TI_TOL
    assert abs(res_x / mt_x - 1) < ANISOTROPY_RTOL


def test_the_limit_is_checked_against_the_scene_bounds_like_each_run():
    """phi 0.05, 8 -> 12 cells (seconds): both runs are below the HS-Willis lower bound (by 2.0 and
    1.2 % as quadratic forms) and warn, their limit is inside and does not; the same run twice (a
    no-op extrapolation) is flagged as the run itself is, so the check is made on the limit's C."""
    s = _scene(0.05, 0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        x = solvers.homogenize_extrapolated(s, "bcc", cells=12, coarse=8)
    texts = [str(w.message) for w in caught if issubclass(w.category, BoundsWarning)]
    assert len(texts) == 2 and all(t.startswith("outside the bounds") for t in texts)
    assert x.fine.info["bounds"].violations and x.coarse.info["bounds"].violations
    assert x.bounds is not None and x.bounds.inside and "C (HS quadratic form)" in x.bounds.checked
    print(f"limit: C - C_lower min eigenvalue {-100 * _below(x.C, rve.bounds(s)['C_hs_lower']):+.3f} %")
    model = lattice.discretize(s, "bcc", 12)
    with pytest.warns(BoundsWarning, match="the first-order limit of 8 and 12 cells is outside the bounds"):
        same = extrapolate(x.fine, x.fine, 8, 12, model=model)
    np.testing.assert_allclose(same.C, x.fine.C, rtol=0, atol=1e-12 * np.abs(x.fine.C).max())
    assert [(v.quantity, v.bound) for v in same.bounds.violations] == \
        [(v.quantity, v.bound) for v in x.fine.info["bounds"].violations]
    assert extrapolate(x.coarse, x.fine, 8, 12).bounds is None  # no model: not checked


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_dilute_fibres_limit_is_within_2_percent_of_mori_tanaka(seed):
    """phi = 0.05 (20 fibres), 12 -> 16 cells: the five TI constants of the limit within 2 % of MT
    (measured: within 0.60 %, seeds 0-2), the limit TI; the 16-cell run alone is below MT in C33
    (measured -1.37 to -1.54 %) and fails C >= MT as a quadratic form (by 0.81-0.93 %). The cheapest
    pair whose neighbours agree (12 -> 24, 16 -> 24: within 0.56 %); of the cheaper ones 8 -> 12 and
    8 -> 16 hold too (within 1.45 %, 0.91 %) but 8 -> 10 and 10 -> 12 do not (C33 +5.2 %, -2.8 %):
    below 12 cells (fibres 1.2 cells thick) the error is not first order yet."""
    s = _scene(0.05, seed)
    mt = mori_tanaka(MATRIX.stiffness_for(3, "strain"), FIBRE.stiffness_for(3, "strain"), 0.05, 5.0)
    x = _extrapolated(s, 12, 16)
    lim, ref, fine = ti(x.C), ti(mt), ti(x.fine.C)
    dev = {k: lim[k] / ref[k] - 1 for k in KEYS}
    print(", ".join(f"{k} {100 * v:+.2f} %" for k, v in dev.items()))
    assert max(abs(v) for v in dev.values()) < 0.02
    _assert_transversely_isotropic(x.C, mt)
    assert fine["C33"] < ref["C33"] and _below(x.fine.C, mt) > QF_TOL  # why the limit is needed


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])  # seed 2 (inside by +0.15 %) measured, left out for time: 16 CPU-s
def test_fibres_at_phi_02_limit_is_inside_the_hs_willis_bounds(seed):
    """phi = 0.2 (100 fibres), 16 -> 24 cells: the limit inside [HS-Willis lower = MT, upper] as
    quadratic forms (QF_TOL), by the library's own check too, and TI; the 24-cell run alone is below
    the lower bound in C33 (measured 2.40-3.04 %) and as a quadratic form (1.72-2.13 %). The
    cheaper 12 -> 16 limit is not inside (0.37-0.94 % below as a quadratic form); 12 -> 24 is within
    QF_TOL (seed 2: 0.026 % below), 16 -> 24 strictly inside for seeds 0-2."""
    s = _scene(0.2, seed)
    b = rve.bounds(s)
    lo, up = b["C_hs_lower"], b["C_hs_upper"]
    x = _extrapolated(s, 16, 24)
    below, above = _below(x.C, lo), _below(-x.C, -up)  # -C >= -C_upper: C_upper - C >= 0
    print(f"limit: C - C_lower min eigenvalue {-100 * below:+.3f} %, C_upper - C {-100 * above:+.3f} %")
    assert below < QF_TOL and above < QF_TOL
    assert x.bounds.inside, x.bounds.text()
    _assert_transversely_isotropic(x.C, lo)
    assert x.fine.C[2, 2] < lo[2, 2] and _below(x.fine.C, lo) > QF_TOL  # why the limit is needed
    assert not x.fine.info["bounds"].inside

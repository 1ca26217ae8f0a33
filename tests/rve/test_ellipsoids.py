"""Ellipsoid and capped-cylinder inclusions: contact kernels, packing, orientations, the scene.

Kernels are checked against loop-based twins that take other routes: the Perram-Wertheim
maximum on a dense grid, overlap as a convex program (``min_x max(q_A(x), q_B(x)) < 1``), the
segment distance by a grid search with local polish. Packings are checked for overlaps by those
twins, and the scene's phase map by a brute-force loop over every inclusion and image.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.optimize import minimize, minimize_scalar
from scipy.spatial.transform import Rotation

import rve
from rve import _ellipsoid_kernels as K
from rve import errors
from rve.ellipsoids import EllipsoidError, orientation_tensor, pack_ellipsoids, sample_axes, shape_volumes
from rve.packing import PackingError

MATRIX = rve.material("composite_matrix")
FIBRE = rve.material("composite_particle")


# -- loop-based twins ----------------------------------------------------------------------------


def _pw_reference(r, Ea, Eb):
    """Dense grid of lam, then a bounded scalar polish around the best grid point."""
    def f(t):
        return t * (1 - t) * r @ np.linalg.solve((1 - t) * Ea + t * Eb, r)

    lam = np.linspace(0.0, 1.0, 401)
    G = (1 - lam)[:, None, None] * Ea + lam[:, None, None] * Eb
    vals = lam * (1 - lam) * np.einsum("i,ni->n", r, np.linalg.solve(G, np.broadcast_to(r, (len(lam), 3))[..., None])[..., 0])
    k = int(np.argmax(vals))
    res = minimize_scalar(lambda t: -f(t), bounds=(lam[max(k - 1, 0)], lam[min(k + 1, 400)]), method="bounded",
                          options={"xatol": 1e-12})
    return max(vals[k], -res.fun)


def _overlap_by_convex_program(r, Ea, Eb):
    """min over x of max(q_A(x), q_B(x)) (q = quadratic forms of the two bodies), A at 0 and B at r."""
    Qa, Qb = np.linalg.inv(Ea), np.linalg.inv(Eb)
    res = minimize(lambda z: z[3], np.append(0.5 * r, 10.0), method="SLSQP", constraints=[
        {"type": "ineq", "fun": lambda z: z[3] - z[:3] @ Qa @ z[:3]},
        {"type": "ineq", "fun": lambda z: z[3] - (z[:3] - r) @ Qb @ (z[:3] - r)}],
        options={"ftol": 1e-12, "maxiter": 500})  # a convex program: the local minimum is global
    return res.fun < 1.0, res.fun


def _segment_reference(r, p, hp, q, hq):
    """Exhaustive cases of the convex quadratic |r + u q - t p|^2 on the box |t| <= hp, |u| <= hq:
    the interior stationary point (if inside) and the clamped minimum on each of the four edges."""
    def dist(t, u):
        return np.linalg.norm(r + u * q - t * p)

    cands = []
    A = np.array([[1.0, -p @ q], [-p @ q, 1.0]])
    if abs(np.linalg.det(A)) > 1e-12:
        t, u = np.linalg.solve(A, [p @ r, -q @ r])
        if abs(t) <= hp and abs(u) <= hq:
            cands.append(dist(t, u))
    for t in (-hp, hp):
        cands.append(dist(t, np.clip(-q @ (r - t * p), -hq, hq)))
    for u in (-hq, hq):
        cands.append(dist(np.clip(p @ (r + u * q), -hp, hp), u))
    return min(cands)


def _random_E(rng, axes):
    R = Rotation.random(random_state=rng).as_matrix()
    return R @ np.diag(np.asarray(axes) ** 2) @ R.T


# -- kernels -------------------------------------------------------------------------------------


def test_contact_function_of_spheres_and_aligned_spheroids():
    I3 = np.eye(3)
    for d in (0.5, 2.0, 3.7):
        assert K.pw_contact(np.array([d, 0, 0.0]), I3, I3, np.inf) == pytest.approx(d * d / 4, rel=1e-12)
    E = np.diag([1.0, 1.0, 25.0])  # prolate (1, 1, 5) along z
    assert K.pw_contact(np.array([0, 0, 10.0]), E, E, np.inf) == pytest.approx(1.0, rel=1e-12)  # tip to tip
    assert K.pw_contact(np.array([2.0, 0, 0]), E, E, np.inf) == pytest.approx(1.0, rel=1e-12)  # side by side


def test_contact_function_matches_dense_maximum_and_scales_with_size():
    rng = np.random.default_rng(3)
    for _ in range(20):
        Ea, Eb = _random_E(rng, rng.uniform(0.2, 2.0, 3)), _random_E(rng, rng.uniform(0.2, 2.0, 3))
        r = rng.normal(size=3) * 2
        F = K.pw_contact(r, Ea, Eb, np.inf)
        assert F == pytest.approx(_pw_reference(r, Ea, Eb), rel=1e-6)
        assert K.pw_contact(r, 4 * Ea, 4 * Eb, np.inf) == pytest.approx(F / 4, rel=1e-10)


def test_overlap_test_agrees_with_the_convex_program():
    rng = np.random.default_rng(7)
    checked = 0
    while checked < 15:
        Ea, Eb = _random_E(rng, rng.uniform(0.2, 1.5, 3)), _random_E(rng, rng.uniform(0.2, 1.5, 3))
        r = rng.normal(size=3) * 1.2
        overlap, value = _overlap_by_convex_program(r, Ea, Eb)
        if abs(value - 1.0) < 1e-3:
            continue  # too close to contact for the optimizer's tolerance
        early = K.pw_contact(r, Ea, Eb, 1.0)
        assert (early < 1.0) == overlap
        assert (K.pw_contact(r, Ea, Eb, np.inf) < 1.0) == overlap
        checked += 1


def test_segment_distance_matches_brute_force():
    rng = np.random.default_rng(11)
    for k in range(200):
        p, q = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
        if k == 0:
            q = p.copy()  # parallel segments
        r = rng.normal(size=3)
        hp, hq = rng.uniform(0.05, 2.0, 2)
        assert K.segment_distance(r, p, hp, q, hq) == pytest.approx(_segment_reference(r, p, hp, q, hq), abs=1e-12)


# -- orientations --------------------------------------------------------------------------------


@pytest.mark.parametrize("target", [np.eye(3) / 3, np.diag([0.7, 0.2, 0.1]), np.diag([0.5, 0.5, 0.0]),
                                    np.array([[0.4, 0.1, 0.0], [0.1, 0.3, 0.05], [0.0, 0.05, 0.3]])])
@pytest.mark.parametrize("n", [6, 50, 400])
def test_sampled_axes_have_the_target_orientation_tensor(target, n):
    p = sample_axes(n, target, np.random.default_rng(n))
    assert np.allclose(np.linalg.norm(p, axis=1), 1.0, atol=1e-14)
    assert np.abs(orientation_tensor(p) - target).max() < 1e-11


def test_sampled_axes_follow_the_angular_central_gaussian_shape():
    # beyond the second moment: a strongly aligned tensor puts most axes near its main direction
    p = sample_axes(2000, np.diag([0.02, 0.02, 0.96]), np.random.default_rng(0))
    assert np.mean(np.abs(p[:, 2]) > 0.9) > 0.8


# -- packing -------------------------------------------------------------------------------------


def _min_image(d, box):
    return d - box * np.round(d / box)


def _close_pairs(pk):
    pairs = []
    bound = pk.semi_axes.max(axis=1)
    for i in range(pk.n):
        r = _min_image(pk.centers - pk.centers[i], pk.box)
        for j in np.flatnonzero(np.linalg.norm(r, axis=1) < bound[i] + bound):
            if j > i:
                pairs.append((i, j, r[j]))
    return pairs


def _assert_no_overlap(pk):
    """Every pair whose bounding spheres meet, by the twins (a grid value >= 1 already proves it apart)."""
    lam = np.linspace(0.0, 1.0, 201)
    for i, j, r in _close_pairs(pk):
        Ri, Rj = pk.rotations[i], pk.rotations[j]
        if pk.shape == "ellipsoid":
            Ea = Ri @ np.diag(pk.semi_axes[i] ** 2) @ Ri.T
            Eb = Rj @ np.diag(pk.semi_axes[j] ** 2) @ Rj.T
            G = (1 - lam)[:, None, None] * Ea + lam[:, None, None] * Eb
            y = np.linalg.solve(G, np.broadcast_to(r, (len(lam), 3))[..., None])[..., 0]
            if np.max(lam * (1 - lam) * (y @ r)) < 1.0:
                assert _pw_reference(r, Ea, Eb) >= 1.0 - 1e-9, (i, j)
        else:
            ri, rj = pk.semi_axes[i, 0], pk.semi_axes[j, 0]
            d = _segment_reference(r, Ri[:, 2], pk.semi_axes[i, 2] - ri, Rj[:, 2], pk.semi_axes[j, 2] - rj)
            assert d >= ri + rj - 1e-7, (i, j)


@pytest.mark.parametrize("kw", [
    dict(aspect_ratio=4.0),
    dict(aspect_ratio=4.0, shape="cylinder"),
    pytest.param(dict(aspect_ratio=4.0, orientation="aligned"), marks=pytest.mark.slow),
    pytest.param(dict(aspect_ratio=0.3, orientation=np.diag([0.5, 0.5, 0.0])), marks=pytest.mark.slow),
    pytest.param(dict(semi_axes=(1.0, 2.0, 3.0), polydispersity=0.2), marks=pytest.mark.slow),
])
def test_packing_is_overlap_free_at_the_exact_fraction(kw):
    pk = pack_ellipsoids(0.25, 100, seed=2, **kw)
    assert pk.volume_fraction == pytest.approx(0.25, rel=1e-12)
    assert pk.info["min_contact"] >= 1.0
    _assert_no_overlap(pk)


def test_aligned_and_direction_orientations():
    pk = pack_ellipsoids(0.1, 30, 3.0, orientation="aligned", seed=0)
    assert np.allclose(pk.axes, [0, 0, 1])
    d = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    pk = pack_ellipsoids(0.1, 30, 3.0, orientation=d, seed=0)
    assert np.allclose(pk.axes, d)
    assert np.abs(pk.orientation_tensor - np.outer(d, d)).max() < 1e-14


def test_random_packing_reports_the_isotropic_tensor():
    pk = pack_ellipsoids(0.15, 80, 5.0, seed=4)
    assert np.abs(pk.orientation_tensor - np.eye(3) / 3).max() < 1e-11


def test_min_gap_of_cylinders_is_honoured():
    pk = pack_ellipsoids(0.2, 40, 3.0, shape="cylinder", min_gap=0.02, seed=1)
    r = pk.semi_axes[:, 0]
    h = pk.semi_axes[:, 2] - r
    for i in range(pk.n):
        for j in range(i + 1, pk.n):
            d = _min_image(pk.centers[j] - pk.centers[i], pk.box)
            dist = K.segment_distance(d, pk.axes[i], h[i], pk.axes[j], h[j])
            assert dist - r[i] - r[j] >= 0.02 * (1 - 1e-9)


def test_volumes():
    assert shape_volumes("ellipsoid", np.array([[1.0, 2.0, 3.0]]))[0] == pytest.approx(8 * np.pi)
    assert shape_volumes("cylinder", np.array([[1.0, 1.0, 3.0]]))[0] == pytest.approx(2 * np.pi * 2 + 4 * np.pi / 3)


def test_unreachable_target_raises_with_the_fraction_reached():
    with pytest.raises(PackingError, match="stalled at volume fraction") as info:
        pack_ellipsoids(0.6, 200, 4.0, seed=0, max_cycles=5)
    assert 0 < info.value.reached < 0.6
    assert isinstance(info.value, errors.GenerationError)


# -- the scene -----------------------------------------------------------------------------------


def _phase_reference(scene, pts):
    pk = scene.packing
    out = np.zeros(len(pts), dtype=int)
    for i in range(pk.n):
        d = _min_image(pts - pk.centers[i], pk.box) @ pk.rotations[i]
        if pk.shape == "ellipsoid":
            inside = np.sum((d / pk.semi_axes[i]) ** 2, axis=1) <= 1
        else:
            r, h = pk.semi_axes[i, 0], pk.semi_axes[i, 2] - pk.semi_axes[i, 0]
            t = np.clip(d[:, 2], -h, h)
            inside = d[:, 0] ** 2 + d[:, 1] ** 2 + (d[:, 2] - t) ** 2 <= r * r
        out[inside] = 1
    return out


@pytest.mark.parametrize("shape", ["ellipsoid", "cylinder"])
def test_phase_map_equals_brute_force_and_fraction(shape):
    s = rve.ellipsoids(0.15, 60, 4.0, matrix=MATRIX, inclusion=FIBRE, shape=shape, seed=5, box=(1.0, 1.2, 0.9))
    pts = np.random.default_rng(0).random((20000, 3)) * np.array([1.0, 1.2, 0.9]) * 1.5 - 0.2  # also outside the box
    ph = s.phase_at(pts)
    assert np.array_equal(ph, _phase_reference(s, pts))
    grid = s.voxelize(40)
    assert abs(grid.mean() - 0.15) < 0.01
    assert np.allclose(s.phase_fractions(), [0.85, 0.15], rtol=1e-12)


@pytest.mark.slow
def test_voids_scene_and_discretization():
    import lattice

    s = rve.ellipsoids(0.15, 40, 3.0, matrix=MATRIX, inclusion=None, orientation="aligned", seed=0)
    assert np.all(s.phase_at(s.packing.centers) == -1)
    assert s.phase_fractions()[1] == 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # 6 cells resolve nothing; this checks the phase assignment only
        m = lattice.discretize(rve.ellipsoids(0.15, 40, 3.0, matrix=MATRIX, inclusion=FIBRE, seed=0), "bcc", cells=6)
    assert set(np.unique(m.phase)) == {0, 1}


def test_scene_estimates_agree_with_the_estimate_functions():
    s = rve.ellipsoids(0.2, 100, 5.0, matrix=MATRIX, inclusion=FIBRE, orientation="aligned", seed=0)
    C = rve.estimates.mori_tanaka(MATRIX.stiffness_for(3, "strain"), FIBRE.stiffness_for(3, "strain"), 0.2, 5.0)
    assert np.abs(s.mori_tanaka() - C).max() < 1e-9 * C.max()
    hs = s.hashin_shtrikman()
    assert np.abs(hs["C_hs_lower"] - C).max() < 1e-9 * C.max()  # aligned: MT is the lower HS-Willis bound
    assert np.linalg.eigvalsh(hs["C_hs_upper"] - C).min() > 0
    b = rve.bounds(s)
    assert b["K_mt"] == pytest.approx(rve.tensors.bulk_shear_from_stiffness(C)[0], rel=1e-12)
    assert b["K_hs_lower"] <= b["K_mt"] <= b["K_hs_upper"]


# -- bad input -----------------------------------------------------------------------------------


@pytest.mark.parametrize("kw, match", [
    (dict(volume_fraction=0.8), "volume_fraction"),
    (dict(volume_fraction=0.0), "volume_fraction"),
    (dict(shape="cube"), "shape"),
    (dict(aspect_ratio=-1.0), "aspect_ratio"),
    (dict(aspect_ratio=0.5, shape="cylinder"), "aspect_ratio"),
    (dict(semi_axes=(1.0, 2.0, 3.0), aspect_ratio=2.0), "shape once"),
    (dict(semi_axes=(1.0, 2.0, 3.0), shape="cylinder", aspect_ratio=None), "semi_axes"),
    (dict(orientation="sideways"), "orientation"),
    (dict(orientation=np.eye(3)), "trace 1"),
    (dict(orientation=np.diag([1.2, -0.1, -0.1])), "positive semi-definite"),
    (dict(orientation=np.zeros(3)), "nonzero"),
    (dict(polydispersity=1.5), "polydispersity"),
    (dict(polydispersity=[1.0, 2.0]), "relative sizes"),
    (dict(min_gap=-0.1), "min_gap"),
    (dict(n=5), "n >="),
])
def test_bad_input_gives_one_clear_error(kw, match):
    args = dict(volume_fraction=0.2, n=100, aspect_ratio=3.0) | kw
    with pytest.raises(EllipsoidError, match=match) as info:
        pack_ellipsoids(args.pop("volume_fraction"), args.pop("n"), args.pop("aspect_ratio"), **args)
    assert isinstance(info.value, errors.InputError) and "\n" not in str(info.value)


def test_constructor_refusals():
    with pytest.raises(EllipsoidError, match="void matrix"):
        rve.ellipsoids(0.2, 60, matrix=None, inclusion=FIBRE)
    with pytest.raises(EllipsoidError, match="volume_fraction"):
        rve.ellipsoids(matrix=MATRIX, inclusion=FIBRE)
    pk = pack_ellipsoids(0.1, 20, 2.0)
    with pytest.raises(EllipsoidError, match="packing fixes"):
        rve.ellipsoids(0.1, 20, matrix=MATRIX, inclusion=FIBRE, packing=pk)
    with pytest.raises(TypeError, match="EllipsoidPacking"):
        rve.ellipsoids(matrix=MATRIX, inclusion=FIBRE, packing="file.npz")
    assert rve.ellipsoids(matrix=MATRIX, inclusion=FIBRE, packing=pk).n == 20

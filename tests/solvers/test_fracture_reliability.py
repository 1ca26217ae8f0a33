"""Reliability of the strength solver (issue 18): unit invariance, input checks, resumable limits, checkpoint files."""

import json
import warnings

import numpy as np
import pytest

import lattice
import rve
from lattice.failure import CriticalForce, CriticalStretch, FailureCriteria, TensileStrength, Weibull, bond_thresholds
from rve.composite import spheres
from rve.errors import InputError
from solvers import fracture, loading
from solvers.grain_preconditioner import GrainAMGPreconditioner
from solvers.preconditioners import FFTPreconditioner, JacobiPreconditioner

AL = rve.Isotropic(E=70e9, nu=0.3)
INCL = rve.Isotropic(E=450e9, nu=0.17)
STRETCH = FailureCriteria(CriticalStretch(1e-3))


def _homogeneous(mat=AL, structure="bcc", dim=3, cells=2):
    scene = rve.homogeneous(mat, dim=dim, box=1e-3)
    return scene, lattice.discretize(scene, structure, cells=cells)


@pytest.fixture(scope="module")
def bcc():
    return _homogeneous()


@pytest.fixture(scope="module")
def composite_2d():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        s = spheres(0.3, n=5, matrix=AL, inclusion=INCL, seed=4, dim=2, box=1e-3)
        m = lattice.discretize(s, "hex", cells=16)
    return s, m, FailureCriteria((CriticalStretch(4e-4), CriticalStretch(8e-4)), disorder=Weibull(5.0, seed=3))


# -- 1. stiff and nearly incompressible materials: the singularity test of the path system is unit-free --------------

@pytest.mark.parametrize("structure,dim", [("bcc", 3), ("hex", 2)])
@pytest.mark.parametrize("E,nu", [(700e9, 0.24), (70e9, 0.49), (70e9, 0.4999), (2e12, 0.3)])
@pytest.mark.parametrize("unit", [1.0, 1e-9, 1e3])
def test_first_break_is_sigma_t_in_any_unit_and_for_any_stiffness(structure, dim, E, nu, unit):
    # the same problem with stiffness and strength in Pa, GPa (x 1e-9) or mPa (x 1e3): the path system mixes
    # dimensionless strain rows with stress rows, whose condition number used to be judged in absolute terms
    scene, m = _homogeneous(rve.Isotropic(E * unit, nu), structure, dim)
    sigma_t = 1e-3 * E * unit
    r = fracture.run(m, FailureCriteria(TensileStrength(sigma_t)), loading.uniaxial_stress(np.eye(dim)[0], dim),
                     materials=scene, settings=fracture.FractureSettings(max_events=1))
    first = r.curve[r.curve.stage == "critical"].iloc[0]
    assert first.stress == pytest.approx(sigma_t, rel=1e-8)
    assert r.initial_stiffness > 0


@pytest.mark.parametrize("unit", [1e-12, 1e-9, 1.0, 1e9, 1e12, 1e15])
def test_path_direction_and_its_singularity_do_not_depend_on_the_unit(rng, unit):
    X = rng.standard_normal((6, 6))
    C = X @ X.T + 6 * np.eye(6)
    for p in (loading.uniaxial_stress([1, 2, 2]), loading.stress_path([1, 1, 0, 0, 0, 0]),
              loading.mixed({0: 1.0}, {k: 0.0 for k in range(1, 6)})):
        assert np.allclose(p.direction(unit * C), p.direction(C), rtol=1e-10, atol=0)
    q = {k: 0.3 * k for k in range(1, 6)}  # prescribed stresses in the unit of C
    a = loading.mixed({0: 1.0}, {k: v * unit for k, v in q.items()}).direction(unit * C)
    assert np.allclose(a, loading.mixed({0: 1.0}, q).direction(C), rtol=1e-10, atol=0)
    cut = np.diag([0.0, 1.0, 1.0, 1.0, 1.0, 1.0]) * unit
    pure = loading.mixed({}, {0: 1.0, 1: 0.0, 2: 0.0, 3: 0.0, 4: 0.0, 5: 0.0})
    assert pure.direction(cut) is None
    assert loading.uniaxial_stress([1, 0, 0]).direction(cut) is not None  # strain-controlled axis: opens at zero stress
    # a one-row stress block is judged against the caller's stiffness scale (that of the intact RVE)
    one = loading.mixed({k: 0.0 for k in range(5)} | {0: 1.0}, {5: 0.0})
    weak = np.diag([1.0, 1, 1, 1, 1, 1e-14]) * unit
    assert one.direction(weak) is not None and one.direction(weak, scale=unit) is None


# -- 2. load paths: NaN, inf, bools, strings, wrong dimensions and bad keys are refused, naming the argument ----------

BAD_PATHS = [
    (lambda: loading.uniaxial_stress([np.nan, 0, 0]), InputError, "direction"),
    (lambda: loading.uniaxial_stress([np.inf, 0, 0]), InputError, "direction"),
    (lambda: loading.uniaxial_stress([True, False], 2), TypeError, "direction"),
    (lambda: loading.uniaxial_stress(["1", "0", "0"]), TypeError, "direction"),
    (lambda: loading.uniaxial_stress("100"), TypeError, "direction"),
    (lambda: loading.uniaxial_stress([1, 0]), InputError, "direction"),
    (lambda: loading.uniaxial_stress([[1, 0, 0]]), InputError, "direction"),
    (lambda: loading.uniaxial_stress([1, 0, 0], compression="yes"), TypeError, "compression"),
    (lambda: loading.uniaxial_stress([1, 0], 2.0), TypeError, "dim"),
    (lambda: loading.uniaxial_stress([1, 0], True), TypeError, "dim"),
    (lambda: loading.uniaxial_stress([1, 0, 0, 0], 4), InputError, "dim"),
    (lambda: loading.uniaxial_strain([np.nan, 0, 0]), InputError, "direction"),
    (lambda: loading.uniaxial_strain([1, 0, 0], compression=1), TypeError, "compression"),
    (lambda: loading.shear(0, 3), InputError, "`j`"),
    (lambda: loading.shear(True, 1), TypeError, "`i`"),
    (lambda: loading.shear(0.0, 1), TypeError, "`i`"),
    (lambda: loading.shear(1, 1), InputError, "different"),
    (lambda: loading.shear(0, 1, "3"), TypeError, "dim"),
    (lambda: loading.strain_path([np.nan, 0, 0]), InputError, "`E`"),
    (lambda: loading.strain_path([1, 0, np.inf, 0, 0, 0]), InputError, "`E`"),
    (lambda: loading.strain_path([True, 0, 0]), TypeError, "`E`"),
    (lambda: loading.strain_path(["1", "0", "0"]), TypeError, "`E`"),
    (lambda: loading.strain_path([1, 0, 0, 0]), InputError, "`E`"),
    (lambda: loading.strain_path([1, 0, 0], 3), InputError, "`E`"),
    (lambda: loading.strain_path([0, 0, 0]), InputError, "`E`"),
    (lambda: loading.stress_path([np.nan, 1, 0]), InputError, "`S`"),
    (lambda: loading.stress_path([1, 0, 0, 0, 0, False]), TypeError, "`S`"),
    (lambda: loading.stress_path(np.zeros(6)), InputError, "`S`"),
    (lambda: loading.mixed({0: np.nan}, {1: 0, 2: 0}, 2), InputError, r"`strain\[0\]`"),
    (lambda: loading.mixed({0: 1.0}, {1: np.inf, 2: 0}, 2), InputError, r"`stress\[1\]`"),
    (lambda: loading.mixed({0: True}, {1: 0, 2: 0}, 2), TypeError, r"`strain\[0\]`"),
    (lambda: loading.mixed({0: "1"}, {1: 0, 2: 0}, 2), TypeError, r"`strain\[0\]`"),
    (lambda: loading.mixed({0: [1.0]}, {1: 0, 2: 0}, 2), TypeError, r"`strain\[0\]`"),
    (lambda: loading.mixed({True: 1.0}, {1: 0, 2: 0}, 2), TypeError, "`strain` keys"),
    (lambda: loading.mixed({0.0: 1.0}, {1: 0, 2: 0}, 2), TypeError, "`strain` keys"),
    (lambda: loading.mixed({0: 1.0}, {-1: 0, 2: 0}, 2), InputError, "`stress` keys"),
    (lambda: loading.mixed({0: 1.0}, {1: 0, 3: 0}, 2), InputError, "`stress` keys"),
    (lambda: loading.mixed({0: 1.0}, {1: 0}, 2), InputError, "once"),
    (lambda: loading.mixed({0: 1.0, 1: 0}, {1: 0, 2: 0}, 2), InputError, "once"),
    (lambda: loading.mixed({0: 0.0}, {1: 0, 2: 0}, 2), InputError, "all be zero"),
    (lambda: loading.mixed([(0, 1.0)], {1: 0, 2: 0}, 2), TypeError, "`strain`"),
    (lambda: loading.load_path("uniaxial_stress", 3), InputError, "Did you mean 'uniaxial-stress'"),
    (lambda: loading.load_path(3, 3), InputError, "`load`"),
    (lambda: loading.load_path("uniaxial-stress", 3, [np.nan, 0, 0]), InputError, "direction"),
    (lambda: loading.load_path("shear", 3, [0, 1, 0]), InputError, "direction"),
    (lambda: loading.load_path("hydrostatic", 3, compression="no"), TypeError, "compression"),
    (lambda: loading.load_path("shear", 3, compression=True), InputError, "compression"),
    (lambda: loading.load_path("hydrostatic", 1), InputError, "dim"),
    (lambda: loading.LoadPath("x", 2, [[1, 0, 0]], [np.nan], np.eye(3)[1:], [0, 0]), InputError, "`g`"),
    (lambda: loading.LoadPath("x", 2, [[1, 0, 0]], [1.0], np.eye(3)[1:], [0, np.inf]), InputError, "`q`"),
    (lambda: loading.LoadPath("x", 2, [[True, False, False]], [1.0], np.eye(3)[1:], [0, 0]), TypeError, "`G`"),
    (lambda: loading.LoadPath("x", 2, [[1, 0, 0]], ["1"], np.eye(3)[1:], [0, 0]), TypeError, "`g`"),
    (lambda: loading.LoadPath("x", 2, [[1, 0, 0, 0]], [1.0], np.eye(3)[1:], [0, 0]), InputError, "`G`"),
    (lambda: loading.LoadPath("x", 2, [[1, 0, 0]], [1.0], [[0, np.nan, 0], [0, 0, 1]], [0, 0]), InputError, "`Q`"),
    (lambda: loading.LoadPath("x", 2.5, [[1, 0, 0]], [1.0], np.eye(3)[1:], [0, 0]), TypeError, "dim"),
    (lambda: loading.LoadPath(None, 2, [[1, 0, 0]], [1.0], np.eye(3)[1:], [0, 0]), TypeError, "`name`"),
    (lambda: loading.LoadPath("x", 2, [[1, 0, 0]], [1.0], np.eye(3)[1:], [0, 0], info=[]), TypeError, "`info`"),
]


@pytest.mark.parametrize("k", range(len(BAD_PATHS)))
def test_bad_load_path_arguments_are_refused_by_name(k):
    make, error, match = BAD_PATHS[k]
    with pytest.raises(error, match=match) as exc:
        make()
    assert isinstance(exc.value, (ValueError, TypeError))


def test_directions_of_any_representable_length_are_unit_vectors():
    for n in ([1e200, 1e200, 0], [1e-200, 0, 1e-200], [3, 0, 4]):
        d = loading.uniaxial_stress(n).info["direction"]
        assert np.allclose(d, np.asarray(n) / np.abs(n).max() / np.linalg.norm(np.asarray(n) / np.abs(n).max()))
        assert np.linalg.norm(TensileStrength(1e6, direction=n).direction) == pytest.approx(1.0)


def test_a_nan_load_never_reaches_the_solver(bcc):
    # before: mixed({0: nan}, ...) ran and reported 'no-tension' with strength 0
    _, m = bcc
    with pytest.raises(InputError, match="strain"):
        fracture.run(m, STRETCH, loading.mixed({0: np.nan}, {k: 0.0 for k in range(1, 6)}))


# -- 3. resume: limits continue exactly, other settings and bad files are refused --------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("kw", [dict(method="cg"), dict(method="direct"), dict(method="cg", rhs="unit")])
def test_a_run_stopped_by_max_events_resumes_exactly_as_an_uninterrupted_run(composite_2d, tmp_path, kw):
    _, m, crit = composite_2d
    path = loading.mixed({0: 1.0}, {1: 2e10, 2: 0.0}, 2)  # nonzero stress values: the path solve's beta is saved
    ck = tmp_path / "run.npz"
    full = fracture.run(m, crit, path, settings=fracture.FractureSettings(**kw))
    assert full.info["events"] > 10
    part = fracture.run(m, crit, path, settings=fracture.FractureSettings(max_events=7, **kw), checkpoint=ck)
    assert part.status == "limit" and part.info["events"] == 7
    same = fracture.run(m, crit, path, settings=fracture.FractureSettings(max_events=7, **kw), checkpoint=ck,
                        resume=True)  # the same limit: stops at once
    assert same.status == "limit" and same.info["events"] == 7
    more = fracture.run(m, crit, path, settings=fracture.FractureSettings(max_events=12, **kw), checkpoint=ck,
                        resume=True)
    assert more.status == "limit" and more.info["events"] == 12
    rest = fracture.run(m, crit, path, settings=fracture.FractureSettings(threads=None, **kw), checkpoint=ck,
                        resume=True)
    assert rest.status == full.status
    assert rest.curve.equals(full.curve)  # exactly, counters included
    assert rest.broken.equals(full.broken)


@pytest.mark.slow
def test_a_run_stopped_by_max_seconds_or_max_load_resumes(composite_2d, tmp_path):
    _, m, crit = composite_2d
    path = loading.uniaxial_stress([1, 0], 2)
    st = fracture.FractureSettings(method="cg")
    full = fracture.run(m, crit, path, settings=st)
    ck = tmp_path / "run.npz"
    r = fracture.run(m, crit, path, settings=st, checkpoint=ck, max_seconds=1e-9)
    assert r.status == "limit" and r.info["events"] == 0
    lam = float(full.events.load.iloc[4])
    r = fracture.run(m, crit, path, settings=fracture.FractureSettings(method="cg", max_load=lam * 1.0000001),
                     checkpoint=ck, resume=True)
    assert r.status == "limit" and r.info["events"] == 5
    r = fracture.run(m, crit, path, settings=st, checkpoint=ck, resume=True, max_seconds=1e6)
    assert r.curve.equals(full.curve) and r.broken.equals(full.broken) and r.status == full.status


@pytest.mark.slow
@pytest.mark.parametrize("change,name", [
    (dict(rtol=1e-8), "rtol"), (dict(tie_tol=1e-5), "tie_tol"), (dict(stop_ratio=0.05), "stop_ratio"),
    (dict(rhs="unit"), "rhs"), (dict(preconditioner="fft"), "preconditioner"), (dict(method="direct"), "method"),
    (dict(rebuild_factor=5.0), "rebuild_factor"),
])
def test_resume_refuses_a_checkpoint_written_with_other_settings(composite_2d, tmp_path, change, name):
    _, m, crit = composite_2d
    path = loading.uniaxial_stress([1, 0], 2)
    ck = tmp_path / "run.npz"
    fracture.run(m, crit, path, settings=fracture.FractureSettings(method="cg", max_events=2), checkpoint=ck)
    before = ck.read_bytes()
    st = fracture.FractureSettings(**{"method": "cg", **change})
    with pytest.raises(fracture.CheckpointError, match=rf"{name} = .* in the checkpoint but .* now") as exc:
        fracture.run(m, crit, path, settings=st, checkpoint=ck, resume=True)
    assert str(ck) in str(exc.value)
    assert ck.read_bytes() == before  # the user's checkpoint is kept
    # limits, maxiter and threads may change
    r = fracture.run(m, crit, path, settings=fracture.FractureSettings(method="cg", max_events=3, maxiter=5000,
                                                                      threads=1), checkpoint=ck, resume=True)
    assert r.info["events"] == 3


def _good_checkpoint(m, tmp_path):
    ck = tmp_path / "good.npz"
    fracture.run(m, STRETCH, loading.uniaxial_stress([1, 0, 0]), settings=fracture.FractureSettings(max_events=1),
                 checkpoint=ck)
    with np.load(ck) as z:
        return ck, {k: z[k] for k in z.files}


def _npz(path, arrays):
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return path


def _meta(arrays, **changes):
    meta = json.loads(bytes(arrays["meta"]).decode())
    meta.update(changes)
    for k in [k for k, v in changes.items() if v is None]:
        del meta[k]
    return {**arrays, "meta": np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)}


def _bad_files(tmp_path, ck, arrays):
    data = ck.read_bytes()
    text = tmp_path / "text.npz"
    text.write_text("not a checkpoint\n")
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(data[: len(data) // 2])
    npy = tmp_path / "one.npz"
    with open(npy, "wb") as fh:
        np.save(fh, np.arange(3))
    crc = tmp_path / "crc.npz"
    damaged = bytearray(data)
    i = data.index(b"NUMPY", data.index(b"intact")) + 200  # inside the stored (uncompressed) `intact` member
    damaged[i] ^= 0xFF
    crc.write_bytes(bytes(damaged))
    folder = tmp_path / "folder.npz"
    folder.mkdir()
    m = arrays["intact"].size
    return [
        (text, "not a checkpoint"), (truncated, "not a checkpoint|truncated|damaged"), (npy, "one array"),
        (crc, "damaged"), (folder, "directory"),
        (_npz(tmp_path / "nometa.npz", {k: v for k, v in arrays.items() if k != "meta"}), r"lacks the array\(s\) \['meta'\]"),
        (_npz(tmp_path / "pickle.npz", {**arrays, "intact": np.array([{"a": 1}], dtype=object)}), "pickled"),
        (_npz(tmp_path / "shape.npz", {**arrays, "intact": np.ones(m + 1, bool)}), "`intact`"),
        (_npz(tmp_path / "dtype.npz", {**arrays, "broken_at": arrays["broken_at"].astype(float)}), "`broken_at`"),
        (_npz(tmp_path / "resp.npz", {**arrays, "responses": arrays["responses"][:, :-1]}), "`responses`"),
        (_npz(tmp_path / "nanresp.npz", {**arrays, "responses": np.full_like(arrays["responses"], np.nan)}),
         "`responses`"),
        (_npz(tmp_path / "mixed.npz", {**arrays, "intact": np.ones(m, bool)}), "`broken_at`"),
        (_npz(tmp_path / "json.npz", {**arrays, "meta": np.frombuffer(b"{not json", dtype=np.uint8)}), "metadata"),
        (_npz(tmp_path / "version.npz", _meta(arrays, version=99)), "version 99"),
        (_npz(tmp_path / "nokey.npz", _meta(arrays, event=None)), r"lacks the metadata \['event'\]"),
        (_npz(tmp_path / "event.npz", _meta(arrays, event="1")), "`event`"),
        (_npz(tmp_path / "rows.npz", _meta(arrays, rows=[])), "event record"),
        (_npz(tmp_path / "status.npz", _meta(arrays, status="done")), "status"),
        (_npz(tmp_path / "load.npz", _meta(arrays, load=float("nan"))), "`load`"),
    ]


def test_bad_checkpoint_files_give_one_clear_error_before_any_solve(bcc, tmp_path, monkeypatch):
    _, m = bcc
    ck, arrays = _good_checkpoint(m, tmp_path)
    cases = _bad_files(tmp_path, ck, arrays)

    def no_solve(*a, **k):
        raise AssertionError("solved before the checkpoint was checked")

    monkeypatch.setattr(fracture.events, "solve_state", no_solve)
    monkeypatch.setattr(fracture.checkpoints, "solve_state", no_solve)
    path = loading.uniaxial_stress([1, 0, 0])
    for bad, match in cases:
        with pytest.raises(fracture.CheckpointError, match=match) as exc:
            fracture.run(m, STRETCH, path, checkpoint=bad, resume=True)
        assert isinstance(exc.value, ValueError) and str(bad) in str(exc.value), bad
        assert "allow_pickle" not in str(exc.value) and exc.value.__cause__ is None, bad
        problem = fracture.problem.make_problem(m, STRETCH, path, None, None, None)
        with pytest.raises(fracture.CheckpointError, match=match):
            fracture.load_checkpoint(bad, problem)


def test_legacy_checkpoint_without_version_still_resumes(bcc, tmp_path):
    _, m = bcc
    ck, arrays = _good_checkpoint(m, tmp_path)
    _npz(ck, _meta(arrays, version=None, settings=None))
    path = loading.uniaxial_stress([1, 0, 0])
    r = fracture.run(m, STRETCH, path, checkpoint=ck, resume=True)
    assert r.curve.equals(fracture.run(m, STRETCH, path).curve)


def test_a_checkpoint_that_is_a_directory_or_in_a_missing_directory_is_refused_at_the_start(bcc, tmp_path,
                                                                                          monkeypatch):
    _, m = bcc
    monkeypatch.setattr(fracture.driver, "start", lambda *a: pytest.fail("solved before the checkpoint path was checked"))
    for ck, match in ((tmp_path, "is a directory"), (tmp_path / "missing" / "run.npz", "does not exist")):
        for resume in (False, True):
            with pytest.raises(fracture.CheckpointError, match=match):
                fracture.run(m, STRETCH, loading.uniaxial_stress([1, 0, 0]), checkpoint=ck, resume=resume)
    with pytest.raises(TypeError, match="checkpoint"):
        fracture.run(m, STRETCH, loading.uniaxial_stress([1, 0, 0]), checkpoint=3)


def test_a_failed_save_leaves_the_previous_checkpoint_and_no_temporary_file(bcc, tmp_path, monkeypatch):
    _, m = bcc
    ck, _ = _good_checkpoint(m, tmp_path)
    before = ck.read_bytes()

    def full_disk(fh, **arrays):
        fh.write(b"PK partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np, "savez", full_disk)
    with pytest.raises(OSError, match="No space"):
        fracture.run(m, STRETCH, loading.uniaxial_stress([1, 0, 0]), settings=fracture.FractureSettings(max_events=2),
                     checkpoint=ck)
    assert ck.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["good.npz"]


def test_event_records_have_the_keys_a_checkpoint_is_checked_for(bcc):
    _, m = bcc
    st = fracture.step(fracture.init(m, STRETCH, loading.uniaxial_stress([1, 0, 0])))
    assert set(st.rows[0]) == set(fracture.events.ROW_KEYS)


# -- 4, 5, 7. every public argument is checked up front, naming it -------------------------------------------------

def test_a_scene_instead_of_a_model_is_refused_with_a_hint(bcc):
    scene, _ = bcc
    for f in (fracture.run, fracture.init):
        with pytest.raises(TypeError, match=r"`model` must be a ParticleModel.*lattice.discretize"):
            f(scene, STRETCH, loading.uniaxial_stress([1, 0, 0]))


BAD_RUN_ARGS = [
    (dict(settings={"rtol": 1e-8}), TypeError, "`settings`.*FractureSettings\\(\\*\\*settings\\)"),
    (dict(settings="fast"), TypeError, "`settings`"),
    (dict(checkpoint_every=1.5), TypeError, "checkpoint_every"),
    (dict(checkpoint_every=0), InputError, "checkpoint_every"),
    (dict(checkpoint_every=True), TypeError, "checkpoint_every"),
    (dict(checkpoint_seconds=float("nan")), InputError, "checkpoint_seconds"),
    (dict(checkpoint_seconds=0), InputError, "checkpoint_seconds"),
    (dict(checkpoint_seconds="60"), TypeError, "checkpoint_seconds"),
    (dict(max_seconds=float("nan")), InputError, "max_seconds"),
    (dict(max_seconds=-1.0), InputError, "max_seconds"),
    (dict(max_seconds=True), TypeError, "max_seconds"),
    (dict(resume="yes"), TypeError, "resume"),
    (dict(resume=True), InputError, "resume"),
    (dict(progress=1), TypeError, "progress"),
    (dict(callback=3), TypeError, "callback"),
    (dict(criteria="stretch"), TypeError, "`criteria`.*thresholds"),
    (dict(criteria=CriticalStretch(1e-3)), TypeError, "`criteria`"),
    (dict(criteria="strech", thresholds=np.full(112, 1e-3)), InputError, "`criteria`"),
    (dict(criteria="stretch", thresholds=np.full(111, 1e-3)), InputError, "`thresholds`"),
    (dict(criteria="stretch", thresholds=np.full(112, np.nan)), InputError, "`thresholds`"),
    (dict(criteria="stretch", thresholds=[True] * 112), TypeError, "`thresholds`"),
    (dict(criteria="stretch", thresholds="1e-3"), TypeError, "`thresholds`"),
    (dict(criteria="stretch", thresholds=np.full(112, 1e-3), materials=[AL]), InputError, "`materials`"),
    (dict(materials=AL), TypeError, "`materials`"),
    (dict(materials=[AL, AL]), InputError, "`materials`"),
    (dict(criteria=FailureCriteria(TensileStrength(1e6)), materials=["Al"]), TypeError, r"`materials\[0\]`"),
    (dict(path=loading.uniaxial_stress([1, 0], 2)), InputError, "`path`"),
    (dict(path=[1, 0, 0]), TypeError, "`path`"),
]


@pytest.mark.parametrize("k", range(len(BAD_RUN_ARGS)))
def test_bad_run_arguments_are_refused_by_name_before_any_solve(bcc, monkeypatch, k):
    _, m = bcc
    assert m.n_bonds == 112
    kw, error, match = BAD_RUN_ARGS[k]
    for mod in (fracture.events, fracture.checkpoints):
        monkeypatch.setattr(mod, "solve_state", lambda *a, **k: pytest.fail("solved before the check"))
    kw = {"criteria": STRETCH, "path": loading.uniaxial_stress([1, 0, 0]), **kw}
    with pytest.raises(error, match=match):
        fracture.run(m, kw.pop("criteria"), kw.pop("path"), **kw)


BAD_SETTINGS = [
    ("method", "lu", InputError), ("method", None, InputError), ("preconditioner", "grain_amg", InputError),
    ("preconditioner", "ilu", InputError), ("rhs", 1, InputError), ("rtol", 0.5, InputError),
    ("rtol", "1e-8", TypeError), ("rtol", True, TypeError), ("rtol", float("nan"), InputError),
    ("tie_tol", 0.0, InputError), ("stop_ratio", 1.0, InputError), ("max_events", 1.5, TypeError),
    ("max_events", 0, InputError), ("max_events", True, TypeError), ("max_load", True, TypeError),
    ("max_load", float("inf"), InputError), ("max_load", -1.0, InputError), ("max_load", "2", TypeError),
    ("rebuild_factor", True, TypeError), ("rebuild_factor", 0.5, InputError), ("rebuild_factor", float("nan"), InputError),
    ("maxiter", 0, InputError), ("maxiter", 10.0, TypeError), ("threads", 0, InputError), ("threads", "all", InputError),
    ("threads", True, TypeError), ("threads", 2.0, TypeError),
]


@pytest.mark.parametrize("name,value,error", BAD_SETTINGS)
def test_bad_fracture_settings_are_refused_by_name(name, value, error):
    with pytest.raises(error, match=f"`{name}`"):
        fracture.FractureSettings(**{name: value})


def test_preconditioner_typo_gets_a_suggestion_and_what_runs_is_what_is_reported(bcc):
    with pytest.raises(InputError, match="Did you mean 'grain-amg'"):
        fracture.FractureSettings(preconditioner="grain_amg")
    with pytest.raises(InputError, match="apply only to method='cg'"):
        fracture.FractureSettings(method="direct", preconditioner="fft")
    with pytest.raises(InputError, match="apply only to method='cg'"):
        fracture.FractureSettings(method="direct", maxiter=10)
    _, hexm = _homogeneous(structure="hex", dim=2, cells=4)
    with pytest.raises(InputError, match="method='auto' picks the direct solver"):
        fracture.init(hexm, STRETCH, loading.uniaxial_stress([1, 0], 2),
                      settings=fracture.FractureSettings(preconditioner="jacobi"))
    _, m = bcc
    kinds = {"auto": GrainAMGPreconditioner, "grain-amg": GrainAMGPreconditioner, "fft": FFTPreconditioner,
             "jacobi": JacobiPreconditioner}
    for name, cls in kinds.items():
        st = fracture.init(m, STRETCH, loading.uniaxial_stress([1, 0, 0]),
                           settings=fracture.FractureSettings(method="cg", preconditioner=name))
        assert isinstance(st.problem.preconditioners.get(st.pc_built_on), cls), name
        r = fracture.result(st)
        assert r.info["preconditioner"] == ("grain-amg" if name == "auto" else name)


BAD_CRITERIA = [
    (lambda: CriticalStretch("1e-3"), TypeError, "alpha"),
    (lambda: CriticalStretch(["1e-3", "2e-3"]), TypeError, "alpha"),
    (lambda: CriticalStretch([1e-3, True]), TypeError, "alpha"),
    (lambda: CriticalStretch(True), TypeError, "alpha"),
    (lambda: CriticalStretch(np.nan), InputError, "alpha"),
    (lambda: CriticalStretch(-1e-3), InputError, "alpha"),
    (lambda: CriticalStretch([[1e-3]]), InputError, "alpha"),
    (lambda: CriticalForce(0.0), InputError, "force"),
    (lambda: CriticalForce(None), TypeError, "force"),
    (lambda: TensileStrength(np.inf), InputError, "sigma_t"),
    (lambda: TensileStrength((1e6, 2e6)), InputError, "sigma_t"),
    (lambda: TensileStrength(1e6, direction=[True, False, False]), TypeError, "direction"),
    (lambda: TensileStrength(1e6, direction=["1", "0", "0"]), TypeError, "direction"),
    (lambda: TensileStrength(1e6, direction=[0, 0, 0]), InputError, "direction"),
    (lambda: TensileStrength(1e6, direction=[np.nan, 1, 0]), InputError, "direction"),
    (lambda: TensileStrength(1e6, direction=[1, 0, 0, 0]), InputError, "direction"),
    (lambda: TensileStrength(1e6, measure="strain"), InputError, "measure"),
    (lambda: TensileStrength(1e6, measure=["stretch"]), InputError, "measure"),
    (lambda: TensileStrength(1e6, ratios=[1, -1]), InputError, "ratios"),
    (lambda: Weibull(1e-3, seed=0), InputError, "modulus"),
    (lambda: Weibull(0.0, seed=0), InputError, "modulus"),
    (lambda: Weibull(np.inf, seed=0), InputError, "modulus"),
    (lambda: Weibull("5", seed=0), TypeError, "modulus"),
    (lambda: Weibull(True, seed=0), TypeError, "modulus"),
    (lambda: Weibull(5.0, seed=-1), InputError, "seed"),
    (lambda: Weibull(5.0, seed=1.0), TypeError, "seed"),
    (lambda: Weibull(5.0, seed=True), TypeError, "seed"),
    (lambda: Weibull(5.0, seed=None), TypeError, "seed"),
    (lambda: Weibull(5.0, seed=0).factors(-1), InputError, "`m`"),
    (lambda: FailureCriteria(()), InputError, "phases"),
    (lambda: FailureCriteria("stretch"), TypeError, "phases"),
    (lambda: FailureCriteria(CriticalStretch(1e-3), interface="mean"), InputError, "interface"),
    (lambda: FailureCriteria(CriticalStretch(1e-3), grain_boundary="weaker"), TypeError, "grain_boundary"),
    (lambda: FailureCriteria(CriticalStretch(1e-3), disorder=5.0), TypeError, "disorder"),
    (lambda: FailureCriteria(CriticalStretch(1e-3), interface=CriticalForce(1.0)), InputError, "one measure"),
]


@pytest.mark.parametrize("k", range(len(BAD_CRITERIA)))
def test_bad_criteria_arguments_are_refused_by_name(k):
    make, error, match = BAD_CRITERIA[k]
    with pytest.raises(error, match=match):
        make()


@pytest.mark.parametrize("modulus", [0.1, 0.5, 1.0, 5.0, 1e6])
def test_weibull_factors_are_positive_and_finite_down_to_the_smallest_modulus(modulus):
    x = Weibull(modulus, seed=0).factors(100_000)
    assert np.all(np.isfinite(x) & (x > 0))
    assert x.mean() == pytest.approx(1.0, rel=0.05 if modulus >= 1 else 1.0)


# -- 6. bond_thresholds: per-phase criteria must match the model ------------------------------------------------------

def test_per_phase_criteria_must_match_the_phases_of_the_model(composite_2d):
    s, m, _ = composite_2d
    c = CriticalStretch(1e-3)
    for phases in ((c, c, c), (c,)):
        with pytest.raises(InputError, match="which has 2 phase"):
            bond_thresholds(m, FailureCriteria(phases))
    with pytest.raises(InputError, match=r"one material per phase of the model \(2\); got 3"):
        bond_thresholds(m, FailureCriteria(TensileStrength(1e6)), [AL, INCL, AL])
    # a void phase counts: a scene with 20 % pores has two phases, the second without particles
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        porous = spheres(0.2, n=4, matrix=AL, inclusion=None, seed=6, dim=2, box=1e-3)
        mp = lattice.discretize(porous, "hex", cells=8)
    assert bond_thresholds(mp, FailureCriteria((c, None))).shape == (mp.n_bonds,)
    with pytest.raises(InputError, match="which has 2 phase"):
        bond_thresholds(mp, FailureCriteria((c,)))


def test_criteria_for_bond_kinds_the_model_lacks_are_reported(composite_2d, bcc):
    _, m, _ = composite_2d
    c = CriticalStretch(1e-3)
    with pytest.warns(UserWarning, match="the criterion `grain_boundary` is set but not used"):
        bond_thresholds(m, FailureCriteria((c, c), grain_boundary=CriticalStretch(1e-4)))
    _, mb = bcc
    with pytest.warns(UserWarning, match="the criterion `interface` is set but not used"):
        bond_thresholds(mb, FailureCriteria(c, interface=CriticalStretch(1e-4)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        bond_thresholds(mb, FailureCriteria(c, interface="harmonic"))  # a rule (the default or not) is fine
        bond_thresholds(m, FailureCriteria((c, c), interface=CriticalStretch(1e-4)))


# -- the direct solver's size limit and the automatic choice ----------------------------------------------------------

def test_a_direct_factorization_too_large_is_refused_before_any_solve(bcc, monkeypatch):
    """Above ``DIRECT_LIMIT_DOF`` ``method='direct'`` is refused with the remedy, before anything is solved
    (the real limits, 12,000 DOFs in 3D, are lowered here to the test model's size)."""
    import solvers
    from solvers import implicit
    from solvers.fracture import events

    def no_solve(*a, **k):
        raise AssertionError("a solve ran before the refusal")

    _, m = bcc
    monkeypatch.setitem(implicit.DIRECT_LIMIT_DOF, 3, m.n_dof - 1)
    monkeypatch.setattr(events, "solve_state", no_solve)
    crit = FailureCriteria((CriticalStretch(4e-4),))
    with pytest.raises(InputError, match=r"`method='direct'` on a 3D model of .* DOFs.*use method='cg'") as e:
        fracture.init(m, crit, loading.uniaxial_stress([1, 0, 0]), settings=fracture.FractureSettings(method="direct"))
    assert "\n" not in str(e.value)
    with pytest.raises(InputError, match=r"`method='direct'`"):
        solvers.solve(m, np.zeros((1, m.n_particles, 3)), method="direct")
    # 'auto' never picks a direct factorization for a 3D fracture run
    monkeypatch.undo()
    st = fracture.init(m, crit, loading.uniaxial_stress([1, 0, 0]))
    assert st.problem.method == "cg"


@pytest.mark.parametrize("cells,method", [(12, "direct"), pytest.param(33, "cg", marks=pytest.mark.slow)])
def test_auto_picks_the_direct_solver_only_for_small_2d_runs(cells, method):
    from solvers.fracture.settings import DIRECT_MAX_DOF

    m = lattice.discretize(rve.homogeneous(AL, dim=2, box=1e-3), "hex", cells=cells)
    assert (m.n_dof <= DIRECT_MAX_DOF) == (method == "direct")
    st = fracture.init(m, FailureCriteria((CriticalStretch(4e-4),)), loading.uniaxial_stress([1, 0], 2))
    assert st.problem.method == method

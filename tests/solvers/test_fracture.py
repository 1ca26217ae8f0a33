"""Event-driven fracture: exact failure loads, initial slopes, energy balance, solver independence, hard cases."""

import dataclasses
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import lattice
import lattice.structures
import rve
from lattice.failure import CriticalStretch, FailureCriteria, TensileStrength, Weibull, bond_thresholds
from lattice.failure import _c as bond_strain_rows
from lattice.state import BondState
from rve.composite import spheres
from rve.errors import InputError
from solvers import fracture, homogenize, loading
from tests.conftest import METALS, PLY

ROOT = Path(__file__).resolve().parents[2]
AL = rve.Isotropic(E=70e9, nu=0.3)
INCL = rve.Isotropic(E=450e9, nu=0.17)
LATTICES = [("sc", 2), ("bcc", 2), ("fcc", 2), ("hex", 1), ("hex", 2), ("hex", 3), ("hex", 4), ("square", 2)]


def _homogeneous(structure, shells, mat=AL, cells=2):
    dim = lattice.structures.get_structure(structure, shells).dim
    scene = rve.homogeneous(mat, dim=dim, box=1e-3)
    return scene, lattice.discretize(scene, structure, cells=cells, shells=shells)


def _composite_2d(seed=0, cells=16, inclusion=INCL, n=5, phi=0.3):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        s = spheres(phi, n=n, matrix=AL, inclusion=inclusion, seed=seed, dim=2, box=1e-3)
        return s, lattice.discretize(s, "hex", cells=cells)


CRIT = FailureCriteria((CriticalStretch(4e-4), CriticalStretch(8e-4)), interface="arithmetic")


@pytest.mark.parametrize("structure,shells", LATTICES)
def test_homogeneous_rve_fails_at_sigma_t_along_the_calibration_direction(structure, shells):
    scene, model = _homogeneous(structure, shells)
    dim = model.dim
    crit = FailureCriteria(TensileStrength(50e6))
    r = fracture.run(model, crit, loading.uniaxial_stress(np.eye(dim)[0], dim), materials=scene,
                     settings=fracture.FractureSettings(max_events=1))
    first = r.curve[r.curve.stage == "critical"].iloc[0]
    assert first.stress == pytest.approx(50e6, rel=1e-8)
    # every bond along x (the most stretched, in every shell that has one) ties and breaks in that first event
    along_x = np.flatnonzero(np.abs(model.unit_vectors[:, 0]) > 1 - 1e-12)
    assert np.array_equal(np.sort(r.broken.bond.values), along_x)


@pytest.mark.parametrize("structure,shells,angle", [("bcc", 2, 0.4), ("hex", 1, 0.3), ("hex", 3, 1.1), ("sc", 2, 0.7)])
def test_failure_in_other_directions_follows_the_affine_bond_strains(structure, shells, angle):
    scene, model = _homogeneous(structure, shells)
    dim = model.dim
    alpha = 5e-4
    n = np.array([np.cos(angle), np.sin(angle), 0.3][:dim])
    n /= np.linalg.norm(n)
    r = fracture.run(model, FailureCriteria(CriticalStretch(alpha)), loading.uniaxial_stress(n, dim),
                     settings=fracture.FractureSettings(max_events=1))
    # independent route: calibrated C, compliance, uniaxial stress, affine bond strains n_b.eps.n_b
    C = lattice.calibrate(AL, structure, shells=shells).stiffness
    N = bond_strain_rows(n[None, :])[0]  # Voigt stress of n (x) n
    eps = np.linalg.solve(C, N)
    nb = model.unit_vectors
    s_max = (bond_strain_rows(nb) @ eps).max()
    expected = alpha / s_max
    assert r.curve.stress.iloc[1] == pytest.approx(expected, rel=1e-8)


PATHS_3D = [loading.uniaxial_stress([1, 0, 0]), loading.uniaxial_stress([1, 2, 2]), loading.uniaxial_strain([0, 1, 0]),
            loading.shear(0, 1), loading.stress_path([1, 1, 0, 0, 0, 0]), loading.strain_path([1, -0.3, -0.3, 0, 0, 0])]


def _expected_slope(path, C):
    e = path.direction(C)
    return float(e @ C @ e)


@pytest.fixture(scope="module")
def composite_3d():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        s = spheres(0.3, n=8, matrix=AL, inclusion=INCL, seed=1, box=1e-3)
        m = lattice.discretize(s, "bcc", cells=6)
    return s, m, homogenize(m, method="direct")  # exact (the CG at rtol 1e-12 agreed to 8e-15 of C, 5x the CPU)


@pytest.mark.parametrize("k", range(len(PATHS_3D)))
def test_initial_slope_equals_homogenized_stiffness_along_the_path_3d(composite_3d, k):
    _, m, h = composite_3d
    path = PATHS_3D[k]
    st = fracture.init(m, CRIT, path)
    assert st.initial_stiffness == pytest.approx(_expected_slope(path, h.C), rel=1e-6)
    if path.name == "uniaxial-stress":
        n = np.asarray(path.info["direction"])
        N = bond_strain_rows(n[None, :])[0]
        assert st.initial_stiffness == pytest.approx(1.0 / (N @ np.linalg.solve(h.C, N)), rel=1e-6)


@pytest.mark.slow
def test_initial_slope_2d_and_lateral_stresses_stay_zero():
    _, m = _composite_2d()
    h = homogenize(m, rtol=1e-12)
    path = loading.uniaxial_stress([1, 1], 2)
    r = fracture.run(m, CRIT, path, settings=fracture.FractureSettings(max_events=20))
    assert r.initial_stiffness == pytest.approx(_expected_slope(path, h.C), rel=1e-6)
    n = np.array([1, 1]) / np.sqrt(2)
    N = bond_strain_rows(n[None, :])[0]
    sig = r.curve[["s_11", "s_22", "s_12"]].to_numpy()
    lateral = sig - np.outer(sig @ N / (N @ N), N)
    assert np.abs(lateral).max() <= 1e-9 * np.abs(sig).max()


def _without(model, keep):
    fields = {f: getattr(model, f)[keep] for f in ("bonds", "shifts", "vectors", "k", "tau", "w", "vcell", "group",
                                                   "kind", "end_groups")}
    return dataclasses.replace(model, **fields)


@pytest.mark.slow
def test_driver_state_equals_the_model_built_without_its_broken_bonds():
    _, m = _composite_2d()
    path = loading.uniaxial_stress([1, 0], 2)
    st = fracture.init(m, CRIT, path, settings=fracture.FractureSettings(method="direct"))
    for _ in range(6):
        st = fracture.step(st)
    assert st.n_broken > 0 and st.floating.sum() == 0
    ref = homogenize(_without(m, st.bonds.intact), rtol=1e-12)
    assert np.allclose(st.C, ref.C, rtol=0, atol=1e-9 * np.abs(ref.C).max())
    row = st.rows[-1]
    e = path.direction(ref.C) * row["load"]
    assert np.allclose(row["stress_voigt_relaxed"], ref.C @ e, rtol=0, atol=1e-8 * np.abs(ref.C @ e).max())


def test_laminate_normal_to_its_plies_fails_at_the_weaker_ply():
    # same elastic plies, different strengths: a uniform field, the weaker ply fails first at its sigma_t exactly
    lam = rve.laminate([(AL, 0.5, 0), (AL, 0.5, 0)], normal="z", box=1e-3)
    m = lattice.discretize(lam, "bcc", cells=8)
    for weak, strong, phase in ((40e6, 60e6, 0), (60e6, 40e6, 1)):
        crit = FailureCriteria((TensileStrength(weak, direction=(0, 0, 1)), TensileStrength(strong, direction=(0, 0, 1))))
        r = fracture.run(m, crit, loading.uniaxial_stress([0, 0, 1]), materials=lam,
                         settings=fracture.FractureSettings(max_events=1))
        assert r.curve.stress.iloc[1] == pytest.approx(40e6, rel=1e-8)
        assert set(r.broken.phase_i) == {phase}


@pytest.mark.slow
def test_cross_ply_laminate_converges_to_laminate_theory():
    # 0/90 orthotropic plies: the in-plane mismatch loads the weaker ply beyond uniaxial stress; laminate theory
    # (uniform in-plane strain, uniform out-of-plane stress, zero mean in-plane stress) predicts the first failure
    lam = rve.laminate([(PLY, 0.5, 0), (PLY, 0.5, 90)], normal="z", box=1e-3)
    Cs = [p.stiffness(3) for p in lam.phases]
    I, O = [0, 1, 5], [2, 3, 4]
    sO = np.array([1.0, 0, 0])
    A, b = np.zeros((3, 3)), np.zeros(3)
    for C in Cs:
        Y, X = np.linalg.solve(C[np.ix_(O, O)], C[np.ix_(O, I)]), np.linalg.solve(C[np.ix_(O, O)], sO)
        A += 0.5 * (C[np.ix_(I, I)] - C[np.ix_(I, O)] @ Y)
        b -= 0.5 * C[np.ix_(I, O)] @ X
    eI = np.linalg.solve(A, b)
    e = np.zeros(6)
    e[I] = eI
    e[O] = np.linalg.solve(Cs[0][np.ix_(O, O)], sO - Cs[0][np.ix_(O, I)] @ eI)
    st = lattice.structures.get_structure("sc", 2)
    nb = st.vectors[st.half] / np.linalg.norm(st.vectors[st.half], axis=1)[:, None]
    crit = FailureCriteria((TensileStrength(40e6, direction=(0, 0, 1)), TensileStrength(60e6, direction=(0, 0, 1))))
    alpha = bond_thresholds(lattice.discretize(rve.homogeneous(PLY), "sc", cells=2), FailureCriteria(
        TensileStrength(40e6, direction=(0, 0, 1))), [PLY])[0]
    expected = alpha / (bond_strain_rows(nb) @ e).max()
    errs = []
    for cells in (8, 16):
        m = lattice.discretize(lam, "sc", cells=cells)
        r = fracture.run(m, crit, loading.uniaxial_stress([0, 0, 1]), materials=lam,
                         settings=fracture.FractureSettings(max_events=1))
        assert set(r.broken.phase_i) == {0}
        errs.append(abs(r.curve.stress.iloc[1] / expected - 1))
    assert errs[1] < 1e-3 and errs[1] < 0.6 * errs[0]  # first-order convergence to laminate theory


def test_pure_compression_breaks_nothing():
    scene, m = _homogeneous("bcc", 2)
    for path in (loading.load_path("hydrostatic", 3, compression=True), loading.uniaxial_strain([1, 0, 0], compression=True)):
        r = fracture.run(m, FailureCriteria(CriticalStretch(1e-4)), path)
        assert r.status == "no-tension" and len(r.broken) == 0 and r.info["events"] == 0
    # a laminate under hydrostatic compression: every bond is shortened (the affine strain of every bond is
    # -lambda and the interface fluctuation is far smaller). Under a uniaxial strain the bonds normal to the load
    # have zero affine strain and the interface fluctuation stretches some of them: those can break, as can bonds
    # stretched by the mismatch of a particle composite; "compressed bonds never break" is about each bond.
    lam = rve.laminate([(AL, 0.5, 0), (rve.Isotropic(E=200e9, nu=0.3), 0.5, 0)], normal="z", box=1e-3)
    ml = lattice.discretize(lam, "bcc", cells=8)
    r = fracture.run(ml, CRIT, loading.load_path("hydrostatic", 3, compression=True))
    assert r.status == "no-tension" and len(r.broken) == 0


def _sequence(r):
    return r.broken[["bond", "event"]].to_numpy()


@pytest.mark.slow
def test_warm_started_pcg_gives_the_direct_break_sequence():
    _, m = _composite_2d(seed=3)
    crit = FailureCriteria((CriticalStretch(4e-4), CriticalStretch(8e-4)), disorder=Weibull(6.0, seed=1))
    path = loading.uniaxial_stress([1, 0], 2)
    runs = {name: fracture.run(m, crit, path, settings=st) for name, st in (
        ("direct", fracture.FractureSettings(method="direct")),
        ("cg-1e-8", fracture.FractureSettings(method="cg", rtol=1e-8)),
        ("cg-1e-10", fracture.FractureSettings(method="cg", rtol=1e-10)),
        ("cg-amg", fracture.FractureSettings(method="cg", preconditioner="grain-amg", rtol=1e-8)))}
    ref = runs["direct"]
    assert ref.status == "failed" and len(ref.broken) > 20
    for name, r in runs.items():
        assert np.array_equal(_sequence(r), _sequence(ref)), name
        assert np.allclose(r.curve.stress, ref.curve.stress, rtol=0, atol=1e-6 * ref.strength), name


@pytest.mark.slow
def test_energy_balance_and_saw_tooth():
    _, m = _composite_2d(seed=2)
    r = fracture.run(m, CRIT, loading.uniaxial_stress([0, 1], 2))
    c = r.curve
    V = m.volume
    # external work: integral of the path stress over the path strain (exact trapezoid on the linear pieces)
    W = V * np.sum(0.5 * (c.stress.values[1:] + c.stress.values[:-1]) * np.diff(c.strain.values))
    assert W == pytest.approx(c.stored_energy.iloc[-1] + r.dissipated_energy, rel=1e-9)
    assert np.all(r.events.dissipated > 0)
    crit, rel = c[c.stage == "critical"], c[c.stage == "relaxed"]
    assert np.all(rel.stress.values < crit.stress.values)  # every event drops the stress at fixed strain
    assert r.strength == crit.stress.max() and r.status == "failed"
    assert rel.stress.iloc[-1] <= 0.01 * r.strength


#: the model, criteria and path of the runs below: source for a fresh interpreter, and built in this process
_CASE = ("import warnings, numpy as np, rve, lattice\nwarnings.simplefilter('ignore')\n"
         "from lattice.failure import *\nfrom solvers import loading, fracture\nfrom rve.composite import spheres\n"
         "AL = rve.Isotropic(E=70e9, nu=0.3); INCL = rve.Isotropic(E=450e9, nu=0.17)\n"
         "s = spheres(0.3, n=5, matrix=AL, inclusion=INCL, seed=4, dim=2, box=1e-3)\n"
         "m = lattice.discretize(s, 'hex', cells=16)\n"
         "crit = FailureCriteria((CriticalStretch(4e-4), CriticalStretch(8e-4)), disorder=Weibull(5.0, seed=3))\n"
         "path = loading.uniaxial_stress([1, 0], 2)\n")


def _script(body: str) -> str:
    return _CASE + body


def _case_here():
    """``m, crit, path`` of ``_CASE``, run in this process (the very same source)."""
    ns = {}
    with warnings.catch_warnings():
        exec(compile(_CASE, "<_CASE>", "exec"), ns)
    return ns["m"], ns["crit"], ns["path"]


def _run_py(code, env_extra=None, **kw):
    env = {**os.environ, "PYTHONPATH": str(ROOT), **(env_extra or {})}
    return subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True, text=True, **kw)


@pytest.mark.slow
def test_same_seed_same_curve_with_one_or_two_threads(tmp_path):
    """One run with numba set to one thread, one with two (``threads=None`` leaves numba's setting),
    in this process: the thread count is what is compared, not the interpreter, so the runs need no
    interpreter start of their own (two of them cost about 10 CPU-s). Each run gets a model built afresh."""
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:  # the pool is sized at import; then run in two fresh interpreters
        return _same_curve_with_one_or_two_threads_in_subprocesses(tmp_path)
    st = fracture.FractureSettings(method="cg", rtol=1e-8, threads=None)
    before, curves = numba.get_num_threads(), []
    try:
        for threads in (1, 2):
            m, crit, path = _case_here()
            numba.set_num_threads(threads)
            curves.append(fracture.run(m, crit, path, settings=st).curve)
            assert numba.get_num_threads() == threads
    finally:
        numba.set_num_threads(before)
    assert len(curves[0]) > 20
    pd.testing.assert_frame_equal(curves[0], curves[1], check_exact=True)


def _same_curve_with_one_or_two_threads_in_subprocesses(tmp_path):
    body = ("r = fracture.run(m, crit, path, settings=fracture.FractureSettings(method='cg', rtol=1e-8, threads=None))\n"
            "r.curve.to_csv(OUT, index=False)\n")
    curves = []
    for threads in ("1", "2"):
        out = tmp_path / f"c{threads}.csv"
        p = _run_py(_script(f"OUT = {str(out)!r}\n" + body), {"NUMBA_NUM_THREADS": threads})
        assert p.returncode == 0, p.stderr
        curves.append(pd.read_csv(out))
    assert len(curves[0]) > 20
    pd.testing.assert_frame_equal(curves[0], curves[1], check_exact=True)


SOLVERS = {"cg-path": dict(method="cg", rtol=1e-8), "direct": dict(method="direct"),
           "cg-unit": dict(method="cg", rhs="unit")}


@pytest.mark.slow
@pytest.mark.parametrize("solver", list(SOLVERS))
def test_killed_run_resumes_from_its_checkpoint_with_the_same_curve(tmp_path, solver):
    """SIGKILL in the middle of a run, resume from the checkpoint: the same curve, on every solver path.

    The uninterrupted reference runs in this process (with a checkpoint written along the way, as the
    killed run); the killed run and the resumed one are fresh interpreters, so that the resumed run
    knows only what the checkpoint file holds."""
    ck = tmp_path / "run.npz"
    full = tmp_path / "full.csv"
    kw = SOLVERS[solver]
    m, crit, path = _case_here()
    fracture.run(m, crit, path, settings=fracture.FractureSettings(**kw), checkpoint=tmp_path / "ref.npz",
                 checkpoint_every=2).curve.to_csv(full, index=False)
    ref = pd.read_csv(full)
    n_events = int(ref.event.max())
    assert n_events > 10
    settings = ", ".join(f"{k}={v!r}" for k, v in kw.items())
    body = (f"import sys\nr = fracture.run(m, crit, path, settings=fracture.FractureSettings({settings}),"
            " checkpoint=CK, checkpoint_every=2, resume=RESUME)\nr.curve.to_csv(OUT, index=False)\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    code = _script(f"CK = {str(ck)!r}; RESUME = False; OUT = {str(tmp_path / 'never.csv')!r}\n" + body)
    proc = subprocess.Popen([sys.executable, "-c", code], env=env, cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    killed_at = None
    t0 = time.monotonic()
    while time.monotonic() - t0 < 300 and proc.poll() is None:
        if ck.exists():
            try:
                with np.load(ck) as z:
                    ev = int(json_event(z))
            except Exception:  # the file is replaced atomically, but it may vanish between exists() and open()
                ev = 0
            if ev >= n_events // 3:
                proc.send_signal(signal.SIGKILL)
                proc.wait()
                killed_at = ev
                break
        time.sleep(0.005)
    assert killed_at is not None, "the run ended before it could be killed; make the case longer"
    assert proc.returncode == -signal.SIGKILL
    p = _run_py(_script(f"CK = {str(ck)!r}; RESUME = True; OUT = {str(tmp_path / 'resumed.csv')!r}\n" + body))
    assert p.returncode == 0, p.stderr
    resumed = pd.read_csv(tmp_path / "resumed.csv")
    cols = [c for c in ref.columns if c not in ("solves", "iterations")]
    pd.testing.assert_frame_equal(resumed[cols], ref[cols], check_exact=False, rtol=1e-12, atol=0)


def json_event(z):
    import json

    return json.loads(bytes(z["meta"]).decode())["event"]


# -- hard cases ------------------------------------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("contrast", [1e3, 1e-3])
def test_stiffness_contrast_1e3(contrast):
    _, m = _composite_2d(seed=5, inclusion=rve.Isotropic(E=70e9 * contrast, nu=0.3))
    path = loading.uniaxial_stress([1, 0], 2)
    ref = fracture.run(m, CRIT, path, settings=fracture.FractureSettings(method="direct", max_events=25))
    cg = fracture.run(m, CRIT, path, settings=fracture.FractureSettings(method="cg", max_events=25))
    assert np.array_equal(_sequence(cg), _sequence(ref))


@pytest.mark.slow
def test_voids_20_percent_run_to_failure():
    s, m = _composite_2d(seed=6, inclusion=None, phi=0.2, n=4)
    crit = FailureCriteria((CriticalStretch(4e-4), None))
    r = fracture.run(m, crit, loading.uniaxial_stress([1, 0], 2), settings=fracture.FractureSettings(method="direct"))
    assert r.status in ("failed", "cut") and len(r.broken) > 0
    h = homogenize(m, rtol=1e-12)
    assert r.initial_stiffness == pytest.approx(_expected_slope(loading.uniaxial_stress([1, 0], 2), h.C), rel=1e-6)


def test_nearly_incompressible_phase():
    scene, m = _homogeneous("bcc", 2, mat=rve.Isotropic(E=70e9, nu=0.45))
    r = fracture.run(m, FailureCriteria(TensileStrength(30e6)), loading.uniaxial_stress([1, 0, 0]), materials=scene,
                     settings=fracture.FractureSettings(max_events=1))
    assert r.curve.stress.iloc[1] == pytest.approx(30e6, rel=1e-8)


@pytest.mark.slow
def test_ties_across_the_whole_lattice_are_deterministic():
    # a homogeneous lattice: every bond of the most stretched group reaches the threshold at once; they all break
    # in one event (tie rule), then the rest of the lattice carries on until it fails; twice the same
    scene, m = _homogeneous("bcc", 2, cells=3)
    runs = [fracture.run(m, FailureCriteria(TensileStrength(50e6)), loading.uniaxial_stress([1, 0, 0]), materials=scene)
            for _ in range(2)]
    a, b = runs
    assert np.array_equal(_sequence(a), _sequence(b))
    ev = a.events
    assert ev.n_first.iloc[0] == np.count_nonzero(m.group == m.group[a.broken.bond.iloc[0]])
    assert a.status in ("failed", "cut") and len(a.broken) == m.n_bonds - np.count_nonzero(
        np.abs(m.unit_vectors[:, 0]) < 1e-12)  # every bond with an x component breaks; the y-z bonds carry nothing


@pytest.mark.slow
def test_a_crack_that_frees_a_cluster_holds_it_and_reports_it():
    # an inclusion of the matrix material with a weak interface: under a hydrostatic strain every bond of the hex
    # lattice has the same strain, so the whole interface ties and breaks in the first event and the inclusion
    # floats; it is held (no singular solve), reported, and the matrix with its hole carries on to failure
    lab = np.zeros((12, 12), dtype=np.int64)
    lab[4:8, 4:8] = 1
    scene = rve.voxels(lab, [AL, AL])
    m = lattice.discretize(scene, "hex", cells=12)
    crit = FailureCriteria((CriticalStretch(1e-2), CriticalStretch(1e-2)), interface=CriticalStretch(1e-5))
    for method in ("direct", "cg"):
        r = fracture.run(m, crit, loading.load_path("hydrostatic", 2), settings=fracture.FractureSettings(method=method))
        first = r.broken[r.broken.event == 1]
        assert set(first.kind) == {"interface"} and len(first) == np.count_nonzero(m.kind == 1)
        assert r.events.n_floating.iloc[0] == np.count_nonzero(m.phase == 1) == r.info["n_floating"]
        assert r.status == "failed" and r.events.shape[0] > 1
        assert not np.any(np.isin(r.broken.bond[r.broken.event > 1],
                                  np.flatnonzero((m.phase[m.bonds[:, 0]] == 1) & (m.kind == 0))))


def test_negative_spring_lattice_is_refused():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        m = lattice.discretize(rve.homogeneous(METALS["Cu"]), "fcc", cells=2)
    with pytest.raises(InputError, match="negative spring"):
        fracture.init(m, "stretch", loading.uniaxial_stress([1, 0, 0]), thresholds=np.full(m.n_bonds, 1e-3))


def test_bad_settings_are_refused():
    with pytest.raises(InputError, match="rtol"):
        fracture.FractureSettings(rtol=0.5)
    with pytest.raises(InputError, match="method"):
        fracture.FractureSettings(method="lu")
    _, m = _homogeneous("hex", 1)
    with pytest.raises(InputError, match="2D"):
        fracture.init(m, FailureCriteria(CriticalStretch(1e-3)), loading.uniaxial_stress([1, 0, 0]))


@pytest.mark.parametrize("structure,shells,angle", [("bcc", 2, np.pi / 3), ("hex", 1, 0.26)])
def test_a_lattice_left_a_mechanism_is_solved_by_both_solvers(structure, shells, angle):
    # removing whole direction groups can leave zero-energy modes; SuperLU does not always flag such a factor as
    # singular (bcc at 60 degrees: a residual 1e135 times the tolerance before the fix), so the direct solve now
    # tethers and refines then too (solvers.implicit)
    scene, m = _homogeneous(structure, shells)
    n = np.array([np.cos(angle), np.sin(angle), 0.0])[:m.dim]
    runs = [fracture.run(m, FailureCriteria(TensileStrength(50e6)), loading.uniaxial_stress(n, m.dim), materials=scene,
                         settings=fracture.FractureSettings(method=meth)) for meth in ("direct", "cg")]
    assert np.array_equal(_sequence(runs[0]), _sequence(runs[1]))
    assert runs[0].strength == pytest.approx(runs[1].strength, rel=1e-9)


def test_evaluator_with_bonds_equals_a_new_evaluator(rng):
    # lattice.energy.Evaluator.with_bonds (added for the driver) shares the setup but not the parameters
    from lattice.energy import Evaluator

    _, m = _composite_2d()
    bonds = BondState.intact_all(m).with_broken(rng.choice(m.n_bonds, 40, replace=False))
    a, b = Evaluator(m).with_bonds(bonds), Evaluator(m, bonds)
    u = rng.standard_normal((2, m.n_particles, 2))
    e = rng.standard_normal((2, 3))
    assert np.array_equal(a.forces(u, e), b.forces(u, e))
    assert np.array_equal(a.hessian_apply(u), b.hessian_apply(u))
    assert np.array_equal(a.energy(u, e), b.energy(u, e))
    assert a.bonds is bonds


# -- one right-hand side per solve (FractureSettings.rhs) ------------------------------------------------------------

def _path_and_unit(m, crit, path, **kw):
    return [fracture.run(m, crit, path, settings=fracture.FractureSettings(method="cg", rhs=rhs, **kw))
            for rhs in ("path", "unit")]


@pytest.mark.slow
def test_one_rhs_path_solve_gives_the_unit_response_sequence_3d(composite_3d):
    # an oblique uniaxial stress couples every Voigt component; the bordered solve (one right-hand side) must
    # break the same bonds in the same events as the six unit responses with the secant C
    _, m, _ = composite_3d
    a, b = _path_and_unit(m, CRIT, loading.uniaxial_stress([1, 2, 2]), max_events=25)
    assert len(a.broken) > 25 and a.info["solves"] >= 25
    assert np.array_equal(_sequence(a), _sequence(b))
    assert np.allclose(a.curve.stress, b.curve.stress, rtol=0, atol=1e-8 * b.strength)
    cols = [c for c in a.curve.columns if c.startswith("e_")]
    assert np.allclose(a.curve[cols], b.curve[cols], rtol=0, atol=1e-8 * np.abs(b.curve[cols].to_numpy()).max())


@pytest.mark.slow
def test_path_solve_with_stress_values_keeps_the_sequence_energy_balance_and_cut_status():
    # nonzero prescribed stress (q != 0: the external-work term V q.beta of the bordered energy) and a path that
    # ends 'cut': the final check by the unit responses decides as without path solves
    _, m = _composite_2d(seed=3)
    crit = FailureCriteria((CriticalStretch(4e-4), CriticalStretch(8e-4)), disorder=Weibull(6.0, seed=1))
    path = loading.mixed({0: 1.0}, {1: 2e10, 2: 0.0}, 2)
    a, b = _path_and_unit(m, crit, path)
    assert a.status == b.status == "cut" and len(a.broken) > 50
    assert np.array_equal(_sequence(a), _sequence(b))
    assert np.allclose(a.curve.stress, b.curve.stress, rtol=0, atol=1e-8 * b.strength)
    c = a.curve
    # the stress constraint holds in every state the RVE carries: s_22 = q lambda (the cut state is reported unloaded)
    held = c.iloc[:-1]
    assert c.s_22.iloc[-1] == 0.0
    assert np.allclose(held.s_22, 2e10 * held.strain, rtol=0, atol=1e-8 * np.abs(held.s_22).max())
    # energy balance with the work of the stress constraint: W_ext = V int sigma . de (trapezoid, exact on the rays)
    E = c[["e_11", "e_22", "e_12"]].to_numpy()
    S = c[["s_11", "s_22", "s_12"]].to_numpy()
    W = m.volume * np.sum(0.5 * np.einsum("ij,ij->i", S[1:] + S[:-1], np.diff(E, axis=0)))
    assert W == pytest.approx(c.stored_energy.iloc[-1] + a.dissipated_energy, rel=1e-8)


def test_rhs_setting_is_checked():
    with pytest.raises(InputError, match="rhs"):
        fracture.FractureSettings(rhs="one")
    _, m = _homogeneous("hex", 1)
    with pytest.raises(InputError, match="needs method='cg'"):
        fracture.init(m, FailureCriteria(CriticalStretch(1e-3)), loading.uniaxial_stress([1, 0], 2),
                      settings=fracture.FractureSettings(method="direct", rhs="path"))

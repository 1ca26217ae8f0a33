"""Rate-dependent strength of a periodic RVE: a strain path applied at a finite rate, by dynamics.

``rate_strength(model, criteria, path, rate)`` drives the macroscopic strain of a periodic model
along a pure strain path (``solvers.uniaxial_strain``, ``shear``, ``strain_path``: ``e = lambda
e_G``) with ``lambda(t)`` rising at ``rate`` [1/s] after a smooth start (the rate ramps up
linearly over ``ramp`` s), the fluctuation following by ``solvers.dynamics`` (velocity Verlet,
bonds breaking in the step loop), and returns the :class:`~solvers.fracture.results.FractureResult`
of the quasi-static strength (``solvers.fracture.run``), so that the two compare directly
(``to_record()``, ``summary()``):

* ``curve``: one row per record (stage 'dynamic'): strain = ``lambda``, stress = the path stress
  ``s = sigma . e_G`` (work-conjugate to ``lambda``, as the quasi-static path stress), the Voigt
  strain and virial stress, broken bonds, stored (strain) and dissipated energy;
* ``strength``, ``strain_at_peak``: the peak of ``s`` over the records; ``first_break``: ``s`` at
  the first record with a broken bond;
* ``initial_stiffness``: ``s / lambda`` at the first record past the ramp, before any break (the
  slope of the early elastic response; dynamic, so near the relaxed ``e_G . C e_G``, not equal);
* ``dissipated_energy``: the work ``V int s dlambda`` done on the RVE minus its strain energy:
  the energy of the broken bonds and the kinetic energy of the waves they sent (a quasi-static
  relaxation would lose it too) and of the damping;
* ``status``: 'failed' when ``s`` fell below ``stop_ratio`` times the peak after it (complete
  failure), 'limit' when ``max_strain`` was reached first.

Stress-controlled paths (uniaxial stress, mixed) need the free strains to follow the stress,
which explicit dynamics does not do here; they are refused.
"""

from __future__ import annotations

import math
import time

import numpy as np

from lattice.failure import FailureCriteria
from lattice.model import BOND_KINDS, ParticleModel
from rve._validation import as_real

from .dynamics import dynamics
from .errors import SolverInputError
from .explicit import stable_time_step
from .loading import LoadPath

__all__ = ["rate_strength"]


def _check(model, path, rate, ramp, max_strain, stop_ratio):
    if not isinstance(model, ParticleModel):
        raise TypeError(f"`model` must be a ParticleModel (a periodic RVE); got {type(model).__name__}.")
    if not isinstance(path, LoadPath):
        raise TypeError(f"`path` must be a solvers.loading.LoadPath (e.g. solvers.uniaxial_strain); got "
                        f"{type(path).__name__}.")
    if not path.strain_controlled:
        raise SolverInputError(f"`path` must be a pure strain path (uniaxial_strain, shear, strain_path); got "
                               f"{path.describe()!r}, which controls stresses.")
    if path.dim != model.dim:
        raise SolverInputError(f"`path` is {path.dim}D but the model is {model.dim}D.")
    out = []
    for name, v in (("rate", rate), ("ramp", ramp), ("max_strain", max_strain)):
        v = as_real(v, name, SolverInputError)
        if not v > 0:
            raise SolverInputError(f"`{name}` must be > 0; got {v!r}.")
        out.append(v)
    stop_ratio = as_real(stop_ratio, "stop_ratio", SolverInputError)
    if not 0 < stop_ratio < 1:
        raise SolverInputError(f"`stop_ratio` must lie in (0, 1); got {stop_ratio!r}.")
    return (*out, stop_ratio)


def _load(rate: float, ramp: float):
    """``lambda(t)``: the rate ramps up linearly over ``ramp``, then stays."""
    return lambda t: rate * (t - ramp / 2) if t > ramp else rate * t * t / (2 * ramp)


def _curve(h, e_G: np.ndarray, names, volume: float):
    """The FractureResult curve of a dynamics history (module docstring)."""
    import pandas as pd

    lam = np.asarray([float(np.dot(e_G, r)) / float(np.dot(e_G, e_G))
                      for r in h[[f"strain_{c}" for c in names]].to_numpy()])
    sig = h[[f"stress_{c}_Pa" for c in names]].to_numpy()
    s = sig @ e_G
    work = volume * np.concatenate([[0.0], np.cumsum(0.5 * (s[1:] + s[:-1]) * np.diff(lam))])
    stored = h["strain_J"].to_numpy()
    curve = pd.DataFrame({"point": np.arange(len(h)), "event": 0, "stage": "dynamic", "strain": lam, "stress": s,
                          **{f"e_{c}": h[f"strain_{c}"] for c in names},
                          **{f"s_{c}": sig[:, k] for k, c in enumerate(names)},
                          "broken": np.diff(h["broken_bonds"].to_numpy(), prepend=0),
                          "broken_total": h["broken_bonds"].to_numpy(), "stored_energy": stored,
                          "dissipated_energy": work - stored, "solves": 0, "iterations": 0})
    return curve


def _broken(model, state):
    import pandas as pd

    idx = np.flatnonzero(state.broken_at >= 0)
    idx = idx[np.lexsort((idx, state.broken_at[idx]))]
    bi, bj = model.bonds[idx, 0], model.bonds[idx, 1]
    broken = pd.DataFrame({"bond": idx, "event": state.broken_at[idx], "kind": [BOND_KINDS[k] for k in model.kind[idx]],
                           "i": bi, "j": bj, "phase_i": model.phase[bi], "phase_j": model.phase[bj]})
    deg = np.bincount(model.bonds.ravel(), minlength=model.n_particles).astype(float)
    nb = np.bincount(np.concatenate([bi, bj]), minlength=model.n_particles).astype(float)
    return broken, np.divide(nb, deg, out=np.zeros_like(nb), where=deg > 0)


def _records(init, step, lam, lam_max, every: int, stop_ratio: float, e_G: np.ndarray):
    """Step and record (strain, stress, energies, broken) until complete failure or ``lam_max``."""
    import pandas as pd

    names = ("11", "22", "33", "23", "13", "12") if e_G.size == 6 else ("11", "22", "12")
    state, rows, peak, status = init(), [], 0.0, "limit"
    while True:
        rows.append({"time_s": state.time, "kinetic_J": state.kinetic, "strain_J": state.strain,
                     "broken_bonds": state.n_broken, **{f"strain_{c}": x for c, x in zip(names, state.macro_strain)},
                     **{f"stress_{c}_Pa": x for c, x in zip(names, state.macro_stress)}})
        s = float(state.macro_stress @ e_G)
        peak = max(peak, s)
        if state.n_broken and s < stop_ratio * peak:
            status = "failed"
            break
        if lam(state.time) >= lam_max:
            break
        state = step(state, every)
    return pd.DataFrame(rows), state, status, names


def rate_strength(model: ParticleModel, criteria: FailureCriteria, path: LoadPath, rate: float, *, masses,
                  materials=None, ramp: float | None = None, dt: float | None = None, damping: float = 0.0,
                  max_strain: float = 0.1, stop_ratio: float = 0.01, every: int = 10, threads="auto"):
    """The strength of ``model`` along the strain ``path`` at the strain ``rate`` (module docstring).

    Parameters
    ----------
    model : a periodic ``ParticleModel`` (``lattice.discretize``).
    criteria, materials : as ``solvers.fracture.run`` (``lattice.failure``).
    path : a pure strain path; rate : ``d lambda / dt`` [1/s] after the ramp.
    masses : (n,) particle masses [kg] (``solvers.explicit.particle_masses``).
    ramp : the time over which the rate ramps up [s] (default 100 steps).
    dt : time step (default 0.9 x ``stable_time_step``); damping : as ``solvers.dynamics``.
    max_strain : stop at this ``lambda`` ('limit'); stop_ratio : complete failure below this
        fraction of the peak ('failed'); every : steps between records (the peak is read off them).

    Returns a ``solvers.fracture.results.FractureResult`` (``info['method']`` = 'dynamics').
    """
    from .fracture.results import FractureResult

    if not isinstance(criteria, FailureCriteria):
        raise TypeError(f"`criteria` must be a lattice.FailureCriteria; got {type(criteria).__name__}.")
    e_G, _ = path.strain_basis() if isinstance(path, LoadPath) else (None, None)
    dt = 0.9 * stable_time_step(model, masses, damping=damping) if dt is None else dt
    ramp = 100.0 * float(dt) if ramp is None else ramp
    rate, ramp, max_strain, stop_ratio = _check(model, path, rate, ramp, max_strain, stop_ratio)
    lam = _load(rate, ramp)
    t0 = time.perf_counter()
    init, step = dynamics(model, masses, dt, criteria=criteria, materials=materials, damping=damping,
                          strain=lambda t: lam(t) * e_G, threads=threads)
    h, state, status, names = _records(init, step, lam, max_strain, int(every), stop_ratio, e_G)
    curve = _curve(h, e_G, names, model.volume)
    broken, damage = _broken(model, state)
    k = int(curve["stress"].values.argmax())
    first = curve[curve["broken_total"] > 0]
    early = curve[(h["time_s"] > ramp) & (curve["broken_total"] == 0)]
    info = {"path": path.describe(), "measure": criteria.measure, "events": 0, "solves": 0, "iterations": 0,
            "method": "dynamics", "preconditioner": "", "wall_time": time.perf_counter() - t0, "bonds": model.n_bonds,
            "particles": model.n_particles, "n_floating": 0, "volume": model.volume, "rate": rate, "ramp": ramp,
            "dt": float(dt), "steps": state.step, "damping": float(damping)}
    return FractureResult(
        curve, curve.iloc[:0], broken, float(curve["stress"].values[k]), float(curve["strain"].values[k]),
        float(early["stress"].values[0] / early["strain"].values[0]) if len(early) else math.nan,
        float(curve["dissipated_energy"].values[-1]), damage, status, info,
        float(first["stress"].values[0]) if len(first) else math.nan)

"""Cost of one path solve of a fracture run and of its parts: products, V-cycles, whole solves.

``python benchmarks/path_solve_cost.py [--cells 16] [--state FILE.npz] [--events 3]
[--what solve|vcycle|product|all] [--repeat N]`` builds the ``readme`` case of
``benchmarks/fracture_profile.py`` (``examples/strength_3d.toml``: bcc, 3 shells; 16 cells give
8,192 particles, 106,496 bonds, 24,576 DOF), takes a damaged bond state and the warm start of its
path solve from ``FILE.npz`` (written on the first call by a run of ``--events`` events, whose last
path solve is recorded), builds the run's preconditioner as the driver does (grain AMG on the
intact bonds) and the bordered system of that state (``solvers.fracture.system.PathOperator``),
then times ``--repeat`` calls of each part (wall seconds, median and min) and prints one JSON line:
the iterations of the solve, its solution's hash and the per-call times. Run it under two trees
(``PYTHONPATH=<tree>``) on the same state file to compare them; the numba threads are numba's
setting (``NUMBA_NUM_THREADS``). The packages come from ``PYTHONPATH`` (this script puts nothing
on the path), so the same script times any tree.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def build(cells: int):
    """(model, criteria, path, materials) of ``examples/strength_3d.toml`` at ``cells`` (the ``readme``
    case of ``benchmarks/fracture_profile.py``)."""
    import warnings

    import lattice
    from lattice.structures import strength_shells
    from studies.scenefile import read_scene_file

    warnings.simplefilter("ignore", UserWarning)
    f = read_scene_file(os.path.join(ROOT, "examples", "strength_3d.toml"))
    disc = dict(f.lattice)
    disc["cells"] = cells
    disc["shells"] = strength_shells(disc.get("structure", "bcc"), None, dim=3)
    return lattice.discretize(f.scene, **disc), f.strength.criteria_for(f.scene), f.strength.path(3), f.scene


def record_state(path: str, cells: int, events: int) -> None:
    """Run ``events`` events of the readme case and save the last path solve's state and warm start."""
    import numpy as np

    from solvers import fracture
    from solvers.fracture import system

    seen = []
    original = system.PathOperator.solve

    def spy(self, M, x0, *args):
        seen.append((self.ev.bonds.intact.copy(), x0))
        return original(self, M, x0, *args)

    system.PathOperator.solve = spy
    try:
        m, crit, spec, mats = build(cells)
        fracture.run(m, crit, spec, materials=mats, settings=fracture.FractureSettings(max_events=events))
    finally:
        system.PathOperator.solve = original
    intact, x0 = seen[-1]
    np.savez(path, intact=intact, u0=x0[0], beta0=x0[1], cells=cells)


def setup(state: str):
    """(problem, system, preconditioner, x0) of the recorded state (the driver's own objects)."""
    import numpy as np

    from lattice.state import BondState
    from solvers import fracture
    from solvers.fracture.problem import make_problem
    from solvers.fracture.system import PathOperator

    z = np.load(state)
    m, crit, spec, mats = build(int(z["cells"]))
    problem = make_problem(m, crit, spec, mats, fracture.FractureSettings(), None)
    active, fixed, _ = problem.mechanics(BondState(z["intact"]))
    ev = problem.evaluator.with_bonds(active)
    system = PathOperator(problem, ev, fixed)
    intact0 = np.ones(m.n_bonds, dtype=bool)
    intact0.setflags(write=False)
    M = problem.preconditioners.get(intact0)
    return problem, system, M, (z["u0"], z["beta0"])


def timed(f, repeat: int) -> dict:
    """Median and min wall milliseconds of ``repeat`` calls of ``f`` (after one untimed call), and the
    median process CPU milliseconds (all threads)."""
    import numpy as np

    f()
    ts, cs = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        f()
        ts.append(time.perf_counter() - t0)
        cs.append(time.process_time() - c0)
    return {"median_ms": round(1e3 * float(np.median(ts)), 3), "min_ms": round(1e3 * min(ts), 3),
            "cpu_ms": round(1e3 * float(np.median(cs)), 3)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=16)
    ap.add_argument("--state", default=None, help="state file (default: /tmp/path_state_<cells>.npz)")
    ap.add_argument("--events", type=int, default=3, help="events run to record a new state")
    ap.add_argument("--what", choices=["solve", "vcycle", "product", "all"], default="all")
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args(argv)
    import numba
    import numpy as np

    import solvers

    state = a.state or f"/tmp/path_state_{a.cells}.npz"
    if not os.path.exists(state):
        record_state(state, a.cells, a.events)
    t0 = time.perf_counter()
    problem, system, M, x0 = setup(state)
    st = problem.settings
    tree = os.path.dirname(os.path.dirname(os.path.abspath(solvers.__file__)))
    out = {"tree": tree, "setup_s": round(time.perf_counter() - t0, 2), "threads": numba.get_num_threads(),
           "load": round(os.getloadavg()[0], 2)}
    v = np.random.default_rng(0).standard_normal(system.shape)
    solve = lambda: system.solve(M, x0, st.rtol, problem.f_scale, problem.beta_scale, 1000)  # noqa: E731
    u, beta, it = solve()
    out["iterations"] = int(it)
    out["solution_hash"] = float(np.sum(u * np.arange(u.size).reshape(u.shape) % 7))
    parts = {"product": lambda: system.ev.hessian_apply(v), "vcycle": lambda: M(v), "solve": solve}
    for name, f in parts.items():
        if a.what in (name, "all"):
            out[name] = timed(f, a.repeat)
    if "solve" in out:
        out["per_iteration_ms"] = round(out["solve"]["median_ms"] / max(it, 1), 3)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())

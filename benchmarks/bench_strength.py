"""Benchmark of the event-driven fracture solver on the dissertation's composite.

The 30-sphere composite (phi = 0.3, matrix E = 70 GPa / nu = 0.3, spheres 450 GPa / 0.17, Table
4.5.1; ``rve.spheres(0.3, n=30, ..., seed=0)``) on bcc lattices, critical stretches
alpha_matrix = 4e-4, alpha_particle = 8e-4 with the arithmetic interface rule (eq. 4.5.5), uniaxial
tension along x to complete failure (path stress below 1 % of the peak).

Run ``python benchmarks/bench_strength.py`` (default ``--cells 16 24 32``). Each case runs in its
own process (clean peak memory). Reported per case: particles, DOF, events, solves, CG iterations
per solve, wall time of the fracture run (build excluded, numba compiled by a warm-up), peak RSS,
strength, strain at peak, broken bonds, status. ``--max-events`` / ``--max-seconds`` cap a case
(status 'limit'): the per-event cost is then measured on the first events only.

``--one CELLS METHOD PRECONDITIONER RTOL MAX_EVENTS MAX_SECONDS THREADS`` runs one case in this
process and prints its row as JSON; ``--save FILE.npz`` also writes its break sequence and curve
(to compare two versions of the solver bond by bond). ``--rhs path|unit`` picks
``FractureSettings.rhs`` (default 'auto': one right-hand side per solve with CG).

``--baseline DIR`` runs every case also with ``PYTHONPATH=DIR`` (a checkout of another version, e.g.
``git worktree add ../base <commit>``), case by case after this tree's run, prints the speed-up and
checks that both break the same bonds in the same events.

``--compare CELLS`` runs the solver variants on one size (direct, PCG with the FFT or the grain-AMG
preconditioner at rtol 1e-6 / 1e-8 / 1e-10) and checks that the break sequence is the same.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
import warnings

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _case(cells: int, method: str, preconditioner: str, rtol: float, max_events, max_seconds, threads,
          save=None, rhs="auto") -> dict:
    import numpy as np

    import lattice
    import rve
    from lattice.failure import CriticalStretch, FailureCriteria
    from rve.composite import spheres
    from solvers import fracture, loading

    warnings.simplefilter("ignore", UserWarning)
    s = spheres(0.3, n=30, matrix=rve.Isotropic(E=70e9, nu=0.3), inclusion=rve.Isotropic(E=450e9, nu=0.17), seed=0)
    crit = FailureCriteria((CriticalStretch(4e-4), CriticalStretch(8e-4)), interface="arithmetic")
    path = loading.uniaxial_stress([1, 0, 0])
    if rtol is None:
        rtol = fracture.FractureSettings().rtol
    settings = fracture.FractureSettings(method=method, preconditioner=preconditioner, rtol=rtol,
                                         max_events=max_events, threads=threads, rhs=rhs)
    warm = lattice.discretize(s, "bcc", cells=8)  # compile / load the kernels, not timed
    fracture.run(warm, crit, path, settings=fracture.FractureSettings(method=method, preconditioner=preconditioner,
                                                                     rtol=rtol, max_events=2, threads=threads, rhs=rhs))
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t0 = time.perf_counter()
    m = lattice.discretize(s, "bcc", cells=cells)
    t_build = time.perf_counter() - t0
    t1, c1 = time.perf_counter(), time.process_time()
    r = fracture.run(m, crit, path, settings=settings, max_seconds=max_seconds)
    wall, cpu = time.perf_counter() - t1, time.process_time() - c1
    seq = r.broken[["bond", "event"]].to_numpy()
    if save:
        np.savez(save, sequence=seq, stress=r.curve.stress.to_numpy(), strain=r.curve.strain.to_numpy(),
                 status=np.array(r.status))
    return {
        "cells": cells, "particles": m.n_particles, "dof": m.n_dof, "bonds": m.n_bonds, "method": r.info["method"],
        "preconditioner": r.info["preconditioner"], "rtol": rtol, "events": r.info["events"],
        "solves": r.info["solves"],
        "iterations": r.info["iterations"], "it_per_solve": r.info["iterations"] / max(r.info["solves"], 1),
        "pc_builds": r.info["preconditioner_builds"], "build_s": t_build, "wall_s": wall,
        "s_per_solve": wall / max(r.info["solves"], 1), "s_per_break": wall / max(len(r.broken), 1), "cpu_s": cpu,
        "cpu_per_solve": cpu / max(r.info["solves"], 1),
        "peak_rss_MiB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "rss_before_MiB": rss0,
        "strength_MPa": r.strength / 1e6, "strain_at_peak": r.strain_at_peak, "broken": len(r.broken),
        "status": r.status, "sequence_hash": int(np.sum(seq[:, 0] * (1 + seq[:, 1]) % 1000003)) if len(seq) else 0,
        "threads": threads, "rhs": rhs, "load_avg": os.getloadavg()[0],
    }


def _run_subprocess(args: list[str], tree: str = ROOT) -> dict:
    env = {**os.environ, "PYTHONPATH": tree}
    p = subprocess.run([sys.executable, os.path.abspath(__file__), "--one", *args], env=env, capture_output=True,
                       text=True)
    if p.returncode != 0:
        raise RuntimeError(p.stderr[-3000:])
    return json.loads(p.stdout.strip().splitlines()[-1])


def _table(rows) -> str:
    cols = ["tree", "cells", "dof", "method", "preconditioner", "rtol", "events", "solves", "it_per_solve", "wall_s",
            "cpu_s", "s_per_solve", "cpu_per_solve", "s_per_break", "peak_rss_MiB", "strength_MPa", "strain_at_peak",
            "broken", "status", "load_avg"]
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        vals = []
        for c in cols:
            v = r.get(c, "")
            vals.append(f"{v:.4g}" if isinstance(v, float) else str(v))
        out.append("| " + " | ".join(vals) + " |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[16, 24, 32])
    ap.add_argument("--method", default="auto")
    ap.add_argument("--preconditioner", default="auto")
    ap.add_argument("--rtol", type=float, default=None, help="CG tolerance (default: FractureSettings' default)")
    ap.add_argument("--baseline", default=None, metavar="DIR",
                    help="also run every case with PYTHONPATH=DIR (a checkout of another version: the solver to "
                         "compare with), alternating with this tree, and check that the break sequences agree")
    ap.add_argument("--max-events", type=int, default=None)
    ap.add_argument("--max-seconds", type=float, default=None)
    ap.add_argument("--threads", default="auto")
    ap.add_argument("--compare", type=int, default=None, metavar="CELLS")
    ap.add_argument("--one", nargs=7, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--rhs", default="auto", choices=["auto", "path", "unit"],
                    help="FractureSettings.rhs: one right-hand side per solve ('path') or the unit responses")
    ap.add_argument("--save", default=None, metavar="FILE.npz",
                    help="with --one: write the break sequence (bond, event) and the curve to FILE.npz")
    a = ap.parse_args(argv)
    if a.one is not None:
        cells, method, pc, rtol, me, ms, th = a.one
        row = _case(int(cells), method, pc, None if rtol == "None" else float(rtol), None if me == "None" else int(me),
                    None if ms == "None" else float(ms),
                    None if th == "None" else ("auto" if th == "auto" else int(th)),
                    a.save, a.rhs)
        print(json.dumps(row))
        return 0
    print(f"# bench_strength: load average {os.getloadavg()[0]:.2f} at start, {os.cpu_count()} cores")
    rows = []
    if a.compare is not None:
        variants = [("direct", "auto", 1e-8), ("cg", "fft", 1e-6), ("cg", "fft", 1e-8), ("cg", "fft", 1e-10),
                    ("cg", "grain-amg", 1e-8)]
        for method, pc, rtol in variants:
            rows.append(_run_subprocess([str(a.compare), method, pc, repr(rtol), str(a.max_events), str(a.max_seconds),
                                         str(a.threads)]))
            print(_table(rows[-1:]).splitlines()[-1], flush=True)
        ref = rows[0]["sequence_hash"]
        same = [r["sequence_hash"] == ref and r["broken"] == rows[0]["broken"] for r in rows]
        print("same break sequence as the direct solver:", same)
    else:
        trees = [("this", ROOT)] + ([("baseline", os.path.abspath(a.baseline))] if a.baseline else [])
        for cells in a.cells:
            for label, tree in trees:
                row = _run_subprocess([str(cells), a.method, a.preconditioner, repr(a.rtol), str(a.max_events),
                                       str(a.max_seconds), str(a.threads), "--rhs", a.rhs], tree)
                rows.append({"tree": label, **row})
                print(_table(rows[-1:]).splitlines()[-1], flush=True)
            if a.baseline:
                new, base = rows[-2], rows[-1]
                print(f"cells {cells}: speed-up {base['wall_s'] / new['wall_s']:.2f}, same break sequence: "
                      f"{new['sequence_hash'] == base['sequence_hash'] and new['broken'] == base['broken']}",
                      flush=True)
    print()
    print(_table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())

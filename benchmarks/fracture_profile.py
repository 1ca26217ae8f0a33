"""Where the time of an event-driven fracture run goes, per event (CPU seconds, cProfile).

``python benchmarks/fracture_profile.py CASE [--cells 16] [--events 60] [--shells S]
[--rebuild-factor F] [--checkpoint DIR] [--save FILE.npz]`` runs one fracture case on one numba
thread for a fixed number of events under cProfile and prints the CPU seconds per event of its
parts: the PCG core (matrix-free products and V-cycles, counted per iteration), the preconditioner
builds, the per-solve setup of the bordered system, the connectivity search, the stretch /
candidate search over the bonds, the unit-response solves, the checkpoint writes and the rest
(Python bookkeeping). CASE:

* ``readme``: ``examples/strength_3d.toml`` as ``vcpm strength`` builds it (bcc with the default
  ``lattice.structures.STRENGTH_SHELLS`` unless ``--shells``, arithmetic interface on the springs,
  the volumetric parameters and the critical stretch);
* ``bench``: the composite of ``benchmarks/bench_strength.py`` (bcc with the default 2 shells
  unless ``--shells``, the default elastic interface).

Both are 30 spheres at phi = 0.3, alpha 4e-4 / 8e-4, uniaxial stress along x. A 2-event run on 8
cells compiles the kernels first (not timed). ``--save`` writes the break sequence to compare runs.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import sys
import time
import warnings

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

#: (label, (file suffix, function name)) of the parts; cumulative time of each, nested parts subtracted below
PARTS = {
    "matvec": ("lattice/energy.py", "hessian_apply"),
    "vcycle": ("solvers/grain_preconditioner.py", "__call__"),
    "pcg": ("solvers/krylov.py", "pcg"),
    "pc_build": ("solvers/preconditioners.py", "build_preconditioner"),
    "path_setup": ("solvers/fracture/system.py", "__init__"),
    "connectivity": ("solvers/fracture/system.py", "_mechanics"),
    "unit_solves": ("solvers/fracture/system.py", "_solve_unit"),
    "path_response": ("solvers/fracture/system.py", "path_response"),
    "critical": ("solvers/fracture/events.py", "_critical"),
    "checkpoint": ("solvers/fracture/checkpoints.py", "save_checkpoint"),
    "step": ("solvers/fracture/events.py", "step"),
    "run": ("solvers/fracture/driver.py", "_run"),
}


def build(case: str, cells: int, shells):
    """(model, criteria, path, materials) of ``case``."""
    import lattice

    warnings.simplefilter("ignore", UserWarning)
    if case == "readme":
        from lattice.structures import strength_shells
        from studies.scenefile import read_scene_file

        f = read_scene_file(os.path.join(ROOT, "examples", "strength_3d.toml"))
        spec = f.strength
        disc = dict(f.lattice)
        disc["cells"] = cells
        disc["shells"] = shells if shells is not None else strength_shells(disc.get("structure", "bcc"), None, dim=3)
        return lattice.discretize(f.scene, **disc), spec.criteria_for(f.scene), spec.path(3), f.scene
    import rve
    from lattice.failure import CriticalStretch, FailureCriteria
    from rve.composite import spheres
    from solvers import loading

    s = spheres(0.3, n=30, matrix=rve.Isotropic(E=70e9, nu=0.3), inclusion=rve.Isotropic(E=450e9, nu=0.17), seed=0)
    crit = FailureCriteria((CriticalStretch(4e-4), CriticalStretch(8e-4)), interface="arithmetic")
    m = lattice.discretize(s, "bcc", cells=cells, **({} if shells is None else {"shells": shells}))
    return m, crit, loading.uniaxial_stress([1, 0, 0]), None


def _cum(stats: pstats.Stats) -> dict:
    """Cumulative seconds and calls of each part (outermost calls only: recursion counted once)."""
    out = {k: [0.0, 0] for k in PARTS}
    for (fname, _, func), (cc, _nc, _tt, ct, _callers) in stats.stats.items():
        for k, (suffix, name) in PARTS.items():
            if func == name and fname.replace(os.sep, "/").endswith(suffix):
                out[k][0] += ct
                out[k][1] += cc
    return out


def breakdown(c: dict, events: int, solves: int, iterations: int) -> list:
    """Rows (part, CPU s, s / event, share) of the profile ``c`` (``_cum``)."""
    t = lambda k: c[k][0]  # noqa: E731
    pcg_rest = t("pcg") - t("matvec") - t("vcycle")
    rows = [
        (f"PCG: matrix-free products ({c['matvec'][1]} calls)", t("matvec")),
        (f"PCG: grain-AMG V-cycles ({c['vcycle'][1]} calls)", t("vcycle")),
        ("PCG: vector updates, norms", pcg_rest),
        (f"preconditioner builds ({c['pc_build'][1]})", t("pc_build")),
        ("bordered-system setup per path solve", t("path_setup")),
        ("connectivity / floating clusters per solve", t("connectivity")),
        ("stretch / candidate search (path_response, _critical)", t("path_response") + t("critical")),
        ("checkpoint writes", t("checkpoint")),
    ]
    rest = t("run") - sum(v for _, v in rows)
    rows.append(("rest (bookkeeping, Python)", rest))
    total = t("run")
    rows += [("total", total), (f"(of the above: unit-response solves, {c['unit_solves'][1]}, all parts)",
                                t("unit_solves"))]
    return [(name, v, v / max(events, 1), v / total if total else 0.0) for name, v in rows]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case", choices=["readme", "bench"])
    ap.add_argument("--cells", type=int, default=16)
    ap.add_argument("--events", type=int, default=60)
    ap.add_argument("--shells", type=int, default=None)
    ap.add_argument("--rebuild-factor", type=float, default=None)
    ap.add_argument("--checkpoint", default=None, metavar="DIR", help="write a checkpoint as vcpm strength does")
    ap.add_argument("--save", default=None, metavar="FILE.npz")
    ap.add_argument("--no-profile", action="store_true", help="time only (no cProfile overhead)")
    a = ap.parse_args(argv)
    import numpy as np

    from solvers import fracture

    kw = {} if a.rebuild_factor is None else {"rebuild_factor": a.rebuild_factor}
    m, crit, path, mats = build(a.case, 8, a.shells)
    fracture.run(m, crit, path, materials=mats, settings=fracture.FractureSettings(max_events=2, threads=1, **kw))
    m, crit, path, mats = build(a.case, a.cells, a.shells)
    settings = fracture.FractureSettings(max_events=a.events, threads=1, **kw)
    ck = None if a.checkpoint is None else os.path.join(a.checkpoint, f"profile-{os.getpid()}.ckpt.npz")
    load0 = os.getloadavg()[0]
    prof = None if a.no_profile else cProfile.Profile(time.process_time)  # CPU seconds: the machine is shared
    c0, w0 = time.process_time(), time.perf_counter()
    if prof is not None:
        prof.enable()
    r = fracture.run(m, crit, path, materials=mats, settings=settings, checkpoint=ck)
    if prof is not None:
        prof.disable()
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    if ck is not None and os.path.exists(ck):
        os.remove(ck)
    info = r.info
    seq = r.broken[["bond", "event"]].to_numpy()
    if a.save:
        np.savez(a.save, sequence=seq, stress=r.curve.stress.to_numpy(), strain=r.curve.strain.to_numpy())
    head = {"case": a.case, "cells": a.cells, "shells": m.shells, "particles": m.n_particles, "bonds": m.n_bonds,
            "events": info["events"], "solves": info["solves"], "iterations": info["iterations"],
            "builds": info["preconditioner_builds"], "broken": len(seq), "cpu_s": round(cpu, 2),
            "wall_s": round(wall, 2), "cpu_per_event": round(cpu / max(info["events"], 1), 4),
            "cpu_per_solve": round(cpu / max(info["solves"], 1), 4),
            "it_per_solve": round(info["iterations"] / max(info["solves"], 1), 2),
            "load_avg": f"{load0:.2f} / {os.getloadavg()[0]:.2f}", "rebuild_factor": settings.rebuild_factor,
            "sequence_hash": int(np.sum(seq[:, 0] * (1 + seq[:, 1]) % 1000003)) if len(seq) else 0,
            "strength_MPa": r.strength / 1e6}
    print(json.dumps(head))
    if prof is None:
        return 0
    c = _cum(pstats.Stats(prof))
    print("| part | CPU s (profiled) | s / event | share |\n|---|---|---|---|")
    for name, v, per, share in breakdown(c, info["events"], info["solves"], info["iterations"]):
        print(f"| {name} | {v:.2f} | {per:.3f} | {100 * share:.0f} % |")
    pstats.Stats(prof).sort_stats("tottime").print_stats(25)
    return 0


if __name__ == "__main__":
    sys.exit(main())

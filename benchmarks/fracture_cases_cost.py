"""Solves, CG iterations and preconditioner builds of the long fracture cases of the tests.

``python benchmarks/fracture_cases_cost.py CASE [EVENTS] [--rebuild-factor F ...]`` runs
``tests/solvers/fracture_cases.py`` case ``CASE`` (weibull-2d, weibull-3d, composite-3d) with the
default settings (or each rebuild factor given) for ``EVENTS`` events (default 520) and prints one
row per run: CPU and wall seconds, solves, CG iterations, preconditioner builds, and whether the
break sequence equals the stored reference (``tests/data/fracture_reference``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def main(argv=None) -> None:
    import numpy as np

    from solvers import fracture
    from tests.solvers.fracture_cases import CASES, REFERENCE, record, run_case

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case", choices=list(CASES))
    ap.add_argument("events", type=int, nargs="?", default=520)
    ap.add_argument("--rebuild-factor", type=float, nargs="+", default=[fracture.FractureSettings().rebuild_factor])
    args = ap.parse_args(argv)
    with np.load(REFERENCE / f"{args.case}.npz") as z:
        ref = z["sequence"]
    ref = ref[ref[:, 1] <= args.events]
    print("case | rebuild factor | CPU [s] | wall [s] | solves | CG iterations | builds | same sequence")
    for factor in args.rebuild_factor:
        t, w = time.process_time(), time.perf_counter()
        r = run_case(args.case, fracture.FractureSettings(rebuild_factor=factor, max_events=args.events))
        seq = record(r)["sequence"]
        same = seq.shape == ref.shape and bool(np.array_equal(seq, ref))
        print(f"{args.case} | {factor:g} | {time.process_time() - t:.1f} | {time.perf_counter() - w:.1f} | "
              f"{r.info['solves']} | {r.info['iterations']} | {r.info['preconditioner_builds']} | {same}", flush=True)


if __name__ == "__main__":
    main()

"""Benchmark of ``rve.packing.pack_spheres``: wall time of the second call (after numba JIT).

Run ``python benchmarks/bench_packing.py`` (``--sweeps`` changes the MC sweeps, ``--quick`` runs
only the 30-sphere cases). The targets of the
project are phi = 0.55 with 30 spheres and phi = 0.60 with 500 spheres, each below 10 s on a
2-core machine. The first call of each case compiles (or loads the cached) kernels and is not
timed; the second, identical call is.
"""

from __future__ import annotations

import argparse
import time

from rve.packing import find_overlaps, pack_spheres

CASES = [
    # (phi, n, dim, polydispersity)
    (0.30, 30, 3, None),
    (0.55, 30, 3, None),
    (0.50, 500, 3, None),
    (0.60, 500, 3, None),
    (0.62, 500, 3, None),
    (0.60, 500, 3, 0.2),
    (0.60, 2000, 3, None),
    (0.75, 1000, 2, None),
]


def measure(phi: float, n: int, dim: int, polydispersity, *, seed: int = 0, sweeps: int = 1000) -> dict:
    """One case: the second call's wall time and the packing's diagnostics (what the table prints)."""
    kwargs = dict(n=n, dim=dim, polydispersity=polydispersity, seed=seed, mc_sweeps=sweeps)
    pack_spheres(phi, **kwargs)  # JIT / cache load, not timed
    t0 = time.perf_counter()
    p = pack_spheres(phi, **kwargs)
    elapsed = time.perf_counter() - t0
    return {"phi": phi, "n": n, "dim": dim, "polydispersity": polydispersity, "time_s": elapsed,
            "achieved_phi": p.volume_fraction, "mc_sweeps": p.info["mc_sweeps"], "fire_steps": p.info["relax_steps"],
            "mc_acceptance": p.info["mc_acceptance"], "overlaps": len(find_overlaps(p.centers, p.radii, p.box))}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweeps", type=int, default=1000, help="hard-sphere MC sweeps (default 1000)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true", help="only the two 30-sphere cases (smoke test)")
    args = parser.parse_args(argv)
    cases = CASES[:2] if args.quick else CASES

    header = (
        f"{'target phi':>10} {'n':>5} {'dim':>3} {'poly':>5} {'time 2nd [s]':>12} {'achieved phi':>14} "
        f"{'MC sweeps':>9} {'FIRE steps':>10} {'MC acc.':>7} {'overlaps':>8}"
    )
    print(header)
    print("-" * len(header))
    for phi, n, dim, poly in cases:
        r = measure(phi, n, dim, poly, seed=args.seed, sweeps=args.sweeps)
        print(
            f"{phi:>10.3f} {n:>5d} {dim:>3d} {poly if poly else '-':>5} {r['time_s']:>12.3f} "
            f"{r['achieved_phi']:>14.12f} {r['mc_sweeps']:>9d} {r['fire_steps']:>10d} "
            f"{r['mc_acceptance']:>7.3f} {r['overlaps']:>8d}"
        )


if __name__ == "__main__":
    main()

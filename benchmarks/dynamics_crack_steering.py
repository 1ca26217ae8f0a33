"""How the lattice's bond directions steer a dynamic mode-I crack (a first look, not a dissertation benchmark).

    python benchmarks/dynamics_crack_steering.py [--spacing 0.4e-3] [--shells 1 2] [--degrees 0 15 30]

A 40 x 20 mm plate (E = 69 GPa, nu = 0.3, rho = 2700, plane stress, hex lattice) with a 10 mm edge
crack at mid-height is pulled apart by its top and bottom strips (0.4 m/s each, ramped over 10 us)
for 60 us; a critical stretch of 1.5e-3 on every bond. Prints, per shell count and lattice
rotation, the broken bonds ahead of the pre-crack, the angle of a straight-line fit through their
midpoints (0 = the mode-I plane), their spread across it, and the mean speed of the tip (the
farthest broken-bond midpoint along x joined to the pre-crack tip by broken bonds,
``solvers.dynamics.run(crack_origin=...)``; ``--farthest``: of any broken bond) against the
Rayleigh speed.
"""

from __future__ import annotations

import argparse

import numpy as np

import rve
from lattice import CriticalStretch, FailureCriteria
from lattice.specimen import Box, Crack, specimen
from solvers.dynamics import Load, run, specimen_masses
from solvers.explicit import stable_time_step

GLASS = rve.Isotropic(E=69e9, nu=0.3, density=2700.0)
L, H = 40e-3, 20e-3


def rayleigh_speed(E: float, nu: float, rho: float) -> float:
    """Rayleigh speed [m/s] in plane stress (the root of the Rayleigh equation, nu' = nu / (1 + nu))."""
    nu2 = nu / (1 + nu)
    cs = np.sqrt(E / (2 * (1 + nu)) / rho)
    k2 = (1 - 2 * nu2) / (2 * (1 - nu2))  # (cs / cl)^2 with the plane-strain formula at nu'
    roots = np.roots([1, -8, 24 - 16 * k2, -16 * (1 - k2)])  # x = (cR / cs)^2
    x = min(r.real for r in roots if abs(r.imag) < 1e-12 and 0 < r.real < 1)
    return float(cs * np.sqrt(x))


def case(shells: int, degrees: float, spacing: float, connected: bool) -> dict:
    pull = lambda t: 0.4 * min(t / 10e-6, 1.0)  # noqa: E731
    loads = [Load("top", Box((-1, H - 1e-3), (1, 1)), "velocity", 1, pull),
             Load("bottom", Box((-1, -1), (1, 1e-3)), "velocity", 1, lambda t: -pull(t))]
    plate = specimen(GLASS, "hex", (L, H), spacing, shells=shells, orientation=np.radians(degrees), plane="stress",
                     cracks=[Crack((0.0, H / 2), (10e-3, 0.0))])
    dt = 0.9 * stable_time_step(plate.model, specimen_masses(plate))
    region = Box((10.5e-3, 2e-3), (L - 1e-3, H - 2e-3))
    r = run(plate, dt, int(60e-6 / dt), every=int(2e-6 / dt), loads=loads,
            criteria=FailureCriteria(CriticalStretch(1.5e-3)), crack_direction=(1.0, 0.0), crack_region=region,
            crack_origin=(10e-3, H / 2) if connected else None)
    m = plate.model
    mid = m.positions[m.bonds[:, 0]] + 0.5 * m.vectors
    sel = (r.state.broken_at >= 0) & region.contains(mid)
    x, y = mid[sel, 0], mid[sel, 1]
    tip, t = r.history["crack_tip_m"].to_numpy(), r.history["time_s"].to_numpy()
    ok = np.isfinite(tip) & (tip < L - 2e-3)
    return dict(particles=m.n_particles, broken=int(sel.sum()),
                angle=float(np.degrees(np.arctan(np.polyfit(x, y, 1)[0]))) if sel.sum() > 5 else np.nan,
                spread=float(np.std(y)) if sel.any() else np.nan,
                speed=float(np.polyfit(t[ok], tip[ok], 1)[0]) if ok.sum() > 2 else np.nan)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spacing", type=float, default=0.4e-3)
    ap.add_argument("--shells", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--degrees", type=float, nargs="+", default=[0.0, 15.0, 30.0])
    ap.add_argument("--farthest", action="store_true", help="tip = farthest broken bond (default: the crack grown "
                    "from the pre-crack tip, crack_origin)")
    args = ap.parse_args(argv)
    cR = rayleigh_speed(GLASS.E, GLASS.nu, GLASS.density)
    print(f"Rayleigh speed (plane stress) {cR:.0f} m/s")
    print(f"{'shells':>6} {'rotation':>8} {'particles':>9} {'broken':>6} {'angle deg':>9} {'spread mm':>9} "
          f"{'tip m/s':>8} {'/ cR':>5}")
    for shells in args.shells:
        for deg in args.degrees:
            c = case(shells, deg, args.spacing, not args.farthest)
            print(f"{shells:6d} {deg:8.1f} {c['particles']:9d} {c['broken']:6d} {c['angle']:9.1f} "
                  f"{c['spread'] * 1e3:9.2f} {c['speed']:8.0f} {c['speed'] / cR:5.2f}", flush=True)


if __name__ == "__main__":
    main()

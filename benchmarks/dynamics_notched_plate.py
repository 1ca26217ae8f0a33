"""The edge-notched plate in mode I (dissertation Sec. 2.3.3, Fig. 2.3.8): crack path, angle and speed.

    python benchmarks/dynamics_notched_plate.py [--spacing 0.25e-3] [--shells 1 2 3 4] [--degrees 0 15 30]
                                                [--velocity 0.5] [--figure docs/figures/notched_plate_crack_paths.png]

A 40 x 20 mm plate (x along, y across; plane stress; E = 69 GPa, nu = 0.3, rho = 2700) with a 10 mm
pre-crack from the left edge at mid-height (every bond across it cut; the dissertation removes
particles, but a notch of removed particles must be wider than the longest bond, 2.65 a with 4
shells, or the farther shells bridge it, and the crack then starts anywhere on its blunt end), whose
top and bottom 0.5 mm strips move apart at ``--velocity`` each (ramped over 5 us); bonds break at
the critical stretch that makes the perfect lattice fail at sigma = 200 MPa in uniaxial tension
(``TensileStrength``); 40 us. The dissertation's figure with the dimensions is not in the text we
have, and it pulls very slowly (600,000 steps) for a quasi-static test: this is a dynamic version of
it, at a size that runs in seconds (``examples/dynamics_notched_plate.toml`` is the same case). LEFM
puts the crack on the notch plane (angle 0). Printed per shell count and lattice rotation:
particles, broken bonds, the angle of a line fit through the broken bonds joined to the notch tip
(from x, in degrees) and of its first 5 mm, the crack's largest distance from the notch plane, the
branching point if it splits (``dynamics_paths.branch_point``), the mean tip speed from 12 mm to 36
mm against the Rayleigh speed, and the wall time.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from dynamics_paths import branch_point, crack_points, line_angle, rayleigh_speed, save_crack_figure, tip_speed

import rve
from lattice import FailureCriteria, TensileStrength
from lattice.specimen import Box, Crack, specimen
from solvers.dynamics import Load, run, specimen_masses
from solvers.explicit import stable_time_step

ALUMINIUM = rve.Isotropic(E=69e9, nu=0.3, density=2700.0)
W, H, NOTCH, T, SIGMA, RAMP = 40e-3, 20e-3, 10e-3, 40e-6, 200e6, 5e-6


def plate(spacing: float, shells: int, degrees: float):
    crack = Crack((0.0, H / 2), (NOTCH, 0.0))
    return specimen(ALUMINIUM, "hex", (W, H), spacing, shells=shells, orientation=np.radians(degrees), cracks=[crack],
                    plane="stress")


def case(spacing: float, shells: int, degrees: float, velocity: float, threads: int) -> tuple[dict, np.ndarray]:
    sp = plate(spacing, shells, degrees)
    dt = 0.9 * stable_time_step(sp.model, specimen_masses(sp))
    pull = lambda t: velocity * min(t / RAMP, 1.0)  # noqa: E731
    loads = [Load("top", Box((-1.0, H - 0.5e-3), (1.0, 1.0)), "velocity", 1, pull),
             Load("bottom", Box((-1.0, -1.0), (1.0, 0.5e-3)), "velocity", 1, lambda t: -pull(t))]
    tip = (NOTCH, H / 2)
    t0 = time.perf_counter()
    steps = int(np.ceil(T / dt))
    r = run(sp, dt, steps, every=max(1, steps // 80), loads=loads, criteria=FailureCriteria(TensileStrength(SIGMA)),
            crack_direction=(1.0, 0.0), crack_origin=tip, threads=threads)
    pts = crack_points(sp, r.state, tip)
    ahead = pts[pts[:, 0] > NOTCH]
    angle, _ = line_angle(ahead, tip)
    early, _ = line_angle(ahead[ahead[:, 0] < NOTCH + 5e-3], tip)
    b = branch_point(pts, tip, spacing, bin_width=1e-3, gap=max(3 * spacing, 0.75e-3))
    return dict(particles=sp.model.n_particles, broken=r.state.n_broken, angle=angle, early=early,
                offset=float(np.abs(ahead[:, 1] - H / 2).max()) if len(ahead) else np.nan,
                reach=float(ahead[:, 0].max()) if len(ahead) else np.nan,
                speed=tip_speed(r.history, 12e-3, 36e-3), wall=time.perf_counter() - t0, **b), pts


def save_figure(panels, path, columns: int) -> None:
    save_crack_figure(panels, path, columns=columns, panel_size=(3.3, 1.9), plate=(W, H), notch=NOTCH,
                      fontsize=7)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spacing", type=float, default=0.25e-3)
    ap.add_argument("--shells", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--degrees", type=float, nargs="+", default=[0.0, 15.0, 30.0])
    ap.add_argument("--velocity", type=float, default=0.5, help="pull of each strip [m/s]")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--figure", help="write the crack of every case to this image (matplotlib)")
    args = ap.parse_args(argv)
    cR = rayleigh_speed(ALUMINIUM.E, ALUMINIUM.nu, ALUMINIUM.density, "stress")
    print(f"Rayleigh speed (plane stress) {cR:.0f} m/s; spacing {args.spacing * 1e3:g} mm; pull {args.velocity:g} m/s")
    print(f"{'shells':>6} {'rotation':>8} {'particles':>9} {'broken':>7} {'angle':>6} {'first 5mm':>9} "
          f"{'offset mm':>9} {'reach mm':>8} {'branch x mm':>11} {'tip m/s':>7} {'/ cR':>5} {'wall s':>7}")
    panels = []
    for shells in args.shells:
        for deg in args.degrees:
            c, pts = case(args.spacing, shells, deg, args.velocity, args.threads)
            print(f"{shells:6d} {deg:8.1f} {c['particles']:9d} {c['broken']:7d} {c['angle']:6.1f} {c['early']:9.1f} "
                  f"{c['offset'] * 1e3:9.2f} {c['reach'] * 1e3:8.1f} {c['x'] * 1e3:11.1f} {c['speed']:7.0f} "
                  f"{c['speed'] / cR:5.2f} {c['wall']:7.1f}", flush=True)
            panels.append((f"{shells} shell(s), {deg:g} deg: {c['angle']:.1f} deg", pts))
    if args.figure:
        save_figure(panels, args.figure, len(args.degrees))


if __name__ == "__main__":
    main()

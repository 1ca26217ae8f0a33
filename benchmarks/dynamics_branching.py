"""Dynamic crack branching (dissertation Sec. 2.3.3, Fig. 2.3.24): the branching point, angle and crack speed.

    python benchmarks/dynamics_branching.py [--spacing 0.25e-3] [--shells 1 2 3 4] [--degrees 0 15]
                                            [--figure docs/figures/branching_crack_paths.png]

A 100 x 40 mm plate (x along, y across; plane stress; E = 32 GPa, nu = 0.2, rho = 2450) with a
pre-crack from the left edge to x = 50 mm at mid-height (every bond across it cut: a notch of
removed particles would have to be wider than the longest bond, 2.65 a with 4 shells, or the
farther shells bridge it), pulled by a total force of 1e5 N on each of its top and bottom
edges (1 MPa on the unit thickness: the dissertation's F = 1e5 N) from t = 0; bonds break at the
critical stretch that makes the perfect lattice fail at sigma = 12 MPa in uniaxial tension
(``TensileStrength``); 60 us (the dissertation's 60,000 steps of 1 ns). The dissertation's
figure with the dimensions is not in the text we have: the plate, notch and traction are those of
the benchmark it follows (Song, Wang and Belytschko 2008; Ha and Bobaru 2010), whose material
constants it uses. Printed per shell count and lattice rotation: particles, steps, broken bonds,
the branching point (``dynamics_paths.branch_point``: the first 1 mm bin of x from which the
damage joined to the notch tip splits in two clusters across y for three bins), the angles of the
two branches from x, the mean tip speed from x = 55 mm to the branching point (or to 95 mm)
against the Rayleigh speed, and the wall time.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from dynamics_paths import branch_point, crack_points, rayleigh_speed, save_crack_figure, tip_speed

import rve
from lattice import FailureCriteria, TensileStrength
from lattice.specimen import Box, Crack, specimen
from solvers.dynamics import Load, run, specimen_masses
from solvers.explicit import stable_time_step

GLASS = rve.Isotropic(E=32e9, nu=0.2, density=2450.0)
W, H, NOTCH, FORCE, T, SIGMA = 100e-3, 40e-3, 50e-3, 1e5, 60e-6, 12e6


def plate(spacing: float, shells: int, degrees: float):
    crack = Crack((0.0, H / 2), (NOTCH, 0.0))
    return specimen(GLASS, "hex", (W, H), spacing, shells=shells, orientation=np.radians(degrees), cracks=[crack],
                    plane="stress")


def case(spacing: float, shells: int, degrees: float, threads: int) -> tuple[dict, np.ndarray]:
    sp = plate(spacing, shells, degrees)
    dt = 0.9 * stable_time_step(sp.model, specimen_masses(sp))
    band = 1.0 * spacing
    loads = [Load("top", Box((-1.0, H - band), (1.0, 1.0)), "force", 1, FORCE),
             Load("bottom", Box((-1.0, -1.0), (1.0, band)), "force", 1, -FORCE)]
    tip = (NOTCH, H / 2)
    t0 = time.perf_counter()
    steps = int(np.ceil(T / dt))
    r = run(sp, dt, steps, every=max(1, steps // 60), loads=loads, criteria=FailureCriteria(TensileStrength(SIGMA)),
            crack_direction=(1.0, 0.0), crack_origin=tip, threads=threads)
    pts = crack_points(sp, r.state, tip)
    b = branch_point(pts, tip, spacing, bin_width=1e-3, gap=max(3 * spacing, 0.75e-3))
    stop = b["x"] if np.isfinite(b["x"]) else 95e-3
    speed = tip_speed(r.history, NOTCH + 5e-3, stop)
    return dict(particles=sp.model.n_particles, steps=r.state.step, broken=r.state.n_broken, speed=speed,
                wall=time.perf_counter() - t0, **b), pts


def save_figure(panels, path) -> None:
    save_crack_figure(panels, path, columns=2, panel_size=(5.2, 2.4), plate=(W, H), notch=NOTCH, fontsize=8)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spacing", type=float, default=0.25e-3)
    ap.add_argument("--shells", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--degrees", type=float, nargs="+", default=[0.0, 15.0])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--figure", help="write the crack of every case to this image (matplotlib)")
    args = ap.parse_args(argv)
    cR = rayleigh_speed(GLASS.E, GLASS.nu, GLASS.density, "stress")
    print(f"Rayleigh speed (plane stress) {cR:.0f} m/s; spacing {args.spacing * 1e3:g} mm")
    print(f"{'shells':>6} {'rotation':>8} {'particles':>9} {'steps':>6} {'broken':>7} {'branch x mm':>11} "
          f"{'upper deg':>9} {'lower deg':>9} {'spread mm':>9} {'tip m/s':>7} {'/ cR':>5} {'wall s':>7}")
    panels = []
    for shells in args.shells:
        for deg in args.degrees:
            c, pts = case(args.spacing, shells, deg, args.threads)
            print(f"{shells:6d} {deg:8.1f} {c['particles']:9d} {c['steps']:6d} {c['broken']:7d} {c['x'] * 1e3:11.1f} "
                  f"{c['upper']:9.1f} {c['lower']:9.1f} {c['spread'] * 1e3:9.2f} {c['speed']:7.0f} "
                  f"{c['speed'] / cR:5.2f} {c['wall']:7.1f}", flush=True)
            label = f"branch at {c['x'] * 1e3:.1f} mm" if np.isfinite(c["x"]) else "no branching"
            panels.append((f"{shells} shell(s), {deg:g} deg: {label}", pts, c["x"]))
    if args.figure:
        save_figure(panels, args.figure)


if __name__ == "__main__":
    main()

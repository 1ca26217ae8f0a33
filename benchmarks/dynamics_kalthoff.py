"""The modified Kalthoff-Winkler test (dissertation Sec. 2.3, Fig. 2.3.17): crack angle from the notch tip.

    python benchmarks/dynamics_kalthoff.py [--spacing 1e-3] [--shells 1 2] [--degrees 0 15]

A 100 x 200 mm plate (x across, y up; plane strain; E = 190 GPa, nu = 0.3, rho = 8000) with two
edge notches from the left edge, 50 mm long and 1.5 mm wide, at y = 75 and 125 mm; the left edge
between them moves at v0 = 10 m/s along x from t = 0 (the dissertation's constant velocity, no
projectile); bonds break at the critical stretch that makes the perfect lattice fail at
sigma = 2.02 GPa in uniaxial tension (``TensileStrength``); 90 us. Printed per shell count and
lattice rotation: particles, steps, broken bonds, and the angle of the crack that grows from the
upper notch tip (a straight-line fit through the midpoints of the broken bonds joined to the tip,
``solvers.dynamics.run(crack_origin=...)``, measured from the notch direction x; the dissertation
and the experiment give about 70 degrees), its length, the speed of its tip and the wall time. The
tip is the highest broken bond joined to the notch tip (recorded 90 times); its speed is the slope
of a line fit of the tip's height against time from 2 mm above the notch tip to 90 % of the crack's
final height, divided by the sine of the crack angle (the speed along the crack), and is given
beside the plane-strain Rayleigh speed c_R of the continuum.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from dynamics_paths import rayleigh_speed, tip_speed

import rve
from lattice import FailureCriteria, TensileStrength
from lattice.specimen import Box, specimen
from solvers.dynamics import Load, run, specimen_masses
from solvers.explicit import stable_time_step

STEEL = rve.Isotropic(E=190e9, nu=0.3, density=8000.0)
W, H, NOTCH, GAP, V0, T = 100e-3, 200e-3, 50e-3, 1.5e-3, 10.0, 90e-6


def plate(spacing: float, shells: int, degrees: float):
    notches = [Box((-1.0, y - GAP / 2), (NOTCH, y + GAP / 2)) for y in (75e-3, 125e-3)]
    return specimen(STEEL, "hex", (W, H), spacing, shells=shells, orientation=np.radians(degrees), holes=notches)


def crack_angle(sp, state, tip, link):
    """(degrees from +x, length [m]) of the line fit through the broken bonds joined to ``tip``."""
    from solvers.dynamics import _connected_to

    m = sp.model
    mid = m.positions[m.bonds[:, 0]] + 0.5 * m.vectors
    broken = np.flatnonzero(state.broken_at >= 0)
    pts = mid[broken][_connected_to(mid[broken], np.asarray(tip), link)]
    pts = pts[pts[:, 1] > tip[1]]  # the branch that runs upward from the upper notch
    if len(pts) < 5:
        return np.nan, 0.0
    d = pts - np.asarray(tip)
    u = np.linalg.svd(d - d.mean(0))[2][0]  # principal direction of the crack points
    u = u if u @ d.mean(0) > 0 else -u
    return float(np.degrees(np.arctan2(u[1], u[0]))), float(np.max(d @ u))


def crack_speed(history, y0: float, angle: float, length: float) -> float:
    """Speed [m/s] along the crack: the tip's rise from ``y0 + 2 mm`` to 90 % of its final rise, over sin(angle)."""
    if not np.isfinite(angle) or length <= 0:
        return np.nan
    rise = length * np.sin(np.radians(angle))
    return tip_speed(history, y0 + 2e-3, y0 + 0.9 * rise) / np.sin(np.radians(angle))


def save_figure(panels, path) -> None:
    """One panel per case: the broken bonds' midpoints, the notches and the impact edge."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(2.4 * len(panels), 4.4), squeeze=False)
    for ax, (title, pts) in zip(axes[0], panels):
        ax.plot(pts[:, 0] * 1e3, pts[:, 1] * 1e3, ",", color="k")
        for y in (75.0, 125.0):
            ax.fill_between([0, NOTCH * 1e3], y - 0.75, y + 0.75, color="tab:red")
        ax.plot([0, 0], [76.5, 123.5], color="tab:blue", lw=3)
        ax.set(xlim=(0, W * 1e3), ylim=(0, H * 1e3), aspect="equal", title=title, xlabel="x [mm]")
        ax.title.set_fontsize(8)
    axes[0][0].set_ylabel("y [mm]")
    fig.tight_layout()
    fig.savefig(path, dpi=150)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spacing", type=float, default=1e-3)
    ap.add_argument("--shells", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--degrees", type=float, nargs="+", default=[0.0, 15.0])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--figure", help="write the broken bonds of every case to this image (matplotlib)")
    args = ap.parse_args(argv)
    criteria = FailureCriteria(TensileStrength(2.02e9))
    tip = (NOTCH, 125e-3 + GAP / 2)
    print(f"{'shells':>6} {'rotation':>8} {'particles':>9} {'steps':>6} {'broken':>7} {'angle deg':>9} "
          f"{'length mm':>9} {'tip m/s':>8} {'/ c_R':>6} {'wall s':>7}")
    c_r = rayleigh_speed(STEEL.E, STEEL.nu, STEEL.density, "strain")
    panels = []
    for shells in args.shells:
        for deg in args.degrees:
            sp = plate(args.spacing, shells, deg)
            dt = 0.9 * stable_time_step(sp.model, specimen_masses(sp))
            impact = Load("impact", Box((-1.0, 75e-3 + GAP), (2 * args.spacing, 125e-3 - GAP)), "velocity", 0, V0)
            t0 = time.perf_counter()
            r = run(sp, dt, int(T / dt), every=max(1, int(T / dt) // 90), loads=[impact], criteria=criteria,
                    crack_direction=(0.0, 1.0), crack_origin=tip, threads=args.threads)
            link = 1.01 * float(np.linalg.norm(sp.model.vectors, axis=1).max())
            angle, length = crack_angle(sp, r.state, tip, link)
            speed = crack_speed(r.history, tip[1], angle, length)
            print(f"{shells:6d} {deg:8.1f} {sp.model.n_particles:9d} {r.state.step:6d} {r.state.n_broken:7d} "
                  f"{angle:9.1f} {length * 1e3:9.1f} {speed:8.0f} {speed / c_r:6.2f} {time.perf_counter() - t0:7.1f}",
                  flush=True)
            m = sp.model
            mid = m.positions[m.bonds[:, 0]] + 0.5 * m.vectors
            panels.append((f"{shells} shell(s), {deg:g} deg: {angle:.1f} deg", mid[r.state.broken_at >= 0]))
    if args.figure:
        save_figure(panels, args.figure)


if __name__ == "__main__":
    main()

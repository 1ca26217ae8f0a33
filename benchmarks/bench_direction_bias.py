"""Direction bias of lattice strength: first-break and peak uniaxial strength of an isotropic material
(E = 70 GPa, nu = 0.25, one critical stretch on every bond, calibrated to 100 MPa first break along
[100]) over quasi-uniform directions on the sphere, for every 3D lattice and shell count.

``python benchmarks/bench_direction_bias.py [N_DIRECTIONS]`` (default 500) prints one row per lattice:
max/min of the first-break and of the peak stress over the directions, the directions where they
occur, and the seconds it took. The perfect lattice breaks by direction groups on affine states
(``lattice.failure.perfect_lattice_strength``), so every direction costs a few small evaluations.
The directions are [100], [110], [111], [210], [211] and ``N`` Fibonacci points on the half sphere.
"""

import sys
import time
import warnings

import numpy as np


def fibonacci_directions(n: int) -> np.ndarray:
    """``n`` quasi-uniform unit vectors on the upper half sphere (a direction and its opposite load alike)."""
    i = np.arange(n) + 0.5
    z = i / n  # uniform in cos(theta) on [0, 1]
    phi = np.pi * (1 + 5**0.5) * i
    r = np.sqrt(1 - z**2)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def main(n: int) -> None:
    import rve
    from lattice.calibration import CalibrationError, calibrate, calibrate_directions
    from lattice.failure import _perfect_curve

    warnings.simplefilter("ignore")
    mat = rve.Isotropic(E=70e9, nu=0.25)
    dirs = fibonacci_directions(n)
    print(f"{n} directions; isotropic E = 70 GPa, nu = 0.25; one critical stretch calibrated to a first break of "
          "100 MPa along [100]")
    print("| lattice | shells | first break max/min (range, MPa) | peak max/min (range, MPa) | peak/first along "
          "[100] | weakest direction | s |")
    print("|---|---|---|---|---|---|---|")
    special = np.array([[1, 0, 0], [1, 1, 0], [1, 1, 1], [2, 1, 0], [2, 1, 1]], float)
    dirs = np.vstack([special / np.linalg.norm(special, axis=1)[:, None], dirs])
    for structure, shells in (("sc", 2), ("bcc", 2), ("bcc", 3), ("bcc", 4), ("fcc", 2), ("fcc", 3)):
        t0 = time.perf_counter()
        try:
            params = calibrate(mat, structure, shells=shells)
            how = "springs + volumetric"
        except CalibrationError:  # more shells: one spring per bond direction (lattice.calibrate_directions)
            try:
                params = calibrate_directions(mat.stiffness_for(3), structure, shells=shells)
                how = "direction springs"
            except CalibrationError as exc:
                print(f"| {structure} | {shells} | not representable: {str(exc)[:90]} | | | | |", flush=True)
                continue
        unit = np.ones(params.structure.n_groups)
        f1 = _perfect_curve(params, np.eye(3)[0], unit, "stretch")[0]
        alpha = unit * (100e6 / f1)  # first break 100 MPa along [100] (the curve is linear in the thresholds)
        res = np.array([_perfect_curve(params, d, alpha, "stretch") for d in dirs])
        f, p = res[:, 0], res[:, 1]
        weak = np.round(dirs[np.argmin(f)], 3).tolist()
        print(f"| {structure} | {shells} ({how}) | {f.max() / f.min():.3f} ({f.min() / 1e6:.1f}-{f.max() / 1e6:.1f}) | "
              f"{p.max() / p.min():.3f} ({p.min() / 1e6:.1f}-{p.max() / 1e6:.1f}) | {p[0] / f[0]:.3f} | {weak} | "
              f"{time.perf_counter() - t0:.1f} |", flush=True)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 500)

"""Direction bias of lattice strength, and three ideas to reduce it (issue 20, item 3).

An isotropic block (E = 70 GPa, nu = 0.25), one critical stretch on every bond, calibrated to a first
break of 100 MPa along [100] (``TensileStrength(100e6)``, i.e. ``alpha = 1/700`` on every lattice:
each has a bond along [100], which carries the axial strain sigma/E), is loaded in uniaxial tension
along many directions. The perfect lattice breaks by whole direction groups on affine states
(``lattice.failure.perfect_lattice_strength``), so one direction costs a few 6 x 6 solves.

``python benchmarks/bench_direction_bias.py [N_DIRECTIONS [SECTION ...]]`` (default 500 and every
section; about 21 minutes on the 2-core machine at load 5-7, most of it ``fits`` and ``cost``) prints

1. ``table``: first-break and peak stress, max/min and range over ``N`` Fibonacci directions on the
   half sphere (a direction and its opposite load alike), and the refined extremes: the first break
   in closed form (``alpha E / ((1 + nu) c - nu)``, ``c`` the largest ``(n_b . m)^2`` over the bond
   directions, minimised over the sphere), the peak on a grid of the fundamental triangle
   [100]-[110]-[111] (the response has the cube's symmetry) plus Nelder-Mead;
2. ``bcc3``: the peak over bcc 3's family of spring splits; ``split``: first and peak spread over nu,
   and with the two spring rules of bcc 4 and fcc 3;
3. ``fits``: per-shell threshold factors fitted to minimise the spread of the peak (the first-break
   spread cannot be lowered by any per-group thresholds: ``tests/lattice/test_direction_bias.py``);
4. ``principal``: a criterion on the particle's principal strain instead of single bonds, on the
   perfect lattice;
5. ``cost``: time per solve of the fracture solver on the 30-sphere composite of ``bench_strength.py``
   at about the same particle count on every lattice.

Lattices: sc 2, bcc 2, fcc 2, and bcc 3, bcc 4, fcc 3, whose one-spring-per-shell fits of an isotropic
stiffness are not unique: ``lattice.calibrate`` takes the member with equal bond-strain stiffness
``k l^2`` over the shells ('shell-equal'); bcc 4 and fcc 3 also with the direction fit of
``lattice.calibration.calibrate_directions`` (the springs of the global-lattice polycrystal). The
bcc 3 family at nu = 1/4 is ``k = (3 t, 28 + t, 28 - t) GPa m`` for the <111>, <100>,
<110> shells, ``0 <= t <= 28`` (t = 28 is bcc 2); calibrate takes t = 12.5 (equal k l^2), and the
peak is shown over t.

The fast per-group curve (``GroupLattice``) is checked against ``lattice.failure._perfect_curve``
(the model-based route, itself tested against the fracture solver) on 20 directions per lattice.
"""

from __future__ import annotations

import sys
import time
import warnings

import numpy as np

E, NU, SIGMA = 70e9, 0.25, 100e6
ALPHA = SIGMA / E
_E0 = np.eye(6)[0]


def fibonacci_directions(n: int) -> np.ndarray:
    """``n`` quasi-uniform unit vectors on the upper half sphere (a direction and its opposite load alike)."""
    i = np.arange(n) + 0.5
    z = i / n  # uniform in cos(theta) on [0, 1]
    phi = np.pi * (1 + 5**0.5) * i
    r = np.sqrt(1 - z**2)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def zone_directions(n: int) -> np.ndarray:
    """Grid of the fundamental triangle [100]-[110]-[111] (edges and corners included), (n+1)(n+2)/2 points."""
    A, B, C = np.eye(3)[0], np.array([1.0, 1, 0]) / 2**0.5, np.ones(3) / 3**0.5
    pts = [i * A + j * B + (n - i - j) * C for i in range(n + 1) for j in range(n + 1 - i)]
    pts = np.array(pts)
    return pts / np.linalg.norm(pts, axis=1)[:, None]


def to_zone(m: np.ndarray) -> np.ndarray:
    """The image of ``m`` in the fundamental triangle (|components| sorted, descending)."""
    return -np.sort(-np.abs(m), axis=-1)


class GroupLattice:
    """Affine states of a perfect lattice with some direction groups broken (the energy of
    ``lattice.calibration``: a broken bond drops out of its springs and of its volumetric cell)."""

    def __init__(self, params):
        from lattice.calibration import bond_strain_rows

        st = params.structure
        v = st.vectors * params.spacing
        L = np.linalg.norm(v, axis=1)
        self.structure, self.group, self.vcell = st, st.group, st.vcell
        self.lc = bond_strain_rows(v / L[:, None]) * (0.5 * L)[:, None]  # l_b c_b
        self.c_rep = bond_strain_rows(v[st.half] / L[st.half, None])  # bond strain rows of each group
        k, tau = params.k[st.group], params.tau[st.group]
        V = st.particle_volume * params.spacing**3
        G, nc = st.n_groups, st.n_vcells
        # per group: spring stiffness (6, 6); per cell and group: sums of tau l c and of l c (6,)
        self.Kg = np.zeros((G, 6, 6))
        self.Pg, self.Sg = np.zeros((nc, G, 6)), np.zeros((nc, G, 6))
        for b in range(len(v)):
            g, c = st.group[b], st.vcell[b]
            self.Kg[g] += k[b] * np.outer(self.lc[b], self.lc[b]) / V
            self.Pg[c, g] += tau[b] * self.lc[b] / np.sqrt(V)
            self.Sg[c, g] += self.lc[b] / np.sqrt(V)
        self.volumetric = bool(np.any(tau != 0))

    def stiffness(self, intact: np.ndarray) -> np.ndarray:
        """Secant Voigt stiffness of the lattice whose groups ``intact`` (bool per group) remain."""
        w = intact.astype(float)
        C = np.tensordot(w, self.Kg, axes=1)
        if self.volumetric:
            P, S = self.Pg.transpose(0, 2, 1) @ w, self.Sg.transpose(0, 2, 1) @ w  # (cells, 6)
            C = C + 0.5 * (P.T @ S + S.T @ P)
        return C

    def response(self, intact: np.ndarray, N: np.ndarray, Q: np.ndarray):
        """(group strains, path stress, strain) per unit axial strain of the uniaxial stress ``N``
        (``Q``: the stresses orthogonal to it, which vanish), or None when the groups cannot carry it."""
        C = self.stiffness(intact)
        M = np.vstack([N[None, :], Q @ C])
        sv = np.linalg.svd(M, compute_uv=False)
        if not sv.min() > 1e-12 * sv.max():
            return None
        e = np.linalg.solve(M, _E0)
        return self.c_rep @ e, float(e @ C @ e), e


def stress_dyad(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Voigt stress of ``m (x) m`` and the five stresses orthogonal to it."""
    from lattice.failure import _stress_voigt

    N = _stress_voigt(np.asarray(m, float))
    return N, np.linalg.svd(N[None, :])[2][1:]


def perfect_curve(gl: GroupLattice, m: np.ndarray, alpha: np.ndarray) -> tuple[float, float]:
    """(first break, peak) of ``lattice.failure._perfect_curve`` (stretch), on groups."""
    from lattice.failure import _STOP_RATIO, _TIE_TOL

    N, Q = stress_dyad(m)
    intact = np.ones(gl.structure.n_groups, dtype=bool)
    first, peak = None, 0.0
    while True:
        resp = gl.response(intact, N, Q)
        if resp is None:
            return first, peak
        mu = resp[0]
        live = intact & (mu > 1e-9 * np.abs(mu[intact]).max())
        r = np.where(live, mu / alpha, 0.0)
        if not r.max() > 0:
            return first, peak
        lam = 1.0 / float(r.max())
        first = lam * resp[1] if first is None else first
        peak = max(peak, lam * resp[1])
        over = r >= (1.0 - _TIE_TOL) * r.max()
        while over.any():  # the avalanche at this axial strain
            intact &= ~over
            resp = gl.response(intact, N, Q)
            if resp is None or lam * resp[1] <= _STOP_RATIO * peak:
                return first, peak
            over = intact & (resp[0] > 0) & (lam * resp[0] >= (1.0 - _TIE_TOL) * alpha)


def principal_strain_curve(gl: GroupLattice, m: np.ndarray, eps_c: float, kappa: float) -> tuple[float, float]:
    """(first break, peak) of a particle criterion: when the principal strain of a particle (the
    affine strain: any fit of an affine field returns it) reaches ``eps_c``, its bonds in tension with
    a strain of at least ``kappa`` times the principal strain break (every particle alike)."""
    from lattice.failure import _STOP_RATIO, _TIE_TOL
    from rve.tensors import strain_tensor_from_voigt

    N, Q = stress_dyad(m)
    intact = np.ones(gl.structure.n_groups, dtype=bool)
    first, peak, lam = None, 0.0, 0.0
    while True:
        resp = gl.response(intact, N, Q)
        if resp is None:
            return first, peak
        s, s_hat, e = resp
        e1 = float(np.linalg.eigvalsh(strain_tensor_from_voigt(e))[-1])
        lam = max(lam, eps_c / e1)  # the axial strain never decreases along the path
        if lam * s_hat < _STOP_RATIO * peak:
            return first, peak
        first = lam * s_hat if first is None else first
        peak = max(peak, lam * s_hat)
        brk = intact & (s > 0) & (s >= kappa * e1 * (1.0 - _TIE_TOL))
        if not brk.any():
            return first, peak
        intact &= ~brk


def lattices(nu: float = NU, direction_fits: bool = True):
    """(label, BondParameters, how, bonds per particle) of every 3D lattice and shell count: the springs
    of ``lattice.calibrate`` (bcc 3-4 and fcc 3: the shell fit with equal k l^2), and on bcc 4 and
    fcc 3 also the direction fit of ``calibrate_directions`` (the global-lattice polycrystal's)."""
    import rve
    from lattice.calibration import calibrate, calibrate_directions
    from lattice.structures import get_structure

    mat = rve.Isotropic(E=E, nu=nu)
    out = []
    for name, shells in (("sc", 2), ("bcc", 2), ("bcc", 3), ("bcc", 4), ("fcc", 2), ("fcc", 3)):
        z = len(get_structure(name, shells).vectors)
        p = calibrate(mat, name, shells=shells)
        out.append((f"{name} {shells}", p, p.scheme, z))
        if direction_fits and shells >= 3 and (name, shells) != ("bcc", 3):
            out.append((f"{name} {shells}", calibrate_directions(mat.stiffness_for(3), name, shells=shells),
                        "direction fit", z))
    return out


def bcc3_params(t: float):
    """bcc 3 shells with springs (3 t, 28e9 + t, 28e9 - t) N/m per shell (cell edge 1 m), tau = 0:
    the one-parameter family reproducing E = 70 GPa, nu = 0.25 (the shell fit's null space)."""
    from lattice.calibration import BondParameters
    from lattice.structures import get_structure

    st = get_structure("bcc", 3)
    k_shell = np.array([3 * t, 28e9 + t, 28e9 - t])
    return BondParameters(st, k_shell[st.shell[st.half]], np.zeros(st.n_groups), 1.0)


def first_break_sup(st) -> tuple[float, np.ndarray]:
    """(smallest c over the sphere, where): c(m) = max_b (n_b . m)^2 (closed form of the first break)."""
    from scipy.optimize import minimize

    u = st.vectors[st.half] / np.linalg.norm(st.vectors[st.half], axis=1)[:, None]
    m = to_zone(fibonacci_directions(40000))
    c = ((m @ u.T) ** 2).max(axis=1)
    best = (np.inf, None)
    for i in np.argsort(c)[:5]:
        f = lambda x: float(((u @ (x / np.linalg.norm(x))) ** 2).max())
        r = minimize(f, m[i], method="Nelder-Mead", options=dict(xatol=1e-12, fatol=1e-15, maxiter=5000))
        best = min(best, (r.fun, to_zone(r.x / np.linalg.norm(r.x))), key=lambda t: t[0])
    return best


def first_break_closed_form(c: float) -> float:
    return ALPHA * E / ((1 + NU) * c - NU)


def peak_extremes(gl: GroupLattice, alpha: np.ndarray, n_grid: int = 40) -> tuple:
    """((min, where), (max, where)) of the peak over the fundamental triangle: grid then Nelder-Mead."""
    from scipy.optimize import minimize

    Z = zone_directions(n_grid)
    pk = np.array([perfect_curve(gl, d, alpha)[1] for d in Z])
    out = []
    for sign in (1.0, -1.0):
        def f(x, sign=sign):
            return sign * perfect_curve(gl, x / np.linalg.norm(x), alpha)[1]

        best = (sign * pk).argmin()
        r = minimize(f, Z[best], method="Nelder-Mead", options=dict(xatol=1e-6, fatol=1e-3, maxiter=400))
        val, where = (r.fun, r.x) if r.fun < sign * pk[best] else (sign * pk[best], Z[best])
        out.append((sign * val, to_zone(where / np.linalg.norm(where))))
    return tuple(out)


def check_against_model(gl: GroupLattice, params, alpha: np.ndarray) -> float:
    """Largest relative difference of (first, peak) to ``lattice.failure._perfect_curve`` on 20 directions."""
    from lattice.failure import _perfect_curve

    err = 0.0
    for d in fibonacci_directions(20):
        a = np.array(perfect_curve(gl, d, alpha))
        b = np.array(_perfect_curve(params, d, alpha, "stretch"))
        err = max(err, float(np.abs(a - b).max() / b.max()))
    return err


def fmt_dir(m) -> str:
    m = np.asarray(m, float)
    return "[" + " ".join(f"{x:.3f}" for x in m) + "]"


def table(n: int) -> None:
    dirs = fibonacci_directions(n)
    print(f"\n## 1. Anisotropy: {n} Fibonacci directions on the half sphere; refined extremes\n")
    print("| lattice | springs | bonds/particle | first break max/min (min-max MPa) | refined max/min (strongest "
          "direction) | peak max/min (min-max MPa) | refined (min, max MPa) | peak/first [100] | check | s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for label, p, how, z in lattices():
        t0 = time.perf_counter()
        gl = GroupLattice(p)
        alpha = np.full(p.structure.n_groups, ALPHA)
        res = np.array([perfect_curve(gl, d, alpha) for d in dirs])
        f, pk = res[:, 0], res[:, 1]
        c_min, where = first_break_sup(p.structure)
        f_sup = first_break_closed_form(c_min) / (ALPHA * E)
        (p_lo, w_lo), (p_hi, w_hi) = peak_extremes(gl, alpha)
        along = perfect_curve(gl, np.eye(3)[0], alpha)
        err = check_against_model(gl, p, alpha)
        print(f"| {label} | {how} | {z} | {f.max() / f.min():.3f} ({f.min() / 1e6:.1f}-{f.max() / 1e6:.1f}) | "
              f"{f_sup:.4f} ({fmt_dir(where)}) | "
              f"{pk.max() / pk.min():.3f} ({pk.min() / 1e6:.1f}-{pk.max() / 1e6:.1f}) | "
              f"{p_hi / p_lo:.3f} ({p_lo / 1e6:.1f} at {fmt_dir(w_lo)}, {p_hi / 1e6:.1f} at {fmt_dir(w_hi)}) | "
              f"{along[1] / along[0]:.3f} | {err:.0e} | {time.perf_counter() - t0:.1f} |", flush=True)


def bcc3_family() -> None:
    print("\n## bcc 3: the peak depends on the free spring t (the first break does not)\n")
    print("| t [GPa m] | springs <111>, <100>, <110> | first max/min | peak max/min (min-max MPa) |")
    print("|---|---|---|---|")
    Z = zone_directions(30)
    for t in (2e9, 7e9, 14e9, 21e9, 27e9):
        p = bcc3_params(t)
        gl = GroupLattice(p)
        alpha = np.full(p.structure.n_groups, ALPHA)
        res = np.array([perfect_curve(gl, d, alpha) for d in Z])
        f, pk = res[:, 0], res[:, 1]
        print(f"| {t / 1e9:g} | {3 * t / 1e9:g}, {28 + t / 1e9:g}, {28 - t / 1e9:g} | {f.max() / f.min():.3f} | "
              f"{pk.max() / pk.min():.3f} ({pk.min() / 1e6:.1f}-{pk.max() / 1e6:.1f}) |", flush=True)


def spread(gl: GroupLattice, factors: np.ndarray, Z: np.ndarray) -> tuple[float, float, float, float]:
    """(first max/min, peak max/min, min first, min peak) over ``Z`` with per-shell factors."""
    alpha = ALPHA * factors[gl.structure.shell[gl.structure.half]]
    res = np.array([perfect_curve(gl, d, alpha) for d in Z])
    return (res[:, 0].max() / res[:, 0].min(), res[:, 1].max() / res[:, 1].min(), res[:, 0].min(), res[:, 1].min())


def fit_shell_factors(gl: GroupLattice, Z: np.ndarray) -> tuple[np.ndarray, float]:
    """Per-shell factors (the first shell's is 1) minimising the peak max/min over ``Z``: a grid of
    factors 0.5-1.4 per free shell, then Nelder-Mead on their logarithms from the best grid point."""
    from itertools import product

    from scipy.optimize import minimize

    ns = gl.structure.n_shells
    obj = lambda x: spread(gl, np.exp(np.r_[0.0, x]), Z)[1]
    grid = [np.array(x) for x in product(np.log([0.5, 0.7, 1.0, 1.4]), repeat=ns - 1)]
    vals = [obj(x) for x in grid]
    x0 = grid[int(np.argmin(vals))]
    r = minimize(obj, x0, method="Nelder-Mead", options=dict(xatol=1e-3, fatol=1e-5, maxfev=80 * (ns - 1),
                                                              initial_simplex=x0 + np.vstack([np.zeros(ns - 1),
                                                                                              0.15 * np.eye(ns - 1)])))
    best = (r.fun, r.x) if r.fun < min(vals) else (min(vals), x0)
    return np.exp(np.r_[0.0, best[1]]), best[0]


def shell_factor_fits() -> None:
    print("\n## 2. Per-shell thresholds fitted to the peak spread (fit on a 10-step triangle grid, "
          "checked on a 40-step one)\n")
    print("| lattice | factors per shell | first max/min | peak max/min | min first, min peak [MPa] | uniform: first, "
          "peak max/min | s |")
    print("|---|---|---|---|---|---|---|")
    Zfit, Zchk = zone_directions(10), zone_directions(40)
    for label, p, _how, _z in lattices():
        t0 = time.perf_counter()
        gl = GroupLattice(p)
        factors, _ = fit_shell_factors(gl, Zfit)
        f, pk, f0, p0 = spread(gl, factors, Zchk)
        fu, pu, *_ = spread(gl, np.ones(p.structure.n_shells), Zchk)
        print(f"| {label} | {', '.join(f'{x:.3f}' for x in factors)} | {f:.3f} | {pk:.3f} | {f0 / 1e6:.1f}, "
              f"{p0 / 1e6:.1f} | {fu:.3f}, {pu:.3f} | {time.perf_counter() - t0:.1f} |", flush=True)


def principal_strain() -> None:
    print("\n## 3. Particle principal-strain criterion on the perfect lattice (eps_c = 1/700; 20-step triangle "
          "grid, 231 directions)\n")
    print("| lattice | kappa = 0: first, peak max/min | kappa = 0.5 | kappa = 0.8 | first break [MPa] |")
    print("|---|---|---|---|---|")
    Z = zone_directions(20)
    for label, p, how, _z in lattices():
        gl = GroupLattice(p)
        cells, f_all = [], []
        for kappa in (0.0, 0.5, 0.8):
            res = np.array([principal_strain_curve(gl, d, ALPHA, kappa) for d in Z])
            f_all.append(res[:, 0])
            cells.append(f"{res[:, 0].max() / res[:, 0].min():.4f}, {res[:, 1].max() / res[:, 1].min():.3f}")
        f_all = np.concatenate(f_all)
        print(f"| {label} ({how}) | {' | '.join(cells)} | {f_all.min() / 1e6:.3f}-{f_all.max() / 1e6:.3f} |",
              flush=True)


def spring_split() -> None:
    print("\n## Over nu, and the spring split of bcc 3, bcc 4, fcc 3 (free where one spring per shell is not "
          "unique): first, peak max/min over a 20-step triangle grid (231 directions)\n")
    labels = [f"{label} {how}" for label, _p, how, _z in lattices()]
    print("| nu | " + " | ".join(labels) + " |")
    print("|---|" + "---|" * len(labels))
    Z = zone_directions(20)
    for nu in (0.0, 0.2, 0.25, 0.3, 0.38, 0.45):
        cells = []
        for label, p, how, _z in lattices(nu):
            gl = GroupLattice(p)
            res = np.array([perfect_curve(gl, d, np.full(p.structure.n_groups, ALPHA)) for d in Z])
            tag = "" if f"{label} {how}" in labels else f" ({how})"
            cells.append(f"{res[:, 0].max() / res[:, 0].min():.3f}, {res[:, 1].max() / res[:, 1].min():.3f}{tag}")
        print(f"| {nu:g} | " + " | ".join(cells) + " |", flush=True)


def cost(cells_bcc: int = 12, max_events: int = 40) -> None:
    """Wall time per solve of the fracture solver on the 30-sphere composite of bench_strength.py
    (phi = 0.3, alpha 4e-4 / 8e-4, arithmetic) at about the same particle count on every lattice."""
    import lattice
    import rve
    from lattice.failure import CriticalStretch, FailureCriteria
    from solvers import fracture, loading

    n_target = 2 * cells_bcc**3
    print(f"\n## Cost: first {max_events} events of the 30-sphere composite at ~{n_target} particles, one thread\n")
    print("| lattice | scheme | cells | particles | bonds | bonds/particle | solves | CG it/solve | s/solve | "
          "relative | first break [MPa] | load avg |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    scene = rve.spheres(0.3, n=30, matrix=rve.Isotropic(E=70e9, nu=0.3), inclusion=rve.Isotropic(E=450e9, nu=0.17),
                        seed=0)
    crit = FailureCriteria((CriticalStretch(4e-4), CriticalStretch(8e-4)), interface="arithmetic")
    settings = fracture.FractureSettings(max_events=max_events, threads=1)
    base = None
    for name, shells in (("bcc", 2), ("sc", 2), ("fcc", 2), ("bcc", 3), ("bcc", 4), ("fcc", 3)):
        per_cell = {"sc": 1, "bcc": 2, "fcc": 4}[name]
        cells = int(round((n_target / per_cell) ** (1 / 3)))
        m = lattice.discretize(scene, name, cells=cells, shells=shells)
        fracture.run(m, crit, loading.uniaxial_stress([1, 0, 0]),
                     settings=fracture.FractureSettings(max_events=2, threads=1))  # compile, warm caches
        t0 = time.perf_counter()
        r = fracture.run(m, crit, loading.uniaxial_stress([1, 0, 0]), settings=settings)
        per = (time.perf_counter() - t0) / max(r.info["solves"], 1)
        base = per if base is None else base
        import os

        print(f"| {name} {shells} | {'/'.join(m.report.schemes)} | {cells} | {m.n_particles} | {m.n_bonds} | "
              f"{m.n_bonds / m.n_particles * 2:.0f} | {r.info['solves']} | "
              f"{r.info['iterations'] / max(r.info['solves'], 1):.1f} | {per:.3f} | {per / base:.2f} | "
              f"{r.first_break / 1e6:.1f} | {os.getloadavg()[0]:.1f} |", flush=True)


SECTIONS = ("table", "bcc3", "split", "fits", "principal", "cost")


def main(n: int, sections=SECTIONS) -> None:
    warnings.simplefilter("ignore")
    print("isotropic E = 70 GPa, nu = 0.25; alpha = 1/700 on every bond (= TensileStrength(100e6), first break "
          "along [100]); uniaxial stress")
    run = {"table": lambda: table(n), "bcc3": bcc3_family, "split": spring_split, "fits": shell_factor_fits,
           "principal": principal_strain, "cost": cost}
    for name in sections:
        t0 = time.perf_counter()
        run[name]()
        print(f"\n({name}: {time.perf_counter() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    args = sys.argv[1:]
    main(int(args[0]) if args else 500, tuple(args[1:]) or SECTIONS)

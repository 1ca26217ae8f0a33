"""Strength studies: stress-strain curves to complete failure of periodic RVEs, as pandas tables.

Every study is a pure ``run_strength_case(params) -> dict`` mapped over a grid with
:func:`studies.sweeps.sweep` (one row per run; stresses in MPa, energies in J/m^3, ``seed`` and
``vcpm_version`` recorded); :func:`summarize` gives mean and spread over seeds.

* :func:`volume_fraction_study` - tensile strength against the sphere fraction (0.1-0.5) for the
  arithmetic and harmonic interface rules of the critical stretch, ``alpha_matrix = 4e-4``,
  ``alpha_particle = 8e-4`` (dissertation eq. 4.5.5, Fig. 4.5.7);
* :func:`inclusion_size_study` - against the number of spheres at a fixed fraction (Fig. 4.5.8);
* :func:`polycrystal_study` - grain-boundary strength ``alpha_GB`` (1e-4, 5e-4, 1e-3) against peak
  stress and the fraction of broken bonds on grain boundaries (Figs. 3.3.8-3.3.9);
* :func:`anisotropy_study` - strength of a homogeneous lattice against the loading direction, for
  each lattice and shell count (the failure-surface anisotropy);
* :func:`resolution_study` - strength and dissipated energy of a composite against the lattice
  resolution (a critical stretch makes both depend on the spacing).

:func:`plot_curve` draws a stress-strain curve (matplotlib) and :func:`demo` runs a small case in
a few seconds and returns printable text (for ``vcpm demo``).
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import pandas as pd

import lattice
import rve
from lattice.failure import CriticalStretch, FailureCriteria, TensileStrength, Weibull
from rve.composite import spheres
from solvers import fracture, loading

from .sweeps import grid, sweep

__all__ = ["run_strength_case", "summarize", "volume_fraction_study", "inclusion_size_study", "polycrystal_study",
           "anisotropy_study", "resolution_study", "energy_scaled_alpha", "plot_curve", "plot_summary", "demo", "ALPHA_MATRIX", "ALPHA_PARTICLE"]

#: Critical stretches of the dissertation's composite study (eq. 4.5.5).
ALPHA_MATRIX, ALPHA_PARTICLE = 4e-4, 8e-4
MATRIX = rve.Isotropic(E=70e9, nu=0.3)
PARTICLE = rve.Isotropic(E=450e9, nu=0.17)
#: 2D polycrystal crystal (the dissertation's Eq. 3.3.14 is a 2D anisotropic crystal; we take a cubic metal
#: that the hexagonal and bcc lattices represent with positive springs).
CRYSTAL = rve.Cubic(C11=231.4e9, C12=134.7e9, C44=116.4e9)  # iron


def _scene(p: dict):
    kind = p.get("scene", "composite")
    dim = int(p.get("dim", 3))
    if kind == "composite":
        return spheres(p["phi"], n=int(p.get("n", 30)), matrix=MATRIX, inclusion=PARTICLE, seed=int(p["seed"]),
                       dim=dim, box=1e-3)
    if kind == "polycrystal":
        return rve.polycrystal(int(p.get("grains", 12)), CRYSTAL, dim=dim, seed=int(p["seed"]), box=1e-3)
    if kind == "homogeneous":
        return rve.homogeneous(MATRIX, dim=dim, box=1e-3)
    raise ValueError(f"`scene` must be 'composite', 'polycrystal' or 'homogeneous'; got {kind!r}.")


def energy_scaled_alpha(alpha: float, spacing: float, spacing_ref: float) -> float:
    """Critical stretch that keeps the fracture energy per unit crack area fixed across resolutions.

    A bond of length ``L ~ a`` and spring ``k ~ E a^(d-2)`` breaks at the elongation ``alpha L`` and
    stores ``~ k (alpha a)^2``; a crack crosses ``~ a^-(d-1)`` bonds per unit area, so the energy per
    area is ``G ~ E alpha^2 a``: constant ``G`` needs ``alpha ~ a^(-1/2)``, i.e.
    ``alpha(a) = alpha_ref sqrt(a_ref / a)``.
    """
    return float(alpha * np.sqrt(spacing_ref / spacing))


def _criteria(p: dict, scene, spacing: float | None = None):
    kind = p.get("scene", "composite")
    if kind == "composite":
        am, ap = p.get("alpha_matrix", ALPHA_MATRIX), p.get("alpha_particle", ALPHA_PARTICLE)
        if p.get("alpha_scaling", "constant") == "energy":
            a_ref = float(scene.box[0]) / int(p.get("cells_ref", 16))
            am, ap = energy_scaled_alpha(am, spacing, a_ref), energy_scaled_alpha(ap, spacing, a_ref)
        return FailureCriteria((CriticalStretch(am), CriticalStretch(ap)),
                               interface=p.get("rule", "arithmetic"),
                               disorder=Weibull(p["weibull"], seed=int(p["seed"])) if p.get("weibull") else None)
    if kind == "polycrystal":
        return FailureCriteria(CriticalStretch(p.get("alpha", 5e-4)), grain_boundary=CriticalStretch(p["alpha_gb"]))
    return FailureCriteria(TensileStrength(p.get("sigma_t", 50e6)))


def run_strength_case(params: dict) -> dict:
    """One strength run (flat dict). Keys of ``params``: scene ('composite' | 'polycrystal' |
    'homogeneous'), dim, structure, cells, shells, seed, and per scene: phi, n, rule, alpha_matrix,
    alpha_particle, weibull, alpha_scaling ('constant' or 'energy': ``energy_scaled_alpha`` with the
    spacing of ``cells_ref`` cells as reference) (composite); grains, alpha, alpha_gb (polycrystal);
    sigma_t (homogeneous);
    angle (loading direction in the x-y plane, radians; default 0), max_events, method."""
    p = dict(params)
    dim = int(p.get("dim", 3))
    structure = p.get("structure", "bcc" if dim == 3 else "hex")
    scene = _scene(p)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        model = lattice.discretize(scene, structure, cells=int(p.get("cells", 12)), shells=p.get("shells"))
    t_build = time.perf_counter() - t0
    a = float(p.get("angle", 0.0))
    n = np.array([np.cos(a), np.sin(a), 0.0])[:dim]
    settings = fracture.FractureSettings(method=p.get("method", "auto"), max_events=p.get("max_events"))
    r = fracture.run(model, _criteria(p, scene, model.spacing), loading.uniaxial_stress(n, dim), materials=scene,
                     settings=settings)
    V = model.volume
    kinds = r.broken["kind"].value_counts()
    nb = max(len(r.broken), 1)
    first = r.curve[r.curve.stage == "critical"]
    return {
        "strength_MPa": r.strength / 1e6, "strain_at_peak": r.strain_at_peak,
        "first_break_MPa": float(first.stress.iloc[0]) / 1e6 if len(first) else np.nan,
        "E_path_GPa": r.initial_stiffness / 1e9, "dissipated_J_m3": r.dissipated_energy / V,
        "broken": len(r.broken), "bonds": model.n_bonds, "particles": model.n_particles,
        "broken_interface_fraction": float(kinds.get("interface", 0)) / nb,
        "broken_gb_fraction": float(kinds.get("grain boundary", 0)) / nb,
        "events": r.info["events"], "solves": r.info["solves"], "iterations": r.info["iterations"],
        "status": r.status, "n_floating": r.info["n_floating"], "build_s": t_build, "fracture_s": r.info["wall_time"],
        "spacing_um": model.spacing * 1e6,
    }


def summarize(df: pd.DataFrame, by, values=("strength_MPa", "dissipated_J_m3")) -> pd.DataFrame:
    """Mean, standard deviation, min, max and count of ``values`` grouped by the columns ``by``."""
    by = [by] if isinstance(by, str) else list(by)
    out = df.groupby(by)[list(values)].agg(["mean", "std", "min", "max", "count"])
    out.columns = [f"{v}_{s}" for v, s in out.columns]
    return out.reset_index()


def volume_fraction_study(fractions=(0.1, 0.2, 0.3, 0.4, 0.5), rules=("arithmetic", "harmonic"), seeds=(0, 1, 2),
                          cells: int = 12, dim: int = 3, n: int = 30, progress: bool = False, **extra) -> pd.DataFrame:
    """Strength against sphere fraction for the interface rules (Fig. 4.5.7)."""
    cases = [dict(c, scene="composite", dim=dim, cells=cells, n=n, **extra)
             for c in grid(phi=fractions, rule=rules, seed=seeds)]
    return sweep(cases, run_strength_case, progress=progress)


def inclusion_size_study(counts=(10, 20, 30, 50), phi: float = 0.3, seeds=(0, 1, 2), cells: int = 12, dim: int = 3,
                         progress: bool = False, **extra) -> pd.DataFrame:
    """Strength against the number of spheres (inclusion size) at a fixed fraction (Fig. 4.5.8)."""
    cases = [dict(c, scene="composite", dim=dim, cells=cells, phi=phi, **extra) for c in grid(n=counts, seed=seeds)]
    return sweep(cases, run_strength_case, progress=progress)


def polycrystal_study(alpha_gb=(1e-4, 5e-4, 1e-3), seeds=(0, 1, 2), cells: int = 12, dim: int = 2, grains: int = 12,
                      progress: bool = False, **extra) -> pd.DataFrame:
    """Peak stress and the fraction of broken bonds on grain boundaries against ``alpha_GB`` (Figs. 3.3.8-3.3.9)."""
    cases = [dict(c, scene="polycrystal", dim=dim, cells=cells, grains=grains, **extra)
             for c in grid(alpha_gb=alpha_gb, seed=seeds)]
    return sweep(cases, run_strength_case, progress=progress)


def anisotropy_study(lattices=(("sc", 2), ("bcc", 2), ("fcc", 2), ("hex", 1), ("hex", 2), ("hex", 3), ("hex", 4),
                               ("square", 2)), angles=None, cells: int = 2, progress: bool = False) -> pd.DataFrame:
    """Strength of a homogeneous lattice (sigma_t = 50 MPa calibrated along x) against the direction in x-y."""
    angles = np.linspace(0, np.pi / 2, 7) if angles is None else angles
    cases = []
    for st, sh in lattices:
        dim = lattice.get_structure(st, sh).dim
        for a in angles:
            cases.append(dict(scene="homogeneous", dim=dim, structure=st, shells=sh, cells=cells, angle=float(a), seed=0))
    return sweep(cases, run_strength_case, progress=progress)


def resolution_study(cells=(8, 12, 16), seeds=(0, 1), phi: float = 0.3, n: int = 10, dim: int = 3,
                     scalings=("constant", "energy"), progress: bool = False, **extra) -> pd.DataFrame:
    """Strength and dissipated energy of the composite against the lattice resolution, for a constant
    critical stretch and for the fracture-energy-scaled one (:func:`energy_scaled_alpha`)."""
    cases = [dict(c, scene="composite", dim=dim, phi=phi, n=n, **extra)
             for c in grid(cells=cells, seed=seeds, alpha_scaling=scalings)]
    return sweep(cases, run_strength_case, progress=progress)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _finish(fig, path) -> None:
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=150)
    _pyplot().close(fig)


def plot_curve(result_or_curve, path=None, *, ax=None, label: str | None = None):
    """Stress-strain curve (MPa against the path strain) with the event peaks marked; saves a PNG if ``path``."""
    plt = _pyplot()
    curve = getattr(result_or_curve, "curve", result_or_curve)
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(5.2, 3.6))
    ax.plot(curve.strain * 1e3, curve.stress / 1e6, "-", lw=1.2, label=label)
    crit = curve[curve.stage == "critical"]
    if len(crit):
        k = int(crit.stress.values.argmax())
        ax.plot(crit.strain.values[k] * 1e3, crit.stress.values[k] / 1e6, "o", color="C3", ms=5,
                label="peak" if label is None else None)
    ax.set_xlabel("strain [1e-3]")
    ax.set_ylabel("stress [MPa]")
    ax.grid(alpha=0.3)
    if label is not None or len(crit):
        ax.legend(frameon=False)
    if own:
        _finish(fig, path)
    return ax


def plot_summary(df: pd.DataFrame, x: str, value: str, hue: str | None = None, path=None, *, ax=None,
                 ylabel: str | None = None, logx: bool = False):
    """Mean over seeds with min-max bars of ``value`` against ``x``, one series per ``hue``; PNG if ``path``."""
    plt = _pyplot()
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(5.2, 3.6))
    groups = [(None, df)] if hue is None else list(df.groupby(hue))
    for k, (name, sub) in enumerate(groups):
        g = sub.groupby(x)[value]
        mean, lo, hi = g.mean(), g.min(), g.max()
        shift = (k - (len(groups) - 1) / 2) * 0.01 * (float(df[x].max()) - float(df[x].min()) or 1.0)
        ax.errorbar(mean.index + (0 if logx else shift), mean.values, yerr=[mean - lo, hi - mean], fmt="o-",
                    capsize=3, label=None if name is None else f"{hue} = {name}")
    if logx:
        ax.set_xscale("log")
    ax.set_xlabel(x)
    ax.set_ylabel(ylabel or value)
    ax.grid(alpha=0.3)
    if hue is not None:
        ax.legend(frameon=False)
    if own:
        _finish(fig, path)
    return ax


def demo(cells: int = 16, seed: int = 0) -> str:
    """A 2D composite (5 disks, phi 0.3, Table 4.5.1 phases) in uniaxial tension to complete failure; printable text."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        s = spheres(0.3, n=5, matrix=MATRIX, inclusion=PARTICLE, seed=seed, dim=2, box=1e-3)
        m = lattice.discretize(s, "hex", cells=cells)
    crit = FailureCriteria((CriticalStretch(ALPHA_MATRIX), CriticalStretch(ALPHA_PARTICLE)), interface="arithmetic")
    r = fracture.run(m, crit, loading.uniaxial_stress([1, 0], 2))
    head = (f"strength: 2D composite, 5 disks, phi = 0.3, hex lattice {cells} cells ({m.n_particles} particles), "
            f"alpha = {ALPHA_MATRIX:g} / {ALPHA_PARTICLE:g}, uniaxial tension along x")
    return head + "\n" + r.summary()

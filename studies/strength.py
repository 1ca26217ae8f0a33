"""Strength studies: stress-strain curves to complete failure of periodic RVEs, as pandas tables.

A run is a pure ``run_strength_case(params) -> dict`` (SI columns: stresses in Pa, energies in J
and J/m^3); :func:`summarize` gives mean and spread over seeds.

Parameter studies of strength are study files (``studies.spec``: a scene template with a
``[strength]`` section and the ``strength`` computation, run by ``vcpm sweep`` into a store);
:func:`run_strength_case` over :func:`studies.sweeps.grid` with :func:`studies.sweeps.sweep` gives
an in-memory table of the built-in composite, polycrystal and homogeneous cases.

:func:`plot_curve` draws a stress-strain curve (matplotlib) and :func:`demo` runs a small case in
a few seconds and returns printable text (for ``vcpm demo``).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd

import lattice
import rve
from lattice.failure import CriticalStretch, FailureCriteria, TensileStrength, Weibull
from lattice.structures import strength_shells
from rve.composite import spheres
from rve.errors import InputError
from solvers import fracture, loading

from ._cases import case_from_mapping, check_choice

__all__ = ["StrengthCase", "StrengthCaseError", "run_strength_case", "strength_columns", "summarize",
           "energy_scaled_alpha", "plot_curve", "plot_summary", "demo", "ALPHA_MATRIX", "ALPHA_PARTICLE"]

#: Critical stretches of the dissertation's composite study (eq. 4.5.5).
ALPHA_MATRIX, ALPHA_PARTICLE = 4e-4, 8e-4
MATRIX = rve.Isotropic(E=70e9, nu=0.3)
PARTICLE = rve.Isotropic(E=450e9, nu=0.17)
#: 2D polycrystal crystal (the dissertation's Eq. 3.3.14 is a 2D anisotropic crystal; we take a cubic metal
#: that the hexagonal and bcc lattices represent with positive springs).
CRYSTAL = rve.Cubic(C11=231.4e9, C12=134.7e9, C44=116.4e9)  # iron


class StrengthCaseError(InputError):
    """The parameters of a strength case are not valid."""


@dataclass(frozen=True, slots=True)
class StrengthCase:
    """Typed, frozen parameters of one strength run (:func:`run_strength_case`).

    ``scene``: 'composite' (``phi``, ``n`` spheres of Table 4.5.1 with critical stretches
    ``alpha_matrix`` / ``alpha_particle``, interface ``rule``, optional Weibull modulus ``weibull``;
    ``alpha_scaling`` 'constant' or 'energy' (:func:`energy_scaled_alpha` with the spacing of
    ``cells_ref`` cells as reference)), 'polycrystal' (``grains`` of iron with ``alpha`` inside
    and ``alpha_gb`` on the boundaries) or 'homogeneous' (``sigma_t``). ``angle``: loading
    direction in the x-y plane [rad]. ``structure`` None: bcc in 3D, hex in 2D; ``shells`` None:
    ``lattice.structures.strength_shells`` (3 on bcc for a 3D composite or block, the least
    direction-biased affordable lattice; discretize's default otherwise).
    """

    scene: str = "composite"
    dim: int = 3
    structure: str | None = None
    cells: int = 12
    shells: int | None = None
    seed: int = 0
    phi: float = 0.3
    n: int = 30
    rule: str = "arithmetic"
    alpha_matrix: float = 4e-4
    alpha_particle: float = 8e-4
    weibull: float | None = None
    alpha_scaling: str = "constant"
    cells_ref: int = 16
    grains: int = 12
    alpha: float = 5e-4
    alpha_gb: float = 1e-4
    sigma_t: float = 50e6
    angle: float = 0.0
    max_events: int | None = None
    method: str = "auto"

    def __post_init__(self) -> None:
        check_choice(self.scene, "scene", ("composite", "polycrystal", "homogeneous"), StrengthCaseError)
        check_choice(self.alpha_scaling, "alpha_scaling", ("constant", "energy"), StrengthCaseError)
        if self.dim not in (2, 3):
            raise StrengthCaseError(f"`dim` must be 2 or 3; got {self.dim!r}.")

    @classmethod
    def from_dict(cls, params) -> StrengthCase:
        """Parameters from a dict; unknown keys are refused with the valid ones listed."""
        return case_from_mapping(cls, params, StrengthCaseError, "strength case")

    def build_scene(self):
        if self.scene == "composite":
            return spheres(self.phi, n=int(self.n), matrix=MATRIX, inclusion=PARTICLE, seed=int(self.seed),
                           dim=self.dim, box=1e-3)
        if self.scene == "polycrystal":
            return rve.polycrystal(int(self.grains), CRYSTAL, dim=self.dim, seed=int(self.seed), box=1e-3)
        return rve.homogeneous(MATRIX, dim=self.dim, box=1e-3)

    def criteria(self, scene, spacing: float):
        if self.scene == "composite":
            am, ap = self.alpha_matrix, self.alpha_particle
            if self.alpha_scaling == "energy":
                a_ref = float(scene.box[0]) / int(self.cells_ref)
                am, ap = energy_scaled_alpha(am, spacing, a_ref), energy_scaled_alpha(ap, spacing, a_ref)
            return FailureCriteria((CriticalStretch(am), CriticalStretch(ap)), interface=self.rule,
                                   disorder=Weibull(self.weibull, seed=int(self.seed)) if self.weibull else None)
        if self.scene == "polycrystal":
            return FailureCriteria(CriticalStretch(self.alpha), grain_boundary=CriticalStretch(self.alpha_gb))
        return FailureCriteria(TensileStrength(self.sigma_t))


def energy_scaled_alpha(alpha: float, spacing: float, spacing_ref: float) -> float:
    """Critical stretch that keeps the fracture energy per unit crack area fixed across resolutions.

    A bond of length ``L ~ a`` and spring ``k ~ E a^(d-2)`` breaks at the elongation ``alpha L`` and
    stores ``~ k (alpha a)^2``; a crack crosses ``~ a^-(d-1)`` bonds per unit area, so the energy per
    area is ``G ~ E alpha^2 a``: constant ``G`` needs ``alpha ~ a^(-1/2)``, i.e.
    ``alpha(a) = alpha_ref sqrt(a_ref / a)``.
    """
    return float(alpha * np.sqrt(spacing_ref / spacing))


def run_strength_case(params) -> dict:
    """One strength run: a flat dict of results in SI (:func:`strength_columns`: ``strength_Pa`` (the
    peak), ``first_break_Pa``, ``initial_stiffness_Pa``, ``dissipated_energy_J_m3``, ...), with
    ``broken_interface_fraction``, ``build_s``, ``fracture_s`` and ``spacing_m``.

    ``params`` is a :class:`StrengthCase` or a dict of its fields (any other key is refused).
    """
    c = StrengthCase.from_dict(params)
    dim = c.dim
    structure = c.structure or ("bcc" if dim == 3 else "hex")
    shells = strength_shells(structure, c.shells, dim=dim, polycrystal=c.scene == "polycrystal")
    scene = c.build_scene()
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        model = lattice.discretize(scene, structure, cells=int(c.cells), shells=shells)
    t_build = time.perf_counter() - t0
    n = np.array([np.cos(c.angle), np.sin(c.angle), 0.0])[:dim]
    settings = fracture.FractureSettings(method=c.method, max_events=c.max_events)
    r = fracture.run(model, c.criteria(scene, model.spacing), loading.uniaxial_stress(n, dim), materials=scene,
                     settings=settings)
    return {**strength_columns(r),
            "broken_interface_fraction": r.to_record()["broken_interface"] / max(len(r.broken), 1),
            "build_s": t_build, "fracture_s": r.info["wall_time"], "spacing_m": model.spacing}


#: Entries of ``FractureResult.to_record()`` that strength tables and the ``strength`` computation
#: store (SI, the unit in the name), and the ones they store under another name (the runner of a
#: study writes ``status`` and ``solver_*`` itself).
STRENGTH_COLUMNS = ("strength_Pa", "strain_at_peak", "first_break_Pa", "initial_stiffness_Pa", "dissipated_energy_J",
                    "dissipated_energy_J_m3", "broken", "broken_bulk", "broken_interface", "broken_grain_boundary",
                    "events", "n_floating", "particles", "bonds")
STRENGTH_RENAMED = {"status": "fracture_status", "solves": "fracture_solves", "solver_iterations": "iterations"}


def strength_columns(r) -> dict:
    """The strength columns of a ``solvers.fracture.FractureResult`` (from its ``to_record()``), with
    ``broken_gb_fraction`` (broken grain-boundary bonds per broken bond)."""
    rec = r.to_record()
    out = {k: rec[k] for k in STRENGTH_COLUMNS}
    out.update({new: rec[old] for old, new in STRENGTH_RENAMED.items()})
    out["broken_gb_fraction"] = rec["broken_grain_boundary"] / max(rec["broken"], 1)
    return out


def summarize(df: pd.DataFrame, by, values=("strength_Pa", "dissipated_energy_J_m3")) -> pd.DataFrame:
    """Mean, standard deviation, min, max and count of ``values`` grouped by the columns ``by``."""
    by = [by] if isinstance(by, str) else list(by)
    out = df.groupby(by)[list(values)].agg(["mean", "std", "min", "max", "count"])
    out.columns = [f"{v}_{s}" for v, s in out.columns]
    return out.reset_index()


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


# -- strength in study files (studies.spec) and their reports (studies.report) -----------------


def compute_strength(ctx, *, max_events: int | None = None) -> dict:
    """Strength of the case by bond breaking (``solvers.fracture``), with the template's [strength].

    The study template carries a ``[strength]`` section (``studies.strengthfile``: criteria per
    material, interface and grain-boundary rules, load path, stop rule); axes may vary any of its
    keys (``strength.materials.matrix.alpha``, ``strength.grain_boundary``, ...). Returns the
    columns of :func:`strength_columns` (SI: ``strength_Pa`` the peak, ``first_break_Pa``, the initial
    slope ``initial_stiffness_Pa``, the dissipated energy ``dissipated_energy_J`` and per volume, the
    broken bonds by kind, the solver's counters) and the curve (``curve_strain``, ``curve_stress_Pa``).
    """
    from dataclasses import replace

    from rve.errors import InputError

    f = ctx.scene_file
    if f.strength is None:
        raise InputError("the 'strength' computation needs a [strength] section in the study's scene template "
                         "(studies.strengthfile).")
    spec = f.strength
    model = ctx.model
    settings = spec.settings if max_events is None else replace(spec.settings, max_events=int(max_events))
    t0 = time.perf_counter()
    r = fracture.run(model, spec.criteria_for(f.scene), spec.path(model.dim), materials=f.scene, settings=settings)
    ctx.timings["solve_s"] += time.perf_counter() - t0
    ctx.diagnostics.append({"only": "strength", "method": r.info.get("method", ""),
                            "preconditioner": r.info.get("preconditioner") or "",
                            "iterations": int(r.info["iterations"]),
                            "residual": 0.0, "converged": True})
    return {**strength_columns(r), "curve_strain": r.curve["strain"].to_numpy(float),
            "curve_stress_Pa": r.curve["stress"].to_numpy(float)}


def strength_report_section(ctx):
    """Report section of stores with the 'strength' computation: strength against each swept
    variable (mean and spread over seeds), the results per case, and the stress-strain curves."""
    from .report import Section, _plt

    if "strength_MPa" not in ctx.ok or ctx.ok["strength_MPa"].isna().all():
        return None
    keys = ctx.groups(method=False)
    cols = [c for c in ("strength_MPa", "strain_at_peak", "first_break_MPa", "initial_stiffness_GPa",
                        "dissipated_energy_J_m3",
                        "broken", "broken_interface", "broken_grain_boundary", "broken_gb_fraction", "events",
                        "fracture_solves", "fracture_status") if c in ctx.ok]
    extra = [c for c in (ctx.resolution,) if c and c not in keys]
    s = Section("Strength")
    s.paragraphs.append(
        "Stress-strain curves to complete failure of each case by bond breaking (<code>solvers.fracture</code>: "
        "event-driven, sequentially linear; every event breaks the most critical bond at its exact load, then the "
        "avalanche at that load). Strength is the peak path stress, the dissipated energy is per RVE volume; "
        "all numbers come from the store.")
    t = ctx.ok[[*keys, *extra, *cols]].reset_index(drop=True)
    s.tables.append(("strength", t, "Strength results per case.", list(t.columns)))
    plt = _plt()
    x = next((c for c in ctx.swept if c in ctx.ok), None)
    if x is not None:
        fig, ax = plt.subplots(figsize=(6.0, 4.2))
        others = [c for c in [*ctx.swept, *extra] if c != x]
        for i, (name, g) in enumerate(ctx.ok.groupby(others) if others else [("", ctx.ok)]):
            agg = g.groupby(x)["strength_MPa"].agg(["mean", "min", "max"]).reset_index()
            lab = ", ".join(f"{c}={v}" for c, v in zip(others, name if isinstance(name, tuple) else (name,))) or None
            ax.errorbar(agg[x], agg["mean"], yerr=[agg["mean"] - agg["min"], agg["max"] - agg["mean"]], marker="o",
                        capsize=3, color=f"C{i}", label=lab)
        ax.set_xlabel(x)
        ax.set_ylabel("strength [MPa]")
        ax.grid(True, lw=0.3, alpha=0.5)
        if others:
            ax.legend(fontsize=7, frameon=False)
        s.figures.append(ctx.figure(fig, f"strength_{x.replace('.', '_')}",
                                    f"Strength against {x}: mean over seeds, bars from the smallest to the largest."))
    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    for i, (_, r) in enumerate(ctx.ok.head(12).iterrows()):
        if isinstance(r.get("curve_strain"), np.ndarray):
            lab = ", ".join(f"{k}={r[k]}" for k in keys) or r["key"][:8]
            ax.plot(r["curve_strain"] * 1e3, r["curve_stress_MPa"], lw=1, color=f"C{i % 10}", label=lab)
    ax.set_xlabel("path strain [1e-3]")
    ax.set_ylabel("path stress [MPa]")
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(fontsize=6, frameon=False)
    s.figures.append(ctx.figure(fig, "strength_curves", "Stress-strain curves (first twelve cases)."))
    return s


def _register() -> None:
    from .computations import computations, register_computation
    from .report import register_report_section

    if "strength" not in computations():
        register_computation("strength", compute_strength, version=2)
    register_report_section("strength", strength_report_section, replace=True)


_register()

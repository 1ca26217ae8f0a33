"""Reports of a study store: an HTML page (and a markdown variant) with PNG figures and CSV tables.

:func:`write_report` reads a store (``studies.store``) and writes into ``out_dir`` (built in a hidden
directory beside it and renamed into place when complete; never inside the store; an existing
report is replaced only with ``force``)::

    index.html        self-contained page: inline CSS, figures referenced relatively, tables inline
    report.md         the same content for BENCHMARKS.md-style use (with ``markdown=True``)
    *.png             figures (matplotlib, Agg backend)
    *.csv             every table behind the page, full precision

Sections (each only where the store has the data):

* **Cases** - every case with its status, errors of failed cases, provenance.
* **Bounds** - K and G (and the C_ij of a full stiffness) against each swept variable, mean over
  seeds with min-max bars, inside the Voigt/Reuss lines, the Hashin-Shtrikman band and the
  self-consistent and Mori-Tanaka estimates.
* **Resolution** - each result against ``1 / cells`` with the first-order Richardson limit of the
  two finest resolutions and its error estimate ``|X_limit - X_finest|``
  (:mod:`solvers.convergence`), the observed order from three resolutions.
* **Speed against error** - per method and resolution the mean wall time against the estimated
  discretization error ``|X(cells) - X_limit| / |X_limit|`` (for C: ``max |C_ij - C_ij,limit| /
  max |C_inf|``), with the external reference points of the study file.
* **S2** - the two-point correlation of the inclusions against Percus-Yevick.
* **Strength** - a hook: :func:`register_report_section` adds or replaces sections.

Every number comes from the store: the page aggregates stored values (means, spreads over seeds,
Richardson limits of stored results) and never recomputes a scene, a model or a bound. The store
holds SI columns (``K_Pa``); the page, its figures and CSV tables show moduli in GPa and strength
stresses in MPa (``K_GPa``, ``strength_MPa``; :mod:`studies.units`), the one place they are converted.
"""

from __future__ import annotations

import html
import json
import math
import os
import re
import secrets
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from rve.errors import InputError
from solvers.convergence import observed_order, richardson

from .store import Store, StoreError
from .units import display_frame, display_name, display_unit

__all__ = ["write_report", "ReportOutputError", "register_report_section", "Section",
           "ReportContext", "report_sections"]


@dataclass
class Section:
    """One section of a report: title, text paragraphs, figures (file, caption), tables (name, frame, caption)."""

    title: str
    paragraphs: list = field(default_factory=list)
    figures: list = field(default_factory=list)
    tables: list = field(default_factory=list)


@dataclass
class ReportContext:
    """What a report section sees: the store's rows, the study metadata and the output folder."""

    df: pd.DataFrame  # all rows of the study
    ok: pd.DataFrame  # rows with status 'ok'
    study: dict
    out_dir: Path
    swept: list  # swept axis columns (not seed, not resolution)
    seed: str | None
    resolution: str | None
    quantities: list

    @property
    def method(self) -> str | None:
        """The axis column that names the method in speed-versus-error (``[report] method``)."""
        return (self.study.get("report") or {}).get("method")

    def groups(self, *, method: bool = True) -> list[str]:
        """Columns that identify one resolution series: swept axes, seed and (optionally) the method."""
        cols = self.swept + ([self.seed] if self.seed else []) + ([self.method] if method and self.method else [])
        return list(dict.fromkeys(cols))

    def figure(self, fig, name: str, caption: str) -> tuple:
        """Save a matplotlib figure as ``name.png`` in the report folder; (file, caption)."""
        fname = f"{name}.png"
        fig.tight_layout()
        fig.savefig(self.out_dir / fname, dpi=100)
        _plt().close(fig)
        return fname, caption


_SECTIONS: dict[str, Callable[[ReportContext], Section | None]] = {}


def register_report_section(name: str, func: Callable[[ReportContext], Section | None], *, replace: bool = False):
    """Add a report section ``func(ctx) -> Section | None`` (None: nothing to show for this store).

    Sections appear in registration order; ``replace=True`` swaps an existing one in place (the
    built-in ``"strength"`` section is a placeholder meant to be replaced).
    """
    if name in _SECTIONS and not replace:
        raise ValueError(f"report section {name!r} exists; pass `replace=True` to replace it.")
    if not callable(func):
        raise TypeError(f"report section `func` must be callable; got {type(func).__name__}.")
    _SECTIONS[name] = func


def report_sections() -> list[str]:
    """Names of the registered report sections, in order."""
    return list(_SECTIONS)


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


# ------------------------------------------------------------------------------------------------
# helpers

_SCALAR_KINDS = "biufcO"


def scalar_columns(df: pd.DataFrame) -> list[str]:
    """Columns that hold scalars (not the numpy arrays of array results)."""
    out = []
    for c in df.columns:
        col = df[c]
        if col.dtype == object and any(isinstance(v, np.ndarray) for v in col):
            continue
        out.append(c)
    return out


def _label(q: str) -> str:
    return q.replace("_GPa", " [GPa]")


def _fmt(v):
    if isinstance(v, (float, np.floating)):
        if math.isnan(v):
            return ""
        return str(int(v)) if float(v).is_integer() and abs(v) < 1e15 else f"{v:.5g}"
    return str(v)


def _groups(df: pd.DataFrame, cols: list):
    if not cols:
        yield (), df
        return
    for k, g in df.groupby(cols, sort=True, dropna=False):
        yield (k if isinstance(k, tuple) else (k,)), g


def _name_of(cols, key) -> str:
    return ", ".join(f"{c}={_fmt(v)}" for c, v in zip(cols, key)) or "all"


# ------------------------------------------------------------------------------------------------
# built-in sections


def _section_cases(ctx: ReportContext) -> Section:
    df = ctx.df
    n_ok, n_fail = len(ctx.ok), int((df["status"] == "failed").sum())
    s = Section("Cases")
    spec = ctx.study
    s.paragraphs.append(
        f"Study <b>{html.escape(spec.get('name', '?'))}</b>: {len(df)} cases in the store, {n_ok} finished, "
        f"{n_fail} failed. Total wall time {df['wall_s'].sum():.1f} s "
        f"(max peak resident memory {df['peak_rss_MiB'].max():.0f} MiB)."
        + (f" 1-minute load average at the end of the cases: {df['load_avg_1min'].min():.1f}-"
           f"{df['load_avg_1min'].max():.1f} (on {df['cpu_count'].max():.0f} cores); wall times grow with it."
           if {"load_avg_1min", "cpu_count"} <= set(df) and df["load_avg_1min"].notna().any() else "")
        + (f" {html.escape(spec.get('description', ''))}" if spec.get("description") else ""))
    axes = [a["column"] for a in spec.get("axes", [])]
    table = df[scalar_columns(df)]
    view = [c for c in ["case_index", *axes, "status", *ctx.quantities, "solver_method", "solver_iterations",
                        "wall_s", "peak_rss_MiB"] if c in table]
    s.tables.append(("cases", table, "Every case (all scalar columns in the CSV).", view))
    if n_fail:
        cols = [c for c in ["case_index", *axes, "error_type", "error_message"] if c in df]
        s.tables.append(("failed", df[df["status"] == "failed"][cols], "Failed cases and their errors.", cols))
    prov = [c for c in ("vcpm_version", "git_commit", "python_version", "numpy_version", "scipy_version",
                        "numba_version", "numba_threads", "cpu_count", "host", "platform") if c in df]
    pv = df[prov].astype(str).drop_duplicates().reset_index(drop=True)
    s.tables.append(("provenance", pv, "Code and machine of the cases (one row per distinct combination).", prov))
    return s


_BANDS = (("hs", "_hs_lower", "_hs_upper"),)
_LINES = (("_voigt", "Voigt", "--"), ("_reuss", "Reuss", ":"), ("_sc", "self-consistent", "-."),
          ("_mt", "Mori-Tanaka", (0, (5, 1, 1, 1))))


def _ref_col(q: str, suffix: str) -> str:
    return q.replace("_GPa", f"{suffix}_GPa")


def _cij_reference(ok: pd.DataFrame, q: str, which: str) -> pd.Series | None:
    """C_ij of the stored Voigt/Reuss stiffness arrays, per row (e.g. C_voigt_GPa[i, j])."""
    col = f"C_{which}_GPa"
    if col not in ok or not q.startswith("C") or len(q) < 3 or not q[1:3].isdigit():
        return None
    lab = ["1", "2", "3", "4", "5", "6"]
    vals = []
    for arr in ok[col]:
        if not isinstance(arr, np.ndarray):
            return None
        lab_here = lab if arr.shape[0] == 6 else ["1", "2", "6"]
        if q[1] not in lab_here or q[2] not in lab_here:
            return None
        vals.append(float(arr[lab_here.index(q[1]), lab_here.index(q[2])]))
    return pd.Series(vals, index=ok.index)


def _with_references(ok: pd.DataFrame, quantities) -> pd.DataFrame:
    out = ok.copy()
    for q in quantities:
        for which in ("voigt", "reuss"):
            c = _ref_col(q, "_" + which)
            if c not in out:
                s = _cij_reference(ok, q, which)
                if s is not None:
                    out[c] = s
    return out


def _bounds_table(ok: pd.DataFrame, keys: list, seed: str | None, quantities) -> pd.DataFrame:
    rows = []
    for key, g in _groups(ok, keys):
        row = dict(zip(keys, key))
        row["n"] = len(g)
        for q in quantities:
            x = g[q].astype(float)
            row[f"{q}_mean"] = x.mean()
            row[f"{q}_std"] = x.std(ddof=1) if len(x) > 1 else 0.0
            row[f"{q}_min"] = x.min()
            row[f"{q}_max"] = x.max()
            for suf in ("_reuss", "_hs_lower", "_hs_upper", "_voigt", "_sc", "_mt"):
                c = _ref_col(q, suf)
                if c in g:
                    row[c] = g[c].astype(float).mean()
            lo, hi = _ref_col(q, "_hs_lower"), _ref_col(q, "_hs_upper")
            if lo in g and hi in g:
                row[f"{q}_in_HS"] = bool(((g[q] >= g[lo]) & (g[q] <= g[hi])).all())
        rows.append(row)
    return pd.DataFrame(rows)


def _section_bounds(ctx: ReportContext) -> Section | None:
    if not ctx.quantities or not len(ctx.ok):
        return None
    ok = _with_references(ctx.ok, ctx.quantities)
    if not any(_ref_col(q, s) in ok for q in ctx.quantities for s in ("_voigt", "_hs_lower", "_mt")):
        return None
    s = Section("Results inside bounds")
    keys = ctx.swept + ([ctx.resolution] if ctx.resolution else [])
    t = _bounds_table(ok, keys, ctx.seed, ctx.quantities)
    s.paragraphs.append(
        "Lattice results (mean over seeds, bars from the smallest to the largest seed) against the "
        "Hashin-Shtrikman band (shaded), the Voigt and Reuss bounds and the self-consistent and Mori-Tanaka "
        "estimates, all taken from the store. <code>*_in_HS</code> is true when every seed lies inside the band. "
        "For stiffness entries C_ij the lines are the entries of the Voigt and Reuss average stiffnesses: bounds for "
        "the diagonal entries (C_Reuss <= C <= C_Voigt as quadratic forms), not for the off-diagonal ones.")
    qcols = [c for c in t.columns if c.endswith(("_mean", "_std", "_hs_lower_GPa", "_hs_upper_GPa", "_in_HS"))
             or c in keys or c == "n"]
    s.tables.append(("bounds", t, "Mean, spread over seeds and bounds per swept value and resolution.", qcols))
    plt = _plt()
    res = ctx.resolution
    for x in ctx.swept or ([res] if res else []):  # a pure resolution study: against cells
        others = [c for c in ctx.swept if c != x] + ([res] if res and res != x else [])
        qs = ctx.quantities
        fig, axs = _panels(plt, len(qs))
        for ax, q in zip(axs.ravel(), qs):
            ref_drawn = False
            for key, g in _groups(ok, others):
                tab = _bounds_table(g, [x], ctx.seed, [q]).sort_values(x)
                xs = tab[x].to_numpy(float)
                m = tab[f"{q}_mean"].to_numpy(float)
                ax.errorbar(xs, m, yerr=[m - tab[f"{q}_min"], tab[f"{q}_max"] - m], fmt="o-", ms=4, capsize=3,
                            lw=1, label=f"lattice {_name_of(others, key)}")
                if ref_drawn:
                    continue
                lo, hi = _ref_col(q, "_hs_lower"), _ref_col(q, "_hs_upper")
                if lo in tab and hi in tab:
                    ax.fill_between(xs, tab[lo], tab[hi], alpha=0.25, color="C7", label="Hashin-Shtrikman")
                for suf, lab, ls in _LINES:
                    c = _ref_col(q, suf)
                    if c in tab:
                        ax.plot(xs, tab[c], ls=ls, color="k", lw=0.9, label=lab)
                ref_drawn = True
            ax.set_xlabel(x)
            ax.set_ylabel(_label(q))
        axs.ravel()[0].legend(fontsize=7, frameon=False)
        s.figures.append(ctx.figure(fig, f"bounds_{_safe(x)}", f"{', '.join(map(_label, qs))} against {x}."))
    return s


def _panels(plt, n: int):
    """A grid of ``n`` axes, three per row (unused cells switched off)."""
    ncol = min(3, n)
    nrow = math.ceil(n / ncol)
    fig, axs = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.3 * nrow), squeeze=False)
    for ax in axs.ravel()[n:]:
        ax.axis("off")
    return fig, axs


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in name)


def _limits_table(ok: pd.DataFrame, group: list, res: str, quantities) -> pd.DataFrame:
    """Per group (all axes but the resolution): values per resolution, Richardson limit, error, order."""
    rows = []
    for key, g in _groups(ok, group):
        g = g.sort_values(res)
        cells = g[res].to_numpy(int)
        if len(np.unique(cells)) < 2 or len(np.unique(cells)) != len(cells):
            continue
        for q in quantities:
            x = g[q].to_numpy(float)
            lim, err = richardson(x[-2], x[-1], cells[-2], cells[-1])
            row = dict(zip(group, key))
            row.update({"quantity": q, **{f"{res}={c}": v for c, v in zip(cells, x)}, "limit": lim,
                        "error_estimate": err, "error_estimate_pct": 100 * err / abs(lim) if lim else np.nan,
                        "pair": f"{cells[-2]}->{cells[-1]}"})
            row["observed_order"] = observed_order(x[-3:], cells[-3:]) if len(x) >= 3 else np.nan
            rows.append(row)
    return pd.DataFrame(rows)


def _section_resolution(ctx: ReportContext) -> Section | None:
    res = ctx.resolution
    if res is None or ctx.ok[res].nunique() < 2 or not ctx.quantities:
        return None
    group = ctx.groups()
    t = _limits_table(ctx.ok, group, res, ctx.quantities)
    if not len(t):
        return None
    s = Section("Convergence with resolution")
    s.paragraphs.append(
        "With a discretization error of first order in the lattice spacing h = box / cells (a staircase interface), "
        "the two finest resolutions give the limit X_limit = X2 + (X2 - X1) h2 / (h1 - h2) and the error estimate "
        "|X_limit - X2| of the finer run (<code>solvers.convergence</code>). With three or more resolutions the "
        "observed order p of X(h) = X_limit + c h<sup>p</sup> tests that assumption (1 = first order).")
    s.tables.append(("resolution", t, "Values per resolution, Richardson limit and error estimate per case group.",
                     list(t.columns)))
    plt = _plt()
    qs = ctx.quantities
    fig, axs = _panels(plt, len(qs))
    others = [c for c in group if c != ctx.seed]
    for ax, q in zip(axs.ravel(), qs):
        for i, (key, g) in enumerate(_groups(ctx.ok, others)):
            m = g.groupby(res)[q].mean().sort_index()
            h = 1.0 / m.index.to_numpy(float)
            lim = t[(t.quantity == q)]
            for c, v in zip(others, key):
                lim = lim[lim[c] == v]
            color = f"C{i % 10}"
            ax.plot(h, m.to_numpy(), "o", color=color, ms=4, label=_name_of(others, key))
            if len(lim):
                L = float(lim["limit"].mean())
                ax.plot([0.0, h[-2]], [L, m.to_numpy()[-2]], "--", color=color, lw=0.8)
                ax.plot([0.0], [L], "s", color=color, ms=4)
        ax.set_xlim(left=-0.05 * float(1.0 / ctx.ok[res].min()))
        ax.set_xlabel("1 / cells")
        ax.set_ylabel(_label(q))
    axs.ravel()[0].legend(fontsize=7, frameon=False)
    s.figures.append(ctx.figure(fig, "resolution", "Results (mean over seeds) against 1 / cells; squares at 0: "
                                "first-order limit of the two finest resolutions (dashed)."))
    return s


def _speed_table(ctx: ReportContext) -> pd.DataFrame:
    res = ctx.resolution
    method = ctx.method
    group = ctx.groups()
    rows = []
    has_C = "C_GPa" in ctx.ok
    for key, g in _groups(ctx.ok, group):
        g = g.sort_values(res)
        cells = g[res].to_numpy(int)
        if len(np.unique(cells)) < 2:
            continue
        errs = {}
        for q in [q for q in ("K_GPa", "G_GPa") if q in g]:
            x = g[q].to_numpy(float)
            lim, _ = richardson(x[-2], x[-1], cells[-2], cells[-1])
            errs[q.replace("_GPa", "_err_pct")] = 100 * np.abs(x - lim) / abs(lim)
        if has_C and all(isinstance(a, np.ndarray) for a in g["C_GPa"]):
            Cs = np.stack(list(g["C_GPa"]))
            Cl, _ = richardson(Cs[-2], Cs[-1], cells[-2], cells[-1])
            errs["C_err_pct"] = 100 * np.abs(Cs - Cl).max(axis=(1, 2)) / np.abs(Cl).max()
        # without a method axis a series is one line, whatever solver `auto` picked at each resolution
        series = None if method else _series_label(g)
        for i, c in enumerate(cells):
            row = {"method": str(g[method].iloc[i]) if method else series, res: int(c),
                   **dict(zip(group, key))}
            for col in ("wall_s", "build_s", "solve_s", "peak_rss_MiB", "particles", "solver_iterations"):
                if col in g:
                    row[col] = g[col].iloc[i]
            row.update({k: float(v[i]) for k, v in errs.items()})
            rows.append(row)
    t = pd.DataFrame(rows)
    if not len(t):
        return t
    num = [c for c in t.columns if c not in ("method", res) + tuple(group) and pd.api.types.is_numeric_dtype(t[c])]
    return t.groupby(["method", res], sort=True)[num].mean().reset_index()


def _series_label(g: pd.DataFrame) -> str:
    """One label for a resolution series: the solvers used, in order of first use (``lattice direct, cg/fft``)."""
    used = list(dict.fromkeys(_method_label(g.iloc[i]) for i in range(len(g))))
    return "lattice " + ", ".join(u.removeprefix("lattice ") for u in used)


def _method_label(row) -> str:
    parts = [str(row.get("solver_method") or "")]
    if row.get("solver_preconditioner"):
        parts.append(str(row["solver_preconditioner"]))
    return "lattice " + "/".join(p for p in parts if p)


def _section_speed(ctx: ReportContext) -> Section | None:
    res = ctx.resolution
    if res is None or ctx.ok[res].nunique() < 2:
        return None
    t = _speed_table(ctx)
    if not len(t):
        return None
    errs = [c for c in ("K_err_pct", "G_err_pct", "C_err_pct") if c in t]
    refs = pd.DataFrame(ctx.study.get("report", {}).get("reference", []))
    s = Section("Speed against error")
    s.paragraphs.append(
        "Estimated discretization error against wall time (build + solve of one case, mean over the cases of a "
        "method and resolution). The error of a run at resolution c is |X(c) - X_limit| / |X_limit| with X_limit the "
        "first-order Richardson limit of the two finest resolutions of its own case group (for C: the largest "
        "entry error over max |C_inf|); it measures the distance to the lattice model's converged value, not the "
        "modelling error. At the finest resolution it equals the Richardson error estimate.")
    s.tables.append(("speed_vs_error", t, "Wall time, memory and estimated error per method and resolution.",
                     list(t.columns)))
    if len(refs):
        lims = _limits_table(ctx.ok, ctx.groups(method=False), res, [q for q in ("K_GPa", "G_GPa") if q in ctx.ok])
        for q in ("K", "G"):
            if f"{q}_GPa" in refs and len(lims[lims.quantity == f"{q}_GPa"]):
                L = float(lims[lims.quantity == f"{q}_GPa"]["limit"].mean())
                given = refs[f"{q}_err_pct"] if f"{q}_err_pct" in refs else pd.Series(np.nan, index=refs.index)
                refs[f"{q}_err_pct"] = given.where(given.notna(), 100 * (refs[f"{q}_GPa"] - L).abs() / abs(L))
        s.tables.append(("references", refs, "External reference points of the study file (errors against the "
                         "lattice limit where a value was given).", list(refs.columns)))
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    markers = {"K_err_pct": "o", "G_err_pct": "s", "C_err_pct": "^"}
    for i, (m, g) in enumerate(t.groupby("method")):
        for e in errs:
            gg = g[g[e] > 0]
            ax.loglog(gg["wall_s"], gg[e], marker=markers[e], color=f"C{i}", lw=1,
                      label=f"{m}: {e.split('_')[0]}")
            for _, r in gg.iterrows():
                ax.annotate(str(int(r[res])), (r["wall_s"], r[e]), fontsize=7, xytext=(3, 3),
                            textcoords="offset points")
    for j, r in refs.iterrows():
        for e in errs:
            if e in refs and pd.notna(r.get(e)) and r[e] > 0:
                ax.loglog([r["wall_time_s"]], [r[e]], marker="*", ms=11, ls="none", color=f"C{5 + j % 5}",
                          label=f"{r['label']} ({e.split('_')[0]})")
    ax.set_xlabel("wall time per case [s]")
    ax.set_ylabel("estimated error [%]")
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    ax.legend(fontsize=7, frameon=False)
    s.figures.append(ctx.figure(fig, "speed_vs_error", "Estimated error against wall time; labels: cells per box "
                                                       "edge."))
    return s


def _section_s2(ctx: ReportContext) -> Section | None:
    if "s2" not in ctx.ok or not any(isinstance(v, np.ndarray) for v in ctx.ok["s2"]):
        return None
    keys = ctx.groups(method=False)
    first = ctx.ok.drop_duplicates(subset=keys or None, keep="first") if keys else ctx.ok.iloc[:1]
    s = Section("Two-point correlation against Percus-Yevick")
    s.paragraphs.append(
        "S2(r) of the inclusion phase of each scene (voxel image, FFT) against the Percus-Yevick S2 of equilibrium "
        "hard spheres at the same volume fraction (dashed), both stored by the <code>s2</code> computation. "
        "The RVE-size check (<code>rve.rve_size_criterion</code>) asks S2 to decay to phi<sup>2</sup> well within "
        "half the box and to follow Percus-Yevick.")
    cols = [c for c in [*keys, "s2_phi", "s2_max_dev_py", "s2_correlation_length", "rve_size_passed"] if c in first]
    s.tables.append(("s2_check", first[cols].reset_index(drop=True), "S2 checks (one case per scene).", cols))
    curves = []
    for _, r in first.iterrows():
        py = r.get("s2_py")
        py = py if isinstance(py, np.ndarray) else np.full(len(r["s2"]), np.nan)
        curves.append(pd.DataFrame({**{k: r[k] for k in keys}, "key": r["key"], "r": r["s2_r"], "S2": r["s2"],
                                    "S2_PY": py}))
    s.tables.append(("s2_curves", pd.concat(curves, ignore_index=True), "S2 curves (CSV only).", None))
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    shown = first.drop_duplicates(subset=ctx.swept, keep="first") if ctx.swept else first.iloc[:1]
    for i, (_, r) in enumerate(shown.head(10).iterrows()):  # one packing (the first seed) per scene
        lab = _name_of(keys, [r[k] for k in keys])
        ax.plot(r["s2_r"], r["s2"], "-", color=f"C{i}", lw=1.2, label=lab)
        if isinstance(r.get("s2_py"), np.ndarray):
            ax.plot(r["s2_r"], r["s2_py"], "--", color=f"C{i}", lw=0.9)
    ax.set_xlabel("r [box units]")
    ax.set_ylabel("S2(r)")
    ax.legend(fontsize=7, frameon=False)
    s.figures.append(ctx.figure(fig, "s2", "S2 of the inclusions (solid; first seed of each scene) and "
                                "Percus-Yevick at the same volume fraction (dashed)."))
    return s


def _section_strength(ctx: ReportContext) -> Section | None:
    """Placeholder until a strength computation is registered: a table of ``strength*`` scalars."""
    cols = [c for c in scalar_columns(ctx.ok) if c.startswith("strength")]
    if not cols:
        return None
    keys = [a["column"] for a in ctx.study.get("axes", [])]
    s = Section("Strength")
    t = ctx.ok[[*keys, *cols]].reset_index(drop=True)
    s.tables.append(("strength", t, "Strength results per case.", list(t.columns)))
    return s


for _n, _f in (("cases", _section_cases), ("bounds", _section_bounds), ("resolution", _section_resolution),
               ("speed", _section_speed), ("s2", _section_s2), ("strength", _section_strength)):
    register_report_section(_n, _f)


# ------------------------------------------------------------------------------------------------
# rendering

#: The page's style, one line of rules (the page stays self-contained).
_CSS = " ".join(rule.strip() for rule in """
body { font-family: system-ui, sans-serif; max-width: 1150px; margin: 2em auto; padding: 0 1em; color: #222; }
h1 { font-size: 1.6em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: 0.2em; margin-top: 2em; }
table { border-collapse: collapse; font-size: 0.8em; margin: 0.5em 0 1.5em; display: block; overflow-x: auto; }
th, td { border: 1px solid #ddd; padding: 2px 6px; text-align: right; white-space: nowrap; }
th { background: #f3f3f3; } figure { margin: 1em 0; } img { max-width: 100%; }
figcaption, .caption { font-size: 0.85em; color: #555; } code { background: #f5f5f5; padding: 0 3px; }
""".strip().splitlines())
_MAX_INLINE_ROWS = 200


def _html_table(df: pd.DataFrame) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in df.columns)
    body = []
    for _, r in df.head(_MAX_INLINE_ROWS).iterrows():
        body.append("<tr>" + "".join(f"<td>{html.escape(_fmt(v))}</td>" for v in r) + "</tr>")
    more = f"<p class='caption'>first {_MAX_INLINE_ROWS} of {len(df)} rows</p>" if len(df) > _MAX_INLINE_ROWS else ""
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>{more}"


def _md_table(df: pd.DataFrame) -> str:
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in df.head(_MAX_INLINE_ROWS).iterrows():
        lines.append("| " + " | ".join(_fmt(v).replace("|", "/") for v in r) + " |")
    return "\n".join(lines)


def _strip_tags(text: str) -> str:
    t = re.sub(r"</?(b|code)>", lambda m: "**" if m.group(1) == "b" else "`", text)
    t = re.sub(r"<sup>(.*?)</sup>", r"^\1", t)
    return html.unescape(re.sub(r"<[^>]+>", "", t))


class ReportOutputError(InputError):
    """The report's output directory cannot be used (inside the store, not a report, exists)."""


#: Marker file of a report directory (``--force`` replaces only report directories).
REPORT_MARKER = ".vcpm-report"
_REPORT_SUFFIXES = (".html", ".md", ".png", ".csv")


def _is_report(d: Path) -> bool:
    """A directory ``write_report`` wrote: its marker, or (reports written before the marker)
    an ``index.html`` with only report files beside it."""
    if (d / REPORT_MARKER).is_file():
        return True
    entries = list(d.iterdir())
    return (d / "index.html").is_file() and all(e.is_file() and e.suffix in _REPORT_SUFFIXES for e in entries)


def _prepare_output(store_path, out_dir, *, force: bool) -> Path:
    """Refuse a report directory that would write into the store, hold the store, or replace
    files that are not a report (or a report without ``force``); clean up after a killed run
    (``_recover``); create the parent directories. Returns ``out_dir`` as a Path.

    Raises
    ------
    ReportOutputError
        The reason and what to give instead.
    """
    out = Path(out_dir)
    s, o = Path(store_path).resolve(), out.resolve()
    if o == s or s in o.parents:
        raise ReportOutputError(f"`-o` {str(out)!r} is {'the store' if o == s else 'inside the store'} "
                                f"{str(store_path)!r}; write the report outside the store (e.g. beside it).")
    if o in s.parents:
        raise ReportOutputError(f"`-o` {str(out)!r} contains the store {str(store_path)!r}; give an output "
                                "directory that does not hold the store.")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        _recover(out)
    except OSError as exc:
        raise ReportOutputError(f"cannot create the report {str(out)!r} ({exc.strerror}: {exc.filename}).") from None
    if out.exists() and not out.is_dir():
        raise ReportOutputError(f"`-o` {str(out)!r} exists and is not a directory; give a directory for the report.")
    if out.is_dir() and any(out.iterdir()):
        if not _is_report(out):
            raise ReportOutputError(
                f"`-o` {str(out)!r} holds files that are not a vcpm report (no index.html or {REPORT_MARKER}); "
                "give a new or empty directory (even --force replaces only a report directory).")
        if not force:
            raise ReportOutputError(f"`-o` {str(out)!r} already holds a report; pass --force to replace it.")
    return out


_WORK_RE = r"^\.{name}\.(?P<what>tmp|old)-(?P<pid>\d+)-[0-9a-f]+$"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - another user's process
        return True
    return True


def _recover(out: Path) -> None:
    """Clean up after a report run that was killed: its half-built ``.NAME.tmp-*`` directory goes;
    an ``.NAME.old-*`` (the previous report, set aside for the swap) returns if no report replaced it."""
    pattern = re.compile(_WORK_RE.format(name=re.escape(out.name)))
    for p in sorted(out.parent.iterdir()):
        m = pattern.match(p.name)
        if not m or _alive(int(m["pid"])):
            continue
        if m["what"] == "old" and not out.exists():
            os.replace(p, out)
        else:
            shutil.rmtree(p, ignore_errors=True)


def _commit(tmp: Path, out: Path, force: bool) -> None:
    """Move the finished report ``tmp`` to ``out`` (missing, empty, or a report with ``force``)."""
    if out.is_dir() and any(out.iterdir()):
        if not force:
            raise ReportOutputError(f"`-o` {str(out)!r} got a report during this run; pass --force to replace it.")
        old = out.with_name(tmp.name.replace(".tmp-", ".old-", 1))
        os.replace(out, old)
        try:
            os.replace(tmp, out)
        except BaseException:
            os.replace(old, out)
            raise
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, out)  # rename(2) onto a missing or an empty directory
    fd = os.open(out.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_report(store, out_dir, *, markdown: bool = True, force: bool = False) -> Path:
    """Write the report of a study store into ``out_dir``; returns the path of ``index.html``.

    The report is built in a hidden directory beside ``out_dir`` and renamed into place when it
    is complete: a run that fails or is killed leaves no partial report (and never a figure
    without its page), and an existing report stays as it was until the new one replaces it.

    Parameters
    ----------
    store : path-like or Store
        A study store (``studies.run_study``). Only the cases of the study last run into it
        (``study.json``) are reported; without ``study.json`` every case is.
    out_dir : path-like
        Output folder: missing (created, with its parents), empty, or a previous report (replaced
        as a whole with ``force``). Not the store, not inside it and not holding it.
        ``index.html``, ``*.png``, ``*.csv`` (and ``report.md``) are written into it, with the
        marker file ``.vcpm-report``.
    markdown : bool
        Also write ``report.md``.
    force : bool
        Replace an existing report in ``out_dir``. A directory that holds other files is never
        replaced.

    Raises
    ------
    studies.store.StoreError
        Not a store, a damaged file, an incompatible store version, or no finished case.
    ReportOutputError
        ``out_dir`` is the store, inside it or holds it; holds files that are not a report; or
        holds a report and ``force`` is False. Raised before any case is read.
    """
    st = store if isinstance(store, Store) else Store(store)
    out = _prepare_output(st.path, out_dir, force=force)
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}")
    try:
        tmp.mkdir()
    except OSError as exc:
        raise ReportOutputError(f"cannot write into {str(out.parent)!r} ({exc.strerror}).") from None
    try:
        spec = st.read_study() or {"name": st.path.name, "axes": [], "report": {}}
        title = f"Study report: {spec.get('name', st.path.name)}"
        sections = _build(st, spec, tmp)
        (tmp / "index.html").write_text(_render_html(title, sections))
        if markdown:
            (tmp / "report.md").write_text(_render_md(title, sections))
        (tmp / REPORT_MARKER).write_text(json.dumps({"store": str(st.path.resolve()), "study": spec.get("name"),
                                                     "written_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())},
                                                    indent=1) + "\n")
        _commit(tmp, out, force)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out / "index.html"


def _build(st: Store, spec: dict, out: Path) -> list:
    """The sections of the report of ``st``; figures and CSV tables written into ``out``."""
    df = st.load([c["key"] for c in spec["cases"]]) if "cases" in spec else st.load()
    if not len(df):
        raise StoreError(f"store {str(st.path)!r} holds no case of study {spec.get('name')!r}; run the study first.")
    df, spec = display_frame(df), {**spec, "report": _display_settings(spec.get("report") or {})}
    ok = df[df["status"] == "ok"].reset_index(drop=True)
    axes = spec.get("axes", [])
    seed = next((a["column"] for a in axes if a["kind"] == "seed"), None)
    resolution = next((a["column"] for a in axes if a["kind"] == "resolution"), None)
    swept = [a["column"] for a in axes if a["kind"] not in ("seed", "resolution")
             and a["column"] != spec.get("report", {}).get("method")]
    quantities = (spec.get("report") or {}).get("quantities") or _default_quantities(ok)
    ctx = ReportContext(df=df, ok=ok, study=spec, out_dir=out, swept=swept, seed=seed, resolution=resolution,
                        quantities=[q for q in quantities if q in ok])
    sections = [sec for sec in (f(ctx) for f in _SECTIONS.values()) if sec is not None]
    for sec in sections:
        for name, table, _, _ in sec.tables:
            table[scalar_columns(table)].to_csv(out / f"{name}.csv", index=False)
    return sections


def _display_settings(report: dict) -> dict:
    """The [report] settings with the presentation names and units of the page (``K_Pa`` ->
    ``K_GPa``); the GPa names of study files written before SI columns stay as they are."""
    def shown(k, v):
        unit = display_unit(k)
        return (display_name(k), v / unit[1] if isinstance(v, (int, float)) and not isinstance(v, bool) else v) \
            if unit else (k, v)

    refs = [dict(shown(k, v) for k, v in r.items()) for r in report.get("reference") or []]
    qs = report.get("quantities")
    return {**report, "reference": refs, "quantities": None if qs is None else [display_name(q) for q in qs]}


def _default_quantities(ok: pd.DataFrame) -> list[str]:
    qs = [q for q in ("K_GPa", "G_GPa") if q in ok]
    cij = [c for c in ok.columns if len(c) == 7 and c.startswith("C") and c.endswith("_GPa") and c[1:3].isdigit()]
    if cij:
        scale = max(float(ok[c].abs().max()) for c in cij)
        qs += [c for c in cij if float(ok[c].abs().mean()) > 1e-3 * scale]
    return qs


def _render_html(title: str, sections: list[Section]) -> str:
    parts = [f"<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
             f"<style>{_CSS}</style></head><body><h1>{html.escape(title)}</h1>",
             "<p>" + " &middot; ".join(f"<a href='#s{i}'>{html.escape(s.title)}</a>" for i, s in enumerate(sections))
             + "</p>"]
    for i, s in enumerate(sections):
        parts.append(f"<section id='s{i}'><h2>{html.escape(s.title)}</h2>")
        parts += [f"<p>{p}</p>" for p in s.paragraphs]
        for fname, cap in s.figures:
            parts.append(f"<figure><img src='{html.escape(fname)}' alt='{html.escape(cap)}'>"
                         f"<figcaption>{html.escape(cap)}</figcaption></figure>")
        for name, table, cap, view in s.tables:
            link = f" <a href='{html.escape(name)}.csv'>{html.escape(name)}.csv</a>"
            parts.append(f"<p class='caption'>{html.escape(cap)}{link}</p>")
            if view is not None:
                parts.append(_html_table(table[view]))
        parts.append("</section>")
    parts.append("</body></html>\n")
    return "\n".join(parts)


def _render_md(title: str, sections: list[Section]) -> str:
    lines = [f"# {title}", ""]
    for s in sections:
        lines += [f"## {s.title}", ""]
        lines += [_strip_tags(p) + "\n" for p in s.paragraphs]
        lines += [f"![{cap}]({fname})\n" for fname, cap in s.figures]
        for name, table, cap, view in s.tables:
            lines.append(f"{cap} ([{name}.csv]({name}.csv))\n")
            if view is not None:
                lines += [_md_table(table[view]), ""]
    return "\n".join(lines) + "\n"

"""Figures from study tables (matplotlib, imported inside the functions; Agg backend for files).

Nothing is recomputed here: every plotted number comes from the DataFrame a study returned.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["plot_bounds", "plot_convergence", "plot_extrapolation", "save"]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def plot_bounds(df, x: str, value: str, lower: str | None = None, upper: str | None = None, *,
                voigt: str | None = None, reuss: str | None = None, group: str | None = None, ax=None,
                ylabel: str | None = None):
    """Lattice results (points, mean over ``group`` repeats with min-max bars) inside bound bands."""
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 3.6))
    g = df.groupby(x)
    mean, lo, hi = g[value].mean(), g[value].min(), g[value].max()
    ax.errorbar(mean.index, mean.values, yerr=[mean - lo, hi - mean], fmt="o", capsize=3, label="lattice")
    if lower and upper:
        b = g[[lower, upper]].mean()
        ax.fill_between(b.index, b[lower], b[upper], alpha=0.3, label="Hashin-Shtrikman")
    for col, style, lab in ((voigt, "--", "Voigt"), (reuss, ":", "Reuss")):
        if col:
            ax.plot(g[col].mean().index, g[col].mean().values, style, color="gray", label=lab)
    ax.set_xlabel(x)
    ax.set_ylabel(ylabel or value)
    ax.legend(frameon=False)
    return ax


def plot_convergence(df, x: str, error: str, *, group: str | None = None, ax=None, order: float | None = 1.0):
    """Log-log error against resolution, with an optional reference slope ``-order``."""
    import numpy as np

    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(4.5, 3.4))
    groups = [(None, df)] if group is None else list(df.groupby(group))
    for name, sub in groups:
        ax.loglog(sub[x], sub[error].abs(), "o-", label=str(name) if name is not None else error)
    if order:
        xs = np.array(sorted(df[x].unique()), float)
        y0 = float(df[df[x] == xs[0]][error].abs().max())
        ax.loglog(xs, y0 * (xs / xs[0]) ** (-order), "k--", lw=0.8, label=f"slope -{order:g}")
    ax.set_xlabel(x)
    ax.set_ylabel(error)
    ax.legend(frameon=False)
    return ax


def plot_extrapolation(df, value: str = "G_GPa", limit: str | None = None, *, band=None, reference=None,
                       ax=None, ylabel: str | None = None):
    """A modulus against ``1 / cells`` with the first-order line of the two finest runs to ``h = 0``.

    ``df`` is a ``studies.polycrystal.resolution`` table in the units to draw, usually GPa
    (``studies.units.display_frame``: ``G_Pa`` as ``G_GPa``); ``limit`` (default ``value`` with
    ``_GPa`` -> ``_limit_GPa``) is its Richardson column, drawn at ``1 / cells = 0``. ``band``
    ``(lo, hi)`` shades bounds (e.g. Hashin-Shtrikman), ``reference`` draws an exact value.
    """
    import numpy as np

    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(4.8, 3.6))
    limit = limit or value.replace("_GPa", "_limit_GPa")
    sub = df.sort_values("cells")
    h = 1.0 / sub["cells"].to_numpy(float)
    y = sub[value].to_numpy(float)
    ax.plot(h, y, "o", label="lattice")
    lim = float(sub[limit].iloc[-1])
    ax.plot([0.0, h[-2]], [lim, y[-2]], "k--", lw=0.8, label="first-order limit")
    ax.plot([0.0], [lim], "ks")
    if band is not None:
        ax.axhspan(band[0], band[1], alpha=0.25, label="bounds")
    if reference is not None:
        ax.axhline(reference, color="gray", ls=":", label="exact / bounds")
    ax.set_xlim(left=-0.05 * float(np.max(h)))
    ax.set_xlabel("1 / cells")
    ax.set_ylabel(ylabel or value)
    ax.legend(frameon=False)
    return ax


def save(ax, path) -> Path:
    path = Path(path)
    ax.figure.tight_layout()
    ax.figure.savefig(path, dpi=130)
    _plt().close(ax.figure)
    return path

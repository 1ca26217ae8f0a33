"""Crack-path measures shared by the dynamic fracture benchmarks (not a benchmark itself).

* :func:`crack_points`: midpoints of the broken bonds joined to a pre-crack tip by chains of
  broken bonds (``solvers.dynamics.run(crack_origin=...)`` counts the same ones);
* :func:`line_angle`: the direction of a straight-line fit through points, from a tip;
* :func:`branch_point`: where the crack splits into two branches, and their angles;
* :func:`tip_speed`: the mean speed of the crack tip over a stretch of its path;
* :func:`rayleigh_speed`: the Rayleigh wave speed of an isotropic solid in plane stress or strain.
"""

from __future__ import annotations

import numpy as np


def rayleigh_speed(E: float, nu: float, rho: float, plane: str = "stress") -> float:
    """Rayleigh speed [m/s]: the root of the Rayleigh equation in (cR / cs)^2 (plane stress: nu' = nu / (1 + nu))."""
    nu2 = nu / (1 + nu) if plane == "stress" else nu
    cs = np.sqrt(E / (2 * (1 + nu)) / rho)
    k2 = (1 - 2 * nu2) / (2 * (1 - nu2))  # (cs / cl)^2 with the plane-strain formula at nu2
    roots = np.roots([1, -8, 24 - 16 * k2, -16 * (1 - k2)])  # x = (cR / cs)^2
    x = min(r.real for r in roots if abs(r.imag) < 1e-12 and 0 < r.real < 1)
    return float(cs * np.sqrt(x))


def crack_points(sp, state, tip) -> np.ndarray:
    """(k, d) midpoints of the broken bonds joined to ``tip`` by chains of broken bonds."""
    from solvers.dynamics import _connected_to

    m = sp.model
    mid = m.positions[m.bonds[:, 0]] + 0.5 * m.vectors
    broken = np.flatnonzero(state.broken_at >= 0)
    if broken.size == 0:
        return np.zeros((0, m.dim))
    link = 1.01 * float(np.linalg.norm(m.vectors, axis=1).max())
    return mid[broken][_connected_to(mid[broken], np.asarray(tip, float), link)]


def line_angle(pts: np.ndarray, tip) -> tuple[float, float]:
    """(degrees from +x, length [m]) of the principal direction of ``pts`` seen from ``tip``."""
    if len(pts) < 5:
        return np.nan, 0.0
    d = pts - np.asarray(tip, float)
    u = np.linalg.svd(d - d.mean(0))[2][0]
    u = u if u @ d.mean(0) > 0 else -u
    return float(np.degrees(np.arctan2(u[1], u[0]))), float(np.max(d @ u))


def _gaps(y: np.ndarray, gap: float) -> int:
    """Clusters of the sorted values ``y`` separated by more than ``gap``."""
    return 1 + int(np.count_nonzero(np.diff(np.sort(y)) > gap)) if y.size else 0


def branch_point(pts: np.ndarray, tip, spacing: float, *, bin_width: float | None = None, gap: float | None = None,
                 run: int = 3) -> dict:
    """Where a crack running along +x splits: the first x bin (width ``bin_width``, default 4
    spacings) from which at least ``run`` consecutive bins hold two or more clusters of points
    across y (separated by more than ``gap``, default 3 spacings); the branches' angles are line
    fits through the points of each side beyond it, from the branch point. Returns ``x``, ``y``
    (NaN without branching), ``upper``, ``lower`` (degrees from +x) and ``spread`` (the largest
    y extent of the damage in one bin [m])."""
    bin_width = 4 * spacing if bin_width is None else bin_width
    gap = 3 * spacing if gap is None else gap
    ahead = pts[pts[:, 0] > tip[0]]
    out = dict(x=np.nan, y=np.nan, upper=np.nan, lower=np.nan, spread=0.0)
    if len(ahead) < 10:
        return out
    edges = np.arange(tip[0], ahead[:, 0].max() + bin_width, bin_width)
    k = np.digitize(ahead[:, 0], edges) - 1
    n = [_gaps(ahead[k == b, 1], gap) for b in range(len(edges))]
    out["spread"] = max(float(np.ptp(ahead[k == b, 1])) for b in range(len(edges)) if np.any(k == b))
    split = [b for b in range(len(edges) - run + 1) if all(c >= 2 for c in n[b: b + run])]
    if not split:
        return out
    b = split[0]
    here = ahead[k == b]
    x0, y0 = float(edges[b]), float(np.median(here[:, 1]))
    out.update(x=x0, y=y0)
    beyond = ahead[ahead[:, 0] > x0]
    for side, sel in (("upper", beyond[:, 1] > y0), ("lower", beyond[:, 1] < y0)):
        out[side] = line_angle(beyond[sel], (x0, y0))[0] if sel.sum() >= 5 else np.nan
    return out


def tip_speed(history, start: float, stop: float) -> float:
    """Mean speed [m/s] of the tip (``crack_tip_m``) from where it first passes ``start`` to where it first passes
    ``stop`` (or its farthest point), by a line fit of tip against time over those records."""
    tip, t = history["crack_tip_m"].to_numpy(), history["time_s"].to_numpy()
    ok = np.isfinite(tip)
    if ok.sum() < 3:
        return np.nan
    tip, t = tip[ok], t[ok]
    first = int(np.argmax(tip >= start)) if np.any(tip >= start) else 0
    last = int(np.argmax(tip >= min(stop, tip.max())))
    if last - first < 2:
        return np.nan
    return float(np.polyfit(t[first: last + 1], tip[first: last + 1], 1)[0])


def save_crack_figure(panels, path, *, columns: int, panel_size: tuple[float, float], plate: tuple[float, float],
                      notch: float, fontsize: int = 8) -> None:
    """The broken-bond midpoints of every case, one panel each, beside the pre-crack (red).

    ``panels``: ``(title, points)`` or ``(title, points, branch_x)`` (a dashed line where the crack
    splits, if finite); ``plate``: (width, height) [m], the pre-crack along ``y = height / 2`` from
    ``x = 0`` to ``notch``; ``panel_size``: inches per panel.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    W, H = plate
    columns = min(columns, len(panels))
    rows = -(-len(panels) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(panel_size[0] * columns, panel_size[1] * rows), squeeze=False)
    for ax, (title, pts, *branch) in zip(axes.ravel(), panels):
        ax.plot(pts[:, 0] * 1e3, pts[:, 1] * 1e3, ",", color="k")
        ax.plot([0, notch * 1e3], [H / 2 * 1e3] * 2, color="tab:red", lw=1.5)
        if branch and np.isfinite(branch[0]):
            ax.axvline(branch[0] * 1e3, color="tab:blue", lw=0.8, ls="--")
        ax.set(xlim=(0, W * 1e3), ylim=(0, H * 1e3), aspect="equal", title=title)
        ax.title.set_fontsize(fontsize)
        ax.tick_params(labelsize=fontsize - 1)
    for ax in axes.ravel()[len(panels):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=150)

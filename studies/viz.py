"""Off-screen renderings (pyvista, imported inside the functions).

``render_crack`` draws the broken bonds of a fracture result as lines coloured by the event at
which they broke, over the particles (grey, or coloured by phase), and writes a PNG without a
display (``off_screen=True``; on a machine without X it starts a virtual frame buffer if pyvista
offers one).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["render_crack"]


def render_crack(model, result, path, *, window_size=(900, 700), show_particles: bool = True) -> Path:
    """Write a PNG of the crack of ``result`` (a ``solvers.fracture.FractureResult`` of ``model``)."""
    import pyvista as pv

    from solvers.io import crack_polydata

    path = Path(path)
    mesh = crack_polydata(model, result)
    pl = pv.Plotter(off_screen=True, window_size=list(window_size))
    pl.set_background("white")
    if show_particles:
        n = model.n_particles
        pts = mesh.points[:n]
        cloud = pv.PolyData(np.ascontiguousarray(pts))
        cloud.point_data["phase"] = model.phase
        pl.add_mesh(cloud, scalars="phase", render_points_as_spheres=True, point_size=4, opacity=0.5,
                    cmap=["#c8c8c8", "#7fa7d9", "#9ad19a", "#e0b070"][: max(int(model.phase.max()) + 1, 1)],
                    show_scalar_bar=False)
    if mesh.n_lines:
        lines = mesh.extract_cells(np.flatnonzero(mesh.cell_data["event"] >= 0))
        pl.add_mesh(lines, scalars="event", line_width=3, cmap="plasma", scalar_bar_args={"title": "event"})
    if model.dim == 2:
        pl.view_xy()
    else:
        pl.view_isometric()
    pl.add_text(f"broken bonds: {len(result.broken)}", font_size=10, color="black")
    pl.screenshot(str(path))
    pl.close()
    return path

"""I/O at the edge for fracture results: VTK export of the damage and of the crack (pyvista inside).

``crack_polydata`` builds one ``pyvista.PolyData`` with

* the particles as vertices (point data ``damage`` = fraction of the particle's bonds that broke,
  ``phase``, ``floating``), and
* the broken bonds as line cells between their two end particles (cell data ``event`` at which the
  bond broke and ``kind`` 0 bulk / 1 interface / 2 grain boundary). A broken bond across the periodic
  box boundary is drawn from its first particle to the periodic image of the second one, so that
  the crack is continuous in the picture (that image point is an extra vertex with ``image`` = 1).

``save_crack_vtk`` writes it as .vtp (or .vtu / .vtk).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["crack_arrays", "crack_polydata", "save_crack_vtk"]


def crack_arrays(model, result) -> dict:
    """Plain arrays of the crack picture (no pyvista): points (p, 3), lines (l, 2), and their data."""
    x = np.asarray(model.positions, float)
    n = len(x)
    br = result.broken
    b = np.asarray(br["bond"].to_numpy(), dtype=np.int64)
    i, j = model.bonds[b, 0], model.bonds[b, 1]
    cross = np.any(model.shifts[b] != 0, axis=1)
    images = x[j[cross]] + model.shifts[b[cross]] @ model.cell
    pts = np.vstack([x, images])
    jj = j.copy()
    jj[cross] = n + np.arange(int(cross.sum()))
    if model.dim == 2:
        pts = np.column_stack([pts, np.zeros(len(pts))])
    kind_code = np.asarray(model.kind[b], dtype=np.int64)
    image = np.zeros(len(pts), dtype=np.int64)
    image[n:] = 1
    pad = np.zeros(len(pts) - n)
    return {
        "points": pts, "lines": np.column_stack([i, jj]), "event": np.asarray(br["event"].to_numpy(), dtype=np.int64),
        "kind": kind_code, "damage": np.concatenate([result.damage, pad]),
        "phase": np.concatenate([model.phase, np.full(len(pts) - n, -1)]), "image": image,
    }


def crack_polydata(model, result):
    """The ``pyvista.PolyData`` described in the module docstring."""
    import pyvista as pv

    a = crack_arrays(model, result)
    mesh = pv.PolyData(np.ascontiguousarray(a["points"]))
    npts = len(a["points"])
    mesh.verts = np.column_stack([np.ones(npts, dtype=np.int64), np.arange(npts)]).ravel()
    if len(a["lines"]):
        mesh.lines = np.column_stack([np.full(len(a["lines"]), 2), a["lines"]]).ravel()
    for k in ("damage", "phase", "image"):
        mesh.point_data[k] = a[k]
    nverts = npts
    # cell data: vertices first, then lines (pyvista orders verts before lines)
    mesh.cell_data["event"] = np.concatenate([np.full(nverts, -1), a["event"]])
    mesh.cell_data["kind"] = np.concatenate([np.full(nverts, -1), a["kind"]])
    return mesh


def save_crack_vtk(model, result, path) -> Path:
    """Write the damage and the crack of ``result`` (a ``FractureResult`` of ``model``) to ``path``."""
    path = Path(path)
    if path.suffix.lower() not in (".vtp", ".vtu", ".vtk"):
        from rve.errors import InputError

        raise InputError(f"`path` must end in .vtp, .vtu or .vtk; got {path.name!r}.")
    mesh = crack_polydata(model, result)
    if path.suffix.lower() == ".vtu":
        mesh = mesh.cast_to_unstructured_grid()
    mesh.save(str(path))
    return path

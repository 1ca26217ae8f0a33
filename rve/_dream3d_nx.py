"""The DREAM3D-NX layout of ``.dream3d`` files (``FileVersion`` 8.0): where its image geometry is.

DREAM.3D 6.x (SIMPL) writes ``/DataContainers/<name>/_SIMPL_GEOMETRY/{DIMENSIONS, SPACING}``
datasets and attribute matrices beside them. DREAM3D-NX (simplnx) writes one HDF5 object per node
of its data structure under ``/DataStructure``; every node has the attributes ``ObjectType`` (a
string) and ``ObjectId`` (uint64), and (from the DREAM3D file specification of simplnx,
``docs/DREAM3D_File_Spec.md``, and its ``ImageGeomIO`` / ``DataStoreIO``):

* an image geometry is a group with ``ObjectType = "ImageGeom"`` and the attributes
  ``_DIMENSIONS`` (3 x uint64, x y z), ``_SPACING`` and ``_ORIGIN`` (3 x float32, x y z) and
  ``Cell Data ID`` (the ``ObjectId`` of its cell attribute matrix);
* attribute matrices are groups with ``ObjectType = "AttributeMatrix"`` and ``TupleDims``; the
  cell data of an image holds one tuple per cell (default name ``Cell Data``), the feature data
  one per feature (``Cell Feature Data`` or ``CellFeatureData``, row 0 = feature 0);
* a data array is a dataset of shape ``tuple shape + component shape`` (``ObjectType =
  "DataArray<int32>"``, ``"DataArray<float32>"``, ...), with ``TupleDimensions`` and
  ``ComponentDimensions``; the tuple shape of cell data is ``(z, y, x)`` (x fastest), as in SIMPL.

The arrays vcpm reads carry the same names as in SIMPL (``FeatureIds``, ``EulerAngles``,
``Phases``, ``AvgEulerAngles``) and the same conventions (Bunge radians, feature 0 unassigned), so
once the geometry and its attribute matrices are found the SIMPL reader of ``rve.io`` reads them.
Spacings are float32 in NX files (about 1e-7 relative).
"""

from __future__ import annotations

import numpy as np

from ._vti import MicrostructureFileError

__all__ = ["is_nx", "nx_image"]

#: Names DREAM3D-NX gives the feature attribute matrix of an image, tried in this order.
FEATURE_DATA_NAMES = ("Cell Feature Data", "CellFeatureData")


def _text(value) -> str:
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace").rstrip("\x00")
    if isinstance(value, np.ndarray):
        return _text(value.reshape(-1)[0]) if value.size else ""
    return str(value).rstrip("\x00")


def _object_type(node) -> str:
    return _text(node.attrs["ObjectType"]) if "ObjectType" in node.attrs else ""


def is_nx(f) -> bool:
    """Is the open HDF5 file ``f`` in the DREAM3D-NX layout (``/DataStructure``, no ``/DataContainers``)?"""
    return "DataStructure" in f and "DataContainers" not in f


def _geometries(f) -> dict:
    """Path of every image geometry under ``/DataStructure`` (any depth: NX nests them in groups)."""
    found = {}

    def visit(name, node):
        if _object_type(node) == "ImageGeom":
            found[name.split("/")[-1]] = f"DataStructure/{name}"

    f["DataStructure"].visititems(visit)
    return found


def _geometry(f, name, path) -> str:
    geoms = _geometries(f)
    if name is not None:
        if name not in geoms:
            raise MicrostructureFileError(f"{path}: no image geometry '{name}' under 'DataStructure' (image "
                                          f"geometries: {sorted(geoms)}).")
        return geoms[name]
    if len(geoms) != 1:
        raise MicrostructureFileError(f"{path}: {len(geoms)} image geometries under 'DataStructure' "
                                      f"({sorted(geoms) or 'none'}); pass data_container= to choose one.")
    return next(iter(geoms.values()))


def _attr(node, key: str, where: str, path) -> np.ndarray:
    if key not in node.attrs:
        raise MicrostructureFileError(f"{path}: missing attribute '{key}' of '{where}'.")
    return np.asarray(node.attrs[key]).ravel()


def _matrices(geom) -> dict:
    """Attribute matrices directly in the geometry group: name -> ObjectId (or -1)."""
    out = {}
    for k, node in geom.items():
        if _object_type(node) == "AttributeMatrix":
            out[k] = int(np.asarray(node.attrs.get("ObjectId", -1)).ravel()[0])
    return out


def _cell_matrix(geom, gpath: str, name, path) -> str:
    mats = _matrices(geom)
    if name is not None:
        if name not in mats:
            raise MicrostructureFileError(f"{path}: missing attribute matrix '{gpath}/{name}' (attribute matrices: "
                                          f"{sorted(mats)}).")
        return name
    cid = int(_attr(geom, "Cell Data ID", gpath, path)[0])
    match = [k for k, oid in mats.items() if oid == cid]
    if len(match) != 1:
        raise MicrostructureFileError(f"{path}: '{gpath}' names cell data ObjectId {cid}, which none of its "
                                      f"attribute matrices {sorted(mats)} has; pass cell_data= to choose one.")
    return match[0]


def _feature_matrix(geom, cell: str, name) -> str:
    """The feature attribute matrix: ``name``, else the one holding AvgEulerAngles, else a default name."""
    if name is not None:
        return name
    mats = [k for k in _matrices(geom) if k != cell]
    with_angles = [k for k in mats if "AvgEulerAngles" in geom[k]]
    if with_angles:
        return with_angles[0]
    return next((k for k in FEATURE_DATA_NAMES if k in mats), FEATURE_DATA_NAMES[0])


def nx_image(f, data_container, cell_data, feature_data, path, length_scale: float) -> tuple:
    """(geometry path, cell matrix name, feature matrix name, dims (x, y, z), spacing (3,) [m]) of an NX file."""
    gpath = _geometry(f, data_container, path)
    geom = f[gpath]
    dims = _attr(geom, "_DIMENSIONS", gpath, path)
    spacing = _attr(geom, "_SPACING", gpath, path).astype(float)
    if dims.shape != (3,) or spacing.shape != (3,) or np.any(dims < 1) or not np.all(spacing > 0):
        raise MicrostructureFileError(f"{path}: '{gpath}' _DIMENSIONS {dims.tolist()} and _SPACING "
                                      f"{spacing.tolist()} must be 3 positive values each.")
    cell = _cell_matrix(geom, gpath, cell_data, path)
    feat = _feature_matrix(geom, cell, feature_data)
    return gpath, cell, feat, tuple(int(d) for d in dims), spacing * length_scale

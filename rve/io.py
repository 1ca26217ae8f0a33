"""Microstructure files: DREAM.3D, DAMASK and EBSD grain maps in, DAMASK and DREAM.3D out.

:func:`read_microstructure` dispatches by suffix and returns a
:class:`rve.labels.LabelPolycrystal` (built by :func:`rve.polycrystal_from_labels`, so its grains
are the connected labels of the file's image; ``disconnected=`` passes through):

==========================  ===================  ==========================================
suffix                      reader               contents
==========================  ===================  ==========================================
``.dream3d``                :func:`read_dream3d`  DREAM.3D image geometry (SIMPL or NX)
``.vti``                    :func:`read_damask`   DAMASK geometry + ``material.yaml``
``.npz``, ``.h5``, ``.hdf5``  :func:`read_ebsd`     a 2D EBSD grain map (format below)
``.tesr``                   :func:`read_neper`    a Neper raster tessellation
==========================  ===================  ==========================================

Orientation conventions (every conversion goes through ``scipy.spatial.transform.Rotation``)
--------------------------------------------------------------------------------------------
vcpm: Bunge ZXZ angles in radians; ``R = Rotation.from_euler("ZXZ", angles).as_matrix()`` maps
crystal -> sample (active); the Bunge orientation matrix ``g = R.T`` maps sample -> crystal.

* **DREAM.3D** (DREAM.3D 6.x ``DataContainers``, and DREAM3D-NX ``DataStructure``:
  ``rve._dream3d_nx``) stores Bunge ``(phi1, Phi, phi2)`` in radians (``EulerAngles`` per cell,
  ``AvgEulerAngles`` per feature), passive: the same angles as vcpm's. Angles beyond
  ``2 pi`` are refused as probable degrees unless ``angle_unit`` says what they are.
* **DAMASK** (``material.yaml``, key ``O`` of each constituent) stores unit quaternions
  ``q = (q0, q1, q2, q3)``, real part first, ``q0 >= 0``, *passive* with ``P = -1`` (Rowenhorst
  et al. 2015): DAMASK's matrix of ``q`` is ``g``. Numerically ``q`` is the scalar-first
  quaternion of vcpm's active ``R``: ``R = Rotation.from_quat(q, scalar_first=True).as_matrix()``
  (reading ``q`` as an active rotation of ``g`` would give ``R.T``: the wrong crystal).
  ``q`` and ``-q`` are the same rotation; the reader accepts both, the writer writes
  ``q0 >= 0``.
* **EBSD maps**: the file states its unit (``unit`` = 'deg' or 'rad'); nothing is guessed.
* **Neper** (``.tesr`` ``*ori``): passive by default; Bunge angles in degrees are vcpm's angles,
  the passive quaternion is DAMASK's, ``rotmat`` is ``g``; ``:active`` gives the inverse
  rotation, and formats 2.0-2.1 named the two the other way round (``rve._neper``).

All Bunge angles are wrapped to ``phi1, phi2 in [0, 2 pi)``, ``Phi in [0, pi]`` (the same
rotations, ``rve.orientations.wrap_bunge``).

Image conventions
-----------------
vcpm images are indexed ``[i, j, k]`` with ``i`` along x. DREAM.3D stores cell arrays as
``(z, y, x, components)`` (x fastest) with ``_SIMPL_GEOMETRY/DIMENSIONS = (nx, ny, nz)`` and
``SPACING``; DAMASK's ``.vti`` orders cells x fastest with the ``Spacing`` attribute. Spacings are
taken as metres (DAMASK is SI; DREAM.3D files carry no unit: pass ``length_scale`` to convert,
e.g. ``1e-6`` for microns). Single-layer files (``nz = 1``) read as 2D scenes with ``dim=2``
(rotations about z only).

The EBSD grain-map format (vcpm's own, simple)
----------------------------------------------
``.npz`` (``numpy.savez``) or HDF5 with:

* ``grain_ids``: (nx, ny) integers, ``grain_ids[i, j]`` the grain at pixel ``x = (i + 1/2)
  step_x``, ``y = (j + 1/2) step_y`` (a map with rows along y needs ``.T``);
* ``euler``: (n_ids, 3) Bunge angles of each grain id (row = id);
* ``unit``: 'deg' or 'rad' (``.npz``: a string array; HDF5: attribute ``unit`` of ``euler``);
* ``step``: pixel size in metres, one number or (step_x, step_y) (HDF5: a root attribute);
* optional ``phases``: (n_ids,) phase of each grain id (index into ``crystal``).

A 2D map of 3D orientations is a 2D scene only if every grain is rotated about z (Bunge
``Phi = 0``); ``layers=n`` extrudes it into a 3D columnar image of ``n`` voxels along z instead.

Bad files raise :class:`MicrostructureFileError` (an ``InputError``) with one line naming the file
and the missing dataset or key. Arrays are read only after the memory guard
(``rve._memory.check_image_memory``) accepted their size from the file's header.

Examples
--------
>>> import tempfile, pathlib
>>> import numpy as np
>>> import rve
>>> img = np.zeros((6, 6, 6), dtype=int)
>>> img[:3] = 1
>>> p = rve.polycrystal_from_labels(img, [[0.1, 0.2, 0.3], [1.0, 0.5, 2.0]], rve.material("Cu"), voxel_size=1e-6)
>>> with tempfile.TemporaryDirectory() as d:
...     path = rve.write_dream3d(p, pathlib.Path(d) / "two.dream3d")
...     q = rve.read_microstructure(path, crystal=rve.material("Cu"))
>>> bool(np.array_equal(q.labels, p.labels)), bool(np.abs(q.rotations - p.rotations).max() < 1e-12)
(True, True)
"""

from __future__ import annotations

import math
import warnings
import zipfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ._memory import BYTES_PER_VOXEL, check_image_memory
from ._validation import as_real
from ._vti import MicrostructureFileError
from .errors import InputError
from .labels import LabelPolycrystal, polycrystal_from_labels
from .materials import Cubic, Material
from .polycrystal import Polycrystal

__all__ = [
    "MicrostructureFileError", "read_microstructure", "read_dream3d", "read_damask", "read_ebsd", "read_neper",
    "write_damask", "write_dream3d", "write_ebsd", "write_neper", "damask_quaternions",
    "rotations_from_damask_quaternions", "READERS",
]


# -- orientation conventions -------------------------------------------------------------------------


def damask_quaternions(R) -> np.ndarray:
    """DAMASK quaternions ``(q0, q1, q2, q3)``, ``q0 >= 0`` (passive, P = -1) of crystal -> sample ``R``.

    They equal the scalar-first quaternions of ``R`` read as an active rotation (module docstring).
    """
    q = Rotation.from_matrix(np.asarray(R, float).reshape(-1, 3, 3)).as_quat(scalar_first=True)
    return np.where(q[:, :1] < 0.0, -q, q)


def rotations_from_damask_quaternions(q, *, where: str = "quaternions") -> np.ndarray:
    """Crystal -> sample matrices ``R`` (n, 3, 3) of DAMASK quaternions (either sign; unit length to 1e-6)."""
    q = np.asarray(q, dtype=float).reshape(-1, 4)
    norm = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(~np.isfinite(norm) | (np.abs(norm - 1.0) > 1e-6))
    if bad.size:
        raise MicrostructureFileError(f"{where}: quaternion {int(bad[0])} {q[bad[0]].tolist()} is not of unit length "
                                      "(DAMASK orientations O are unit quaternions (q0, q1, q2, q3)).")
    return Rotation.from_quat(q / norm[:, None], scalar_first=True).as_matrix()


def _bunge_from_matrices(R: np.ndarray) -> np.ndarray:
    """Bunge angles (radians) of crystal -> sample matrices; the degenerate Phi = 0 case is exact in R."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # scipy's gimbal-lock note: R is still reproduced
        return Rotation.from_matrix(R).as_euler("ZXZ")


def _radians(angles: np.ndarray, unit, where: str, stated: bool) -> np.ndarray:
    """Angles in radians from ``unit`` ('deg' or 'rad'); unstated radians beyond 2 pi are refused."""
    u = str(unit).strip().lower()
    if u in ("deg", "degree", "degrees"):
        return np.deg2rad(angles)
    if u not in ("rad", "radian", "radians"):
        raise MicrostructureFileError(f"{where}: angle unit {unit!r} is neither 'deg' nor 'rad'.")
    big = float(np.abs(angles).max(initial=0.0))
    if not stated and big > 2.0 * math.pi + 1e-6:
        raise MicrostructureFileError(
            f"{where}: Euler angles up to {big:.4g} exceed 2 pi, so they are probably degrees; pass "
            "angle_unit='deg' to convert them (or angle_unit='rad' if they are radians)."
        )
    return np.asarray(angles, float)


# -- shared steps ---------------------------------------------------------------------------------------


def _path(path) -> Path:
    if not isinstance(path, (str, Path)):
        raise TypeError(f"`path` must be a str or pathlib.Path; got {type(path).__name__}.")
    p = Path(path)
    if not p.is_file():
        raise MicrostructureFileError(f"{p}: no such file.")
    return p


def _crystals(crystal, phase_ids, where: str) -> list:
    """One crystal per phase id of ``phase_ids``: ``crystal`` itself, or ``crystal[phase_id]`` of a mapping."""
    if isinstance(crystal, Mapping):
        missing = [p for p in phase_ids if p not in crystal]
        if missing:
            raise InputError(f"`crystal` has no entry for phase {missing[0]!r} of {where}; give one per phase "
                             f"{list(phase_ids)}.")
        return [crystal[p] for p in phase_ids]
    if crystal is None:
        raise InputError(f"`crystal` is required for {where} (the file carries no elastic constants vcpm reads).")
    return [crystal] * max(1, len(phase_ids))


def _scene(labels, angles, crystals, phases, spacing, dim, where, **kw) -> LabelPolycrystal:
    """The polycrystal of a (nx, ny, nz) image; ``dim=2`` squeezes a one-layer image to 2D."""
    if dim == 2:
        if labels.shape[2] != 1:
            raise InputError(f"`dim=2` needs a single-layer image; {where} has {labels.shape[2]} layers along z.")
        labels, spacing = labels[:, :, 0], spacing[:2]
    elif dim != 3:
        raise InputError(f"`dim` must be 2 or 3; got {dim!r}.")
    return polycrystal_from_labels(labels, angles, crystals, voxel_size=spacing, phases=phases, **kw)


# -- DREAM.3D -------------------------------------------------------------------------------------------


def _h5_get(f, key: str, path: Path):
    if key not in f:
        raise MicrostructureFileError(f"{path}: missing dataset '{key}'.")
    return f[key]


def _data_container(f, name, path: Path) -> str:
    if "DataContainers" not in f:
        raise MicrostructureFileError(f"{path}: missing dataset 'DataContainers' (DREAM.3D 6.x, SIMPL) or "
                                      "'DataStructure' (DREAM3D-NX).")
    root = f["DataContainers"]
    names = sorted(root.keys())
    if name is not None:
        if name not in root:
            raise MicrostructureFileError(f"{path}: missing dataset 'DataContainers/{name}' (data containers: "
                                          f"{names}).")
        return f"DataContainers/{name}"
    images = [n for n in names if "_SIMPL_GEOMETRY/DIMENSIONS" in root[n]]
    if len(images) != 1:
        raise MicrostructureFileError(
            f"{path}: {len(images)} image data containers ({images or names}); pass data_container= to choose one."
        )
    return f"DataContainers/{images[0]}"


def _d3d_geometry(f, dc: str, path: Path, length_scale: float):
    dims = np.asarray(_h5_get(f, f"{dc}/_SIMPL_GEOMETRY/DIMENSIONS", path)[()]).ravel()
    spacing = np.asarray(_h5_get(f, f"{dc}/_SIMPL_GEOMETRY/SPACING", path)[()], dtype=float).ravel()
    if dims.shape != (3,) or spacing.shape != (3,) or np.any(dims < 1):
        raise MicrostructureFileError(f"{path}: '{dc}/_SIMPL_GEOMETRY' DIMENSIONS {dims.tolist()} and SPACING "
                                      f"{spacing.tolist()} must be 3 positive values each.")
    return tuple(int(d) for d in dims), spacing * length_scale


def _d3d_cells(f, key: str, dims: tuple, path: Path, max_memory, ncomp: int | None = None) -> np.ndarray:
    """A cell array (z, y, x, c) read after the memory guard, returned as [i, j, k(, c)]."""
    ds = _h5_get(f, key, path)
    want = dims[::-1]
    if tuple(ds.shape[:3]) != want or (ncomp is not None and (ds.shape + (1,))[3] != ncomp):
        raise MicrostructureFileError(f"{path}: dataset '{key}' has shape {ds.shape}; DIMENSIONS {list(dims)} "
                                      f"need {want + ((ncomp,) if ncomp else ())} (z, y, x, components).")
    check_image_memory(dims, f"{path}: '{key}'", max_memory, BYTES_PER_VOXEL + 8 * (ncomp or 1))
    a = np.asarray(ds[()])
    a = a.reshape(want + ((a.shape[3],) if a.ndim == 4 and a.shape[3] > 1 else ()))
    return np.ascontiguousarray(np.moveaxis(a, (0, 1, 2), (2, 1, 0)))


def _d3d_feature_angles(f, dc, ids, dims, path, max_memory, feature_data, cell_data) -> tuple[np.ndarray, str]:
    """Per-feature Bunge angles (file units) and the dataset they came from."""
    key = f"{dc}/{feature_data}/AvgEulerAngles"
    n_ids = int(ids.max()) + 1
    if key in f:
        a = np.asarray(f[key][()], dtype=float).reshape(-1, 3) if f[key].size % 3 == 0 else None
        if a is None or a.shape[0] < n_ids:
            raise MicrostructureFileError(f"{path}: dataset '{key}' has shape {f[key].shape}; FeatureIds up to "
                                          f"{n_ids - 1} need ({n_ids}, 3).")
        return a, key
    key = f"{dc}/{cell_data}/EulerAngles"
    if key not in f:
        raise MicrostructureFileError(f"{path}: missing dataset '{dc}/{feature_data}/AvgEulerAngles' (and no "
                                      f"per-cell '{key}').")
    cells = _d3d_cells(f, key, dims, path, max_memory, 3).reshape(-1, 3).astype(float)
    flat = ids.ravel()
    uniq, first = np.unique(flat, return_index=True)
    a = np.zeros((n_ids, 3))
    a[uniq] = cells[first]
    R_cell = Rotation.from_euler("ZXZ", cells).as_matrix()
    dev = np.abs(R_cell - Rotation.from_euler("ZXZ", a[flat]).as_matrix()).max(axis=(1, 2))
    if np.any(dev > 1e-6):
        v = int(np.argmax(dev))
        raise MicrostructureFileError(
            f"{path}: '{key}' varies inside feature {int(flat[v])} (rotation matrices differ by {dev[v]:.3g}); a "
            f"grain takes one orientation: add '{dc}/{feature_data}/AvgEulerAngles' (DREAM.3D 'Find Feature "
            "Average Orientations')."
        )
    return a, key


def _d3d_phases(f, dc, ids, dims, path, max_memory, feature_data, cell_data) -> np.ndarray | None:
    """Phase id of each feature id (None when the file has no Phases)."""
    key = f"{dc}/{feature_data}/Phases"
    if key in f:
        ph = np.asarray(f[key][()])
        if ph.dtype.kind not in "iu":
            raise MicrostructureFileError(f"{path}: dataset '{key}' must hold integers; got {ph.dtype}.")
        return ph.reshape(-1).astype(np.int64)
    key = f"{dc}/{cell_data}/Phases"
    if key not in f:
        return None
    cells = _d3d_cells(f, key, dims, path, max_memory, 1).reshape(-1)
    if cells.dtype.kind not in "iu":
        raise MicrostructureFileError(f"{path}: dataset '{key}' must hold integers; got {cells.dtype}.")
    cells = cells.astype(np.int64)
    flat = ids.ravel()
    ph = np.zeros(int(flat.max()) + 1, dtype=np.int64)
    ph[flat] = cells
    if np.any(ph[flat] != cells):
        raise MicrostructureFileError(f"{path}: '{key}' varies inside a feature; each grain needs one phase.")
    return ph


def _d3d_layout(f, p: Path, data_container, cell_data, feature_data, scale: float) -> tuple:
    """(container path, cell matrix, feature matrix, dims (x, y, z), spacing [m]) of either layout."""
    from ._dream3d_nx import is_nx, nx_image

    if is_nx(f):
        return nx_image(f, data_container, cell_data, feature_data, p, scale)
    dc = _data_container(f, data_container, p)
    dims, spacing = _d3d_geometry(f, dc, p, scale)
    return dc, cell_data or "CellData", feature_data or "CellFeatureData", dims, spacing


def read_dream3d(path, crystal, *, data_container=None, cell_data=None, feature_data=None,
                 angle_unit=None, length_scale=1.0, dim=3, max_memory=None, disconnected="split") -> LabelPolycrystal:
    """A polycrystal from a DREAM.3D ``.dream3d`` file, SIMPL or DREAM3D-NX layout (module docstring).

    Parameters
    ----------
    path : str or Path
    crystal : Material or mapping {phase id: Material}
        The crystal (DREAM.3D phase ids start at 1).
    data_container : str, optional
        SIMPL: the name under ``DataContainers``; NX: the name of the image geometry under
        ``DataStructure`` (default: the only image geometry).
    cell_data, feature_data : str, optional
        Attribute matrices holding ``FeatureIds`` (and ``EulerAngles``, ``Phases``) and
        ``AvgEulerAngles`` (and ``Phases``). Defaults: SIMPL ``CellData`` and
        ``CellFeatureData``; NX the geometry's ``Cell Data ID`` matrix and the other matrix of
        the geometry holding ``AvgEulerAngles`` (else ``Cell Feature Data``; ``rve._dream3d_nx``).
    angle_unit : {None, 'rad', 'deg'}
        None: radians (DREAM.3D's unit), angles beyond 2 pi refused as probable degrees.
    length_scale : float
        Metres per file length unit (e.g. 1e-6 when SPACING is in microns).
    dim : {3, 2}
        2 reads a single-layer file as a 2D scene.
    max_memory, disconnected
        As for :func:`rve.polycrystal_from_labels`.

    Notes
    -----
    Feature 0 of DREAM.3D is "unassigned": a file whose ``FeatureIds`` holds 0 is refused (fill
    the bad voxels first). Grains are ordered by feature id, so feature ``f`` is grain ``f - 1``
    when all features are connected.
    """
    import h5py

    p = _path(path)
    scale = as_real(length_scale, "length_scale")
    try:
        f = h5py.File(p, "r")
    except OSError as exc:
        raise MicrostructureFileError(f"{p}: not a readable HDF5 file ({exc}).") from None
    with f:
        dc, cell_data, feature_data, dims, spacing = _d3d_layout(f, p, data_container, cell_data, feature_data, scale)
        ids = _d3d_cells(f, f"{dc}/{cell_data}/FeatureIds", dims, p, max_memory, 1)
        if ids.dtype.kind not in "iu":
            raise MicrostructureFileError(f"{p}: dataset '{dc}/{cell_data}/FeatureIds' must hold integers; got "
                                          f"{ids.dtype}.")
        ids = ids.astype(np.int64)
        if np.any(ids <= 0):
            raise MicrostructureFileError(
                f"{p}: '{dc}/{cell_data}/FeatureIds' holds {int(np.count_nonzero(ids <= 0))} voxel(s) of feature 0 "
                "(unassigned in DREAM.3D) or below; fill them before import (DREAM.3D 'Fill Bad Data')."
            )
        ang, key = _d3d_feature_angles(f, dc, ids, dims, p, max_memory, feature_data, cell_data)
        phases = _d3d_phases(f, dc, ids, dims, p, max_memory, feature_data, cell_data)
    ang = _radians(ang, angle_unit or "rad", f"{p}: '{key}'", stated=angle_unit is not None)
    mats, index = _d3d_crystals(crystal, ids, phases, p)
    return _scene(ids, ang, mats, index, spacing, dim, str(p), max_memory=max_memory, disconnected=disconnected)


def _d3d_crystals(crystal, ids: np.ndarray, phases, p: Path) -> tuple[list, np.ndarray | None]:
    """(crystal of each phase used, index into them of every feature id); DREAM.3D phases start at 1."""
    used = np.unique(ids)
    if phases is None:
        return _crystals(crystal, [1], str(p)), None
    if phases.size <= int(used.max()):
        raise MicrostructureFileError(f"{p}: feature Phases has {phases.size} entries; FeatureIds go up to "
                                      f"{int(used.max())}.")
    phase_ids = sorted(int(v) for v in np.unique(phases[used]))
    index = np.clip(np.searchsorted(phase_ids, phases), 0, len(phase_ids) - 1)
    return _crystals(crystal, phase_ids, str(p)), index


# -- DAMASK ---------------------------------------------------------------------------------------------


def _yaml_get(d, key, where: str):
    if not isinstance(d, Mapping) or key not in d:
        raise MicrostructureFileError(f"{where}: missing key '{key}'.")
    return d[key]


def _yaml_numbers(v, n: int, where: str, what: str) -> list:
    """``n`` numbers of a YAML list; numeric strings count (YAML 1.1 reads ``1.5e9`` as a string)."""
    try:
        ok = isinstance(v, list) and len(v) == n and not any(isinstance(x, bool) for x in v)
        out = [float(x) for x in v] if ok else None
    except (TypeError, ValueError):
        out = None
    if out is None:
        raise MicrostructureFileError(f"{where} must be {n} numbers ({what}); got {v!r}.")
    return out


def _damask_materials(doc, where: str) -> tuple[np.ndarray, list]:
    """(quaternion (n, 4), phase name) of every entry of ``material`` (one constituent each)."""
    entries = _yaml_get(doc, "material", where)
    if not isinstance(entries, list) or not entries:
        raise MicrostructureFileError(f"{where}: key 'material' must be a non-empty list of materials.")
    qs, names = [], []
    for m, entry in enumerate(entries):
        cons = _yaml_get(entry, "constituents", f"{where}: material[{m}]")
        if not isinstance(cons, list) or len(cons) != 1:
            raise MicrostructureFileError(f"{where}: material[{m}] has {len(cons) if isinstance(cons, list) else 0} "
                                          "constituents; a grain is one constituent (N_constituents: 1).")
        q = _yaml_get(cons[0], "O", f"{where}: material[{m}].constituents[0]")
        qs.append(_yaml_numbers(q, 4, f"{where}: material[{m}].constituents[0].O", "a unit quaternion q0, q1, q2, q3"))
        names.append(str(_yaml_get(cons[0], "phase", f"{where}: material[{m}].constituents[0]")))
    return np.array(qs, dtype=float), names


def _damask_crystal(doc, name: str, where: str) -> Material:
    """The cubic Hooke crystal of phase ``name`` (C_11, C_12, C_44 in Pa)."""
    ph = _yaml_get(_yaml_get(doc, "phase", where), name, f"{where}: phase")
    mech = _yaml_get(ph, "mechanical", f"{where}: phase.{name}")
    el = _yaml_get(mech, "elastic", f"{where}: phase.{name}.mechanical")
    keys = ("C_11", "C_12", "C_44")
    lattice = ph.get("lattice") if isinstance(ph, Mapping) else None
    if lattice not in ("cF", "cI") or any(k not in el for k in keys):
        missing = [k for k in keys if k not in el]
        raise MicrostructureFileError(
            f"{where}: phase.{name} is lattice {lattice!r} with elastic keys {sorted(el)}; vcpm reads cubic Hooke "
            f"constants (lattice cF or cI, {', '.join(keys)}{'; missing ' + ', '.join(missing) if missing else ''}): "
            "pass crystal= instead."
        )
    c = _yaml_numbers([el[k] for k in keys], 3, f"{where}: phase.{name}.mechanical.elastic C_11, C_12, C_44",
                      "Pa")
    return Cubic(C11=c[0], C12=c[1], C44=c[2])


def read_damask(path, crystal=None, *, material=None, dim=3, max_memory=None,
                disconnected="split") -> LabelPolycrystal:
    """A polycrystal from a DAMASK grid: a ``.vti`` geometry and its ``material.yaml``.

    Parameters
    ----------
    path : str or Path
        The geometry (VTK image data with the cell array ``material``: the 0-based index of
        each cell's entry in ``material.yaml``'s ``material`` list). Read without VTK
        (``rve._vti``: ascii, base64 or raw appended data, zlib/LZMA compressed or not).
    crystal : Material or mapping {phase name: Material}, optional
        Default: the cubic ``Hooke`` constants ``C_11``, ``C_12``, ``C_44`` [Pa] of each phase.
    material : str or Path, optional
        The material configuration (default ``material.yaml`` beside the geometry). Every
        material must have one constituent with a ``phase`` and an orientation ``O``: a unit
        quaternion, passive, P = -1, ``q0 >= 0`` (module docstring).
    dim, max_memory, disconnected
        As for :func:`read_dream3d`.
    """
    import yaml

    from ._vti import read_vti

    p = _path(path)
    m_path = _path(p.with_name("material.yaml") if material is None else material)
    img = read_vti(p)
    check_image_memory(img.cells, f"{p}: cell array 'material'", max_memory)
    mat = img.read("material")
    if mat.dtype.kind not in "iu":
        raise MicrostructureFileError(f"{p}: cell array 'material' must hold integers; got {mat.dtype}.")
    try:
        doc = yaml.safe_load(m_path.read_text())
    except yaml.YAMLError as exc:
        raise MicrostructureFileError(f"{m_path}: not valid YAML ({str(exc).splitlines()[0]}).") from None
    q, names = _damask_materials(doc, str(m_path))
    if mat.min() < 0 or mat.max() >= len(names):
        raise MicrostructureFileError(f"{p}: cell array 'material' holds ids {int(mat.min())}..{int(mat.max())}; "
                                      f"{m_path} lists {len(names)} materials (ids 0..{len(names) - 1}).")
    R = rotations_from_damask_quaternions(q, where=f"{m_path}: material")
    phase_names = sorted(set(names))
    if crystal is None:
        crystal = {n: _damask_crystal(doc, n, str(m_path)) for n in phase_names}
    mats = _crystals(crystal, phase_names, str(m_path))
    phases = np.searchsorted(phase_names, names)
    return _scene(mat, _bunge_from_matrices(R), mats, phases, img.spacing.copy(), dim, str(p),
                  max_memory=max_memory, disconnected=disconnected)


# -- EBSD grain maps ---------------------------------------------------------------------------------------


def _npz_shape(z, key: str, where: str):
    """Shape of an ``.npz`` member read from its header (before loading the array)."""
    name = key + ".npy"
    if name not in z.zip.namelist():
        raise MicrostructureFileError(f"{where}: missing key '{key}'.")
    with z.zip.open(name) as fh:
        version = np.lib.format.read_magic(fh)
        fmt = np.lib.format
        shape = (fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0)(fh)[0]
    return shape


def _ebsd_fields(p: Path, max_memory) -> dict:
    """grain_ids, euler, unit, step, phases (or None) of an EBSD map file."""
    if p.suffix == ".npz":
        try:
            z = np.load(p, allow_pickle=False)
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise ValueError("it holds one array, not named arrays")
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise MicrostructureFileError(f"{p}: not a readable .npz file ({exc}).") from None
        with z:
            check_image_memory(_npz_shape(z, "grain_ids", str(p)), f"{p}: 'grain_ids'", max_memory)
            out = {k: z[k] for k in ("grain_ids", "euler", "unit", "step") if _npz_shape(z, k, str(p)) is not None}
            out["phases"] = z["phases"] if "phases" in z.files else None
        out["unit"] = str(out["unit"])
        return out
    import h5py

    try:
        f = h5py.File(p, "r")
    except OSError as exc:
        raise MicrostructureFileError(f"{p}: not a readable HDF5 file ({exc}).") from None
    with f:
        ds = _h5_get(f, "grain_ids", p)
        check_image_memory(ds.shape if ds.ndim else (1,), f"{p}: 'grain_ids'", max_memory)
        euler = _h5_get(f, "euler", p)
        if "unit" not in euler.attrs:
            raise MicrostructureFileError(f"{p}: missing attribute 'unit' of dataset 'euler' ('deg' or 'rad').")
        if "step" not in f.attrs:
            raise MicrostructureFileError(f"{p}: missing root attribute 'step' (pixel size in metres).")
        unit = euler.attrs["unit"]
        unit = unit.decode() if isinstance(unit, bytes) else str(unit)
        return {"grain_ids": ds[()], "euler": euler[()], "unit": unit, "step": f.attrs["step"],
                "phases": f["phases"][()] if "phases" in f else None}


def read_ebsd(path, crystal, *, layers=None, max_memory=None, disconnected="split") -> LabelPolycrystal:
    """A polycrystal from a 2D EBSD grain map (vcpm's ``.npz`` / HDF5 format, module docstring).

    Parameters
    ----------
    path : str or Path
    crystal : Material or mapping {phase: Material}
    layers : int, optional
        None: a 2D scene (every grain must be rotated about z, Bunge ``Phi = 0``). ``n``: a 3D
        columnar image of ``n`` voxels along z (voxel edge ``step_x``).
    max_memory, disconnected
        As for :func:`rve.polycrystal_from_labels`.
    """
    p = _path(path)
    d = _ebsd_fields(p, max_memory)
    ids = np.asarray(d["grain_ids"])
    if ids.ndim != 2 or ids.dtype.kind not in "iu":
        raise MicrostructureFileError(f"{p}: 'grain_ids' must be a 2D integer map; got dtype {ids.dtype}, shape "
                                      f"{ids.shape}.")
    euler = np.asarray(d["euler"])
    if euler.dtype.kind not in "iuf" or euler.ndim != 2 or euler.shape[1] != 3:
        raise MicrostructureFileError(f"{p}: 'euler' must be (n_ids, 3) Bunge angles; got shape {euler.shape}.")
    ang = _radians(euler.astype(float), d["unit"], f"{p}: 'euler'", stated=True)
    step = np.asarray(d["step"], dtype=float).ravel()
    if step.size not in (1, 2):
        raise MicrostructureFileError(f"{p}: 'step' must be one pixel size or (step_x, step_y) in metres; got "
                                      f"{step.tolist()}.")
    spacing = np.broadcast_to(step, (2,)).astype(float)
    phases = None if d["phases"] is None else np.asarray(d["phases"])
    phase_ids = [0] if phases is None else sorted(int(v) for v in np.unique(phases))
    mats = _crystals(crystal, phase_ids, str(p))
    index = None if phases is None else np.searchsorted(phase_ids, phases)
    if layers is None:
        return polycrystal_from_labels(ids, ang, mats, voxel_size=spacing, phases=index, max_memory=max_memory,
                                       disconnected=disconnected)
    from ._validation import as_int

    n = as_int(layers, "layers", 1)
    return polycrystal_from_labels(np.repeat(ids[:, :, None], n, axis=2), ang, mats,
                                   voxel_size=np.append(spacing, spacing[0]), phases=index, max_memory=max_memory,
                                   disconnected=disconnected)


# -- Neper ------------------------------------------------------------------------------------------------


def read_neper(path, crystal, *, length_scale=1.0, max_memory=None, disconnected="split") -> LabelPolycrystal:
    """A polycrystal from a Neper raster tessellation (``.tesr``, format 2.0-2.2; ``rve._neper``).

    Parameters
    ----------
    path : str or Path
    crystal : Material
    length_scale : float
        Metres per file length unit (Neper's voxel sizes carry no unit).
    max_memory, disconnected
        As for :func:`rve.polycrystal_from_labels`.

    Notes
    -----
    The cell orientations (``**cell *ori``) are required; every descriptor Neper writes except
    the Kocks and Roe Euler angles is read, with Neper's conventions (passive by default; the
    swapped names of formats 2.0 and 2.1; ``rve._neper`` has the derivation). Cell ``c`` of
    ``**data`` (1..n) is grain ``c - 1`` when all cells are connected; void voxels (0) are
    refused. A 2D file gives a 2D scene (rotations about z only).
    """
    from ._neper import read_tesr

    p = _path(path)
    scale = as_real(length_scale, "length_scale")
    cells, R, n_cells, vsize = read_tesr(p, max_memory)
    n = R.shape[0]
    if cells.min() < 1 or cells.max() > n:
        raise MicrostructureFileError(f"{p}: **data holds cells {int(cells.min())}..{int(cells.max())}; vcpm needs "
                                      f"cells 1..{n} (no void voxel 0) with one *ori row each.")
    angles = np.vstack([np.zeros((1, 3)), _bunge_from_matrices(R)])
    mats = _crystals(crystal, [0], str(p))
    return polycrystal_from_labels(cells, angles, mats, voxel_size=vsize * scale, max_memory=max_memory,
                                   disconnected=disconnected)


# -- writers --------------------------------------------------------------------------------------------


def _as_scene(scene, resolution, orientations, crystal, voxel_size) -> tuple:
    """(grain image (nx, ny, nz), crystal -> sample R (n, 3, 3), Bunge angles (n, 3), (distinct crystals,
    crystal index of every grain), spacing (3,), the scene's dimension)."""
    if isinstance(scene, Polycrystal):
        given = [k for k, v in (("orientations", orientations), ("crystal", crystal), ("voxel_size", voxel_size))
                 if v is not None]
        if given:
            raise InputError(f"{', '.join(given)} come(s) from the scene; pass them only with a label image.")
    else:
        if orientations is None or crystal is None:
            raise InputError("a label image needs `orientations` (Bunge radians per label id) and `crystal`; or pass "
                             "a polycrystal scene.")
        scene = polycrystal_from_labels(scene, orientations, crystal, voxel_size=1.0 if voxel_size is None else
                                        voxel_size, disconnected="keep")
    if isinstance(scene, LabelPolycrystal) and resolution is None:
        labels = scene.labels
    elif resolution is None:
        raise InputError(f"a {type(scene).__name__} has no voxel image; pass `resolution` (voxels per axis).")
    else:
        labels = scene.label_image(resolution)
    spacing = np.asarray(scene.box, float) / np.asarray(labels.shape)
    n = scene.n_grains
    if scene.dim == 2:
        labels, spacing = labels[:, :, None], np.append(spacing, spacing[0])
        angles = np.column_stack([scene.angles, np.zeros(n), np.zeros(n)])
    else:
        angles = np.asarray(scene.angles, float)
    crystals, index = [], np.zeros(n, dtype=np.int64)
    for g, ph in enumerate(scene.phases):
        found = [i for i, c in enumerate(crystals) if c is ph.material]
        if not found:
            crystals.append(ph.material)
        index[g] = found[0] if found else len(crystals) - 1
    return labels, Rotation.from_euler("ZXZ", angles).as_matrix(), angles, (crystals, index), spacing, scene.dim


def _fresh(path: Path, overwrite: bool) -> Path:
    if path.exists() and not overwrite:
        raise InputError(f"{path} exists; pass overwrite=True to replace it.")
    return path


def _cubic_hooke(crystal) -> dict:
    C = crystal.stiffness_for(3, "strain")
    c11, c12, c44 = float(C[0, 0]), float(C[0, 1]), float(C[3, 3])
    ref = np.zeros((6, 6))
    ref[:3, :3] = c12
    ref[[0, 1, 2], [0, 1, 2]] = c11
    ref[[3, 4, 5], [3, 4, 5]] = c44
    if np.abs(C - ref).max() > 1e-9 * np.abs(C).max():
        raise InputError(f"write_damask writes cubic Hooke constants (C_11, C_12, C_44); {crystal!r} is not cubic or "
                         "isotropic.")
    return {"type": "Hooke", "C_11": c11, "C_12": c12, "C_44": c44}


def write_damask(scene, directory, *, resolution=None, orientations=None, crystal=None, voxel_size=None,
                 geometry: str = "geometry.vti", lattice: str = "cF", overwrite: bool = False) -> tuple[Path, Path]:
    """Write a polycrystal as a DAMASK grid: ``directory/geometry`` (.vti) and ``directory/material.yaml``.

    Parameters
    ----------
    scene : Polycrystal, LabelPolycrystal, or (nx, ny[, nz]) integer label image
        A Voronoi polycrystal needs ``resolution``; a label image needs ``orientations``
        (Bunge radians per label id), ``crystal`` and ``voxel_size`` (its labels are kept as
        grains, numbered 0.. in label order).
    directory : str or Path
        Created if missing.
    lattice : {'cF', 'cI'}
        DAMASK lattice of the phase (elastically the same for a cubic crystal).

    Notes
    -----
    Cell array ``material`` = grain index; material ``g`` has one constituent of phase
    ``crystal`` (``crystal0``, ``crystal1``, ... for several crystals) with ``O`` = the DAMASK
    quaternion of grain ``g`` (``damask_quaternions``: passive, P = -1, ``q0 >= 0``). Each phase
    holds its cubic ``Hooke`` constants [Pa] (cubic and isotropic crystals only). 2D scenes are
    written as one layer (``nz = 1``).
    """
    import yaml

    from ._vti import write_vti

    labels, R, _, (crystals, index), spacing, _ = _as_scene(scene, resolution, orientations, crystal, voxel_size)
    if lattice not in ("cF", "cI"):
        raise InputError(f"`lattice` must be 'cF' or 'cI'; got {lattice!r}.")
    names = ["crystal"] if len(crystals) == 1 else [f"crystal{i}" for i in range(len(crystals))]
    phases = {name: {"lattice": lattice, "mechanical": {"output": ["F", "P"], "elastic": _cubic_hooke(c)}}
              for name, c in zip(names, crystals)}
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    g_path, m_path = _fresh(d / geometry, overwrite), _fresh(d / "material.yaml", overwrite)
    write_vti(g_path, {"material": labels.astype(np.int32 if labels.max() < 2**31 else np.int64)}, spacing)
    doc = {
        "homogenization": {"SX": {"N_constituents": 1, "mechanical": {"type": "pass"}}},
        "phase": phases,
        "material": [{"homogenization": "SX", "constituents": [{"phase": names[i], "v": 1.0, "O": q.tolist()}]}
                     for q, i in zip(damask_quaternions(R), index)],
    }
    m_path.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
    return g_path, m_path


def _d3d_array(group, name: str, data: np.ndarray, dims: tuple, cell: bool) -> None:
    """A SIMPL data array with the attributes DREAM.3D reads (data as (z, y, x, c) for cell arrays)."""
    types = {"i4": "int32_t", "u4": "uint32_t", "f4": "float", "f8": "double"}
    comp = data.shape[-1]
    ds = group.create_dataset(name, data=data)
    ds.attrs["ComponentDimensions"] = np.array([comp], dtype=np.uint64)
    ds.attrs["DataArrayVersion"] = np.array([2], dtype=np.int32)
    ds.attrs["ObjectType"] = np.bytes_(f"DataArray<{types[data.dtype.str[1:]]}>")
    ds.attrs["TupleDimensions"] = np.array(dims if cell else data.shape[:1], dtype=np.uint64)
    axes = ",".join(f"{a}={n}" for a, n in zip("xyz", dims)) if cell else f"x={data.shape[0]}"
    ds.attrs["Tuple Axis Dimensions"] = np.bytes_(axes)


def _d3d_group(parent, name: str, kind: int, dims) -> object:
    g = parent.create_group(name)
    g.attrs["AttributeMatrixType"] = np.array([kind], dtype=np.uint32)
    g.attrs["TupleDimensions"] = np.array(dims, dtype=np.uint64)
    return g


def write_dream3d(scene, path, *, resolution=None, orientations=None, crystal=None, voxel_size=None,
                  data_container: str = "DataContainer", float_dtype="float64", overwrite: bool = False) -> Path:
    """Write a polycrystal as a DREAM.3D (SIMPL 7) ``.dream3d`` HDF5 image geometry.

    ``scene`` as for :func:`write_damask`. Written: ``_SIMPL_GEOMETRY`` (DIMENSIONS, ORIGIN,
    SPACING in metres), ``CellData`` (FeatureIds = grain index + 1, EulerAngles per cell,
    Phases = the grain's crystal index + 1), ``CellFeatureData`` (AvgEulerAngles and Phases,
    row 0 = feature 0) and ``CellEnsembleData`` (CrystalStructures per phase: 1 = cubic m-3m, 999
    otherwise). Angles are Bunge
    radians. ``float_dtype='float64'`` keeps them (and SPACING) exact; DREAM.3D's own files use
    'float32', which rounds them to about 1e-7.
    """
    import h5py

    labels, _, angles, (crystals, index), spacing, _ = _as_scene(scene, resolution, orientations, crystal, voxel_size)
    fdt = np.dtype(float_dtype)
    if fdt not in (np.dtype("float32"), np.dtype("float64")):
        raise InputError(f"`float_dtype` must be 'float32' or 'float64'; got {float_dtype!r}.")
    p = _fresh(Path(path), overwrite)
    dims = tuple(int(n) for n in labels.shape)
    zyx = np.ascontiguousarray(np.moveaxis(labels, (0, 1, 2), (2, 1, 0)))
    n = angles.shape[0]
    feat_angles = np.vstack([np.zeros((1, 3)), angles]).astype(fdt)
    structures = [1 if c.symmetry in ("cubic", "isotropic") else 999 for c in crystals]  # 1: Cubic_High m-3m
    feat_phase = np.r_[0, index + 1].astype(np.int32)
    with h5py.File(p, "w") as f:
        f.attrs["FileVersion"] = np.bytes_("7.0")
        f.attrs["DREAM3D Version"] = np.bytes_("6.5 (written by vcpm)")
        dc = f.create_group(f"DataContainers/{data_container}")
        geo = dc.create_group("_SIMPL_GEOMETRY")
        for k, v in (("GeometryName", "ImageGeometry"), ("GeometryTypeName", "ImageGeometry")):
            geo.attrs[k] = np.bytes_(v)
        geo.attrs["GeometryType"] = np.array([0], dtype=np.uint32)
        geo.attrs["SpatialDimensionality"] = geo.attrs["UnitDimensionality"] = np.array([3], dtype=np.uint32)
        geo.create_dataset("DIMENSIONS", data=np.array(dims, dtype=np.uint64))
        geo.create_dataset("ORIGIN", data=np.zeros(3, dtype=fdt))
        geo.create_dataset("SPACING", data=spacing.astype(fdt))
        cells = _d3d_group(dc, "CellData", 3, dims)
        _d3d_array(cells, "FeatureIds", (zyx + 1).astype(np.int32)[..., None], dims, True)
        _d3d_array(cells, "EulerAngles", feat_angles[zyx + 1], dims, True)
        _d3d_array(cells, "Phases", feat_phase[zyx + 1][..., None], dims, True)
        feats = _d3d_group(dc, "CellFeatureData", 7, [n + 1])
        _d3d_array(feats, "AvgEulerAngles", feat_angles, dims, False)
        _d3d_array(feats, "Phases", feat_phase[:, None], dims, False)
        ens = _d3d_group(dc, "CellEnsembleData", 11, [len(crystals) + 1])
        _d3d_array(ens, "CrystalStructures", np.array([[999]] + [[v] for v in structures], dtype=np.uint32), dims,
                    False)
        _d3d_array(ens, "PhaseTypes", np.array([[999]] + [[0]] * len(crystals), dtype=np.uint32), dims, False)
    return p


def write_ebsd(scene, path, *, orientations=None, crystal=None, voxel_size=None, overwrite: bool = False) -> Path:
    """Write a 2D polycrystal as an EBSD grain map in vcpm's format (``.npz``, or HDF5 for ``.h5``/``.hdf5``).

    ``scene`` as for :func:`write_damask` (2D). ``grain_ids`` = grain index, ``euler`` = Bunge
    ``(theta, 0, 0)`` in radians with ``unit = 'rad'``, ``step`` = the pixel edges [m]; with
    several crystals ``phases`` = each grain's crystal index (0, 1, ...).
    """
    labels, _, angles, (crystals, index), spacing, dim = _as_scene(scene, None, orientations, crystal, voxel_size)
    if dim != 2:
        raise InputError("an EBSD grain map is 2D; this is a 3D scene.")
    p = _fresh(Path(path), overwrite)
    fields = {"grain_ids": labels[:, :, 0].astype(np.int64), "euler": angles, "step": spacing[:2]}
    if len(crystals) > 1:
        fields["phases"] = index  # the index into read_ebsd's `crystal` mapping {0: ..., 1: ...}
    if p.suffix == ".npz":
        with open(p, "wb") as fh:
            np.savez(fh, unit="rad", **fields)
        return p
    import h5py

    with h5py.File(p, "w") as f:
        for k in ("grain_ids", "euler", "phases"):
            if k in fields:
                f[k] = fields[k]
        f["euler"].attrs["unit"] = "rad"
        f.attrs["step"] = fields["step"]
    return p


def write_neper(scene, path, *, resolution=None, orientations=None, crystal=None, voxel_size=None,
                overwrite: bool = False) -> Path:
    """Write a polycrystal as a Neper raster tessellation (``.tesr`` format 2.2, ascii).

    ``scene`` as for :func:`write_damask`. Cells are grain index + 1, x fastest; ``*ori`` holds
    ``euler-bunge:passive`` angles in degrees (17 significant digits) and ``*crysym`` is 'cubic'
    for a cubic (or isotropic) crystal, else 'triclinic'. Voxel sizes in metres.
    """
    labels, _, angles, (crystals, _), spacing, dim = _as_scene(scene, resolution, orientations, crystal, voxel_size)
    if len(crystals) > 1:
        raise InputError(f"a .tesr carries no phases; this scene has {len(crystals)} crystals (write it to DREAM.3D or "
                         "DAMASK instead).")
    cryst = crystals[0]
    p = _fresh(Path(path), overwrite)
    img = labels[:, :, 0] if dim == 2 else labels
    n = angles.shape[0]
    lines = ["***tesr", " **format", "   2.2", " **general", f"   {dim}", "   " + " ".join(map(str, img.shape)),
             "   " + " ".join(repr(float(v)) for v in spacing[:dim]), " **cell", f"   {n}", "  *id",
             "   " + " ".join(str(g + 1) for g in range(n)), "  *ori", "   euler-bunge:passive"]
    lines += ["   " + " ".join(repr(float(v)) for v in row) for row in np.degrees(angles)]
    lines += ["  *crysym", "   " + ("cubic" if cryst.symmetry in ("cubic", "isotropic") else "triclinic"),
              " **data", "   ascii"]
    flat = (img.ravel(order="F") + 1).astype(np.int64)
    lines += ["   " + " ".join(map(str, flat[i:i + 20])) for i in range(0, flat.size, 20)]
    p.write_text("\n".join(lines + ["***end", ""]))
    return p


# -- dispatch -----------------------------------------------------------------------------------------------

#: Reader of each file suffix (lower case).
READERS = {".dream3d": read_dream3d, ".vti": read_damask, ".npz": read_ebsd, ".h5": read_ebsd, ".hdf5": read_ebsd,
           ".tesr": read_neper}


def read_microstructure(path, crystal=None, **options) -> LabelPolycrystal:
    """A polycrystal from a microstructure file, by suffix (:data:`READERS`; the module docstring).

    ``crystal`` and ``options`` go to the reader (:func:`read_dream3d`, :func:`read_damask`,
    :func:`read_ebsd`); e.g. ``disconnected``, ``max_memory``, ``dim``, ``angle_unit``,
    ``length_scale``, ``layers``.

    Raises
    ------
    MicrostructureFileError (an InputError)
        An unknown suffix, a missing file, dataset or key (one line naming the file and it).
    """
    if not isinstance(path, (str, Path)):
        raise TypeError(f"`path` must be a str or pathlib.Path; got {type(path).__name__}.")
    suffix = Path(path).suffix.lower()
    reader = READERS.get(suffix)
    if reader is None:
        raise MicrostructureFileError(f"{path}: unknown microstructure suffix {suffix!r}; vcpm reads "
                                      f"{', '.join(sorted(READERS))}.")
    return reader(path, crystal, **options)

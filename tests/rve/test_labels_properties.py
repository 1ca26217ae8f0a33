"""Property-based tests of ``rve.polycrystal_from_labels`` and the microstructure readers
(hypothesis, derandomized).

Fuzzed inputs (images, orientations, crystals, voxel sizes, phases, options; corrupted files of
every format) must build a scene or raise ``InputError`` or ``TypeError``, never anything else.
Valid random images keep their invariants: every voxel's grain carries its label, the grains are
the periodic face-connected pieces, the volumes fill the box, the rotations are the labels'.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import h5py
import hypothesis.extra.numpy as hnp
import hypothesis.strategies as st
import numpy as np
import yaml
from hypothesis import HealthCheck, given, settings
from scipy.ndimage import label as nd_label

import rve
from rve.errors import InputError
from rve.io import read_damask, read_dream3d, read_ebsd

from .. import corruptions as bad

SETTINGS = settings(max_examples=100, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow])
CU = rve.material("Cu")
ALLOWED = (InputError, TypeError)
FILES = settings(SETTINGS, max_examples=40)  # each draw writes and reads a file

SHAPES = hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=4)
ANY_ARRAY = st.one_of(
    hnp.arrays(st.sampled_from([np.int8, np.int64, np.uint8, np.uint64, np.float64, np.bool_, np.complex128]),
               SHAPES, elements=None),
    hnp.arrays(np.float64, SHAPES, elements=st.floats(allow_nan=True, allow_infinity=True)),
    st.just(np.array(["a", "b"])), st.just(np.array([object(), 1], dtype=object)),
    st.lists(st.lists(st.integers(-2, 3), max_size=3), max_size=3), st.none(), bad.TEXT, st.integers(),
)
GOOD_LABELS = hnp.arrays(np.int64, hnp.array_shapes(min_dims=2, max_dims=3, min_side=1, max_side=5),
                         elements=st.integers(0, 3))


def _call(labels, orientations, crystal=CU, **kw):
    try:
        return rve.polycrystal_from_labels(labels, orientations, crystal, **kw)
    except ALLOWED:
        return None


@SETTINGS
@given(labels=st.one_of(ANY_ARRAY, GOOD_LABELS), orientations=st.one_of(ANY_ARRAY, st.just(np.zeros((4, 3)))))
def test_fuzzed_images_and_orientations_raise_only_input_or_type_errors(labels, orientations):
    _call(labels, orientations)


@SETTINGS
@given(labels=GOOD_LABELS, voxel_size=st.one_of(bad.box(3), bad.box(2), st.floats(1e-9, 1.0)),
       crystal=st.one_of(st.just(CU), st.none(), bad.TEXT, st.just([CU, None]), st.just(np.eye(6)),
                         st.just([rve.material("Al"), CU])),
       phases=st.one_of(st.none(), ANY_ARRAY, st.just([0, 1, 0, 1])),
       disconnected=st.one_of(st.sampled_from(["split", "keep", "raise"]), bad.TEXT, st.integers()),
       plane=st.one_of(st.just("strain"), bad.TEXT, st.none()),
       max_memory=st.one_of(st.none(), st.floats(allow_nan=True), bad.TEXT))
def test_fuzzed_options_raise_only_input_or_type_errors(labels, voxel_size, crystal, phases, disconnected, plane,
                                                        max_memory):
    _call(labels, np.zeros((4, 3)), crystal, voxel_size=voxel_size, phases=phases, disconnected=disconnected,
          plane=plane, max_memory=max_memory)


def _periodic_pieces(img: np.ndarray) -> int:
    """Pieces of all labels with periodic face connectivity: non-periodic pieces (scipy.ndimage)
    merged across the faces by union-find (an independent route to rve.labels' voxel graph)."""
    total = 0
    for value in np.unique(img):
        lab, n = nd_label(img == value)
        parent = list(range(n + 1))

        def find(a, parent=parent):
            while parent[a] != a:
                a = parent[a]
            return a
        for ax in range(img.ndim):
            first, last = np.take(lab, 0, axis=ax).ravel(), np.take(lab, -1, axis=ax).ravel()
            for a, b in zip(first, last):
                if a and b:
                    parent[find(a)] = find(b)
        total += len({find(a) for a in range(1, n + 1)})
    return total


@SETTINGS
@given(img=GOOD_LABELS, seed=st.integers(0, 2**16))
def test_valid_images_keep_their_invariants(img, seed):
    ang = np.random.default_rng(seed).uniform(-7, 7, (4, 3))
    ori = ang if img.ndim == 3 else ang[:, 0]
    p = rve.polycrystal_from_labels(img, ori, CU, voxel_size=0.5)
    assert np.array_equal(p.label_ids[p.labels], img)
    assert p.n_grains == _periodic_pieces(img)
    assert abs(p.volumes.sum() - p.volume) <= 1e-12 * p.volume
    want = rve.tensors.rotation_matrix(ang[p.label_ids]) if img.ndim == 3 else \
        np.array([rve.tensors.rotation_matrix_2d(t) for t in ang[p.label_ids, 0]])
    assert np.abs(p.rotations - want).max() <= 1e-12
    keep = rve.polycrystal_from_labels(img, ori, CU, disconnected="keep")
    assert keep.n_grains == np.unique(img).size


# -- corrupted files ---------------------------------------------------------------------------------------


def _read(reader, path, *args, **kw):
    try:
        reader(path, *args, **kw)
    except ALLOWED:
        pass


@FILES
@given(data=st.binary(max_size=200), suffix=st.sampled_from([".dream3d", ".vti", ".npz", ".h5", ".tesr"]))
def test_random_bytes_in_any_format_raise_only_input_or_type_errors(data, suffix):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"x{suffix}"
        path.write_bytes(data)
        (Path(d) / "material.yaml").write_bytes(data)
        _read(rve.read_microstructure, path, CU)


_SMALL = hnp.array_shapes(min_dims=1, max_dims=4, min_side=1, max_side=3)
DATASET = st.one_of(
    hnp.arrays(st.sampled_from([np.int32, np.int64]), _SMALL, elements=st.integers(-2, 4)),
    hnp.arrays(np.uint64, _SMALL, elements=st.integers(0, 4)),
    hnp.arrays(st.sampled_from([np.float32, np.float64]), _SMALL, elements=st.floats(allow_nan=True, width=32)),
    st.none(),
)


@FILES
@given(dims=DATASET, spacing=DATASET, ids=DATASET, avg=DATASET, cell=DATASET, phases=DATASET,
       unit=st.sampled_from([None, "rad", "deg"]))
def test_corrupted_dream3d_datasets_raise_only_input_or_type_errors(dims, spacing, ids, avg, cell, phases, unit):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "x.dream3d"
        with h5py.File(path, "w") as f:
            dc = f.create_group("DataContainers/D")
            for key, v in (("_SIMPL_GEOMETRY/DIMENSIONS", dims), ("_SIMPL_GEOMETRY/SPACING", spacing),
                           ("CellData/FeatureIds", ids), ("CellFeatureData/AvgEulerAngles", avg),
                           ("CellData/EulerAngles", cell), ("CellFeatureData/Phases", phases)):
                if v is not None:
                    dc[key] = v
        _read(read_dream3d, path, CU, angle_unit=unit)


YAML = st.recursive(st.one_of(st.none(), st.integers(-2, 3), st.floats(allow_nan=True), bad.TEXT, st.booleans()),
                    lambda kids: st.one_of(st.lists(kids, max_size=3),
                                           st.dictionaries(st.sampled_from(["material", "constituents", "O", "phase",
                                                                            "mechanical", "elastic", "lattice",
                                                                            "C_11", "C_12", "C_44", "x"]),
                                                           kids, max_size=4)), max_leaves=12)


@FILES
@given(doc=YAML, cells=hnp.arrays(np.int64, (2, 2, 2), elements=st.integers(-1, 2)))
def test_corrupted_damask_material_yaml_raises_only_input_or_type_errors(doc, cells):
    from rve._vti import write_vti

    with tempfile.TemporaryDirectory() as d:
        write_vti(Path(d) / "g.vti", {"material": cells}, spacing=(1.0, 1.0, 1.0))
        (Path(d) / "material.yaml").write_text(yaml.safe_dump(doc))
        _read(read_damask, Path(d) / "g.vti")
        _read(read_damask, Path(d) / "g.vti", CU)


@FILES
@given(ids=st.one_of(DATASET, ANY_ARRAY.filter(lambda a: isinstance(a, np.ndarray) and a.dtype.kind != "O")),
       euler=DATASET, unit=st.one_of(bad.TEXT, st.sampled_from(["deg", "rad"])), step=DATASET,
       layers=st.one_of(st.none(), st.integers(-1, 2), bad.TEXT))
def test_corrupted_ebsd_maps_raise_only_input_or_type_errors(ids, euler, unit, step, layers):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "m.npz"
        fields = {k: v for k, v in (("grain_ids", ids), ("euler", euler), ("step", step)) if v is not None}
        np.savez(path, unit=unit, **fields)
        _read(read_ebsd, path, CU, layers=layers)


TESR_TOKENS = st.sampled_from(["***tesr", "**format", "2.0", "2.1", "2.2", "ascii", "binary8", "binary16", "**general",
                               "2", "3", "1", "0", "-1", "4", "1.5", "nan", "**cell", "*id", "*ori", "*crysym", "cubic",
                               "euler-bunge", "quaternion:active", "rotmat", "axis-angle", "e:passive", "**data",
                               "*file", "x.raw", "***end", "*origin", "*hasvoid", "**oridata"])


@FILES
@given(tokens=st.lists(TESR_TOKENS, max_size=40), head=st.booleans())
def test_corrupted_neper_tesr_raises_only_input_or_type_errors(tokens, head):
    from rve.io import read_neper

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "x.tesr"
        start = ["***tesr", "**format", "2.2", "**general", "3", "2", "2", "2", "1", "1", "1"] if head else []
        path.write_text("\n".join(start + tokens))
        _read(read_neper, path, CU)

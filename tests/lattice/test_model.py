"""ParticleModel validates every field: what no build produces is refused, naming the field."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import lattice
import rve
from lattice.model import LatticeEmbedding

ISO = rve.Isotropic(E=70e9, nu=0.3)
MODEL = lattice.discretize(rve.voxels(np.array([[0, 1], [1, 0]]), [ISO, rve.Isotropic(E=450e9, nu=0.17)]),
                           "square", 4)


def _with(**fields):
    return dataclasses.replace(MODEL, **fields)


def _set(name, index, value):
    a = np.array(getattr(MODEL, name))
    a[index] = value
    return _with(**{name: a})


@pytest.mark.parametrize("make, error, match", [
    (lambda: _set("k", 2, np.nan), ValueError, r"`k` must be finite; got nan at index \(2,\)"),
    (lambda: _set("tau", (0, 1), -np.inf), ValueError, "`tau` must be finite"),
    (lambda: _set("w", (1, 0), np.inf), ValueError, "`w` must be finite"),
    (lambda: _set("positions", (0, 0), np.nan), ValueError, "`positions` must be finite"),
    (lambda: _with(bonds=MODEL.bonds + 0.5), TypeError, "`bonds` must be an array of integers; got dtype float64"),
    (lambda: _with(k=MODEL.k.astype(str)), TypeError, "`k` must be an array of real numbers"),
    (lambda: _with(k=MODEL.k > 0), TypeError, "`k` must be an array of real numbers; got dtype bool"),
    (lambda: _set("bonds", (0, 1), MODEL.n_particles), ValueError, "`bonds` must lie in 0..15"),
    (lambda: _set("bonds", (0, 1), -1), ValueError, "`bonds` must lie in 0..15"),
    (lambda: _with(k=MODEL.k[:-1]), ValueError, rf"`k` must have shape \({MODEL.n_bonds},\)"),
    (lambda: _with(bonds=MODEL.bonds[:, 0]), ValueError, r"`bonds` must have shape \(None, 2\)"),
    (lambda: _set("kind", 0, 3), ValueError, "`kind` must lie in 0..2"),
    (lambda: _with(kind=np.full(MODEL.n_bonds, 300)), ValueError, "`kind` must hold int8 values"),
    (lambda: _set("vcell", 0, 2), ValueError, r"`vcell` must lie in 0..1 \(n_vcells = 2\)"),
    (lambda: _set("group", 0, 4), ValueError, r"`group` must lie in 0..3 \(4 direction groups\)"),
    (lambda: _set("end_groups", (0, 1), -1), ValueError, "`end_groups` must lie in 0..3"),
    (lambda: _set("phase", 0, -1), ValueError, "`phase` must lie in >= 0"),
    (lambda: _set("component", 3, 1), ValueError, "`component` must lie in 0..0"),
    (lambda: _with(pinned=np.array([0, 1])), ValueError, "`pinned` must hold one particle of each component"),
    (lambda: _set("vectors", (5, 0), 0.3), ValueError, "`vectors` must equal positions"),
    (lambda: _set("shifts", (5, 0), 7), ValueError, "`vectors` must equal positions"),
    (lambda: _with(cell=np.zeros((2, 2))), ValueError, "`cell` must span a positive 2D volume"),
    (lambda: _with(structure="hcp"), ValueError, "`structure` must be one of"),
    (lambda: _with(structure="bcc"), ValueError, "`structure` 'bcc' is 3D but the positions are 2D"),
    (lambda: _with(shells="2"), TypeError, "`shells` must be an integer"),
    (lambda: _with(shells=True), TypeError, "`shells` must be an integer; got bool"),
    (lambda: _with(n_vcells=2.0), TypeError, "`n_vcells` must be an integer"),
    (lambda: _with(spacing=np.nan), ValueError, "`spacing` must be finite"),
    (lambda: _with(spacing=True), TypeError, "`spacing` must be a real number"),
    (lambda: _with(thickness=0.0), ValueError, "`thickness` must be > 0"),
    (lambda: _with(plane="strains"), ValueError, "`plane` must be 'strain' or 'stress'"),
    (lambda: _with(embedding=dataclasses.replace(MODEL.embedding, rotation=2 * np.eye(2))), ValueError,
     "`rotation` must be a proper rotation"),
    (lambda: _with(embedding=dataclasses.replace(MODEL.embedding, site=MODEL.embedding.site + 100)), ValueError,
     r"`site` must lie in 0..15 \(n_sites = 16\)"),
    (lambda: _with(embedding="lattice"), TypeError, "`embedding` must be a LatticeEmbedding"),
])
def test_fields_no_build_produces_are_refused(make, error, match):
    with pytest.raises(error, match=match):
        make()


def test_a_self_bond_without_a_shift_is_refused_but_a_periodic_one_is_a_valid_model():
    b, s, v0 = MODEL.bonds.copy(), MODEL.shifts.copy(), MODEL.vectors.copy()
    b[0, 1], s[0], v0[0] = b[0, 0], 0, 0.0  # consistent geometry: only the self bond is wrong
    with pytest.raises(ValueError, match="must not join a particle to itself"):
        _with(bonds=b, shifts=s, vectors=v0)
    one = lattice.discretize(rve.homogeneous(ISO), "sc", 1)  # one particle bonded to its own images
    assert np.all(one.bonds[:, 0] == one.bonds[:, 1]) and np.all(np.any(one.shifts != 0, axis=1))


def test_negative_springs_and_weights_are_valid_models():
    """Stable calibrations have negative springs (fcc copper) and tau < 0 (nu < 1/4): accepted."""
    m = _with(k=-MODEL.k, tau=-np.abs(MODEL.tau))
    assert np.all(m.k < 0) and not m.k.flags.writeable


def test_every_field_is_read_only_after_validation():
    for name in ("positions", "cell", "bonds", "shifts", "vectors", "k", "tau", "w", "kind", "vcell", "group",
                 "end_groups", "phase", "pinned", "component"):
        assert not getattr(MODEL, name).flags.writeable, name
    assert not MODEL.embedding.rotation.flags.writeable
    with pytest.raises(ValueError, match="`grid` must have 2 or 3 entries"):
        LatticeEmbedding(np.array([4]), np.zeros(0, dtype=np.int64), np.eye(1), None, 0)

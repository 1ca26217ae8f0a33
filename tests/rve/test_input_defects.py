"""Regression tests of input defects (issue 9): each of these was accepted or failed inside numpy."""

import math
import re

import numpy as np
import pytest

import rve
import rve.materials

ISO = rve.Isotropic(E=70e9, nu=0.3)
W = rve.Cubic(C11=522.4e9, C12=204.4e9, C44=160.6e9)


@pytest.mark.parametrize("ply, exc, match", [
    ((ISO, "0.5", 0.0), TypeError, r"`plies\[0\] thickness fraction` must be a real number; got str '0.5'"),
    ((ISO, True, 0.0), TypeError, r"`plies\[0\] thickness fraction` must be a real number; got bool"),
    ((ISO, 0.5, "45"), TypeError, r"`plies\[0\] angle_deg` must be a real number; got str '45'"),
    ((ISO, 0.5, False), TypeError, r"`plies\[0\] angle_deg` must be a real number; got bool"),
    ((ISO, 0.5, math.nan), ValueError, r"`plies\[0\] angle_deg` must be finite; got nan"),
    ((ISO, math.inf, 0.0), ValueError, r"`plies\[0\] thickness fraction` must be finite"),
])
def test_laminate_refuses_string_bool_and_nan_plies_naming_the_ply(ply, exc, match):
    with pytest.raises(exc, match=match):
        rve.laminate([ply, (ISO, 0.5, 0.0)])


def test_laminate_normal_must_be_an_axis_not_a_bool():
    with pytest.raises(ValueError, match="`normal` must be one of"):
        rve.laminate([(ISO, 1.0, 0.0)], normal=False)  # False == 0 used to select x
    with pytest.raises(ValueError, match="`normal` must be one of"):
        rve.laminate([(ISO, 1.0, 0.0)], normal={"z": 1})


@pytest.mark.parametrize("shape", [(0, 4), (4, 0, 4), (0, 0)])
def test_empty_voxel_image_is_a_clear_value_error(shape):
    with pytest.raises(ValueError, match=re.escape(f"`labels` must contain at least one voxel; got shape {shape}")):
        rve.voxels(np.zeros(shape, dtype=np.int64), [ISO])


def test_voxel_materials_and_sizes_are_named():
    lab = np.zeros((2, 2), dtype=np.int64)
    with pytest.raises(TypeError, match="`materials` must be a list of materials"):
        rve.voxels(lab, 5)
    with pytest.raises(ValueError, match="`voxel_size` edges must be finite"):
        rve.voxels(lab, [ISO], voxel_size=math.nan)
    with pytest.raises(TypeError, match="`voxel_size` must be a real number"):
        rve.voxels(lab, [ISO], voxel_size="1e-6")
    with pytest.raises(TypeError, match="`orientations` must be a list"):
        rve.voxels(lab, [ISO], orientations=5)


def test_orientation_values_are_named():
    with pytest.raises(ValueError, match="`orientation` must be finite"):
        rve.homogeneous(W, orientation=[0.0, math.nan, 0.0])
    with pytest.raises(TypeError, match="`orientation` must hold real numbers; got a bool"):
        rve.homogeneous(W, orientation=[0.0, 0.0, False])
    with pytest.raises(ValueError, match="`orientation` as a 3x3 matrix must be a proper rotation"):
        rve.homogeneous(W, orientation=2 * np.eye(3))


@pytest.mark.parametrize("box, match", [("1", "must be a real number"), (True, "must be a real number"),
                                        ([1e200] * 3, "not a finite positive float"), (1e-200, "not a finite positive float")])
def test_box_strings_bools_and_overflowing_volumes_are_refused(box, match):
    with pytest.raises((TypeError, ValueError), match=f"`box`.*{match}|`box` must"):
        rve.homogeneous(ISO, box=box)


def test_huge_counts_are_refused_before_any_allocation():
    with pytest.raises(ValueError, match="`n` must be <= 100000"):
        rve.spheres(0.3, n=10**12, matrix=ISO, inclusion=None)  # was: MemoryError (7 TiB)
    with pytest.raises(ValueError, match="`radius` 1e-09 is too small"):
        rve.spheres(0.3, radius=1e-9, matrix=ISO, inclusion=None)  # was: numpy "maximum dimension"
    with pytest.raises(ValueError, match="`n_grains` must be in 1..50000"):
        rve.polycrystal(10**12, W)  # was: MemoryError
    with pytest.raises(ValueError, match="`resolution`.*more than 134217728 voxels"):
        rve.polycrystal(3, W, resolution=10**6)  # was: MemoryError (7 EiB)
    with pytest.raises(TypeError, match="`n_grains` must be a positive integer; got str"):
        rve.polycrystal("8", W)


def test_moduli_that_overflow_or_underflow_float64_are_refused():
    with pytest.raises(rve.materials.MaterialError, match="`E` must be at most 1e\\+30 Pa"):
        rve.Isotropic(E=1e308, nu=0.3)  # its stiffness was inf
    with pytest.raises(rve.materials.MaterialError, match="`C11` must be at most"):
        rve.Cubic(C11=10**400, C12=1.0, C44=1.0)  # was: OverflowError
    with pytest.raises(rve.materials.MaterialError, match="compliance"):
        rve.Isotropic(E=1e-320, nu=0.3)
    with pytest.raises(rve.materials.MaterialError, match="compliance is not finite"):
        rve.Orthotropic(E1=1e-320, E2=1e9, E3=1e9, nu12=0.3, nu13=0.3, nu23=0.3, G12=1e9, G13=1e9, G23=1e9)
    with pytest.raises(TypeError, match="`C` must be a real number or an array"):
        rve.Anisotropic(C=np.full((6, 6), "1e9"))  # numeric strings were converted


def test_texture_and_points_errors_name_the_argument():
    with pytest.raises(ValueError, match="`orientations` as a texture specification must have the key 'fraction'"):
        rve.polycrystal(3, W, orientations={})
    with pytest.raises(TypeError, match="`orientations` texture: `fraction` must be a real number"):
        rve.polycrystal(3, W, orientations={"fraction": "half"})
    with pytest.raises(TypeError, match="`points` must be a real number or an array"):
        rve.polycrystal(3, W, points="")
    with pytest.raises(TypeError, match="`laguerre` must be True or False"):
        rve.polycrystal(3, W, laguerre="yes")

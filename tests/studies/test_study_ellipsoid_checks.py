"""An ellipsoid study refuses a bad axis value when it is loaded, before any packing runs.

Each case of a study is checked up front (``studies._scenecheck``); for ``[scene] type =
"ellipsoids"`` the values are checked with ``rve.ellipsoids``' own rules (shape, aspect ratio,
semi-axes, sizes, orientation), and the message names the axis, the value and the case. A value
the check lets through must be one the constructor accepts too: the last test builds one.
"""

import numpy as np
import pytest

import rve
from studies.spec import StudyError, load_study
from tests.studies import study_helpers as H


def _study(path, values, **scene):
    d = H.tiny_study(phis=(0.1,))
    d["scene"] = {"type": "ellipsoids", "volume_fraction": 0.1, "n": 20, "aspect_ratio": 3.0, "matrix": "matrix",
                  "inclusion": "sphere", **scene}
    d["axes"] = {"grid": {path: values}, "resolutions": [4]}
    return d


BAD = [  # (axis, good value, bad value, what the message says, extra scene keys)
    ("scene.volume_fraction", 0.1, 0.8, "`volume_fraction` must be < 0.74", {}),
    ("scene.volume_fraction", 0.1, 0.0, "`volume_fraction` must be > 0", {}),
    ("scene.n", 20, 0, "`n` must be >= 1", {}),
    ("scene.aspect_ratio", 3.0, -2.0, "`aspect_ratio` must be in [1, 1000] for a capped cylinder", {}),
    ("scene.aspect_ratio", 3.0, 0.5, "`aspect_ratio` must be in [1, 1000] for a capped cylinder",
     {"shape": "cylinder"}),
    ("scene.shape", "ellipsoid", "sphere", "`shape` must be one of 'ellipsoid', 'cylinder'", {}),
    ("scene.orientation", "random", "isotropic", "`orientation` must be 'random', 'aligned'", {}),
    ("scene.orientation", "aligned", [0.0, 0.0, 0.0], "direction must be a nonzero vector", {}),
    ("scene.orientation", "aligned", [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], "trace", {}),
    ("scene.polydispersity", 0.1, 1.5, "`polydispersity` as a relative standard deviation must be in (0, 1]",
     {"n": 40}),
    ("scene.seed", 0, -3, "`seed` must be >= 0", {}),
    ("scene.min_gap", 0.0, -1e-3, "`min_gap` must be >= 0", {}),
    ("scene.mc_sweeps", 5, -1, "`mc_sweeps` must be >= 0", {}),
]


@pytest.mark.parametrize("path, good, bad, text, scene", BAD, ids=[f"{p}={b!r}" for p, _, b, _, _ in BAD])
def test_bad_ellipsoid_values_are_refused_when_the_study_is_loaded(path, good, bad, text, scene):
    load_study(_study(path, [good], **scene))  # the good value alone is a valid study
    with pytest.raises(StudyError) as info:
        load_study(_study(path, [good, bad], **scene))
    msg = str(info.value)
    assert msg.startswith(f"axis `{path}`") and f"value {bad!r} in case 1 (" in msg, msg
    assert "[scene] (ellipsoids)" in msg and text in msg, msg


def test_inclusions_too_large_for_the_box_are_refused_with_the_count_that_fits():
    """pack_ellipsoids' own check (the largest bounding sphere under a quarter of the box edge), here
    before any case runs: 6 spheroids of aspect 3 at phi 0.1 are too large, 20 fit."""
    load_study(_study("scene.n", [20]))
    with pytest.raises(StudyError, match=r"^case 1 \(n=6, .*exceeds a quarter of the smallest box edge.*n >= 16"):
        load_study(_study("scene.n", [20, 6]))


def test_semi_axes_and_aspect_ratio_together_are_refused():
    with pytest.raises(StudyError, match="give the shape once"):
        load_study(_study("scene.seed", [0, 1], semi_axes=[1.0, 0.5, 0.2]))


def test_a_value_the_check_accepts_is_one_the_constructor_builds():
    load_study(_study("scene.orientation", [[0.0, 0.0, 1.0], [[0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.0]]]))
    s = rve.ellipsoids(0.1, 20, 3.0, matrix=rve.Isotropic(E=70e9, nu=0.3), inclusion=rve.Isotropic(E=450e9, nu=0.17),
                       orientation=[[0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.0]], seed=0)
    np.testing.assert_allclose(s.orientation_tensor, np.diag([0.5, 0.5, 0.0]), atol=1e-12)

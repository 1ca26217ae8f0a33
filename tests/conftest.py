import numpy as np
import pytest

from rve import Isotropic, material

# Single-crystal constants [Pa] of the dissertation's Table 3.5.3 crystals (rve.library, sources there).
METALS = {name: material(name) for name in ("Al", "Cu", "W", "Fe")}

PLY = material("carbon_epoxy_ply")

POISSON = (-0.5, 0.0, 0.2, 0.3, 0.45, 0.49, 0.4999)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture
def steel():
    return Isotropic(E=210e9, nu=0.3)


def rel_err(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.abs(a - b).max() / np.abs(b).max())


def two_phase_labels(shape, seed=0, fraction=0.3):
    """A smooth random two-phase image (thresholded Gaussian-filtered noise), periodic."""
    from scipy.ndimage import gaussian_filter

    r = np.random.default_rng(seed)
    f = gaussian_filter(r.standard_normal(shape), sigma=max(1.0, shape[0] / 8), mode="wrap")
    return (f > np.quantile(f, 1 - fraction)).astype(np.int64)

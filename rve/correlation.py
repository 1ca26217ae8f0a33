"""Two-point correlation function S2 of voxel images, hard-sphere theory and the RVE-size check.

Definitions
-----------
For the indicator ``I(x)`` of a phase (1 inside, 0 outside) of a statistically homogeneous medium
with volume fraction ``phi``, the two-point probability function is

.. math::  S_2(\\mathbf r) = \\langle I(\\mathbf x)\\, I(\\mathbf x + \\mathbf r) \\rangle,
           \\qquad S_2(0) = \\phi, \\qquad S_2(r \\to \\infty) = \\phi^2,

and ``S2'(0) = -s/4`` in 3D (``-s/pi`` in 2D) with ``s`` the specific surface. For the other phase
of a two-phase medium ``S2_m(r) = 1 - 2 phi + S2_i(r)``. On a periodic voxel image the average over
``x`` is a circular autocorrelation, computed by FFT (Wiener-Khinchin),
``S2[m] = IFFT(|FFT(I)|**2)[m] / N``, then averaged over all lattice displacements whose
minimum-image length falls into a radial bin. Only ``r`` up to half the smallest box edge is
meaningful (beyond it the periodic images correlate with themselves).

Hard spheres (3D)
-----------------
For hard spheres of radius R at number density ``rho`` (``phi = rho v``, ``v = 4/3 pi R**3``),
``chi(r) = S2(r) - phi**2`` is the autocovariance of a sum of sphere indicators:

.. math::  \\hat\\chi(k) = \\rho\\, \\hat m(k)^2\\, S(k), \\qquad
           \\hat m(k) = 4\\pi R^3\\, \\frac{\\sin kR - kR\\cos kR}{(kR)^3},

with ``S(k) = 1 / (1 - rho c_hat(k))`` the structure factor. :func:`percus_yevick_s2` uses the
Percus-Yevick direct correlation function (Wertheim 1963, Thiele 1963), ``x = r / (2R)``,
``eta = phi``:

.. math::  c(x) = -\\lambda_1 - 6\\eta\\lambda_2 x - \\tfrac12 \\eta\\lambda_1 x^3 \\; (x < 1),
           \\quad c = 0 \\; (x > 1), \\qquad
           \\lambda_1 = \\frac{(1+2\\eta)^2}{(1-\\eta)^4}, \\;
           \\lambda_2 = -\\frac{(1+\\eta/2)^2}{(1-\\eta)^4}.

Splitting ``S = 1 + (S - 1)`` gives the exact self term ``rho v_int(r)`` (``v_int`` the lens
volume of two spheres at distance r, ``v_int(r) = v (1 - 3r/(4R) + r**3/(16 R**3))`` for
``r < 2R``) plus a rapidly converging radial Fourier integral

.. math::  \\chi(r) = \\rho v_{int}(r) + \\frac{1}{2\\pi^2 r}\\int_0^\\infty
           k \\sin(kr)\\, \\rho \\hat m(k)^2 [S(k) - 1]\\, dk,

whose integrand decays like ``k**-5``.

Fully penetrable spheres
------------------------
Spheres with Poisson-distributed centres at density ``rho`` leave the matrix with
``S2_m(r) = exp(-rho V_2(r))``, ``V_2 = 2 v - v_int(r)`` the union volume of two spheres a
distance r apart (Torquato 2002, ch. 3) - see :func:`penetrable_spheres_s2`.

RVE size
--------
Following Torquato (2002) as used by Chen (2015, sec. 4.5.3, Fig. 4.5.3), a periodic box is an
adequate RVE for a particulate composite when S2 has decayed to ``phi**2`` well within half the
box edge (the correlation length is small compared with the box) and the measured S2 agrees with
the theoretical one of the intended microstructure; :func:`rve_size_criterion` turns that into a
pass/fail with the numbers behind it.

References
----------
S. Torquato, *Random Heterogeneous Materials*, Springer, 2002 (ch. 2, 3, 12).
M. S. Wertheim, Phys. Rev. Lett. 10, 321 (1963); E. Thiele, J. Chem. Phys. 39, 474 (1963).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np
import scipy.fft

from ._validation import as_box

__all__ = [
    "TwoPointCorrelation",
    "two_point_correlation",
    "two_point_correlation_bf",
    "percus_yevick_structure_factor",
    "percus_yevick_s2",
    "penetrable_spheres_s2",
    "RVESizeCheck",
    "rve_size_criterion",
]


@dataclass(frozen=True, slots=True)
class TwoPointCorrelation:
    """Radially averaged two-point probability function of one phase of a periodic image.

    Attributes
    ----------
    r : (nb,) float64 ndarray
        Mean length of the displacement vectors in each bin [m] (0 for the first default bin,
        which holds only the zero displacement); NaN for empty bins.
    S2 : (nb,) float64 ndarray
        Bin average of ``S2`` (NaN for empty bins).
    bin_edges : (nb + 1,) float64 ndarray
        Bin ``b`` holds displacements with ``bin_edges[b] <= |r| < bin_edges[b + 1]`` [m].
    counts : (nb,) int64 ndarray
        Number of lattice displacement vectors in each bin.
    phi : float
        Volume fraction of the phase in the image (``S2(0)``).
    box : (ndim,) float64 ndarray
        Image edge lengths ``shape * voxel_size`` [m]; S2 is meaningful up to ``min(box) / 2``.
    """

    r: np.ndarray
    S2: np.ndarray
    bin_edges: np.ndarray
    counts: np.ndarray
    phi: float
    box: np.ndarray

    def __post_init__(self) -> None:
        nb = np.shape(self.S2)
        for name, dtype, shape in (
            ("r", np.float64, nb),
            ("S2", np.float64, nb),
            ("bin_edges", np.float64, (nb[0] + 1,)),
            ("counts", np.int64, nb),
            ("box", np.float64, None),
        ):
            arr = np.array(getattr(self, name), dtype=dtype)
            if shape is not None and arr.shape != shape:
                raise ValueError(f"`{name}` must have shape {shape}; got {arr.shape}.")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "phi", float(self.phi))

    @property
    def r_valid(self) -> float:
        """Half the smallest box edge: the largest meaningful distance [m]."""
        return 0.5 * float(self.box.min())

    def to_frame(self):
        """Table with columns ``r``, ``r_lo``, ``r_hi``, ``S2``, ``counts`` (pandas DataFrame)."""
        import pandas as pd

        return pd.DataFrame(
            {
                "r": self.r,
                "r_lo": self.bin_edges[:-1],
                "r_hi": self.bin_edges[1:],
                "S2": self.S2,
                "counts": self.counts,
            }
        )

    def plot(self, ax=None, *, label: str | None = "S2", reference: bool = True):
        """Plot S2 against r, with the asymptote ``phi**2`` if ``reference``; returns the axes."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots()
        ok = self.counts > 0
        ax.plot(self.r[ok], self.S2[ok], marker=".", label=label)
        if reference:
            ax.axhline(self.phi**2, color="k", ls="--", lw=0.8, label=r"$\phi^2$")
        ax.set_xlabel("r")
        ax.set_ylabel(r"$S_2(r)$")
        ax.legend()
        return ax


# ----------------------------------------------------------------------------------------------
# image S2


def _indicator(image, phase) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim < 1 or img.ndim > 3:
        raise ValueError(f"`image` must be 1D, 2D or 3D; got {img.ndim}D.")
    if img.size == 0:
        raise ValueError("`image` must not be empty.")
    if isinstance(phase, (bool, np.bool_)):
        pass
    elif not isinstance(phase, numbers.Integral):
        raise TypeError(f"`phase` must be an int label or a bool; got {type(phase).__name__} {phase!r}.")
    if img.dtype == np.bool_:
        if not isinstance(phase, (bool, np.bool_)) and int(phase) not in (0, 1):
            raise ValueError(f"`phase` of a boolean image must be True/False or 1/0; got {phase}.")
        ind = img if bool(phase) else ~img
    elif np.issubdtype(img.dtype, np.integer):
        ind = img == int(phase)
    else:
        raise TypeError(
            f"`image` must be an integer label image or a boolean indicator; got dtype {img.dtype}. "
            "Use `image == label` or `image.astype(bool)`."
        )
    if not ind.any():
        raise ValueError(f"`phase` {phase!r} does not occur in `image`.")
    return ind


def _voxel_size(voxel_size, ndim: int) -> np.ndarray:
    return as_box(voxel_size, ndim, "voxel_size")


def _bin_edges(bins, r_max, h, box) -> np.ndarray:
    half = 0.5 * float(box.min())
    if r_max is None:
        r_max = half
    else:
        if isinstance(r_max, bool) or not isinstance(r_max, numbers.Real) or not r_max > 0:
            raise ValueError(f"`r_max` must be a positive number; got {r_max!r}.")
        r_max = float(r_max)
        if r_max > half * (1 + 1e-12):
            raise ValueError(
                f"`r_max` must be <= half the smallest box edge ({half:g}), beyond which the "
                f"periodic images correlate with themselves; got {r_max:g}."
            )
    hmin = float(h.min())
    if bins is None:
        nb = int(math.floor(r_max / hmin - 0.5 + 1e-9)) + 1
        edges = np.concatenate([[0.0], (np.arange(nb) + 0.5) * hmin])
        if edges[-1] > r_max:
            edges = edges[:-1]
        return edges
    if isinstance(bins, numbers.Integral) and not isinstance(bins, bool):
        if bins < 1:
            raise ValueError(f"`bins` must be >= 1; got {bins}.")
        return np.linspace(0.0, r_max, int(bins) + 1)
    edges = np.asarray(bins, dtype=np.float64)
    if edges.ndim != 1 or edges.size < 2:
        raise ValueError(f"`bins` edges must be a 1D array of at least 2 values; got shape {edges.shape}.")
    if np.any(np.diff(edges) <= 0) or edges[0] < 0:
        raise ValueError("`bins` edges must be non-negative and strictly increasing.")
    if edges[-1] > half * (1 + 1e-12):
        raise ValueError(
            f"`bins` last edge must be <= half the smallest box edge ({half:g}); got {edges[-1]:g}."
        )
    return edges


def _displacement_lengths(shape, h) -> np.ndarray:
    """Minimum-image length of every lattice displacement, in FFT order."""
    d2 = np.zeros(shape)
    for a, (n, ha) in enumerate(zip(shape, h)):
        k = np.fft.fftfreq(n) * n  # integer shifts in [-n/2, n/2)
        sl = [np.newaxis] * len(shape)
        sl[a] = slice(None)
        d2 = d2 + (k * ha)[tuple(sl)] ** 2
    return np.sqrt(d2)


def _radial_average(values, dist, edges):
    nb = edges.size - 1
    idx = np.searchsorted(edges, dist.ravel(), side="right") - 1
    ok = (idx >= 0) & (idx < nb)
    idx = idx[ok]
    counts = np.bincount(idx, minlength=nb).astype(np.int64)
    sums = np.bincount(idx, weights=values.ravel()[ok], minlength=nb)
    rsum = np.bincount(idx, weights=dist.ravel()[ok], minlength=nb)
    with np.errstate(invalid="ignore", divide="ignore"):
        s2 = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
        r = np.where(counts > 0, rsum / np.maximum(counts, 1), np.nan)
    return r, s2, counts


def two_point_correlation(image, phase=1, voxel_size=1.0, bins=None, r_max=None) -> TwoPointCorrelation:
    """Radially averaged S2 of one phase of a periodic voxel image, by FFT.

    Parameters
    ----------
    image : ndarray (1D, 2D or 3D) of int or bool
        Label image (the phase is ``image == phase``) or a boolean indicator.
    phase : int or bool, optional
        Label of the phase (default 1). For a boolean image, True/1 selects the True voxels and
        False/0 the False ones. For all inclusions of :func:`rve.packing.voxelize_spheres` pass
        ``image > 0``.
    voxel_size : float or (ndim,) array_like, optional
        Voxel edge length(s) [m].
    bins : None, int or array_like, optional
        None: edges ``0, h/2, 3h/2, ...`` (``h`` the smallest voxel edge), so the first bin holds
        only ``r = 0``; an int: that many equal bins on ``[0, r_max]``; an array: explicit edges.
    r_max : float, optional
        Largest distance, at most (and by default) half the smallest box edge [m].

    Returns
    -------
    TwoPointCorrelation

    Raises
    ------
    TypeError
        Float image or non-integer phase.
    ValueError
        Bad shapes, a phase absent from the image, ``r_max`` or edges beyond half the box.

    Notes
    -----
    ``S2[m] = IFFT(|FFT(I)|**2)[m] / N`` is exact for the periodic image (circular
    autocorrelation); each bin averages it over the lattice displacements of minimum-image length
    in the bin. See the module docstring.

    Examples
    --------
    >>> img = np.zeros((16, 16), dtype=int); img[:8] = 1      # a laminate, phi = 1/2
    >>> s2 = two_point_correlation(img)
    >>> float(s2.S2[0]), bool(s2.S2[1] < 0.5)
    (0.5, True)
    """
    ind = _indicator(image, phase)
    h = _voxel_size(voxel_size, ind.ndim)
    box = np.array(ind.shape) * h
    edges = _bin_edges(bins, r_max, h, box)
    f = ind.astype(np.float64)
    spec = scipy.fft.rfftn(f)
    auto = scipy.fft.irfftn(spec.real**2 + spec.imag**2, s=f.shape) / f.size
    dist = _displacement_lengths(f.shape, h)
    r, s2, counts = _radial_average(auto, dist, edges)
    return TwoPointCorrelation(r, s2, edges, counts, float(f.mean()), box)


def two_point_correlation_bf(image, phase=1, voxel_size=1.0, bins=None, r_max=None) -> TwoPointCorrelation:
    """Brute-force reference for :func:`two_point_correlation` (same arguments and result).

    Loops over every lattice displacement ``m``, evaluates ``mean(I * roll(I, -m))`` directly and
    bins by the minimum-image length. O(N**2): for small test images only.
    """
    ind = _indicator(image, phase)
    h = _voxel_size(voxel_size, ind.ndim)
    box = np.array(ind.shape) * h
    edges = _bin_edges(bins, r_max, h, box)
    f = ind.astype(np.float64)
    nb = edges.size - 1
    sums = np.zeros(nb)
    rsum = np.zeros(nb)
    counts = np.zeros(nb, dtype=np.int64)
    for m in np.ndindex(*f.shape):
        shift = [mi if mi < (n + 1) // 2 else mi - n for mi, n in zip(m, f.shape)]  # minimum image
        dist = math.sqrt(sum((s * ha) ** 2 for s, ha in zip(shift, h)))
        b = int(np.searchsorted(edges, dist, side="right")) - 1
        if b < 0 or b >= nb:
            continue
        val = float(np.mean(f * np.roll(f, tuple(-mi for mi in m), axis=tuple(range(f.ndim)))))
        sums[b] += val
        rsum[b] += dist
        counts[b] += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        s2 = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
        r = np.where(counts > 0, rsum / np.maximum(counts, 1), np.nan)
    return TwoPointCorrelation(r, s2, edges, counts, float(f.mean()), box)


# ----------------------------------------------------------------------------------------------
# theory


def _check_hs(radius, phi):
    if isinstance(radius, bool) or not isinstance(radius, numbers.Real) or not (
        radius > 0 and math.isfinite(radius)
    ):
        raise ValueError(f"`radius` must be a finite number > 0; got {radius!r}.")
    if isinstance(phi, bool) or not isinstance(phi, numbers.Real) or not 0 < phi < 0.64:
        raise ValueError(f"`phi` must be in (0, 0.64) for hard spheres; got {phi!r}.")
    return float(radius), float(phi)


def _sin_moments(q: np.ndarray):
    """``I_n(q) = int_0^1 x**n sin(q x) dx`` for n = 1, 2, 4 (closed form, quadrature for small q)."""
    q = np.asarray(q, dtype=np.float64)
    i1 = np.empty_like(q)
    i2 = np.empty_like(q)
    i4 = np.empty_like(q)
    small = q < 2.0
    big = ~small
    qb = q[big]
    s, c = np.sin(qb), np.cos(qb)
    i1[big] = (s - qb * c) / qb**2
    i2[big] = (2 * qb * s - (qb**2 - 2) * c - 2) / qb**3
    i4[big] = ((4 * qb**3 - 24 * qb) * s - (qb**4 - 12 * qb**2 + 24) * c + 24) / qb**5
    if small.any():
        xg, wg = np.polynomial.legendre.leggauss(24)
        xg = 0.5 * (xg + 1.0)
        wg = 0.5 * wg
        sq = np.sin(np.outer(q[small], xg))
        i1[small] = sq @ (wg * xg)
        i2[small] = sq @ (wg * xg**2)
        i4[small] = sq @ (wg * xg**4)
    return i1, i2, i4


def _py_rho_c_hat(k_r: np.ndarray, eta: float) -> np.ndarray:
    """``rho * c_hat(k)`` of PY hard spheres, ``k_r = k R`` (diameter 2R)."""
    lam1 = (1 + 2 * eta) ** 2 / (1 - eta) ** 4
    lam2 = -((1 + 0.5 * eta) ** 2) / (1 - eta) ** 4
    q = 2.0 * np.asarray(k_r, dtype=np.float64)  # k * sigma
    i1, i2, i4 = _sin_moments(np.maximum(q, 1e-300))
    # c_hat = 4 pi sigma^3 / q * int_0^1 c(x) x sin(qx) dx; rho sigma^3 = 6 eta / pi
    integral = -lam1 * i1 - 6 * eta * lam2 * i2 - 0.5 * eta * lam1 * i4
    out = 24.0 * eta * integral / np.maximum(q, 1e-300)
    at0 = q == 0
    if at0.any():
        out[at0] = 24.0 * eta * (-lam1 / 3 - 6 * eta * lam2 / 4 - 0.5 * eta * lam1 / 6)
    return out


def percus_yevick_structure_factor(k, radius, phi) -> np.ndarray:
    """Percus-Yevick structure factor ``S(k) = 1 / (1 - rho c_hat(k))`` of hard spheres.

    Parameters
    ----------
    k : array_like
        Wavenumbers [1/m], >= 0.
    radius : float
        Sphere radius [m] (diameter ``2 radius``).
    phi : float
        Volume fraction in (0, 0.64).

    Returns
    -------
    ndarray
        ``S(k)``; ``S(0) = (1 - phi)**4 / (1 + 2 phi)**2`` (PY compressibility).
    """
    R, eta = _check_hs(radius, phi)
    kr = np.asarray(k, dtype=np.float64) * R
    return 1.0 / (1.0 - _py_rho_c_hat(np.atleast_1d(kr).ravel(), eta)).reshape(np.shape(kr))


def _lens_volume(r, R):
    """Intersection volume of two spheres of radius R at distance r."""
    x = np.minimum(np.asarray(r, dtype=np.float64) / R, 2.0)
    return (4.0 / 3.0) * np.pi * R**3 * (1.0 - 0.75 * x + x**3 / 16.0)


def _lens_area(r, R):
    """Intersection area of two disks of radius R at distance r."""
    x = np.minimum(np.asarray(r, dtype=np.float64) / (2 * R), 1.0)
    return 2 * R**2 * (np.arccos(x) - x * np.sqrt(1 - x**2))


def percus_yevick_s2(r, radius, phi, *, phase: str = "inclusion", k_max: float = 150.0) -> np.ndarray:
    """S2 of equilibrium hard spheres in the Percus-Yevick approximation (3D).

    Parameters
    ----------
    r : array_like
        Distances [m], >= 0.
    radius : float
        Sphere radius [m].
    phi : float
        Sphere volume fraction, in (0, 0.64) (PY is accurate up to about 0.45-0.5).
    phase : {'inclusion', 'matrix'}, optional
        S2 of the spheres, or of the matrix via ``S2_m = 1 - 2 phi + S2_i``.
    k_max : float, optional
        Upper limit of the radial Fourier integral in units of 1/radius (the integrand decays
        like ``k**-5``; the default truncation error is below 1e-8).

    Returns
    -------
    ndarray
        S2 at ``r`` (same shape).

    Notes
    -----
    ``S2 = phi**2 + rho v_int(r) + (2 pi**2 r)**-1 int_0^kmax k sin(kr) rho m_hat**2 (S - 1) dk``
    (module docstring), evaluated with composite Simpson on a uniform grid fine enough for the
    largest ``r`` (at least 16 points per period of ``sin(kr)``). Checks: ``S2(0) = phi``,
    ``S2 -> phi**2`` and ``S2'(0) = -s/4`` with ``s = 3 phi / R``.

    Examples
    --------
    >>> s = percus_yevick_s2([0.0, 10.0], radius=1.0, phi=0.3)
    >>> np.round(s, 4).tolist()
    [0.3, 0.09]
    """
    R, eta = _check_hs(radius, phi)
    if phase not in ("inclusion", "matrix"):
        raise ValueError(f"`phase` must be one of 'inclusion', 'matrix'; got {phase!r}.")
    r_arr = np.asarray(r, dtype=np.float64)
    if np.any(~np.isfinite(r_arr)) or np.any(r_arr < 0):
        raise ValueError("`r` must be finite and >= 0.")
    x = r_arr.ravel() / R  # work in units of R
    rho = 3.0 * eta / (4.0 * np.pi)
    xmax = float(x.max()) if x.size else 0.0
    dk = min(0.01, np.pi / (16.0 * max(xmax, 1.0)))
    nk = int(math.ceil(k_max / dk))
    nk += nk % 2  # even number of intervals for Simpson
    k = np.linspace(0.0, k_max, nk + 1)
    m_hat = np.empty_like(k)
    m_hat[0] = 4.0 * np.pi / 3.0
    kk = k[1:]
    small = kk < 1e-2
    m_hat[1:] = np.where(
        small,
        4.0 * np.pi * (1.0 / 3.0 - kk**2 / 30.0 + kk**4 / 840.0),
        4.0 * np.pi * (np.sin(kk) - kk * np.cos(kk)) / np.maximum(kk, 1e-2) ** 3,
    )
    rc = _py_rho_c_hat(k, eta)
    f = rho * m_hat**2 * (rc / (1.0 - rc))  # rho m^2 (S - 1)
    w = np.full(nk + 1, 2.0)
    w[1::2] = 4.0
    w[0] = w[-1] = 1.0
    w *= (k[1] - k[0]) / 3.0
    wf = w * f * k
    chi_corr = np.empty_like(x)
    for start in range(0, x.size, 64):
        xs = x[start : start + 64]
        sk = np.sin(np.outer(xs, k))
        with np.errstate(invalid="ignore", divide="ignore"):
            val = (sk @ wf) / (2.0 * np.pi**2 * xs)
        zero = xs == 0
        if zero.any():
            val[zero] = (w * f * k * k).sum() / (2.0 * np.pi**2)
        chi_corr[start : start + 64] = val
    s2 = eta**2 + rho * _lens_volume(x, 1.0) + chi_corr
    if phase == "matrix":
        s2 = 1.0 - 2.0 * eta + s2
    return s2.reshape(r_arr.shape)


def penetrable_spheres_s2(r, radius, number_density, *, dim: int = 3, phase: str = "matrix") -> np.ndarray:
    """Exact S2 of fully penetrable (Poisson-centred, overlapping) spheres or disks.

    Parameters
    ----------
    r : array_like
        Distances [m], >= 0.
    radius : float
        Sphere (2D: disk) radius [m].
    number_density : float
        Centres per unit volume (area in 2D) ``rho`` [1/m**dim].
    dim : {3, 2}, optional
    phase : {'matrix', 'inclusion'}, optional

    Returns
    -------
    ndarray
        Matrix: ``exp(-rho V_2(r))`` with ``V_2 = 2 v - v_int(r)`` the union volume of two
        spheres at distance r; inclusions: ``1 - 2 exp(-rho v) + exp(-rho V_2(r))``.
    """
    if dim not in (2, 3):
        raise ValueError(f"`dim` must be 2 or 3; got {dim!r}.")
    if phase not in ("inclusion", "matrix"):
        raise ValueError(f"`phase` must be one of 'inclusion', 'matrix'; got {phase!r}.")
    if not (radius > 0 and number_density > 0):
        raise ValueError(f"`radius` and `number_density` must be > 0; got {radius!r}, {number_density!r}.")
    r_arr = np.asarray(r, dtype=np.float64)
    if dim == 3:
        v = 4.0 / 3.0 * np.pi * radius**3
        inter = _lens_volume(r_arr, radius)
    else:
        v = np.pi * radius**2
        inter = _lens_area(r_arr, radius)
    s2m = np.exp(-number_density * (2.0 * v - inter))
    if phase == "matrix":
        return s2m
    return 1.0 - 2.0 * math.exp(-number_density * v) + s2m


# ----------------------------------------------------------------------------------------------
# RVE size


@dataclass(frozen=True, slots=True)
class RVESizeCheck:
    """Outcome of :func:`rve_size_criterion`.

    Attributes
    ----------
    passed : bool
        ``decay_passed`` and (if checked) ``theory_passed``.
    decay_passed : bool
        S2 reached ``phi**2`` (within ``tol * phi (1 - phi)``) at ``correlation_length`` and stays
        there up to half the box edge, with ``correlation_length <= max_decay_fraction * half_box``.
    theory_passed : bool or None
        ``max_theory_deviation <= theory_atol``; None when no radius was given.
    correlation_length : float
        Smallest r from which on ``|S2 - phi**2| <= tol phi (1 - phi)`` [m] (inf if never).
    half_box : float
        Half the smallest box edge [m].
    max_theory_deviation : float
        ``max |S2 - S2_PY|`` over the bins with ``radius <= r <= half_box`` (NaN if unchecked).
    phi : float
    tol, max_decay_fraction, theory_atol : float
        The thresholds used.
    message : str
        Human-readable verdict with the numbers.
    """

    passed: bool
    decay_passed: bool
    theory_passed: bool | None
    correlation_length: float
    half_box: float
    max_theory_deviation: float
    phi: float
    tol: float
    max_decay_fraction: float
    theory_atol: float
    message: str

    def __bool__(self) -> bool:
        return bool(self.passed)


def rve_size_criterion(
    s2: TwoPointCorrelation,
    *,
    radius: float | None = None,
    tol: float = 0.05,
    max_decay_fraction: float = 0.8,
    theory_atol: float = 0.01,
) -> RVESizeCheck:
    """Torquato's RVE-size check from the two-point correlation function (Chen 2015, Fig. 4.5.3).

    Parameters
    ----------
    s2 : TwoPointCorrelation
        Measured S2 of the inclusion phase of the periodic RVE (bins up to half the box edge).
    radius : float, optional
        Inclusion radius [m]; if given, S2 is also compared with :func:`percus_yevick_s2`
        (identical hard spheres in 3D) at the measured ``phi`` for ``r >= radius``.
    tol : float, optional
        Decay tolerance relative to the variance: S2 counts as decayed where
        ``|S2 - phi**2| <= tol * phi * (1 - phi)``.
    max_decay_fraction : float, optional
        The correlation length must not exceed this fraction of half the box edge, so that a
        stretch of decorrelated S2 lies inside the box.
    theory_atol : float, optional
        Absolute tolerance of the comparison with Percus-Yevick.

    Returns
    -------
    RVESizeCheck
        Truthy when passed; ``message`` states the numbers.

    Notes
    -----
    The box of edge L is an adequate RVE when the microstructure decorrelates within it:
    ``S2(r) ~= phi**2`` for ``l_c <= r <= L/2`` with the correlation length ``l_c`` well below
    ``L/2`` (beyond ``L/2`` a periodic S2 only sees the box's own images), and when its S2 is
    that of the intended material (here: equilibrium hard spheres, Percus-Yevick).
    """
    _check_size_criterion_args(s2, tol, max_decay_fraction, theory_atol)
    phi = s2.phi
    half = s2.r_valid
    ok = (s2.counts > 0) & (s2.r <= half)
    r = s2.r[ok]
    dev = np.abs(s2.S2[ok] - phi**2)
    thr = tol * phi * (1.0 - phi)
    lc = _decay_length(r, dev, thr)
    decay_passed = bool(lc <= max_decay_fraction * half)
    theory_passed = None
    dmax = math.nan
    if radius is not None:
        sel = r >= radius
        if not sel.any():
            raise ValueError(f"`radius` {radius:g} exceeds every measured distance (up to {half:g}).")
        s_py = percus_yevick_s2(r[sel], radius, phi)
        dmax = float(np.max(np.abs(s2.S2[ok][sel] - s_py)))
        theory_passed = bool(dmax <= theory_atol)
    passed = decay_passed and (theory_passed is not False)
    parts = [_decay_message(phi, tol, thr, lc, half, max_decay_fraction, dev)]
    if theory_passed is not None:
        parts.append(
            f"max |S2 - S2_PY| for r >= R is {dmax:.3g} ({'<=' if theory_passed else '>'} {theory_atol:g})"
        )
    verdict = "RVE size adequate" if passed else "RVE too small or not representative"
    message = f"{verdict}: " + "; ".join(parts) + "."
    return RVESizeCheck(
        passed=passed,
        decay_passed=decay_passed,
        theory_passed=theory_passed,
        correlation_length=lc,
        half_box=half,
        max_theory_deviation=dmax,
        phi=phi,
        tol=float(tol),
        max_decay_fraction=float(max_decay_fraction),
        theory_atol=float(theory_atol),
        message=message,
    )


def _check_size_criterion_args(s2, tol, max_decay_fraction, theory_atol) -> None:
    """Check the arguments of :func:`rve_size_criterion`."""
    if not isinstance(s2, TwoPointCorrelation):
        raise TypeError(f"`s2` must be a TwoPointCorrelation; got {type(s2).__name__}.")
    for name, val in (("tol", tol), ("max_decay_fraction", max_decay_fraction), ("theory_atol", theory_atol)):
        if isinstance(val, bool) or not isinstance(val, numbers.Real) or not val > 0:
            raise ValueError(f"`{name}` must be a positive number; got {val!r}.")
    if max_decay_fraction > 1:
        raise ValueError(f"`max_decay_fraction` must be <= 1; got {max_decay_fraction}.")


def _decay_length(r: np.ndarray, dev: np.ndarray, thr: float) -> float:
    """First distance ``r`` from which on every deviation ``dev`` is <= ``thr`` (inf if none)."""
    bad = np.nonzero(dev > thr)[0]
    if bad.size == 0:
        return float(r[0]) if r.size else math.inf
    if bad[-1] + 1 < r.size:
        return float(r[bad[-1] + 1])
    return math.inf


def _decay_message(phi, tol, thr, lc, half, max_decay_fraction, dev) -> str:
    """The decay part of the :func:`rve_size_criterion` message."""
    if math.isfinite(lc):
        return (
            f"S2 decays to phi^2 = {phi**2:.4g} (|S2 - phi^2| <= {tol:g} phi(1-phi) = {thr:.3g}) from "
            f"r = {lc:.4g} on, {100 * lc / half:.0f} % of half the box edge {half:.4g} "
            f"(limit {100 * max_decay_fraction:.0f} %)"
        )
    return (
        f"S2 has not decayed to phi^2 = {phi**2:.4g} within {tol:g} phi(1-phi) = {thr:.3g} by half the "
        f"box edge {half:.4g} (last deviation {dev[-1]:.3g})"
    )

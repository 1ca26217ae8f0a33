"""Crystal orientations of grains: random (Haar) and textured sets, and misorientations.

Conventions
-----------
Orientations are Bunge Euler angles ``(phi1, Phi, phi2)`` in radians, stored as ``(n_grains, 3)``
float64 arrays. Generators return them in the canonical ranges ``phi1, phi2 in [0, 2 pi)`` and
``Phi in [0, pi]`` (see :func:`wrap_bunge`).

The Bunge orientation matrix ``g`` is passive: it maps sample coordinates to crystal coordinates,
``x_crystal = g @ x_sample``. Its transpose ::

    R = g.T = Rz(phi1) @ Rx(Phi) @ Rz(phi2)          (crystal -> sample, active)

is what ``rve.tensors.rotation_matrix(angles)`` returns, identical to
``scipy.spatial.transform.Rotation.from_euler("ZXZ", angles).as_matrix()`` (uppercase = intrinsic).
For example ``phi1 = 90 deg`` (``Phi = phi2 = 0``) maps the crystal x axis to the sample y axis.

Crystal symmetry acts in the crystal frame: for a proper rotation ``S`` of the crystal's point
group, ``S @ g`` (equivalently ``R @ S.T``) describes the same crystal. ``CUBIC_SYMMETRY`` holds
the 24 proper rotations of the cube (the signed permutation matrices with determinant +1).

Misorientation of grain ``b`` relative to grain ``a`` is ``dg = g_b @ g_a.T = R_b.T @ R_a``, and
its rotation angle is ``omega(M) = arccos((trace(M) - 1) / 2)``. The disorientation angle is the
smallest angle over all symmetry-equivalent descriptions,

    omega_dis = min_{S_i, S_j in G}  omega(S_i @ dg @ S_j.T) = min_{S in G} omega(S @ dg),

(the second form because ``trace(S_i M S_j.T) = trace(S_j.T S_i M)`` and ``G`` is a group); it is
symmetric in ``a`` and ``b`` because ``omega(M) = omega(M.T)``. For cubic crystals
``omega_dis <= 62.80 deg`` (``2 arccos((2 + sqrt 2) / 4)``), and for random orientations its
distribution is Mackenzie's (1958), with mean 40.74 deg.

Random orientations are uniform on SO(3) (Haar measure): unit quaternions uniform on the 3-sphere
(normalised 4D Gaussian vectors). In Euler angles this means ``phi1`` and ``phi2`` uniform on
[0, 2 pi) and ``cos(Phi)`` uniform on [-1, 1]; the rotation angle ``omega`` has density
``(1 - cos omega) / pi`` on [0, pi].

All randomness is drawn from ``np.random.default_rng(seed)``; equal arguments give equal output.

Examples
--------
>>> import numpy as np

>>> from rve.orientations import random_orientations, misorientation_statistics
>>> ang = random_orientations(200, seed=1)
>>> ang.shape
(200, 3)
>>> stats = misorientation_statistics(ang)
>>> bool(35 < np.degrees(stats.mean) < 46)
True
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ._validation import as_real, as_seed
from .periodic import wrap
from .tensors import rotation_matrix

__all__ = [
    "CUBIC_SYMMETRY",
    "CUBIC_MAX_DISORIENTATION",
    "MACKENZIE_CUBIC_MEAN",
    "MisorientationStatistics",
    "wrap_bunge",
    "random_orientations",
    "textured_orientations",
    "random_angles_2d",
    "textured_angles_2d",
    "misorientation_angles",
    "misorientation_statistics",
]

_TWO_PI = 2.0 * math.pi
_SYMMETRIES = ("cubic", "none")
_SCATTERS = ("uniform", "normal")
_CHUNK = 1 << 16


def _cubic_group() -> np.ndarray:
    mats = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            for row, (col, sg) in enumerate(zip(perm, signs)):
                m[row, col] = sg
            if np.linalg.det(m) > 0.0:
                mats.append(m)
    out = np.array(mats)  # identity first: permutation (0, 1, 2) with signs (+, +, +)
    out.setflags(write=False)
    return out


#: (24, 3, 3) float64: the proper rotations of the cubic point group (432), identity first.
CUBIC_SYMMETRY = _cubic_group()
#: Largest cubic disorientation angle, 2 arccos((2 + sqrt 2) / 4) = 62.7994 deg, in radians.
CUBIC_MAX_DISORIENTATION = 2.0 * math.acos((2.0 + math.sqrt(2.0)) / 4.0)
#: Mean of the Mackenzie (1958) disorientation distribution of random cubic crystals, radians.
MACKENZIE_CUBIC_MEAN = math.radians(40.74)


# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------


def _check_n(n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise TypeError(f"`n` must be an integer; got {type(n).__name__} {n!r}.")
    if n < 0:
        raise ValueError(f"`n` must be >= 0; got {n}.")
    return int(n)






def _as_angles(name: str, angles) -> np.ndarray:
    a = np.asarray(angles)
    if a.dtype.kind not in "iuf":
        raise TypeError(f"`{name}` must be a real array of Euler angles; got dtype {a.dtype}.")
    a = a.astype(float)
    if a.ndim == 1:
        a = a.reshape(1, -1)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"`{name}` must have shape (3,) or (n, 3) in radians; got {np.shape(angles)}.")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"`{name}` must be finite.")
    return a


def _mod_2pi(x: np.ndarray) -> np.ndarray:
    """Angles mapped into [0, 2 pi) (a periodic coordinate: ``rve.periodic.wrap``)."""
    return wrap(x, _TWO_PI)


# --------------------------------------------------------------------------------------------
# generators
# --------------------------------------------------------------------------------------------


def wrap_bunge(angles) -> np.ndarray:
    """Bunge angles of the same rotations in the ranges phi1, phi2 in [0, 2 pi), Phi in [0, pi].

    Parameters
    ----------
    angles : (3,) or (n, 3) array_like
        Bunge angles in radians, any real values.

    Returns
    -------
    (n, 3) float64 ndarray
        Uses ``Rz(a + pi) Rx(-P) Rz(c + pi) = Rz(a) Rx(P) Rz(c)`` for ``Phi`` in (pi, 2 pi), so no
        matrix round trip (and no gimbal-lock ambiguity) is involved.
    """
    a = _as_angles("angles", angles).copy()
    big = _mod_2pi(a[:, 1])
    flip = big > math.pi
    a[:, 1] = np.where(flip, _TWO_PI - big, big)
    a[:, 0] = _mod_2pi(a[:, 0] + np.where(flip, math.pi, 0.0))
    a[:, 2] = _mod_2pi(a[:, 2] + np.where(flip, math.pi, 0.0))
    return a


def _haar_rotations(n: int, rng: np.random.Generator) -> Rotation:
    q = rng.standard_normal((n, 4))
    norm = np.linalg.norm(q, axis=1)
    # A zero 4-vector has probability 0; redraw to keep the contract unconditional.
    while np.any(norm < 1e-12):
        bad = norm < 1e-12
        q[bad] = rng.standard_normal((int(bad.sum()), 4))
        norm = np.linalg.norm(q, axis=1)
    return Rotation.from_quat(q / norm[:, None])


def _euler(rot: Rotation) -> np.ndarray:
    return wrap_bunge(rot.as_euler("ZXZ").reshape(-1, 3))


def random_orientations(n: int, *, seed: int = 0) -> np.ndarray:
    """Orientations uniform on SO(3) (Haar measure), as Bunge angles.

    Parameters
    ----------
    n : int
        Number of grains.
    seed : int, optional
        Seed of ``np.random.default_rng``.

    Returns
    -------
    (n, 3) float64 ndarray
        ``(phi1, Phi, phi2)`` in radians; ``phi1``, ``phi2`` uniform on [0, 2 pi) and
        ``cos(Phi)`` uniform on [-1, 1].

    Examples
    --------
    >>> random_orientations(4, seed=0).shape
    (4, 3)
    """
    n = _check_n(n)
    rng = np.random.default_rng(as_seed(seed))
    if n == 0:
        return np.zeros((0, 3))
    return _euler(_haar_rotations(n, rng))


def _texture_count(n: int, fraction: float) -> int:
    """Grains at the texture orientation: round half up, ``floor(fraction * n + 0.5)``."""
    return int(math.floor(fraction * n + 0.5))


def _check_texture(fraction, spread_deg, scatter):
    f = as_real(fraction, "fraction")
    if not 0.0 <= f <= 1.0:
        raise ValueError(f"`fraction` must be in [0, 1]; got {f}.")
    s = as_real(spread_deg, "spread_deg")
    if s < 0.0:
        raise ValueError(f"`spread_deg` must be >= 0; got {s}.")
    if scatter not in _SCATTERS:
        raise ValueError(f"`scatter` must be one of {', '.join(map(repr, _SCATTERS))}; got {scatter!r}.")
    return f, s


def _scatter_angles(n: int, spread: float, scatter: str, rng: np.random.Generator) -> np.ndarray:
    if scatter == "uniform":
        return rng.uniform(0.0, spread, size=n)
    return np.abs(rng.normal(0.0, spread, size=n))


def textured_orientations(
    n: int,
    fraction: float,
    orientation=(0.0, 0.0, 0.0),
    *,
    seed: int = 0,
    spread_deg: float = 0.0,
    scatter: str = "uniform",
    return_mask: bool = False,
):
    """Random orientations with a fraction of the grains at one texture orientation.

    Parameters
    ----------
    n : int
        Number of grains.
    fraction : float
        Degree of texture in [0, 1] (Chen 2015, Fig. 3.3.7): the share of grains given
        ``orientation``. The number of textured grains is ``floor(fraction * n + 0.5)`` (round
        half up), e.g. 3 of 5 grains for ``fraction = 0.5``.
    orientation : (3,) array_like, optional
        Bunge angles of the texture component, radians. Default the cube orientation (0, 0, 0).
    seed : int, optional
        Seed of ``np.random.default_rng``.
    spread_deg : float, optional
        Scatter of the textured grains about ``orientation``, degrees. Each textured grain gets
        ``R_i = dR_i @ R_0`` (``R = g.T``, crystal -> sample), with ``dR_i`` a rotation about an
        axis uniform on the sphere by an angle uniform on [0, spread_deg] (``scatter="uniform"``)
        or half-normal ``|N(0, spread_deg)|`` (``scatter="normal"``). The angle is the
        misorientation of the grain from ``orientation`` without crystal symmetry. Default 0.
    scatter : {"uniform", "normal"}, optional
        Distribution of the scatter angle.
    return_mask : bool, optional
        Also return the (n,) bool mask of the textured grains.

    Returns
    -------
    angles : (n, 3) float64 ndarray
        Bunge angles in radians (canonical ranges).
    mask : (n,) bool ndarray
        Only with ``return_mask=True``.

    Notes
    -----
    The random grains are exactly ``random_orientations(n, seed=seed)``: texturing overwrites a
    random subset of them ("a specific orientation assigned to a certain number of random grains
    while the others keep intact", Chen 2015 Sec. 3.3). The subset is the first
    ``floor(fraction * n + 0.5)`` entries of a random permutation that does not depend on
    ``fraction``, so for one seed a larger fraction textures a superset of the grains.
    """
    n = _check_n(n)
    f, spread = _check_texture(fraction, spread_deg, scatter)
    rng = np.random.default_rng(as_seed(seed))
    if np.shape(orientation) != (3,):
        raise ValueError(f"`orientation` must have shape (3,) in radians; got {np.shape(orientation)}.")
    target = wrap_bunge(orientation)
    # the same draws as random_orientations(n, seed=seed), then the texture's own
    angles = _euler(_haar_rotations(n, rng)) if n else np.zeros((0, 3))
    perm = rng.permutation(n)
    k = _texture_count(n, f)
    mask = np.zeros(n, dtype=bool)
    chosen = perm[:k]
    mask[chosen] = True
    if spread > 0.0 and n > 0:
        # one axis and angle per permutation slot, so a grain's scatter does not depend on f
        axes = rng.standard_normal((n, 3))
        axes /= np.maximum(np.linalg.norm(axes, axis=1), 1e-300)[:, None]
        omega = _scatter_angles(n, math.radians(spread), scatter, rng)
        if k:
            d = Rotation.from_rotvec(axes[:k] * omega[:k, None])
            angles[chosen] = _euler(d * Rotation.from_euler("ZXZ", target[0]))
    elif k:
        angles[chosen] = target[0]
    return (angles, mask) if return_mask else angles


def random_angles_2d(n: int, *, seed: int = 0) -> np.ndarray:
    """In-plane crystal angles uniform on [0, 2 pi) for 2D scenes, radians, shape (n,).

    The angle rotates the crystal frame counter-clockwise into the sample frame
    (``rve.tensors.rotation_matrix_2d``).
    """
    n = _check_n(n)
    rng = np.random.default_rng(as_seed(seed))
    return _mod_2pi(rng.random(n) * _TWO_PI)


def textured_angles_2d(
    n: int, fraction: float, angle: float = 0.0, *, seed: int = 0, spread_deg: float = 0.0,
    scatter: str = "uniform", return_mask: bool = False,
):
    """2D analogue of :func:`textured_orientations` (Chen 2015 Sec. 3.3 used ``angle = pi / 4``).

    A random subset of ``floor(fraction * n + 0.5)`` grains gets ``angle`` (radians) plus a
    signed scatter (uniform on [-spread_deg, spread_deg] or ``N(0, spread_deg)``, degrees); the
    others are ``random_angles_2d(n, seed=seed)``. Returns (n,) radians in [0, 2 pi) and, with
    ``return_mask=True``, the (n,) bool mask of the textured grains.
    """
    n = _check_n(n)
    f, spread = _check_texture(fraction, spread_deg, scatter)
    seed = as_seed(seed)
    angle = as_real(angle, "angle")
    rng = np.random.default_rng(seed)
    theta = _mod_2pi(rng.random(n) * _TWO_PI)  # the same draws as random_angles_2d(n, seed=seed)
    perm = rng.permutation(n)
    k = _texture_count(n, f)
    s = math.radians(spread)
    if scatter == "uniform":
        delta = rng.uniform(-s, s, size=n) if s > 0 else np.zeros(n)
    else:
        delta = rng.normal(0.0, s, size=n) if s > 0 else np.zeros(n)
    mask = np.zeros(n, dtype=bool)
    mask[perm[:k]] = True
    theta[perm[:k]] = _mod_2pi(angle + delta[:k])
    return (theta, mask) if return_mask else theta


# --------------------------------------------------------------------------------------------
# misorientation
# --------------------------------------------------------------------------------------------


def _symmetry_ops(symmetry) -> np.ndarray:
    if symmetry == "cubic":
        return CUBIC_SYMMETRY
    if symmetry == "none":
        return np.eye(3)[None]
    raise ValueError(f"`symmetry` must be one of {', '.join(map(repr, _SYMMETRIES))}; got {symmetry!r}.")


def _disorientation(Ra: np.ndarray, Rb: np.ndarray, ops: np.ndarray) -> np.ndarray:
    out = np.empty(Ra.shape[0])
    for start in range(0, Ra.shape[0], _CHUNK):
        sl = slice(start, start + _CHUNK)
        M = np.einsum("nji,njk->nik", Rb[sl], Ra[sl])  # dg = R_b.T @ R_a = g_b @ g_a.T
        # trace(S @ M) = sum_kl S_kl M_lk; the largest trace is the smallest angle
        tr = np.einsum("skl,nlk->ns", ops, M)
        best = np.argmax(tr, axis=1)
        SM = np.einsum("nkl,nlm->nkm", ops[best], M)
        # the angle from the (well conditioned) quaternion rather than arccos of the trace
        out[sl] = Rotation.from_matrix(SM).magnitude()
    return out


def misorientation_angles(angles_a, angles_b=None, *, symmetry: str = "cubic", pairs=None) -> np.ndarray:
    """Disorientation angles between orientations, radians.

    Parameters
    ----------
    angles_a : (n, 3) or (3,) array_like
        Bunge angles, radians.
    angles_b : (n, 3) or (3,) array_like, optional
        Second set, compared element-wise with ``angles_a`` (a single orientation broadcasts).
    symmetry : {"cubic", "none"}, optional
        Crystal symmetry: the 24 proper cubic rotations, or none (plain rotation angle).
    pairs : (m, 2) array_like of int, optional
        Only with ``angles_b=None``: compare ``angles_a[pairs[:, 0]]`` with
        ``angles_a[pairs[:, 1]]``, e.g. ``GrainStatistics.neighbour_pairs`` for grain-boundary
        misorientations. Without ``pairs`` (and ``angles_b``) all distinct pairs ``i < j`` are
        compared, in the order of ``np.triu_indices(n, 1)``.

    Returns
    -------
    (m,) float64 ndarray
        ``min_S omega(S @ g_b @ g_a.T)`` in [0, pi] (in [0, 62.80 deg] for cubic symmetry).

    Examples
    --------
    >>> import numpy as np
    >>> a = np.radians([[0, 0, 0]]); b = np.radians([[90, 0, 0]])
    >>> round(float(np.degrees(misorientation_angles(a, b, symmetry="none"))[0]), 9)
    90.0
    >>> float(misorientation_angles(a, b)[0]) < 1e-7   # a cubic symmetry operation
    True
    """
    ops = _symmetry_ops(symmetry)
    a = _as_angles("angles_a", angles_a)
    if angles_b is not None:
        if pairs is not None:
            raise ValueError("`pairs` must be None when `angles_b` is given; got both.")
        b = _as_angles("angles_b", angles_b)
        if a.shape[0] != b.shape[0] and 1 not in (a.shape[0], b.shape[0]):
            raise ValueError(
                f"`angles_a` and `angles_b` must have the same length (or one of them 1); got "
                f"{a.shape[0]} and {b.shape[0]}."
            )
        m = max(a.shape[0], b.shape[0])
        Ra = np.broadcast_to(rotation_matrix(a), (m, 3, 3))
        Rb = np.broadcast_to(rotation_matrix(b), (m, 3, 3))
        return _disorientation(Ra, Rb, ops)
    n = a.shape[0]
    if pairs is None:
        i, j = np.triu_indices(n, 1)
    else:
        p = np.asarray(pairs)
        if p.dtype.kind not in "iu":
            raise TypeError(f"`pairs` must be an integer array; got dtype {p.dtype}.")
        if p.ndim != 2 or p.shape[1] != 2:
            raise ValueError(f"`pairs` must have shape (m, 2); got {p.shape}.")
        if p.size and (p.min() < 0 or p.max() >= n):
            raise ValueError(f"`pairs` must index grains 0..{n - 1}; got values in [{p.min()}, {p.max()}].")
        i, j = p[:, 0], p[:, 1]
    R = rotation_matrix(a).reshape(-1, 3, 3)
    return _disorientation(R[i], R[j], ops)


@dataclass(frozen=True, slots=True, eq=False)
class MisorientationStatistics:
    """Summary of a set of disorientation angles (all angles in radians).

    Attributes
    ----------
    count : int
        Number of angles.
    mean, std, min, max : float
        Sample mean, standard deviation (ddof = 1; 0 for a single angle), extremes; NaN if empty.
    counts : (n_bins,) int64 ndarray
        Histogram counts.
    bin_edges : (n_bins + 1,) float64 ndarray
        Histogram bin edges, radians.
    symmetry : str
        Symmetry used.
    """

    count: int
    mean: float
    std: float
    min: float
    max: float
    counts: np.ndarray
    bin_edges: np.ndarray
    symmetry: str

    def __post_init__(self) -> None:
        c = np.array(self.counts, dtype=np.int64)
        e = np.array(self.bin_edges, dtype=float)
        if e.shape != (c.shape[0] + 1,):
            raise ValueError(f"`bin_edges` must have shape ({c.shape[0] + 1},); got {e.shape}.")
        c.setflags(write=False)
        e.setflags(write=False)
        object.__setattr__(self, "counts", c)
        object.__setattr__(self, "bin_edges", e)

    @property
    def density(self) -> np.ndarray:
        """Histogram normalised to unit area (per radian); zeros when empty."""
        total = self.counts.sum()
        if total == 0:
            return np.zeros(self.counts.shape)
        return self.counts / (total * np.diff(self.bin_edges))

    def as_dict(self) -> dict:
        """Flat summary in degrees (``mis_mean_deg`` ...), for study tables."""
        return {
            "mis_count": self.count,
            "mis_mean_deg": math.degrees(self.mean),
            "mis_std_deg": math.degrees(self.std),
            "mis_min_deg": math.degrees(self.min),
            "mis_max_deg": math.degrees(self.max),
            "mis_symmetry": self.symmetry,
        }


def misorientation_statistics(
    angles_a, angles_b=None, *, symmetry: str = "cubic", pairs=None, bins=None
) -> MisorientationStatistics:
    """Mean, standard deviation and histogram of disorientation angles.

    Parameters
    ----------
    angles_a, angles_b, symmetry, pairs
        As in :func:`misorientation_angles`.
    bins : int or (k + 1,) array_like, optional
        Number of equal bins on [0, max angle] (62.80 deg for cubic, 180 deg for none) or bin
        edges in radians. Default: about 1-degree bins (63 for cubic, 180 for none).

    Returns
    -------
    MisorientationStatistics
    """
    ops = _symmetry_ops(symmetry)
    omega = misorientation_angles(angles_a, angles_b, symmetry=symmetry, pairs=pairs)
    top = CUBIC_MAX_DISORIENTATION if ops.shape[0] == 24 else math.pi
    if bins is None:
        bins = int(math.ceil(math.degrees(top) - 1e-9))
    if isinstance(bins, (int, np.integer)) and not isinstance(bins, bool):
        if bins < 1:
            raise ValueError(f"`bins` must be >= 1; got {bins}.")
        # a hair above the maximum so that the largest possible angle falls in the last bin
        edges = np.linspace(0.0, top * (1.0 + 1e-12), int(bins) + 1)
    else:
        edges = np.asarray(bins, dtype=float)
        if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0):
            raise ValueError("`bins` must be an int or an increasing 1D array of at least 2 edges.")
    counts, _ = np.histogram(omega, bins=edges)
    m = omega.size
    return MisorientationStatistics(
        count=int(m),
        mean=float(omega.mean()) if m else math.nan,
        std=float(omega.std(ddof=1)) if m > 1 else (0.0 if m == 1 else math.nan),
        min=float(omega.min()) if m else math.nan,
        max=float(omega.max()) if m else math.nan,
        counts=counts,
        bin_edges=edges,
        symmetry=str(symmetry),
    )

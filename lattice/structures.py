"""Lattice structures: conventional cells, neighbour shells, direction groups and volumetric cells.

All five structures are Bravais lattices, so every particle of a perfect lattice sees the same
neighbourhood. Lengths are in units of the conventional cell edge ``a``:

=========  ===  ==========================  ==============  ==========================
structure  dim  conventional cell            particles/cell  1st-neighbour distance
=========  ===  ==========================  ==============  ==========================
sc         3    a x a x a                    1               a
bcc        3    a x a x a                    2               a sqrt(3)/2
fcc        3    a x a x a                    4               a / sqrt(2)
square     2    a x a                        1               a
hex        2    a x sqrt(3) a (rectangular)  2               a
=========  ===  ==========================  ==============  ==========================

The dissertation's particle radius is ``R = (1st-neighbour distance) / 2``.

Each neighbour shell ``s`` holds all bond vectors of one length. Bonds ``+n`` and ``-n`` form a
*direction group* (they carry the same parameters: a bond is shared by its two particles). The
volumetric (multi-body) term of a particle sums bond elongations over a *volumetric cell*: the orbit
of a bond vector under the proper rotations of the lattice point group. For the cubic lattices and
for the first three hexagonal shells this is the whole shell; the 12 fourth-shell vectors of the
hexagonal lattice form two chiral cells of six (the two "unit cells 4" of the dissertation,
eq. 2.3.22).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

__all__ = ["Structure", "STRUCTURES", "get_structure", "DEFAULT_SHELLS", "MAX_SHELLS", "DIRECTION_SHELLS",
           "STRENGTH_SHELLS", "strength_shells"]

STRUCTURES = ("sc", "bcc", "fcc", "hex", "square")
DEFAULT_SHELLS = {"sc": 2, "bcc": 2, "fcc": 2, "hex": 1, "square": 2}
#: Shells of a strength run on a 3D scene when none are given (:func:`strength_shells`): over all
#: loading directions of an isotropic block the first-break stress of bcc 3 spreads by 1.37 (max/min)
#: against 1.77 for bcc 2, at about 13 % more time per solve; bcc 4 (1.15) costs 2.75 times per
#: solve and has 3.6 times the bonds, so it is a choice to make by hand (docs/strength.md).
STRENGTH_SHELLS = {"bcc": 3}
#: bcc 4 and fcc 3 shells are the smallest cubic neighbourhoods whose bond directions span every
#: fully symmetric 4th-order tensor (``lattice.calibration.calibrate_directions``).
MAX_SHELLS = {"sc": 2, "bcc": 4, "fcc": 3, "hex": 4, "square": 2}


@dataclass(frozen=True, slots=True, eq=False)
class Structure:
    """A lattice structure truncated at ``n_shells`` neighbour shells (lengths in units of ``a``).

    Attributes
    ----------
    name, dim, n_shells
    cell : (dim, dim) conventional cell, rows are cell vectors.
    basis : (nb, dim) fractional coordinates of the particles in the conventional cell.
    vectors : (z, dim) all bond vectors of one particle (both signs), shells in order.
    shell : (z,) shell index of each vector.
    group : (z,) direction-group index (``+n`` and ``-n`` share one), numbered 0..n_groups-1.
    vcell : (z,) volumetric-cell index.
    half : (n_groups,) index into ``vectors`` of one representative of each direction group.
    particle_volume : volume (area in 2D) per particle, in ``a**dim``.
    nn_distance : first-neighbour distance, in ``a``.
    """

    name: str
    dim: int
    n_shells: int
    cell: np.ndarray
    basis: np.ndarray
    vectors: np.ndarray
    shell: np.ndarray
    group: np.ndarray
    vcell: np.ndarray
    half: np.ndarray
    particle_volume: float
    nn_distance: float

    @property
    def n_groups(self) -> int:
        return int(self.half.size)

    @property
    def n_vcells(self) -> int:
        return int(self.vcell.max()) + 1

    @property
    def max_bond_length(self) -> float:
        return float(np.linalg.norm(self.vectors, axis=1).max())

    @property
    def n_basis(self) -> int:
        return int(self.basis.shape[0])

    def shell_lengths(self) -> np.ndarray:
        L = np.linalg.norm(self.vectors, axis=1)
        return np.array([L[self.shell == s].mean() for s in range(self.n_shells)])

    def group_of_directions(self, n: np.ndarray, tol: float = 1e-6) -> np.ndarray:
        """Direction-group index of unit vectors ``n`` (k, dim) given in the lattice frame; -1 if none."""
        u = self.vectors / np.linalg.norm(self.vectors, axis=1)[:, None]
        dots = np.asarray(n) @ u.T
        best = np.argmax(dots, axis=1)
        ok = dots[np.arange(len(best)), best] > 1 - tol
        return np.where(ok, self.group[best], -1)


def _cell_and_basis(name: str) -> tuple[np.ndarray, np.ndarray]:
    if name == "sc":
        return np.eye(3), np.zeros((1, 3))
    if name == "bcc":
        return np.eye(3), np.array([[0, 0, 0], [0.5, 0.5, 0.5]])
    if name == "fcc":
        return np.eye(3), np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    if name == "square":
        return np.eye(2), np.zeros((1, 2))
    if name == "hex":
        return np.diag([1.0, np.sqrt(3.0)]), np.array([[0, 0], [0.5, 0.5]])
    raise ValueError(f"`structure` must be one of {', '.join(map(repr, STRUCTURES))}; got {name!r}.")


def _cubic_rotations() -> np.ndarray:
    """The 24 proper rotations of the cube (signed permutation matrices with det +1)."""
    out = []
    for perm in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)):
        for signs in np.ndindex(2, 2, 2):
            M = np.zeros((3, 3))
            for r, (c, s) in enumerate(zip(perm, signs)):
                M[r, c] = 1.0 if s == 0 else -1.0
            if np.linalg.det(M) > 0:
                out.append(M)
    return np.array(out)


def _planar_rotations(order: int) -> np.ndarray:
    t = 2 * np.pi * np.arange(order) / order
    return np.array([[[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]] for a in t])


def _point_rotations(name: str) -> np.ndarray:
    if name in ("sc", "bcc", "fcc"):
        return _cubic_rotations()
    return _planar_rotations(6 if name == "hex" else 4)


def strength_shells(structure: str, shells: int | None, *, dim: int, polycrystal: bool = False) -> int | None:
    """Shells of a strength run: ``shells`` when given, else ``STRENGTH_SHELLS[structure]`` for a 3D
    scene that is not a polycrystal (whose grain boundaries are built for the default shells), else
    None (``discretize``'s default).

    >>> strength_shells("bcc", None, dim=3), strength_shells("bcc", 2, dim=3), strength_shells("sc", None, dim=3)
    (3, 2, None)
    """
    if shells is not None or dim != 3 or polycrystal:
        return shells
    return STRENGTH_SHELLS.get(structure)


def get_structure(name: str, n_shells: int | None = None) -> Structure:
    """The structure ``name`` truncated at ``n_shells`` shells (default ``DEFAULT_SHELLS[name]``).

    Raises
    ------
    ValueError
        ``name`` is not one of ``STRUCTURES``, or ``n_shells`` is outside 1..``MAX_SHELLS[name]``.
    TypeError
        ``n_shells`` is not an integer (bools, floats such as 2.0 and strings are refused).
    """
    if not isinstance(name, str) or name not in STRUCTURES:
        raise ValueError(f"`structure` must be one of {', '.join(map(repr, STRUCTURES))}; got {name!r}.")
    if n_shells is None:
        n_shells = DEFAULT_SHELLS[name]
    if isinstance(n_shells, (bool, np.bool_)) or not isinstance(n_shells, (int, np.integer)):
        raise TypeError(f"`shells` must be an integer; got {type(n_shells).__name__} {n_shells!r}.")
    n_shells = int(n_shells)
    if not 1 <= n_shells <= MAX_SHELLS[name]:
        raise ValueError(
            f"`shells` must be between 1 and {MAX_SHELLS[name]} for {name!r}; got {n_shells}."
        )
    # Validated before the cache: lru_cache keys compare by ==, so 2.0 and True would hit the
    # entries of 2 and 1 (a float or a bool silently taken as a shell count).
    return _build_structure(name, n_shells)


def _pair_directions(vecs: np.ndarray) -> tuple:
    """Direction groups pairing each bond vector +n with -n: (group of each vector, first vector of each group)."""
    z = len(vecs)
    group = -np.ones(z, dtype=np.int64)
    half = []
    for i in range(z):
        if group[i] >= 0:
            continue
        j = int(np.argmin(np.linalg.norm(vecs + vecs[i], axis=1)))
        group[i] = group[j] = len(half)
        half.append(i)
    return group, half


@cache
def _build_structure(name: str, n_shells: int) -> Structure:
    cell, basis = _cell_and_basis(name)
    dim = cell.shape[0]
    # All lattice vectors from the particle at the origin, within a generous radius.
    rng = range(-4, 5)
    pts = []
    for idx in np.ndindex(*([len(rng)] * dim)):
        c = np.array(idx) - 4
        for b in basis:
            pts.append((c + b) @ cell)
    pts = np.array(pts)
    L = np.linalg.norm(pts, axis=1)
    keep = L > 1e-9
    pts, L = pts[keep], L[keep]
    lengths = np.unique(np.round(L, 9))
    shell_len = lengths[:n_shells]
    sel = np.isin(np.round(L, 9), shell_len)
    vecs, Ls = pts[sel], np.round(L[sel], 9)
    shell = np.searchsorted(shell_len, Ls)
    order = np.lexsort((*(vecs[:, d] for d in reversed(range(dim))), shell))
    vecs, shell = vecs[order], shell[order]
    z = len(vecs)
    group, half = _pair_directions(vecs)
    # volumetric cells: orbits under proper rotations, within each shell
    rots = _point_rotations(name)
    vcell = -np.ones(z, dtype=np.int64)
    n_vc = 0
    for i in range(z):
        if vcell[i] >= 0:
            continue
        images = np.einsum("rij,j->ri", rots, vecs[i])
        for im in images:
            j = int(np.argmin(np.linalg.norm(vecs - im, axis=1)))
            vcell[j] = n_vc
        n_vc += 1
    for arr in (cell, basis, vecs, shell, group, vcell):
        arr.setflags(write=False)
    half_arr = np.array(half, dtype=np.int64)
    half_arr.setflags(write=False)
    return Structure(
        name=name,
        dim=dim,
        n_shells=n_shells,
        cell=cell,
        basis=basis,
        vectors=vecs,
        shell=shell.astype(np.int64),
        group=group,
        vcell=vcell,
        half=half_arr,
        particle_volume=float(abs(np.linalg.det(cell)) / len(basis)),
        nn_distance=float(np.linalg.norm(vecs[shell == 0], axis=1).mean()),
    )


#: Fewest shells whose direction groups span the 15 fully symmetric 4th-order tensors (3D), so that
#: per-direction springs can carry any rotated cubic or isotropic crystal
#: (``lattice.calibration.calibrate_directions``).
DIRECTION_SHELLS = {"bcc": 4, "fcc": 3}

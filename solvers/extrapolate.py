"""Homogenize a scene at two resolutions and remove the first-order discretization error.

``homogenize_extrapolated(scene, structure, cells)`` builds the scene at ``cells`` and at a coarser
``coarse`` (default ``cells // 2``: one eighth of the work in 3D), homogenizes both, and returns
the first-order Richardson limit ``X_inf = X_f + (X_f - X_c) h_f / (h_c - h_f)`` of ``C``, ``K``
and ``G`` (``solvers.convergence``) with ``|X_inf - X_f|``, the error estimate of the finer run.

It extrapolates the lattice's own values (``lattice_moduli``): the boundary correction that
``solvers.homogenize`` adds on a global-lattice polycrystal removes most of the first-order error
(the 32-cell run then agrees with this limit; BENCHMARKS.md), so the limit of corrected values
would assume an order they do not have.

When it pays: the error of a polycrystal (boundary zones of fixed thickness in lattice spacings)
and of a staircase interface is ``c h + o(h)``. The limit is only as good as that assumption; on
the global-lattice polycrystal it holds closely (BENCHMARKS.md "Global lattice"): 40 grains of
Cu, Fe, W, Al, 3 seeds, the 16 -> 32 limit of G is within 0.085 % of the continuum limit of the
same grains in all 12 cases (the 32-cell run alone: +0.04 to +1.16 %), with K exact. On the
rotated-lattice polycrystal the error is less regular (16 -> 32: within 0.6 %, 32 -> 48: within
0.26 %).

The limit is checked against the bounds of the microstructure as each run is (``solvers.homogenize``:
Voigt/Reuss, and Hashin-Shtrikman where they apply, for aligned spheroids the HS-Willis tensors as
quadratic forms), with the finer model's bounds; ``Extrapolation.bounds`` holds the check and a
``BoundsWarning`` says when the limit is outside. A single run of aligned fibres is below the lower
bound at every practical resolution while the limit is inside (BENCHMARKS.md "Ellipsoid and fibre
composites"), so the limit's check is the one that tells whether the value respects the bounds.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from lattice.references import BoundsCheck
from rve.errors import InputError
from rve.tensors import bulk_shear_from_stiffness

from .convergence import richardson
from .homogenize import Homogenization, _check_bounds, homogenize

__all__ = ["Extrapolation", "homogenize_extrapolated", "extrapolate", "lattice_moduli"]


@dataclass(frozen=True, slots=True, eq=False)
class Extrapolation:
    """Two homogenizations of one scene and their first-order limit (moduli in Pa).

    Attributes
    ----------
    C : Voigt limit of the stiffness, or None when ``only='KG'``
    K, G : limits of the moduli (of ``C``'s isotropic projection for the full C)
    K_err, G_err : ``|limit - finer run|``, the error estimate of the finer run alone (of its lattice
        value, without the boundary correction: ``lattice_moduli``)
    cells : (coarse, fine) cells per box edge
    coarse, fine : the two ``Homogenization`` results
    times : (coarse, fine) wall time of build + solve [s]
    bounds : ``lattice.references.BoundsCheck`` of the limit against the finer model's bounds (its
        ``inside``, ``violations``, ``text()``), or None when not checked (``extrapolate`` without
        ``model``, a model without bounds)
    """

    C: np.ndarray | None
    K: float
    G: float
    K_err: float
    G_err: float
    cells: tuple
    coarse: Homogenization
    fine: Homogenization
    times: tuple
    bounds: BoundsCheck | None = None

    @property
    def cost_ratio(self) -> float:
        """Total wall time over the finer run's (what the extrapolation cost on top of one run)."""
        return float(sum(self.times) / self.times[1])


def homogenize_extrapolated(scene, structure: str = "bcc", cells: int = 32, *, coarse: int | None = None,
                            discretize=None, **homogenize_kw) -> Extrapolation:
    """Homogenize ``scene`` at ``coarse`` and ``cells`` cells per edge and extrapolate (module docstring).

    Parameters
    ----------
    scene : an ``rve`` scene.
    cells : the finer resolution.
    coarse : the coarser one (default ``cells // 2``), at least 2 and below ``cells``.
    structure, discretize : passed to ``lattice.discretize`` (``discretize`` a dict of its other
        keyword arguments, e.g. ``{"shells": 4, "boundaries": {"lattice": "global"}}``).
    homogenize_kw : passed to ``solvers.homogenize`` for both runs (``only``, ``method``, ``rtol``, ...).

    Raises
    ------
    InputError
        Bad resolutions (checked before any work); everything ``discretize`` and ``homogenize`` raise.
    """
    import lattice

    if not isinstance(structure, str):
        raise TypeError(f"`structure` must be a lattice name ('sc', 'bcc', 'fcc', 'hex', 'square'); got "
                        f"{type(structure).__name__} {structure!r}. The order is (scene, structure, cells), as "
                        "lattice.discretize; pass `cells=` by name.")
    for name, value in (("cells", cells), ("coarse", coarse)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, np.integer))):
            raise TypeError(f"`{name}` must be an integer; got {type(value).__name__} {value!r}.")
    coarse = int(cells) // 2 if coarse is None else int(coarse)
    if not 2 <= coarse < cells:
        raise InputError(f"need 2 <= coarse < cells for an extrapolation; got coarse = {coarse}, cells = {cells}. "
                         "Raise `cells` or pass `coarse`.")
    kw = dict(discretize or {})
    for key in ("cells", "structure"):
        if key in kw:
            raise InputError(f"`discretize` must not hold {key!r}: pass it as the argument of homogenize_extrapolated.")
    runs, times = [], []
    for c in (coarse, int(cells)):
        t0 = time.perf_counter()
        model = lattice.discretize(scene, structure, c, **kw)
        runs.append(homogenize(model, **homogenize_kw))
        times.append(time.perf_counter() - t0)
    x = extrapolate(runs[0], runs[1], coarse, int(cells), tuple(times))
    check = _check_bounds(model, x.fine.bc, None, x.K, x.G, x.C, what=_what(x))  # warns at the caller's line
    return replace(x, bounds=check.get("bounds"))


def lattice_moduli(h: Homogenization) -> tuple:
    """``(C, K, G)`` of the lattice's own energy: without the boundary correction of
    ``solvers.homogenize`` (equal to ``(h.C, h.K, h.G)`` for models without boundary lines)."""
    C = h.C if h.C_lattice is None else h.C_lattice
    return C, h.info.get("K_lattice", h.K), h.info.get("G_lattice", h.G)


def _what(x: Extrapolation) -> str:
    return f"the first-order limit of {x.cells[0]} and {x.cells[1]} cells is "


def extrapolate(coarse: Homogenization, fine: Homogenization, cells_coarse: int, cells_fine: int,
                times: tuple = (float("nan"), float("nan")), *, model=None) -> Extrapolation:
    """The first-order limit of two homogenizations of one scene at ``cells_coarse < cells_fine``.

    It extrapolates the lattice's own values (``C_lattice``, ``info["K_lattice"]``, ...): the
    boundary correction of global-lattice polycrystals removes the first-order error that the
    limit assumes, so corrected values are not extrapolated (``Extrapolation.fine`` keeps them).
    ``model`` (the finer run's ``ParticleModel``): check the limit against its bounds as
    ``solvers.homogenize`` checks its C (``Extrapolation.bounds``, a ``BoundsWarning`` when outside).
    """
    (Cc, Kc, Gc), (Cf, Kf, Gf) = lattice_moduli(coarse), lattice_moduli(fine)
    K, K_err = richardson(Kc, Kf, cells_coarse, cells_fine)
    G, G_err = richardson(Gc, Gf, cells_coarse, cells_fine)
    C = None
    if Cc is not None and Cf is not None:
        C, _ = richardson(Cc, Cf, cells_coarse, cells_fine)
        C = 0.5 * (C + C.T)
        K, G = bulk_shear_from_stiffness(C)
    x = Extrapolation(C=C, K=float(K), G=float(G), K_err=float(K_err), G_err=float(G_err),
                      cells=(int(cells_coarse), int(cells_fine)), coarse=coarse, fine=fine, times=tuple(times))
    if model is None:
        return x
    check = _check_bounds(model, fine.bc, None, x.K, x.G, x.C, what=_what(x))  # warns at the caller's line
    return replace(x, bounds=check.get("bounds"))

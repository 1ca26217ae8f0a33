"""``bounds(scene)``: the closed-form references a homogenized result is judged against.

Returns a flat dict (moduli in Pa; 2D scenes use the area bulk modulus K2 and in-plane shear G2,
see ``rve.estimates``):

* always: ``K_voigt``, ``K_reuss``, ``K_hill``, ``G_voigt``, ``G_reuss``, ``G_hill``, ``C_voigt``,
  ``C_reuss`` and the phase ``fractions`` used (voids count as a phase of zero stiffness);
* when every solid phase is isotropic: ``K_hs_lower``, ``K_hs_upper``, ``G_hs_lower``,
  ``G_hs_upper`` (multiphase Hashin-Shtrikman-Walpole);
* laminates: ``C_exact``, the exact effective stiffness; homogeneous scenes: ``C_exact`` too.

Scene types from other modules add their own entries (polycrystals, sphere composites). Aligned
spheroids (``rve.ellipsoids``, isotropic phases) add the Hashin-Shtrikman-Willis tensor bounds
``C_hs_lower``, ``C_hs_upper`` (ellipsoidal two-point statistics of the inclusions' shape) and
replace the isotropic ``K_hs_*``, ``G_hs_*``, which do not hold for them, by the Voigt projections
of those tensors (``Ellipsoids.extra_bounds``).
"""

from __future__ import annotations

import numpy as np

from . import estimates
from ._validation import as_real_array
from .errors import InputError
from .estimates._common import _voigt_moduli
from .scene import Homogeneous, Laminate, Scene

__all__ = ["bounds", "phase_stiffnesses"]


def _as_fractions(scene: Scene, fractions) -> np.ndarray:
    """The scene's phase fractions, or ``fractions`` checked against the scene (one per phase, sum <= 1)."""
    if fractions is None:
        return np.asarray(scene.phase_fractions(), dtype=float)
    f = as_real_array(fractions, "fractions")
    n = len(scene.phases)
    if f.shape != (n,):
        raise InputError(f"`fractions` must have one value per phase of the scene ({n}); got shape {f.shape}.")
    if np.any(f < 0) or f.sum() > 1.0 + 1e-9:
        raise InputError(f"`fractions` must be non-negative and sum to at most 1 (the rest is void); got {f.tolist()}.")
    return f


def phase_stiffnesses(scene: Scene, fractions=None) -> tuple[list[np.ndarray], np.ndarray]:
    """Sample-frame stiffness of every phase (zero matrix for voids) and the phase fractions.

    ``fractions`` (one per phase of the scene, summing to at most 1; the rest is void) replaces the
    scene's own, e.g. by the particle fractions of a discretized model.
    """
    nv = 6 if scene.dim == 3 else 3
    Cs = [np.zeros((nv, nv)) if p is None else p.stiffness(scene.dim, scene.plane) for p in scene.phases]
    f = _as_fractions(scene, fractions)
    void = 1.0 - f.sum()
    if void > 1e-12:
        Cs.append(np.zeros((nv, nv)))
        f = np.append(f, void)
    return Cs, f


def bounds(scene: Scene, *, fractions=None) -> dict:
    """Voigt/Reuss/Hill, Hashin-Shtrikman (isotropic phases) and exact values for ``scene``.

    ``fractions`` (one per phase, summing to at most 1, the rest void) replaces the scene's phase
    fractions, e.g. by the particle fractions of a discretized model (``lattice.references.ModelBounds``).
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"`scene` must be a scene from rve; got {type(scene).__name__}.")
    Cs, f = phase_stiffnesses(scene, fractions)
    keep = f > 0
    Cs = [C for C, k in zip(Cs, keep) if k]
    f = f[keep]
    out = dict(estimates.voigt_reuss_hill(Cs, f))
    out["fractions"] = f
    iso = all(p is None or p.material.symmetry == "isotropic" for p in scene.phases)
    if iso:
        KG = [_voigt_moduli(C) for C in Cs]
        hs = estimates.hashin_shtrikman_isotropic([k for k, _ in KG], [g for _, g in KG], f, dim=scene.dim)
        out.update(hs)
    if isinstance(scene, Laminate):
        out["C_exact"] = estimates.laminate_exact(Cs, f, normal=scene.normal)
    elif isinstance(scene, Homogeneous):
        out["C_exact"] = Cs[0]
    extra = getattr(scene, "extra_bounds", None)
    if callable(extra):
        out.update(extra() if fractions is None else extra(fractions=_as_fractions(scene, fractions)))
    return out

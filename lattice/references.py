"""Bounds a model's effective stiffness must respect, and the check every homogenization runs.

``lattice.discretize`` attaches to each model the :class:`ModelBounds` of the microstructure it
was built from: the Voigt and Reuss bounds (``rve.bounds``) at the scene's phase fractions, and the
Hashin-Shtrikman bounds where they apply. The scene's fractions, not the model's particle counts:
the interface rules and the boundary springs sample the exact geometry along each bond, so the
lattice represents the scene's fractions more closely than its particle counts do (30 spheres at
phi = 0.1, 12 bcc cells: the particle fraction is up to 2 % high while K follows the exact fraction),
and the scene is what the user compares with. The particle fractions are kept beside them
(``ModelBounds.model_fractions``: particles per phase over lattice sites; a site left empty by a
void, or by a cluster removed because it carries no load, counts as void); ``rve.bounds(scene,
fractions=...)`` gives the bounds at them. ``solvers.homogenize`` checks its K, G and diagonal C_ii against them
(:meth:`ModelBounds.check`) and reports every excess, as a warning and in its record.

Why these bounds, and which are rigorous. For any periodic microstructure of the phases with
fractions ``f_p`` the effective stiffness satisfies ``C_R <= C <= C_V`` in the order of quadratic
forms (``C_V = sum f_p C_p``, ``C_R = (sum f_p S_p)^-1``; minimum energy and minimum
complementary energy with uniform trial fields), hence ``(C_R)_ii <= C_ii <= (C_V)_ii`` for each
diagonal entry (the energy of one unit Voigt strain). The Voigt isotropic projections ``K =
u.C u / 9`` (``u`` = (1, 1, 1, 0, 0, 0)) and ``G`` (the trace of C on deviatoric strains over 10, in
Mandel form) are monotone in that order, so ``K <= K_voigt``, ``G <= G_voigt``; and by the
Cauchy-Schwarz and Schur-complement inequalities (``u.C u u.S u >= (u.u)^2``, the compression of
``S`` to deviatoric strains is at least the inverse of the compression of ``C``) they are at least
the compliance-based Reuss moduli ``K_reuss``, ``G_reuss`` of ``rve.estimates``. These hold for
every geometry. The Hashin-Shtrikman bounds are rigorous for statistically isotropic mixtures of
isotropic phases (random sphere composites) and random (untextured) cubic polycrystals, where the
bulk bounds coincide with the exact ``K = (C11 + 2 C12) / 3``; a finite periodic RVE is isotropic
only approximately, so ``HS`` excesses are reported as such, apart from the Voigt/Reuss ones.

The moduli ``K, G`` of ``solvers.homogenize(..., only="KG")`` come from the two loadings of eq.
4.5.4; ``K`` is exactly ``u.C u / 9`` and is bounded as above, ``G`` equals the projection only
for an isotropic ``C`` (it is checked too, and is exact to the RVE's anisotropy).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from rve._validation import as_real_array
from rve.bounds import bounds as scene_bounds
from rve.composite import Spheres
from rve.ellipsoids import Ellipsoids
from rve.polycrystal import Polycrystal
from rve.scene import Homogeneous, Scene

from .report import GlobalGrainsReport, RotatedGrainsReport

__all__ = ["ModelBounds", "BoundsCheck", "BoundsWarning", "Violation", "model_bounds", "bounds_hint", "BOUNDS_RTOL",
           "HS_RTOL"]

#: Relative amount by which a modulus may pass a bound before it counts as outside: the solvers'
#: default tolerance gives C to about 1e-7 relative, the hydrostatic boundary balance makes K of a
#: cubic polycrystal exact to about 2e-6 (Cu and Fe, 8-16 cells), a perfect lattice reproduces its
#: calibrated stiffness to round-off.
BOUNDS_RTOL = 1e-5


class BoundsWarning(UserWarning):
    """A homogenized modulus lies outside a bound of the microstructure (``ModelBounds.check``)."""


#: Relative amount by which a modulus may pass a Hashin-Shtrikman bound before it counts as
#: outside: the bounds are those of a statistically isotropic ensemble, and a finite RVE deviates
#: from it (40 random Al grains: the continuum limit of the same grains is up to 0.004 % outside a
#: band 0.04 % wide; BENCHMARKS.md "Global lattice").
HS_RTOL = 1e-3

#: Fewest grains for which a randomly oriented polycrystal counts as statistically isotropic, so
#: that the Hashin-Shtrikman bounds are checked (one grain is a single crystal, whose G lies above
#: the upper bound; the orientation scatter of N grains falls as 1 / sqrt(N)).
HS_MIN_GRAINS = 10


@dataclass(frozen=True, slots=True)
class Violation:
    """One modulus outside one bound: ``excess`` is ``|value - bound| / |bound|`` (> 0)."""

    quantity: str
    bound: str
    value: float
    limit: float
    excess: float

    def describe(self) -> str:
        side = "above" if self.value > self.limit else "below"
        return f"{self.quantity} {side} {self.bound} by {100 * self.excess:.3g} %"


@dataclass(frozen=True, slots=True)
class BoundsCheck:
    """Result of :meth:`ModelBounds.check`: every violation found (empty when inside all bounds)."""

    violations: tuple = ()
    checked: tuple = ()
    hs: str = ""

    @property
    def inside(self) -> bool:
        return not self.violations

    @property
    def excess(self) -> float:
        """Largest relative excess over all violations (0 when inside)."""
        return max((v.excess for v in self.violations), default=0.0)

    @property
    def rigorous(self) -> tuple:
        """The violations of Voigt/Reuss bounds (rigorous for every geometry)."""
        return tuple(v for v in self.violations if not v.bound.startswith("HS"))

    def text(self) -> str:
        """One line: the violations, or an empty string."""
        return "; ".join(v.describe() for v in self.violations)

    def record(self) -> dict:
        """Flat JSON-safe entries: ``bounds_violation`` (text), ``bounds_excess`` (largest relative
        excess), ``bounds_checked`` (quantities checked, comma separated)."""
        return {"bounds_violation": self.text(), "bounds_excess": float(self.excess),
                "bounds_checked": ",".join(self.checked)}


@dataclass(frozen=True, slots=True, eq=False)
class ModelBounds:
    """Bounds on the effective stiffness of the microstructure a model represents (module docstring).

    Attributes
    ----------
    fractions : (p,) volume fraction of each scene phase the bounds are for (the scene's; the rest
        of the box is void)
    K_voigt, K_reuss, G_voigt, G_reuss : Voigt and Reuss moduli [Pa] (2D: area bulk, in-plane shear)
    C_voigt, C_reuss : (nv, nv) Voigt and Reuss stiffness [Pa]
    K_hs_lower, K_hs_upper, G_hs_lower, G_hs_upper : Hashin-Shtrikman bounds [Pa], NaN where they
        do not apply
    hs : why the Hashin-Shtrikman bounds apply ('' where they do not)
    model_fractions : (p,) particle fraction of each scene phase over the model's lattice sites
    C_hs_lower, C_hs_upper : (nv, nv) tensor Hashin-Shtrikman(-Willis) bounds [Pa] where they apply
        (aligned spheroids), else None: C is checked against them in the quadratic-form sense
    """

    fractions: np.ndarray
    K_voigt: float
    K_reuss: float
    G_voigt: float
    G_reuss: float
    C_voigt: np.ndarray
    C_reuss: np.ndarray
    K_hs_lower: float = math.nan
    K_hs_upper: float = math.nan
    G_hs_lower: float = math.nan
    G_hs_upper: float = math.nan
    hs: str = ""
    model_fractions: np.ndarray | None = None
    C_hs_lower: np.ndarray | None = None
    C_hs_upper: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.model_fractions is None:
            object.__setattr__(self, "model_fractions", self.fractions)
        hs_tensors = [n for n in ("C_hs_lower", "C_hs_upper") if getattr(self, n) is not None]
        for name in ("fractions", "C_voigt", "C_reuss", "model_fractions", *hs_tensors):
            a = as_real_array(getattr(self, name), name)  # finite reals only
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        f = self.fractions
        if f.ndim != 1 or f.size == 0 or self.model_fractions.shape != f.shape or np.any(f < 0) or f.sum() > 1 + 1e-9:
            raise ValueError(f"`fractions` and `model_fractions` must be equal-length lists of non-negative phase "
                             f"fractions summing to at most 1; got {f.tolist()} and {self.model_fractions.tolist()}.")
        nv = self.C_voigt.shape[0] if self.C_voigt.ndim == 2 else 0
        for name in ("C_voigt", "C_reuss", *hs_tensors):
            if nv not in (3, 6) or getattr(self, name).shape != (nv, nv):
                raise ValueError(f"`{name}` must be a (6, 6) or (3, 3) Voigt matrix like `C_voigt`; got shape "
                                 f"{getattr(self, name).shape}.")
        for name in ("K_voigt", "K_reuss", "G_voigt", "G_reuss", "K_hs_lower", "K_hs_upper", "G_hs_lower",
                     "G_hs_upper"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real):
                raise TypeError(f"`{name}` must be a real number [Pa]; got {type(v).__name__} {v!r}.")
            v = float(v)
            if not (math.isfinite(v) or (math.isnan(v) and name.startswith(("K_hs", "G_hs")))):
                raise ValueError(f"`{name}` must be a finite modulus [Pa] (NaN only for a Hashin-Shtrikman bound that "
                                 f"does not apply); got {v!r}.")
            object.__setattr__(self, name, v)
        if not isinstance(self.hs, str):
            raise TypeError(f"`hs` must be a string; got {type(self.hs).__name__}.")

    def check(self, K: float, G: float, C: np.ndarray | None = None, *, rtol: float = BOUNDS_RTOL,
              hs_rtol: float = HS_RTOL, hs: bool = True, g_projection: bool = True) -> BoundsCheck:
        """Every bound that ``K``, ``G`` and the diagonal of ``C`` (if given) pass by more than ``rtol``
        (Voigt, Reuss) or ``hs_rtol`` (Hashin-Shtrikman), relative to the bound; ``hs=False`` leaves
        the Hashin-Shtrikman bounds out. ``g_projection=False``: ``G`` is not the isotropic projection
        of C (the two loadings of ``only="KG"``, exact for an isotropic C only), so every bound on it
        takes ``hs_rtol``."""
        scale = max(abs(self.K_voigt), abs(self.G_voigt), float(np.abs(np.diag(self.C_voigt)).max()))
        pairs = [("K", K, self.K_reuss, self.K_voigt, "Reuss", "Voigt"),
                 ("G", G, self.G_reuss, self.G_voigt, "Reuss", "Voigt")]
        if self.hs and hs:
            pairs += [("K", K, self.K_hs_lower, self.K_hs_upper, "HS lower", "HS upper"),
                      ("G", G, self.G_hs_lower, self.G_hs_upper, "HS lower", "HS upper")]
        checked = ["K", "G"]
        if C is not None:
            nv = self.C_voigt.shape[0]
            for a in range(nv):
                pairs.append((f"C{_voigt_label(a, nv)}", float(C[a, a]), float(self.C_reuss[a, a]),
                              float(self.C_voigt[a, a]), "Reuss", "Voigt"))
                checked.append(f"C{_voigt_label(a, nv)}")
        tensor = C is not None and self.hs and hs and self.C_hs_lower is not None
        if tensor:  # the diagonal of C between those of the tensor bounds (quadratic form on unit strains)
            for a in range(self.C_voigt.shape[0]):
                pairs.append((f"C{_voigt_label(a, nv)}", float(C[a, a]), float(self.C_hs_lower[a, a]),
                              float(self.C_hs_upper[a, a]), "HS lower", "HS upper"))
        out = []
        for q, value, lo, hi, lo_name, hi_name in pairs:
            for limit, name, outside in ((hi, hi_name, value > hi), (lo, lo_name, value < lo)):
                if not (np.isfinite(limit) and outside):
                    continue
                excess = abs(value - limit) / max(abs(limit), 1e-9 * scale)
                approximate = name.startswith("HS") or (q == "G" and not g_projection)
                if excess > (hs_rtol if approximate else rtol):
                    out.append(Violation(q, name, float(value), float(limit), float(excess)))
        if tensor:
            out += _tensor_violations(np.asarray(C, float), self.C_hs_lower, self.C_hs_upper, hs_rtol)
            checked.append("C (HS quadratic form)")
        return BoundsCheck(tuple(out), tuple(checked), self.hs if hs else "")


def _voigt_label(a: int, nv: int) -> str:
    labels = ("11", "22", "33", "44", "55", "66") if nv == 6 else ("11", "22", "66")
    return labels[a]


def _mandel(C: np.ndarray) -> np.ndarray:
    nv = C.shape[0]
    w = np.ones(nv)
    w[nv // 2:] = math.sqrt(2.0)  # shear rows and columns (3D: 3 of 6, 2D: 1 of 3)
    return C * np.outer(w, w)


def quadratic_form_excess(C: np.ndarray, C_lower: np.ndarray) -> float:
    """``-lambda_min(C - C_lower) / |C_lower|`` (Mandel form, spectral norm): by how much ``C >= C_lower``
    fails as a quadratic form, relative to the bound (<= 0 when it holds; 0 for a zero bound)."""
    scale = np.linalg.norm(_mandel(C_lower), 2)
    if scale == 0.0:
        return 0.0
    D = _mandel(np.asarray(C, float) - C_lower)
    return float(-np.linalg.eigvalsh(0.5 * (D + D.T)).min() / scale)


def _tensor_violations(C: np.ndarray, lower: np.ndarray, upper: np.ndarray, rtol: float) -> list:
    """``C >= lower`` and ``upper >= C`` as quadratic forms (relative to the bound), as Violations."""
    out = []
    low = quadratic_form_excess(C, lower)
    if low > rtol:
        out.append(Violation("C (quadratic form)", "HS lower", -low, 0.0, low))
    up = quadratic_form_excess(-np.asarray(C, float), -upper)  # upper - C >= 0, relative to |upper|
    if up > rtol:
        out.append(Violation("C (quadratic form)", "HS upper", up, 0.0, up))
    return out


def model_fractions(scene: Scene, model) -> np.ndarray:
    """Particle fraction of every scene phase over the model's lattice sites (rotated grain
    lattices: over its particles, since grains fill the box)."""
    counts = np.bincount(model.phase, minlength=len(scene.phases)).astype(float)[:len(scene.phases)]
    sites = model.embedding.n_sites if model.embedding is not None and model.embedding.n_sites else model.n_particles
    return counts / float(sites)


def _hs_reason(scene: Scene, b: dict) -> str:
    if "K_hs_lower" not in b:
        return ""
    if isinstance(scene, Polycrystal):
        random = b.get("texture_fraction", 1.0) == 0.0 and scene.n_grains >= HS_MIN_GRAINS
        return "random cubic polycrystal" if random else ""
    if isinstance(scene, Spheres):
        return "random spheres of isotropic phases"
    if isinstance(scene, Homogeneous):
        return "homogeneous isotropic"
    if isinstance(scene, Ellipsoids) and "C_hs_lower" in b:
        return "aligned spheroids of isotropic phases (HS-Willis: ellipsoidal two-point statistics of their shape)"
    return ""


def model_bounds(scene: Scene, model) -> ModelBounds:
    """The :class:`ModelBounds` of ``model`` built from ``scene`` (module docstring)."""
    b = scene_bounds(scene)
    hs = _hs_reason(scene, b)
    nan = math.nan
    return ModelBounds(
        fractions=np.asarray(scene.phase_fractions(), float), model_fractions=model_fractions(scene, model),
        K_voigt=b["K_voigt"], K_reuss=b["K_reuss"], G_voigt=b["G_voigt"], G_reuss=b["G_reuss"],
        C_voigt=b["C_voigt"], C_reuss=b["C_reuss"],
        K_hs_lower=b["K_hs_lower"] if hs else nan, K_hs_upper=b["K_hs_upper"] if hs else nan,
        G_hs_lower=b["G_hs_lower"] if hs else nan, G_hs_upper=b["G_hs_upper"] if hs else nan, hs=hs,
        C_hs_lower=b.get("C_hs_lower") if hs else None, C_hs_upper=b.get("C_hs_upper") if hs else None,
    )


def bounds_hint(model, check: BoundsCheck, *, g_projection: bool = True) -> str:
    """What usually causes ``check``'s violations on ``model``, and what to do about it."""
    if not g_projection and {v.quantity for v in check.violations} == {"G"}:
        return ("G from the two loadings of only='KG' (eq. 4.5.4) is the isotropic shear modulus only when the RVE "
                "is isotropic; an RVE of few or strongly anisotropic grains (or inclusions) is not (40 random Cu "
                "grains: 7 % off the projection of the full C). Use the full C (only=None) for G")
    info = model.info
    if isinstance(model.report, (RotatedGrainsReport, GlobalGrainsReport)):
        return ("the rotated grain lattices' boundaries relax in shear, so G converges from below at first order in "
                "1 / cells" + (": in 3D the global lattice (boundaries={'lattice': 'global'}) stays inside the bounds "
                               "from 16 cells" if model.dim == 3 else "") +
                "; or raise `cells`, or extrapolate two resolutions (solvers.homogenize_extrapolated)")
    rule = info.get("interface_rule")
    if rule is not None and int(info.get("interface_bonds", 0)) > 0:
        negative = bool(np.any(model.tau[model.kind == 0] < 0))
        text = (f"interface bonds ('{rule}' rule) are where the lattice departs from the phases it represents; the "
                "error falls at first order in 1 / cells: raise `cells`")
        if negative and rule == "series":
            text += (". A phase with a negative volumetric term (Poisson's ratio below 1/4 in 3D, 1/3 in 2D; "
                     "strongly so when auxetic) loses more of it than of its springs at a 'series' interface, "
                     "which makes interface particles too stiff in bulk: expect K far above its bounds for "
                     "auxetic phases at any practical resolution")
        return text
    return "this is the lattice's discretization error: raise `cells`"

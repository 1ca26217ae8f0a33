"""Bond failure criteria as data, their calibration from a tensile strength, and bond thresholds.

Measures (what a criterion compares with its threshold)
-------------------------------------------------------
With ``dl_b`` the *half* elongation of bond ``b`` (``lattice.model``), ``L_b = |d_b|`` its
reference length and ``g_b = dU/d(dl_b)`` its bond gradient (``lattice.energy``):

``"stretch"`` (critical elongation, dissertation eq. 2.4.15, eqs. 3.2.10 / 3.3.15 per direction)
    the bond strain ``s_b = (full elongation) / L_b = 2 dl_b / L_b`` reaches ``alpha``; the
    critical elongation is ``alpha * L_b``. *Tension* means ``dl_b > 0`` (the bond is longer than
    in the reference state). The dissertation writes ``alpha * R`` with the particle radius ``R``
    (half the first-neighbour distance) for the *half* elongation of a first-neighbour bond, which
    is the same number ``alpha`` (``dl_crit = alpha R = alpha L_1 / 2``); for the longer shells it
    uses either ``R`` (3.2.10) or the bond's own length (2.4.15). Here it is always the bond's own
    length, so ``alpha`` is a critical *strain* and one ``alpha`` for every shell is the natural
    isotropic choice; per-shell or per-direction values are given per direction group.
``"force"`` (critical force, eqs. 2.3.31-2.3.32)
    the bond force ``f_b = g_b / 2`` [N] (the force conjugate to the full elongation, whose virial
    ``1/V sum_b f_b d_b (x) n_b`` is the stress; it includes the bond's share of the volumetric
    terms at both ends, the "effective spring" of eq. 2.4.14) reaches ``F_c``. *Tension* means
    ``f_b > 0``.

Compressed bonds (``dl_b <= 0``, resp. ``f_b <= 0``) never break, whatever their magnitude.

Criteria
--------
:class:`CriticalStretch` and :class:`CriticalForce` give the threshold directly (one value, or one
per direction group of the structure in the phase's material frame, numbered as
``lattice.structures.Structure.group``). :class:`TensileStrength` gives a tensile strength
``sigma_t`` along a stated direction (material frame) and is *calibrated* (:func:`calibrate_threshold`):
the perfect lattice of the phase under the uniaxial stress ``sigma_t n (x) n`` deforms affinely
(all five structures are Bravais lattices, so the affine field is the exact equilibrium), with
strain ``eps = C^-1 sigma`` (``C`` the calibrated lattice stiffness, equal to the material's),
half elongations ``dl_g = l_g n_g.eps.n_g`` (``l_g`` half the length of group ``g``) and bond
forces ``f_g = g_g / 2`` with

    g_g = 2 k_g dl_g + tau_g S_c + P_c,     S_c = sum_{b in cell c} dl_b,   P_c = sum_{b in c} tau_b dl_b

(both ends of a bond of a perfect lattice see the same cell sums). With threshold ratios ``r_g``
between the groups (default all equal), the threshold is ``t_g = r_g max_h (m_h / r_h)`` over the
groups in tension, ``m`` the measure: the most loaded bond reaches its threshold exactly at
``sigma_t``. A calibration along a direction that puts no bond in tension is refused.

:class:`FailureCriteria` holds one criterion per phase (or one for all), the rule for bonds between
two phases (``"arithmetic"`` or ``"harmonic"`` mean of the two ends' thresholds as in Fig. 4.5.7,
``"weaker"`` the smaller one, or an explicit criterion), the grain-boundary criterion
(``alpha_GB`` of Fig. 3.3.8; without one grain-boundary bonds follow the interface rule), and an
optional quenched disorder (:class:`Weibull`). :func:`bond_thresholds` returns the (m,) thresholds
of a model.

Comparison with the dissertation's closed forms (tested in ``tests/lattice/test_failure.py``)
-----------------------------------------------------------------------------------------------
* Eqs. 2.3.31 and 2.2.45 (hexagonal packing, first neighbours): the force balance of eq. 2.2.41
  is the one of a uniaxial stress *perpendicular* to a bond direction (``y`` for bonds at 0, 60,
  120 degrees): the two inclined bonds carry ``F = 2 R h sigma / sqrt(3)`` and the horizontal one
  is compressed. The generic force calibration along ``y`` reproduces ``F_c = 2 h R sigma_t / sqrt 3``
  exactly; along ``x`` (a bond direction) it gives ``sqrt(3) h R sigma_t``, 3/2 times more.
* Eq. 2.3.32 (``F_N = 2 h R_N sigma / (H sqrt 3)``, ``H`` = 1, 4, 8, 22 for 1-4 shells) is a
  heuristic share; the exact per-shell forces of the perfect lattice differ (documented, not
  asserted, in BENCHMARKS.md).
* Eq. 2.4.22 (``alpha_1 = c sigma_t R / k_1`` with fitted ``c`` = 1.25 sc, 1.2 bcc, 1.2 fcc from a
  notched PMMA plate): the perfect-lattice calibration gives, for sc along ``[100]``,
  ``alpha_1 = sigma_t / E`` (the axial bond carries the uniaxial strain) i.e. ``c = 2 / (1 + nu)``
  (1.449 for the PMMA nu = 0.38): the fitted value is a dynamic notched-plate fit, 14 % lower.
* Eqs. 2.4.17 / 2.4.19 / 2.4.21 (``alpha_1 / alpha_2`` = sqrt 2 sc, 1/sqrt 3 bcc, 1/sqrt 2 fcc)
  are ratios of first- to second-shell *elongations* ``dl / R``; only sc agrees with the
  elongation ratio under a uniaxial ``[100]`` strain (sqrt 2); for bcc and fcc the exact ratios
  are 1 / (2 sqrt 3) and 1 / (2 sqrt 2) (under a hydrostatic strain: sqrt 3 / 2 and 1 / sqrt 2). The
  ``ratios`` option of :class:`TensileStrength` takes any such per-group ratios.
"""

from __future__ import annotations

import math
import numbers
import warnings
from dataclasses import dataclass

import numpy as np

from rve._validation import as_real_array
from rve.errors import InputError
from rve.materials import Material
from rve.tensors import rotate_stiffness

from .calibration import calibrate, calibrate_directions
from .model import BOND_GRAIN_BOUNDARY, BOND_INTERFACE, ParticleModel
from .structures import Structure, get_structure

__all__ = [
    "MEASURES", "INTERFACE_RULES", "CriticalStretch", "CriticalForce", "TensileStrength", "Weibull",
    "FailureCriteria", "calibrate_threshold", "bond_thresholds", "bond_measure", "check_fracture_lattice",
]

MEASURES = ("stretch", "force")
INTERFACE_RULES = ("arithmetic", "harmonic", "weaker")


def _positive_values(name: str, value) -> float | tuple:
    """A positive finite scalar, or a tuple of them (one per direction group)."""
    if isinstance(value, bool):
        raise TypeError(f"`{name}` must be a number or a sequence of numbers; got bool.")
    if isinstance(value, numbers.Real):
        v = float(value)
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"`{name}` must be a positive finite number; got {value!r}.")
        return v
    if isinstance(value, (str, bytes)):
        raise TypeError(f"`{name}` must be a number or a sequence of numbers; got {type(value).__name__} {value!r}.")
    arr = as_real_array(value, name, finite=False)  # refuses bools, strings and ragged nesting, naming `name`
    if arr.ndim != 1 or arr.size == 0:
        raise InputError(f"`{name}` must be a number or a 1-D sequence (one value per direction group); got shape "
                         f"{arr.shape}.")
    if not (np.all(np.isfinite(arr)) and np.all(arr > 0)):
        raise InputError(f"every entry of `{name}` must be positive and finite; got {arr.tolist()}.")
    return tuple(float(x) for x in arr)


def _per_group(name: str, value, structure: Structure) -> np.ndarray:
    G = structure.n_groups
    if isinstance(value, float):
        return np.full(G, value)
    arr = np.asarray(value, dtype=float)
    if arr.shape != (G,):
        raise InputError(
            f"`{name}` has {arr.size} entries but the {structure.name} lattice with {structure.n_shells} shell(s) has "
            f"{G} direction groups; give one value or {G} (numbered as lattice.structures.get_structure"
            f"({structure.name!r}, {structure.n_shells}).group)."
        )
    return arr


@dataclass(frozen=True, slots=True)
class CriticalStretch:
    """Critical bond strain ``alpha`` (dimensionless): ``2 dl_b / L_b >= alpha`` breaks a bond in tension.

    ``alpha`` is one value or one per direction group (material frame).
    """

    alpha: float | tuple

    measure = "stretch"

    def __post_init__(self) -> None:
        object.__setattr__(self, "alpha", _positive_values("alpha", self.alpha))

    def values(self, structure: Structure) -> np.ndarray:
        return _per_group("alpha", self.alpha, structure)

    def values_scalar(self):
        return self.alpha


@dataclass(frozen=True, slots=True)
class CriticalForce:
    """Critical bond force ``force`` [N]: ``f_b = g_b / 2 >= F_c`` breaks a bond in tension."""

    force: float | tuple

    measure = "force"

    def __post_init__(self) -> None:
        object.__setattr__(self, "force", _positive_values("force", self.force))

    def values(self, structure: Structure) -> np.ndarray:
        return _per_group("force", self.force, structure)

    def values_scalar(self):
        return self.force


@dataclass(frozen=True, slots=True)
class TensileStrength:
    """Tensile strength ``sigma_t`` [Pa] along ``direction`` (material frame), calibrated to a threshold.

    Parameters
    ----------
    sigma_t : uniaxial tensile strength [Pa].
    direction : loading direction in the phase's material (crystal) frame; default the first axis.
    measure : 'stretch' (calibrate a critical bond strain) or 'force' (a critical bond force).
    ratios : optional relative thresholds of the direction groups (default all equal).
    calibrate : 'first' (default): the perfect lattice's first bond breaks at ``sigma_t``; 'peak':
        the peak stress of the perfect lattice under this uniaxial stress, to complete failure
        (:func:`perfect_lattice_strength`), is ``sigma_t``. They differ because a lattice whose
        most loaded direction group has broken may carry more load on its other groups (a block
        calibrated to its first break peaks 1.6 times higher along [100] on sc and fcc).
    """

    sigma_t: float
    direction: tuple | None = None
    measure: str = "stretch"
    ratios: tuple | None = None
    calibrate: str = "first"

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma_t", _positive_values("sigma_t", self.sigma_t))
        if not isinstance(self.sigma_t, float):
            raise InputError(f"`sigma_t` must be one number [Pa]; got {self.sigma_t!r}.")
        if not isinstance(self.measure, str) or self.measure not in MEASURES:
            raise InputError(f"`measure` must be one of {', '.join(map(repr, MEASURES))}; got {self.measure!r}.")
        if self.direction is not None:
            d = as_real_array(self.direction, "direction", finite=False)  # no bools or strings
            if d.ndim != 1 or d.size not in (2, 3) or not np.all(np.isfinite(d)) or not np.any(d):
                raise InputError(f"`direction` must be a nonzero finite 2- or 3-vector; got {self.direction!r}.")
            with np.errstate(over="ignore", under="ignore"):
                norm = float(np.linalg.norm(d))
                if not 0 < norm < np.inf:  # |d|^2 over- or underflows: scale first
                    d = d / np.abs(d).max()
                    norm = float(np.linalg.norm(d))
            object.__setattr__(self, "direction", tuple(float(x) for x in d / norm))
        if self.ratios is not None:
            object.__setattr__(self, "ratios", _positive_values("ratios", self.ratios))
        if not isinstance(self.calibrate, str) or self.calibrate not in CALIBRATIONS:
            raise InputError(f"`calibrate` must be one of {', '.join(map(repr, CALIBRATIONS))} (the stress of the "
                             f"perfect lattice's first break or its peak); got {self.calibrate!r}.")


#: ``TensileStrength.calibrate`` choices.
CALIBRATIONS = ("first", "peak")


#: Smallest Weibull modulus. The factors ``(-ln U)^(1/m) / Gamma(1 + 1/m)`` span ``(2^-53)^(1/m)`` to
#: ``36.7^(1/m)`` over the float64 uniforms: at m = 0.1 from 1e-167 to 1e9 (representable), while below
#: m ~ 0.0058 ``Gamma(1 + 1/m)`` overflows and below m ~ 0.05 the smallest factors underflow to zero.
#: Moduli of brittle solids are ~1-50.
WEIBULL_MIN_MODULUS = 0.1


@dataclass(frozen=True, slots=True)
class Weibull:
    """Quenched disorder: every threshold is multiplied by an independent Weibull factor of mean 1.

    ``x_b = (-ln U_b)^(1/modulus) / Gamma(1 + 1/modulus)`` with ``U_b`` uniform, drawn in bond order
    from ``numpy.random.default_rng(seed)``.

    Parameters
    ----------
    modulus : Weibull modulus, a finite number >= ``WEIBULL_MIN_MODULUS`` (0.1); large: little scatter.
    seed : non-negative integer (explicit, for reproducible thresholds).
    """

    modulus: float
    seed: int

    def __post_init__(self) -> None:
        if isinstance(self.modulus, (bool, np.bool_)) or not isinstance(self.modulus, numbers.Real):
            raise TypeError(f"`modulus` must be one number; got {type(self.modulus).__name__} {self.modulus!r}.")
        m = float(self.modulus)
        if not (math.isfinite(m) and m >= WEIBULL_MIN_MODULUS):
            raise InputError(f"`modulus` must be a finite number >= {WEIBULL_MIN_MODULUS} (below it the factors "
                             f"overflow or underflow float64); got {self.modulus!r}.")
        object.__setattr__(self, "modulus", m)
        if isinstance(self.seed, (bool, np.bool_)) or not isinstance(self.seed, numbers.Integral):
            raise TypeError(f"`seed` must be an integer (explicit, for reproducible thresholds); got "
                            f"{type(self.seed).__name__} {self.seed!r}.")
        if self.seed < 0:
            raise InputError(f"`seed` must be a non-negative integer; got {self.seed}.")

    def factors(self, m: int) -> np.ndarray:
        """(m,) factors of mean 1, the same for the same ``seed``."""
        if isinstance(m, (bool, np.bool_)) or not isinstance(m, numbers.Integral):
            raise TypeError(f"`m` must be a number of bonds (an integer >= 0); got {type(m).__name__} {m!r}.")
        if m < 0:
            raise InputError(f"`m` must be a number of bonds (an integer >= 0); got {m}.")
        rng = np.random.default_rng(int(self.seed))
        u = rng.random(m)
        return (-np.log1p(-u)) ** (1.0 / self.modulus) / math.gamma(1.0 + 1.0 / self.modulus)


_CRITERIA = (CriticalStretch, CriticalForce, TensileStrength)


def _check_criterion(name: str, c, allow_none: bool = False):
    if c is None and allow_none:
        return None
    if not isinstance(c, _CRITERIA):
        raise TypeError(f"`{name}` must be a CriticalStretch, CriticalForce or TensileStrength; got "
                        f"{type(c).__name__}.")
    return c


def _check_explicit(name: str, c) -> None:
    """An interface or grain-boundary value: one explicit threshold (no phase material to calibrate on)."""
    if not isinstance(c, (CriticalStretch, CriticalForce)):
        alternative = "a rule name" if name == "interface" else "None (the interface rule)"
        raise TypeError(f"`{name}` must be {alternative} or a CriticalStretch / CriticalForce with one value; "
                        f"got {type(c).__name__} {c!r}.")
    if not isinstance(c.values_scalar(), float):
        raise InputError(f"`{name}` must have one threshold (bonds between phases or grains have no common "
                         f"material frame for per-group values); got {c.values_scalar()!r}.")


@dataclass(frozen=True, slots=True)
class FailureCriteria:
    """Failure criteria of every bond of a model (module docstring).

    Parameters
    ----------
    phases : one criterion for every phase, or a sequence with exactly one per phase of the scene
        (grains of a polycrystal count as phases; None for a void phase, which has no bonds).
        :func:`bond_thresholds` refuses a sequence of another length.
    interface : bonds between two phases (``ParticleModel.kind == 1``): 'arithmetic' (default),
        'harmonic', 'weaker' (the smaller end threshold) or an explicit criterion.
    grain_boundary : criterion of grain-boundary bonds (``kind == 2``); None: the interface rule.
    disorder : optional :class:`Weibull` disorder applied to every threshold.

    An explicit ``grain_boundary`` or ``interface`` criterion on a model without bonds of that kind
    is not used: :func:`bond_thresholds` warns (``UserWarning``) rather than refuse, so that one set
    of criteria serves a sweep that includes single-grain or single-phase models.
    """

    phases: object
    interface: object = "arithmetic"
    grain_boundary: object = None
    disorder: Weibull | None = None

    def __post_init__(self) -> None:
        if isinstance(self.phases, (list, tuple)):
            if len(self.phases) == 0:
                raise InputError("`phases` must hold one criterion per phase; got an empty sequence.")
            ph = tuple(_check_criterion(f"phases[{i}]", c, allow_none=True) for i, c in enumerate(self.phases))
            if all(c is None for c in ph):
                raise InputError("`phases` must give a criterion for at least one phase; got only None.")
            object.__setattr__(self, "phases", ph)
        else:
            _check_criterion("phases", self.phases)
        if isinstance(self.interface, str):
            if self.interface not in INTERFACE_RULES:
                raise InputError(f"`interface` must be one of {', '.join(map(repr, INTERFACE_RULES))} or a criterion; "
                                 f"got {self.interface!r}.")
        else:
            _check_explicit("interface", self.interface)
        if self.grain_boundary is not None:
            _check_explicit("grain_boundary", self.grain_boundary)
        if self.disorder is not None and not isinstance(self.disorder, Weibull):
            raise TypeError(f"`disorder` must be None or a Weibull; got {type(self.disorder).__name__}.")
        measures = {c.measure for c in self._criteria()}
        if len(measures) > 1:
            raise InputError("all criteria must use one measure (all 'stretch' or all 'force'); got "
                             f"{sorted(measures)}.")

    def _criteria(self):
        out = list(self.phases) if isinstance(self.phases, tuple) else [self.phases]
        out += [c for c in (self.interface, self.grain_boundary) if not isinstance(c, str) and c is not None]
        return [c for c in out if c is not None]

    @property
    def measure(self) -> str:
        return self._criteria()[0].measure

    def phase_criterion(self, p: int):
        if isinstance(self.phases, tuple):
            if p >= len(self.phases):
                raise InputError(f"the model has phase {p} but `phases` gives criteria for {len(self.phases)} phases; "
                                 "give one per phase of the scene (or one criterion for all).")
            return self.phases[p]
        return self.phases


def check_fracture_lattice(k: np.ndarray, what: str = "the model") -> None:
    """Refuse bond breaking on a lattice with a negative spring (its bond measures are meaningless)."""
    k = np.asarray(k, float)
    if k.size and np.any(k < 0):
        raise InputError(
            f"{what} has negative spring parameters (min k = {k.min():.4g} N/m on {int(np.count_nonzero(k < 0))} "
            "bonds), "
            "so bond-breaking criteria are meaningless (a compressed negative spring stores less energy than an "
            "intact one). "
            "Use a lattice with positive springs for this material (e.g. 'bcc' instead of 'fcc' for cubic crystals "
            "with C11 < C12 + C44), or a material the lattice represents with positive springs."
        )


def _c(n: np.ndarray) -> np.ndarray:
    """Rows with n.eps.n = c . e_voigt (engineering shear)."""
    if n.shape[1] == 3:
        return np.stack([n[:, 0] ** 2, n[:, 1] ** 2, n[:, 2] ** 2,
                         n[:, 1] * n[:, 2], n[:, 0] * n[:, 2], n[:, 0] * n[:, 1]], 1)
    return np.stack([n[:, 0] ** 2, n[:, 1] ** 2, n[:, 0] * n[:, 1]], 1)


def _stress_voigt(n: np.ndarray) -> np.ndarray:
    """Voigt stress (no factor 2) of the dyad n (x) n."""
    c = _c(n[None, :])[0]
    return c  # (n1^2, n2^2, n3^2, n2 n3, n1 n3, n1 n2): stress Voigt of n (x) n


def perfect_lattice_measures(structure: Structure, k: np.ndarray, tau: np.ndarray, strain: np.ndarray,
                             spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-group bond strain and bond force ``(s_g, f_g)`` of a perfect lattice under an affine Voigt strain.

    ``k``, ``tau`` per group (lattice frame), ``spacing`` the cell edge; see the module docstring.
    """
    v = structure.vectors * spacing
    L = np.linalg.norm(v, axis=1)
    n = v / L[:, None]
    s = _c(n) @ np.asarray(strain, float)  # bond strain n.eps.n of every vector
    dl = 0.5 * L * s
    grp = structure.group
    tb = np.asarray(tau, float)[grp]
    S = np.zeros(structure.n_vcells)
    P = np.zeros(structure.n_vcells)
    np.add.at(S, structure.vcell, dl)
    np.add.at(P, structure.vcell, tb * dl)
    g = 2.0 * np.asarray(k, float)[grp] * dl + tb * S[structure.vcell] + P[structure.vcell]
    rep = structure.half
    return s[rep], 0.5 * g[rep]


def calibrate_threshold(strength: TensileStrength, material, structure: str, *, shells: int | None = None,
                        spacing: float = 1.0, plane: str = "strain", thickness: float = 1.0):
    """The :class:`CriticalStretch` / :class:`CriticalForce` that makes the perfect lattice fail at ``sigma_t``.

    Parameters
    ----------
    strength : the tensile strength, its direction (material frame) and measure.
    material : the phase's material (or a Voigt stiffness), as for ``lattice.calibrate``.
    structure, shells, spacing, plane, thickness : the lattice, as for ``lattice.calibrate``
        (``spacing`` and ``thickness`` matter for a critical force only).

    Raises
    ------
    InputError
        A lattice with negative springs, a direction of the wrong dimension, or a direction that
        puts no bond in tension.
    """
    if not isinstance(strength, TensileStrength):
        raise TypeError(f"`strength` must be a TensileStrength; got {type(strength).__name__}.")
    params = calibrate(material, structure, shells=shells, spacing=spacing, plane=plane, thickness=thickness)
    st = params.structure
    check_fracture_lattice(params.k, f"the {st.name} lattice with {st.n_shells} shell(s) calibrated to {material!r}")
    d = st.dim
    n = np.zeros(d)
    n[0] = 1.0
    if strength.direction is not None:
        n = np.asarray(strength.direction, float)
        if n.size != d:
            raise InputError(f"`direction` must have {d} components for the {d}D {st.name} lattice; got {n.size}.")
    sigma = strength.sigma_t * _stress_voigt(n)
    eps = np.linalg.solve(params.stiffness, sigma)
    s, f = perfect_lattice_measures(st, params.k, params.tau, eps, params.spacing)
    m = s if strength.measure == "stretch" else f
    r = np.ones(st.n_groups) if strength.ratios is None else _per_group("ratios", strength.ratios, st)
    q = np.where(m > 0, m / r, -np.inf)
    top = float(q.max())
    if not top > 0:
        raise InputError(f"a uniaxial stress along {n.tolist()} puts no bond of the {st.name} lattice in tension "
                         f"({strength.measure}); give another `direction`.")
    values = r * top
    if strength.calibrate == "peak":
        first, peak = _perfect_curve(params, n, values, strength.measure)
        values = values * (first / peak)
    if strength.measure == "stretch":
        return CriticalStretch(float(values[0]) if np.all(values == values[0]) else tuple(values))
    return CriticalForce(float(values[0]) if np.all(values == values[0]) else tuple(values))


def perfect_lattice_strength(criterion, material, structure: str, *, direction=None, shells: int | None = None,
                             spacing: float = 1.0, plane: str = "strain", thickness: float = 1.0) -> tuple:
    """``(first_break, peak)`` uniaxial stress [Pa] of the perfect lattice of ``material`` along ``direction``.

    ``criterion`` is a :class:`CriticalStretch` / :class:`CriticalForce` (its thresholds as given) or
    a :class:`TensileStrength` (calibrated by :func:`calibrate_threshold`); ``direction`` (material
    frame) defaults to the TensileStrength's direction, else the first axis. The perfect lattice is a
    Bravais lattice whose bonds break by whole direction groups (they tie), so every state of the run
    is affine: the event sequence of ``solvers.fracture`` reduces to the secant stiffness of the
    intact groups, without a solve (:func:`_perfect_curve`; tested against the fracture solver on a
    periodic block).
    """
    kw = dict(shells=shells, spacing=spacing, plane=plane, thickness=thickness)
    params = calibrate(material, structure, **kw)
    st = params.structure
    if isinstance(criterion, TensileStrength):
        if direction is None:
            direction = criterion.direction
        criterion = calibrate_threshold(criterion, material, structure, **kw)
    if not isinstance(criterion, (CriticalStretch, CriticalForce)):
        raise TypeError(f"`criterion` must be a CriticalStretch, CriticalForce or TensileStrength; got "
                        f"{type(criterion).__name__}.")
    n = np.eye(st.dim)[0] if direction is None else as_real_array(direction, "direction")
    if n.shape != (st.dim,) or not np.any(n):
        raise InputError(f"`direction` must be a nonzero {st.dim}-vector; got {direction!r}.")
    measure = "stretch" if isinstance(criterion, CriticalStretch) else "force"
    return _perfect_curve(params, n / np.linalg.norm(n), criterion.values(st), measure)


#: Bonds within this relative distance of the critical ratio break together (``FractureSettings.tie_tol``).
_TIE_TOL = 1e-6
#: Complete failure below this fraction of the peak (``FractureSettings.stop_ratio``).
_STOP_RATIO = 0.01


def _perfect_curve(params, n: np.ndarray, values: np.ndarray, measure: str) -> tuple[float, float]:
    """(first-break, peak) uniaxial stress along ``n`` of the perfect lattice of ``params`` with the
    per-group thresholds ``values``: the events of ``solvers.fracture`` on affine states."""
    from .energy import Evaluator, voigt_size
    from .one_lattice import perfect_lattice  # the model of the perfect lattice (build imports this module's users)
    from .state import BondState

    st = params.structure
    model = perfect_lattice(params, np.full(st.dim, 3, dtype=np.int64))
    t = values[model.group]
    length = np.linalg.norm(model.vectors, axis=1)
    N = _stress_voigt(n)
    intact = np.ones(model.n_bonds, dtype=bool)
    first, peak = None, 0.0
    while True:
        resp = _affine_response(Evaluator, BondState, voigt_size, model, intact, N, measure, length)
        if resp is None:
            return first, peak
        mu, s_hat = resp
        live = intact & (mu > 1e-9 * np.abs(mu[intact]).max())
        r = np.where(live, mu / t, 0.0)
        if not r.max() > 0:
            return first, peak
        lam = 1.0 / float(r.max())
        first = lam * s_hat if first is None else first
        peak = max(peak, lam * s_hat)
        over = r >= (1.0 - _TIE_TOL) * r.max()
        while over.any():  # the avalanche at the critical axial strain
            intact &= ~over
            resp = _affine_response(Evaluator, BondState, voigt_size, model, intact, N, measure, length)
            if resp is None or lam * resp[1] <= _STOP_RATIO * peak:
                return first, peak
            over = intact & (resp[0] > 0) & (lam * resp[0] >= (1.0 - _TIE_TOL) * t)


def _affine_response(Evaluator, BondState, voigt_size, model, intact, N, measure, length):
    """(bond measures, path stress) per unit axial strain of the uniaxial-stress path on the affine
    state of the intact bonds, or None when they cannot carry it (singular secant stiffness)."""
    ev = Evaluator(model, BondState(intact))
    nv = voigt_size(model.dim)
    dl = ev.half_elongations(np.zeros((nv, model.n_particles, model.dim)), np.eye(nv))
    g = ev.bond_gradient(dl)
    dl[:, ~intact] = 0.0
    g[:, ~intact] = 0.0
    X = dl @ g.T / model.volume
    C = 0.5 * (X + X.T)
    Q = np.linalg.svd(N[None, :])[2][1:]  # stresses orthogonal to n (x) n vanish
    M = np.vstack([N[None, :], Q @ C])
    sv = np.linalg.svd(M, compute_uv=False)
    if not sv.min() > 1e-12 * sv.max():
        return None
    rhs = np.zeros(nv)
    rhs[0] = 1.0
    e_hat = np.linalg.solve(M, rhs)  # unit axial strain n.e.n
    dl_p, g_p = e_hat @ dl, e_hat @ g
    return bond_measure(measure, dl_p, g_p, length), float(e_hat @ (C @ e_hat))


def _n_phases(model: ParticleModel) -> int:
    """Phases of the scene ``model`` was built from (grains of a polycrystal), voids and phases
    without particles included; ``phase.max() + 1`` for a model without a build report."""
    info = model.info
    present = int(model.phase.max()) + 1 if model.n_particles else 0
    for key in ("phase_fractions_discrete", "grain_particles"):  # one-lattice builds; grain builds
        if info.get(key) is not None and len(info[key]):
            return max(len(info[key]), present)
    return present


def _phase_materials(materials, n_ph: int):
    if materials is None:
        return None
    what = "`materials`"
    if hasattr(materials, "phases"):  # a scene
        what = f"the scene `materials` ({type(materials).__name__})"
        materials = [None if p is None else p.material for p in materials.phases]
    if isinstance(materials, (Material, str)) or not hasattr(materials, "__iter__"):
        raise TypeError(f"`materials` must be the scene or a sequence of one Material (or None) per phase; got "
                        f"{type(materials).__name__}.")
    mats = list(materials)
    for i, mt in enumerate(mats):
        if mt is not None and not isinstance(mt, Material):
            raise TypeError(f"`materials[{i}]` must be a Material or None; got {type(mt).__name__}.")
    if len(mats) != n_ph:
        raise InputError(f"{what} must give one material per phase of the model ({n_ph}); got {len(mats)}. Pass the "
                         "scene the model was built from.")
    return mats


def _check_counts(model: ParticleModel, criteria: FailureCriteria, n_ph: int) -> None:
    """Refuse per-phase criteria that do not match the model; warn about explicit criteria for bond
    kinds the model does not have (they are not used)."""
    if isinstance(criteria.phases, tuple) and len(criteria.phases) != n_ph:
        raise InputError(f"`phases` must give one criterion per phase of the model, which has {n_ph} phase(s) (grains "
                         f"of a polycrystal count as phases); got {len(criteria.phases)}. Give {n_ph}, or one "
                         "criterion for all.")
    kinds = np.bincount(model.kind, minlength=3) if model.n_bonds else np.zeros(3, int)
    unused = []
    if criteria.grain_boundary is not None and kinds[BOND_GRAIN_BOUNDARY] == 0:
        unused.append(("grain_boundary", "grain-boundary bonds"))
    uses_iface = kinds[BOND_INTERFACE] > 0 or (criteria.grain_boundary is None and kinds[BOND_GRAIN_BOUNDARY] > 0)
    if not isinstance(criteria.interface, str) and not uses_iface:
        unused.append(("interface", "interface bonds (nor grain-boundary bonds that follow the interface criterion)"))
    for name, what in unused:
        warnings.warn(f"the criterion `{name}` is set but not used: the {model.structure} model has no {what}. Drop "
                      "it, or check that this is the model you meant.", UserWarning, stacklevel=4)


def _group_table(model: ParticleModel, criteria: FailureCriteria, materials) -> np.ndarray:
    """(n_phases, n_groups) thresholds of bulk bonds, material-frame groups."""
    st = get_structure(model.structure, model.shells)
    n_ph = _n_phases(model)
    _check_counts(model, criteria, n_ph)
    mats = _phase_materials(materials, n_ph)
    table = np.full((n_ph, st.n_groups), np.nan)
    cache: dict = {}
    present = np.unique(model.phase)
    global_grains = model.info.get("gb_method") == "global lattice"
    for p in present:
        c = criteria.phase_criterion(int(p))
        if c is None:
            raise InputError(f"phase {int(p)} has particles but no failure criterion (`phases[{int(p)}]` is None).")
        if global_grains and isinstance(c, TensileStrength):
            table[p] = _global_grain_threshold(c, int(p), materials, model, st, cache)
        else:
            table[p] = _resolve(c, int(p), mats, model, st, cache)
    return table


def _global_grain_threshold(c: TensileStrength, g: int, scene, model: ParticleModel, st, cache) -> np.ndarray:
    """One threshold for every bond of grain ``g`` of a global-lattice polycrystal: the value at which
    the perfect lattice carrying the grain's rotated crystal (its direction springs, ``lattice.
    global_grains``) under ``sigma_t`` along the grain's crystal ``direction`` breaks its most loaded
    bond (the calibration of :func:`calibrate_threshold`, with the rotated crystal on the unrotated
    lattice)."""
    rotations = getattr(scene, "rotations", None)
    if rotations is None or not getattr(scene, "phases", None):
        raise InputError("a TensileStrength on a global-lattice polycrystal is calibrated per grain on the grain's "
                         "rotated crystal: pass the polycrystal scene as `materials`.")
    if c.ratios is not None:
        raise InputError(f"`ratios` of a TensileStrength refer to the crystal's own direction groups, which a "
                         f"global-lattice polycrystal does not have (its groups are the sample frame's); got {c!r}. "
                         "Drop `ratios`, or build with boundaries={'lattice': 'rotated'}.")
    R = np.asarray(rotations[g], float)
    material = scene.phases[g].material  # the grain's own crystal (several crystals: rve.polycrystal_from_labels)
    key = ("global", id(material), np.round(R, 12).tobytes(), c)
    if key not in cache:
        C = rotate_stiffness(material.stiffness_for(3, scene.plane), R)
        params = calibrate_directions(C, st.name, shells=st.n_shells, spacing=model.spacing, check_stability=False)
        n = np.eye(3)[0] if c.direction is None else np.asarray(c.direction, float)
        if n.size != 3:
            raise InputError(f"`direction` must have 3 components for a 3D polycrystal; got {n.size}.")
        eps = np.linalg.solve(C, c.sigma_t * _stress_voigt(R @ n))
        s, f = perfect_lattice_measures(st, params.k, params.tau, eps, model.spacing)
        m = s if c.measure == "stretch" else f
        top = float(np.max(np.where(m > 0, m, -np.inf)))
        if not top > 0:
            raise InputError(f"a uniaxial stress along the crystal direction {n.tolist()} puts no bond of grain {g} in "
                             "tension; give another `direction`.")
        values = np.full(st.n_groups, top)
        if c.calibrate == "peak":
            first, peak = _perfect_curve(params, R @ n, values, c.measure)
            values = values * (first / peak)
        cache[key] = values
    return cache[key]


def _resolve(c, p, mats, model, st, cache) -> np.ndarray:
    if not isinstance(c, TensileStrength):
        return c.values(st)
    if mats is None or p >= len(mats) or mats[p] is None:
        raise InputError(f"phase {p} has a TensileStrength, which is calibrated on the phase's material: pass "
                         "`materials` (the scene, or one Material per phase).")
    key = (id(mats[p]), c)
    if key not in cache:
        cal = calibrate_threshold(c, mats[p], model.structure, shells=model.shells, spacing=model.spacing,
                                  plane=model.plane, thickness=model.thickness)
        cache[key] = cal.values(st)
    return cache[key]


def _check_global_lattice(model: ParticleModel, criteria: FailureCriteria) -> None:
    """A global-lattice polycrystal (``lattice.global_grains``) has direction groups in the sample
    frame: one scalar threshold per criterion, or a TensileStrength calibrated per grain."""
    if model.info.get("gb_method") != "global lattice":
        return
    for c in criteria._criteria():
        if not isinstance(c, TensileStrength) and not np.isscalar(c.values_scalar()):
            raise InputError(
                "a global-lattice polycrystal (the default for a 3D cubic polycrystal on bcc or fcc) takes scalar "
                "CriticalStretch or CriticalForce thresholds, or a TensileStrength calibrated per grain (its direction "
                f"groups are the sample frame's, not the grains' crystal axes); got per-direction values {c!r}. Use "
                "one value, or build with boundaries={'lattice': 'rotated'} (one rotated lattice per grain)."
            )


def bond_thresholds(model: ParticleModel, criteria: FailureCriteria, materials=None) -> np.ndarray:
    """(m,) threshold of every bond, in the unit of ``criteria.measure`` (bond strain, or force [N]).

    Bulk bonds take their phase's value for their direction group (``model.end_groups``, material
    frame); interface bonds (``kind == 1``) the interface rule of the two ends' values; grain-boundary
    bonds (``kind == 2``) the grain-boundary criterion (else the interface rule). A
    :class:`TensileStrength` is calibrated on ``materials`` (a scene, or one Material per phase),
    and :class:`Weibull` disorder multiplies the result.

    Raises
    ------
    InputError
        Negative springs in the model, a phase without criterion, per-phase criteria or materials
        whose number differs from the model's phases, a TensileStrength without materials,
        per-group values of the wrong length.
    TypeError
        A model, criteria or materials of the wrong type.

    Warns
    -----
    UserWarning
        An explicit grain-boundary or interface criterion that no bond of the model uses.
    """
    if not isinstance(model, ParticleModel):
        raise TypeError(f"`model` must be a ParticleModel; got {type(model).__name__}.")
    if not isinstance(criteria, FailureCriteria):
        raise TypeError(f"`criteria` must be a FailureCriteria; got {type(criteria).__name__}.")
    check_fracture_lattice(model.k, f"the {model.structure} model")
    _check_global_lattice(model, criteria)
    table = _group_table(model, criteria, materials)
    pi, pj = model.phase[model.bonds[:, 0]], model.phase[model.bonds[:, 1]]
    ti = table[pi, model.end_groups[:, 0]]
    tj = table[pj, model.end_groups[:, 1]]
    t = ti.copy()
    def rule(rule_or_crit, sel):
        if isinstance(rule_or_crit, str):
            a, b = ti[sel], tj[sel]
            if rule_or_crit == "arithmetic":
                return 0.5 * (a + b)
            if rule_or_crit == "harmonic":
                return 2.0 * a * b / (a + b)
            return np.minimum(a, b)
        return np.full(int(np.count_nonzero(sel)), float(rule_or_crit.values_scalar()))

    for kind, spec in ((BOND_INTERFACE, criteria.interface),
                       (BOND_GRAIN_BOUNDARY, criteria.grain_boundary if criteria.grain_boundary is not None
                        else criteria.interface)):
        sel = model.kind == kind
        if np.any(sel):
            t[sel] = rule(spec, sel)
    if criteria.disorder is not None:
        t = t * criteria.disorder.factors(model.n_bonds)
    if not np.all(np.isfinite(t) & (t > 0)):
        raise InputError("some bond thresholds are not positive and finite; check the criteria of every phase.")
    t.setflags(write=False)
    return t


def bond_measure(measure: str, dl: np.ndarray, g: np.ndarray, length: np.ndarray) -> np.ndarray:
    """The tension measure of bonds with half elongations ``dl`` and gradients ``g`` (module docstring)."""
    if measure == "stretch":
        return 2.0 * dl / length
    return 0.5 * g

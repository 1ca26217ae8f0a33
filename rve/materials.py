"""Linear elastic materials of the phases of a scene.

Each material is a small frozen dataclass that validates itself and exposes its stiffness in its
own (crystal / material) frame as a Voigt matrix in Pa, order 11, 22, 33, 23, 13, 12 with
engineering shear (see ``rve.tensors``). Their one public home is the package level of ``rve``
(``rve.Isotropic`` etc.): the lattice calibration consumes them, but they live here, in the bottom
layer, because scenes and bounds need them too and ``rve`` imports nothing from the layers above it.

Examples
--------
>>> from rve import Isotropic, material
>>> Isotropic(E=70e9, nu=0.3, density=2700.0).bulk_modulus / 1e9  # doctest: +ELLIPSIS
58.33...
>>> material("Cu").zener_ratio  # copper of rve.library  # doctest: +ELLIPSIS
3.20...
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import tensors
from ._validation import as_real, as_real_array
from .errors import InputError

__all__ = ["Material", "Isotropic", "Cubic", "Orthotropic", "Anisotropic", "MaterialError", "as_material"]


class MaterialError(InputError):
    """A material's constants are not admissible."""


#: Largest admissible modulus or stiffness entry [Pa] (diamond is about 1e12 Pa): a larger value
#: is a units error, and products of moduli would overflow float64 in the bounds and calibration.
MAX_MODULUS = 1e30
#: Smallest admissible stiffness scale [Pa] (the largest entry of a material's stiffness): the
#: softest solids are about 1 Pa, so a smaller value is a units error; near the float64 underflow
#: products of moduli (energies, norms, bounds) and their compliance leave float64 as well.
MIN_MODULUS = 1.0 / MAX_MODULUS


def _check_real(name: str, value) -> float:
    return as_real(value, name, MaterialError, largest=MAX_MODULUS)


def _check_modulus(name: str, value: float) -> None:
    if abs(value) > MAX_MODULUS:
        raise MaterialError(
            f"`{name}` must be at most {MAX_MODULUS:.0e} Pa in magnitude; got {value:.4g}. Give moduli in Pa."
        )


def _check_pd(C: np.ndarray, what: str) -> None:
    if not np.all(np.isfinite(C)):
        raise MaterialError(
            f"{what}: the stiffness matrix is not finite (a modulus too small or too large for float64); "
            "give moduli in Pa."
        )
    w = np.linalg.eigvalsh(C)
    if w.min() <= 1e-12 * np.abs(w).max():
        raise MaterialError(
            f"{what}: the stiffness matrix must be positive definite; its smallest eigenvalue is "
            f"{w.min():.4g} Pa (largest {w.max():.4g} Pa). Check units (Pa) and signs; a material "
            "with a non-positive-definite stiffness is unstable and has no equilibrium."
        )
    _check_compliance(C, what)


def _check_compliance(C: np.ndarray, what: str) -> None:
    """The stiffness scale must be at least ``MIN_MODULUS`` and the compliance finite (moduli near
    the float64 underflow, 1e-308, have none)."""
    scale = float(np.abs(C).max())
    if scale < MIN_MODULUS:
        raise MaterialError(
            f"{what}: the stiffness must reach at least {MIN_MODULUS:.0e} Pa; its largest entry is {scale:.4g} Pa. "
            "That is a units error (the softest solids are about 1 Pa); toward 1e-154 Pa products of moduli "
            "underflow float64 (calibration, energies, norms) and toward 1e-308 Pa the compliance overflows. "
            "Give moduli in Pa (70 GPa is 70e9)."
        )
    with np.errstate(all="ignore"):
        S = np.linalg.inv(C)
    if not np.all(np.isfinite(S)):
        raise MaterialError(f"{what}: the compliance (inverse stiffness) is not finite; a modulus is too small for "
                            "float64 (give moduli in Pa).")


def _check_density(material) -> None:
    """Validate and store ``material.density`` [kg/m^3]: positive and finite, or None."""
    rho = material.density
    if rho is None:
        return
    if isinstance(rho, bool) or not isinstance(rho, (int, float, np.integer, np.floating)):
        raise TypeError(f"`density` must be a real number in kg/m^3 or None; got {type(rho).__name__} {rho!r}.")
    rho = float(rho)
    if not (np.isfinite(rho) and rho > 0.0):
        raise MaterialError(f"`density` must be finite and > 0 kg/m^3 (or None); got {rho}.")
    object.__setattr__(material, "density", rho)


class Material:
    """Common interface: ``stiffness`` (Voigt, Pa), ``dim``, ``symmetry``, ``stiffness_2d(plane)``.

    Every material also carries an optional mass ``density`` [kg/m^3] (keyword only; None when
    unknown), which statics ignore and explicit dynamics use for the particle masses.
    """

    symmetry: str = "anisotropic"
    dim: int = 3
    density: float | None = None

    @property
    def stiffness(self) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def stiffness_2d(self, plane: str = "strain") -> np.ndarray:
        """(3, 3) in-plane stiffness under plane strain or plane stress (x1-x2 plane)."""
        if self.dim == 2:
            return self.stiffness
        return tensors.plane_stiffness(self.stiffness, plane)

    def stiffness_for(self, dim: int, plane: str = "strain") -> np.ndarray:
        """Stiffness for a ``dim``-dimensional scene (3: 6x6; 2: in-plane 3x3)."""
        if dim == 3:
            if self.dim != 3:
                raise MaterialError(
                    f"{self!r} is a 2D (3x3) material and cannot be used in a 3D scene; "
                    "give a (6, 6) stiffness or an Isotropic/Cubic/Orthotropic material."
                )
            return self.stiffness
        if dim == 2:
            return self.stiffness_2d(plane)
        raise ValueError(f"`dim` must be 2 or 3; got {dim!r}.")

    @property
    def compliance(self) -> np.ndarray:
        return np.linalg.inv(self.stiffness)

    @property
    def bulk_modulus(self) -> float:
        """Voigt-average bulk modulus (exact for isotropic and cubic symmetry), Pa."""
        return tensors.bulk_shear_from_stiffness(self.stiffness)[0]


@dataclass(frozen=True, slots=True)
class Isotropic(Material):
    """Isotropic solid from Young's modulus ``E`` [Pa] and Poisson's ratio ``nu`` (-1 < nu < 0.5)."""

    E: float
    nu: float
    density: float | None = field(default=None, kw_only=True)
    symmetry: str = field(default="isotropic", init=False, repr=False)
    dim: int = field(default=3, init=False, repr=False)

    def __post_init__(self) -> None:
        _check_density(self)
        E = _check_real("E", self.E)
        nu = _check_real("nu", self.nu)
        if E <= 0:
            raise MaterialError(f"`E` must be > 0 Pa; got {E}.")
        _check_modulus("E", E)
        if not (-1.0 < nu < 0.5):
            raise MaterialError(
                f"`nu` must satisfy -1 < nu < 0.5 for a stable isotropic solid; got {nu}. "
                "nu = 0.5 is the incompressible limit, which has no finite bulk modulus: "
                "use e.g. nu = 0.4999."
            )
        object.__setattr__(self, "E", E)
        object.__setattr__(self, "nu", nu)
        _check_compliance(self.stiffness, f"Isotropic(`E`={E:.4g}, `nu`={nu:.4g})")

    @property
    def stiffness(self) -> np.ndarray:
        return tensors.isotropic_stiffness(self.E, self.nu)

    @property
    def K(self) -> float:
        return tensors.bulk_shear_from_young_poisson(self.E, self.nu)[0]

    @property
    def G(self) -> float:
        return tensors.bulk_shear_from_young_poisson(self.E, self.nu)[1]

    @classmethod
    def from_bulk_shear(cls, K: float, G: float) -> Isotropic:
        """Construct from bulk modulus ``K`` and shear modulus ``G`` [Pa]."""
        E, nu = tensors.young_poisson_from_bulk_shear(float(K), float(G))
        return cls(E=E, nu=nu)


@dataclass(frozen=True, slots=True)
class Cubic(Material):
    """Cubic crystal from ``C11``, ``C12``, ``C44`` [Pa] in the crystal frame.

    Stability (Born): C11 > |C12|, C11 + 2 C12 > 0, C44 > 0.
    """

    C11: float
    C12: float
    C44: float
    density: float | None = field(default=None, kw_only=True)
    symmetry: str = field(default="cubic", init=False, repr=False)
    dim: int = field(default=3, init=False, repr=False)

    def __post_init__(self) -> None:
        _check_density(self)
        c11, c12, c44 = (_check_real(n, getattr(self, n)) for n in ("C11", "C12", "C44"))
        for n, v in zip(("C11", "C12", "C44"), (c11, c12, c44)):
            _check_modulus(n, v)
        problems = []
        if c11 - c12 <= 0:
            problems.append(f"C11 - C12 = {c11 - c12:.4g} must be > 0")
        if c11 + 2 * c12 <= 0:
            problems.append(f"C11 + 2 C12 = {c11 + 2 * c12:.4g} must be > 0")
        if c44 <= 0:
            problems.append(f"C44 = {c44:.4g} must be > 0")
        if problems:
            raise MaterialError(
                "Cubic constants violate the Born stability conditions: " + "; ".join(problems) + "."
            )
        for n, v in zip(("C11", "C12", "C44"), (c11, c12, c44)):
            object.__setattr__(self, n, v)
        _check_compliance(self.stiffness, f"Cubic(`C11`={c11:.4g}, `C12`={c12:.4g}, `C44`={c44:.4g})")

    @property
    def stiffness(self) -> np.ndarray:
        C = np.zeros((6, 6))
        C[:3, :3] = self.C12
        C[[0, 1, 2], [0, 1, 2]] = self.C11
        C[[3, 4, 5], [3, 4, 5]] = self.C44
        return C

    @property
    def zener_ratio(self) -> float:
        """Anisotropy ratio A = 2 C44 / (C11 - C12) (1 for an isotropic crystal)."""
        return 2.0 * self.C44 / (self.C11 - self.C12)


@dataclass(frozen=True, slots=True)
class Orthotropic(Material):
    """Orthotropic solid from nine engineering constants in its principal frame.

    ``nu_ij`` is the contraction along j under uniaxial stress along i (``S_ij = -nu_ij / E_i``).
    Moduli in Pa.
    """

    E1: float
    E2: float
    E3: float
    nu12: float
    nu13: float
    nu23: float
    G12: float
    G13: float
    G23: float
    density: float | None = field(default=None, kw_only=True)
    symmetry: str = field(default="orthotropic", init=False, repr=False)
    dim: int = field(default=3, init=False, repr=False)

    def __post_init__(self) -> None:
        _check_density(self)
        names = ("E1", "E2", "E3", "nu12", "nu13", "nu23", "G12", "G13", "G23")
        vals = {n: _check_real(n, getattr(self, n)) for n in names}
        for n in ("E1", "E2", "E3", "G12", "G13", "G23"):
            if vals[n] <= 0:
                raise MaterialError(f"`{n}` must be > 0 Pa; got {vals[n]}.")
            _check_modulus(n, vals[n])
        for n, v in vals.items():
            object.__setattr__(self, n, v)
        what = "Orthotropic(" + ", ".join(f"{n}={v:.4g}" for n, v in vals.items()) + ")"
        S = self._compliance()
        if not np.all(np.isfinite(S)):
            raise MaterialError(f"{what}: the compliance is not finite (a modulus too small for float64).")
        _check_pd(np.linalg.inv(S), what)

    def _compliance(self) -> np.ndarray:
        S = np.zeros((6, 6))
        S[0, 0], S[1, 1], S[2, 2] = 1 / self.E1, 1 / self.E2, 1 / self.E3
        S[0, 1] = S[1, 0] = -self.nu12 / self.E1
        S[0, 2] = S[2, 0] = -self.nu13 / self.E1
        S[1, 2] = S[2, 1] = -self.nu23 / self.E2
        S[3, 3], S[4, 4], S[5, 5] = 1 / self.G23, 1 / self.G13, 1 / self.G12
        return S

    @property
    def stiffness(self) -> np.ndarray:
        C = np.linalg.inv(self._compliance())
        return 0.5 * (C + C.T)


@dataclass(frozen=True, slots=True, eq=False)
class Anisotropic(Material):
    """General anisotropic solid from a Voigt stiffness ``C`` [Pa]: (6, 6) in 3D, (3, 3) in 2D.

    A (3, 3) matrix is an in-plane stiffness (order 11, 22, 12) already reduced to plane strain or
    plane stress by the user.
    """

    C: np.ndarray
    density: float | None = field(default=None, kw_only=True)
    symmetry: str = field(default="anisotropic", init=False, repr=False)
    dim: int = field(default=3, init=False, repr=False)

    def __post_init__(self) -> None:
        _check_density(self)
        C = as_real_array(self.C, "C", finite=False)
        if C.shape not in ((6, 6), (3, 3)):
            hint = " Use `rve.tensors.voigt_from_tensor()` for full-index input." if C.ndim == 4 else ""
            raise MaterialError(f"`C` must be a (6, 6) or (3, 3) Voigt matrix; got shape {C.shape}.{hint}")
        if not np.all(np.isfinite(C)):
            raise MaterialError("`C` must contain only finite numbers.")
        _check_modulus("C", float(np.abs(C).max()))
        asym = np.abs(C - C.T).max()
        if asym > 1e-10 * np.abs(C).max():
            raise MaterialError(
                f"`C` must be symmetric (major symmetry); max |C - C.T| = {asym:.4g} Pa."
            )
        C = 0.5 * (C + C.T)
        _check_pd(C, "Anisotropic `C`")
        C.setflags(write=False)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "dim", 3 if C.shape == (6, 6) else 2)

    @property
    def stiffness(self) -> np.ndarray:
        return self.C.copy()

    def stiffness_2d(self, plane: str = "strain") -> np.ndarray:
        if self.dim == 2:
            return self.C.copy()
        return tensors.plane_stiffness(self.C, plane)

    def __eq__(self, other) -> bool:
        return isinstance(other, Anisotropic) and np.array_equal(self.C, other.C) and self.density == other.density

    def __hash__(self) -> int:
        return hash((self.C.tobytes(), self.density))


def as_material(value, name: str = "material") -> Material | None:
    """Accept a Material, ``None`` (void), or a Voigt array (-> ``Anisotropic``)."""
    if value is None or isinstance(value, Material):
        return value
    if isinstance(value, (np.ndarray, list, tuple)):
        try:
            return Anisotropic(value)
        except MaterialError as exc:
            raise MaterialError(f"`{name}` as a Voigt matrix: {exc}") from None
        except TypeError as exc:
            raise TypeError(f"`{name}` as a Voigt matrix: {exc}") from None
    raise TypeError(
        f"`{name}` must be a material (Isotropic, Cubic, Orthotropic, Anisotropic), a Voigt "
        f"matrix, or None for a void; got {type(value).__name__}."
    )

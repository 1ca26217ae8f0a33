"""Closed-form bounds and estimates of effective elastic moduli.

Pure functions on numpy arrays that give the reference values a lattice homogenisation is judged
against: Voigt / Reuss / Hill averages (phases and polycrystals), Hashin-Shtrikman bounds in
Walpole's multiphase form (isotropic phases, random cubic polycrystals), the Hershey-Kroner
self-consistent estimate of cubic polycrystals, the exact stiffness of a periodic laminate, and the
dilute, Mori-Tanaka and self-consistent estimates of spherical (3D) or circular-fibre (2D)
inclusion composites.

Conventions follow ``rve.tensors``: Voigt order 11, 22, 33, 23, 13, 12 (2D: 11, 22, 12) with
engineering shear, moduli in Pa (every formula is homogeneous of degree one in the moduli, so any
consistent unit works).

Isotropic moduli in 2D
----------------------
A 2D (in-plane) isotropic stiffness is described by the area bulk modulus ``K2`` and the in-plane
shear modulus ``G2``,

    sigma = K2 tr(eps) I + 2 G2 dev(eps),    C11 = C22 = K2 + G2,  C12 = K2 - G2,  C66 = G2,

so that an equibiaxial strain ``eps11 = eps22 = e`` gives ``sigma11 = sigma22 = 2 K2 e``. For a 3D
isotropic solid (E, nu) in plane strain ``K2 = E / (2 (1 + nu)(1 - 2 nu)) = K + G/3``; in plane
stress ``K2 = E / (2 (1 - nu))``; in both ``G2 = G``. This is the same ``K`` as the energy of
Chen (2015), eq. (3.3.7), and as ``Material.bulk_modulus`` for a (3, 3) stiffness. Every 2D formula
below is written in (K2, G2) only, so it holds for plane strain and plane stress alike.

Hashin-Shtrikman-type formulas
------------------------------
All isotropic inclusion formulas here share Hill's constraint moduli of an isotropic reference
medium (K0, G0) for a spherical (3D) or circular (2D) inclusion, the bulk and shear parts of
``L* = C0 (S^-1 - I)`` with ``S`` the Eshelby tensor:

    3D:  K*(G0) = 4 G0 / 3,   zeta(K0, G0) = G0 (9 K0 + 8 G0) / (6 (K0 + 2 G0))
    2D:  K*(G0) = G0,         zeta(K0, G0) = K0 G0 / (K0 + 2 G0)

(2D: the Eshelby tensor of a circle has bulk part ``K0 / (K0 + G0)`` and shear part
``(K0 + 2 G0) / (2 (K0 + G0))``; with plane-strain ``K0 = G0 / (1 - 2 nu)`` these are the familiar
``1 / (2 (1 - nu))`` and ``(3 - 4 nu) / (4 (1 - nu))``.) The dilute strain concentration of phase r
in the reference is ``(K0 + K*) / (K_r + K*)`` for the bulk part and ``(G0 + zeta) / (G_r + zeta)``
for the shear part, and the Hashin-Shtrikman-Walpole functional is

    K_HS(G0)     = [ sum_r f_r / (K_r + K*(G0)) ]^-1 - K*(G0)
    G_HS(K0, G0) = [ sum_r f_r / (G_r + zeta(K0, G0)) ]^-1 - zeta(K0, G0).

References
----------
Hill, R. (1952). The elastic behaviour of a crystalline aggregate. Proc. Phys. Soc. A 65, 349.
Hashin, Z., Shtrikman, S. (1962). A variational approach to the theory of the elastic behaviour of
polycrystals. J. Mech. Phys. Solids 10, 343-352.
Hashin, Z., Shtrikman, S. (1963). A variational approach to the theory of the elastic behaviour of
multiphase materials. J. Mech. Phys. Solids 11, 127-140.
Walpole, L. J. (1966). On bounds for the overall elastic moduli of inhomogeneous systems I.
J. Mech. Phys. Solids 14, 151-162.
Hashin, Z. (1965). On elastic behaviour of fibre reinforced materials of arbitrary transverse
phase geometry. J. Mech. Phys. Solids 13, 119-134 (the 2D / transverse bounds).
Kroner, E. (1958). Berechnung der elastischen Konstanten des Vielkristalls aus den Konstanten des
Einkristalls. Z. Phys. 151, 504-518.
Mori, T., Tanaka, K. (1973). Acta Metall. 21, 571-574; Benveniste, Y. (1987). Mech. Mater. 6,
147-157 (the Mori-Tanaka estimate as used here).
Chen, H. (2015). Lattice particle method (dissertation), sections 3.3 and 4.5.

Modules
-------
One private module per family, all names re-exported here:
``_common`` (input checks, constraint moduli, ``stiffness_from_bulk_shear``, the isotropic
projections), ``_bounds`` (Voigt / Reuss / Hill, Hashin-Shtrikman of isotropic phases),
``_polycrystal`` (cubic polycrystal HS bounds and self-consistent estimate), ``_inclusions``
(dilute, Mori-Tanaka and self-consistent spheres), ``_laminate`` (exact laminate) and
``_mori_tanaka`` (Eshelby tensors of spheroids and ellipsoids, Mori-Tanaka of aligned, oriented
or random ellipsoids, Hashin-Shtrikman-Willis bounds of spheroidal statistics).

Examples
--------
>>> from rve.estimates import hashin_shtrikman_cubic_polycrystal
>>> from rve import material
>>> cu = material("Cu")
>>> hs = hashin_shtrikman_cubic_polycrystal(cu.C11, cu.C12, cu.C44)
>>> round(hs["G_hs_lower"] / 1e9, 2), round(hs["G_hs_upper"] / 1e9, 2)
(45.96, 49.45)
"""

from __future__ import annotations

from ._bounds import hashin_shtrikman_isotropic, polycrystal_voigt_reuss_hill, voigt_reuss_hill
from ._common import SelfConsistentError, isotropic_moduli_reuss, stiffness_from_bulk_shear
from ._inclusions import dilute_spheres, mori_tanaka_spheres, self_consistent_spheres
from ._laminate import laminate_exact
from ._mori_tanaka import (
    EstimateError,
    anisotropy_index,
    eshelby_ellipsoid,
    eshelby_spheroid,
    hashin_shtrikman_spheroids,
    mori_tanaka,
    transversely_isotropic_constants,
)
from ._polycrystal import hashin_shtrikman_cubic_polycrystal, self_consistent_cubic_polycrystal

__all__ = [
    "SelfConsistentError",
    "stiffness_from_bulk_shear",
    "isotropic_moduli_reuss",
    "voigt_reuss_hill",
    "polycrystal_voigt_reuss_hill",
    "hashin_shtrikman_isotropic",
    "hashin_shtrikman_cubic_polycrystal",
    "self_consistent_cubic_polycrystal",
    "laminate_exact",
    "dilute_spheres",
    "mori_tanaka_spheres",
    "self_consistent_spheres",
    "EstimateError",
    "eshelby_spheroid",
    "eshelby_ellipsoid",
    "mori_tanaka",
    "hashin_shtrikman_spheroids",
    "transversely_isotropic_constants",
    "anisotropy_index",
]

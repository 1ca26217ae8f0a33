"""Named materials: the constants that examples, tests, studies and benchmarks share, with sources.

``material(name)`` returns the material (SI units: Pa, kg/m^3); ``MATERIALS`` maps every name to
it and ``SOURCES`` to where its constants come from (densities in kg/m^3)::

    name                  kind          constants [GPa]                                    density
    Cu                    Cubic         C11 168.4, C12 121.4, C44 75.4                     8960
    Al                    Cubic         C11 108.2, C12 61.3, C44 28.5                      2700
    Fe                    Cubic         C11 231.4, C12 134.7, C44 116.4                    7874
    W                     Cubic         C11 522.4, C12 204.4, C44 160.6                    19300
    Zener8                Cubic         C11 100, C12 80, C44 80 (Zener ratio 8)            None
    Al_2D                 Anisotropic   (3, 3): C11 = C22 108.24, C12 62.16, C66 28.41     2700
    composite_matrix      Isotropic     E 70, nu 0.3                                       None
    composite_particle    Isotropic     E 450, nu 0.17                                     None
    carbon_epoxy_ply      Orthotropic   E1 140, E2 = E3 10, G12 = G13 5, G23 3.4,          None
                                        nu12 = nu13 0.3, nu23 0.45

The cubic metals are the crystals of Chen (2015), Table 3.5.3 (Al, Cu, Fe from Lubarda 1997,
W from Bolef & De Klerk 1962), which lists slightly different, rounded values (Al 108 / 62 /
28.3, Cu 169 / 122 / 75.3, Fe 230 / 135 / 117, W 521 / 202 / 160.4 GPa). The values here are the
room-temperature single-crystal constants the project has used since its first polycrystal
study (attributed there to the Simmons & Wang 1971 tables), so every stored result stays valid.
Densities are room-temperature handbook values (CRC Handbook
of Chemistry and Physics); the dissertation uses 2700 kg/m^3 for aluminium (Table 2.2.2). A
density is None where the source gives none: explicit dynamics then needs one set explicitly,
e.g. ``dataclasses.replace(material("composite_matrix"), density=2700.0)``.

Examples
--------
>>> from rve import material
>>> cu = material("Cu")
>>> round(cu.zener_ratio, 3), cu.density
(3.209, 8960.0)
>>> material("composite_particle").E / 1e9
450.0
"""

from __future__ import annotations

from types import MappingProxyType

import numpy as np

from .errors import InputError
from .materials import Anisotropic, Cubic, Isotropic, Material, Orthotropic

__all__ = ["MATERIALS", "SOURCES", "material"]

_SIMMONS_WANG = (
    "room-temperature single-crystal constants as tabulated by Simmons, G., Wang, H. (1971), Single "
    "Crystal Elastic Constants and Calculated Aggregate Properties, MIT Press; Chen (2015) Table 3.5.3 "
    "lists {rounded} GPa"
)
_CRC = "density: CRC Handbook of Chemistry and Physics (room temperature)"

MATERIALS: MappingProxyType = MappingProxyType({
    "Cu": Cubic(C11=168.4e9, C12=121.4e9, C44=75.4e9, density=8960.0),
    "Al": Cubic(C11=108.2e9, C12=61.3e9, C44=28.5e9, density=2700.0),
    "Fe": Cubic(C11=231.4e9, C12=134.7e9, C44=116.4e9, density=7874.0),
    "W": Cubic(C11=522.4e9, C12=204.4e9, C44=160.6e9, density=19300.0),
    "Zener8": Cubic(C11=100e9, C12=80e9, C44=80e9),
    "Al_2D": Anisotropic(np.array([[108.24, 62.16, 0.0], [62.16, 108.24, 0.0], [0.0, 0.0, 28.41]]) * 1e9,
                         density=2700.0),
    "composite_matrix": Isotropic(E=70e9, nu=0.3),
    "composite_particle": Isotropic(E=450e9, nu=0.17),
    "carbon_epoxy_ply": Orthotropic(E1=140e9, E2=10e9, E3=10e9, nu12=0.3, nu13=0.3, nu23=0.45,
                                    G12=5e9, G13=5e9, G23=3.4e9),
})

SOURCES: MappingProxyType = MappingProxyType({
    "Cu": _SIMMONS_WANG.format(rounded="169 / 122 / 75.3") + "; " + _CRC,
    "Al": _SIMMONS_WANG.format(rounded="108 / 62 / 28.3") + "; " + _CRC + " (and Chen 2015, Table 2.2.2)",
    "Fe": _SIMMONS_WANG.format(rounded="230 / 135 / 117") + "; " + _CRC,
    "W": _SIMMONS_WANG.format(rounded="521 / 202 / 160.4") + "; " + _CRC,
    "Zener8": "synthetic test crystal of strong anisotropy, Zener ratio 2 C44 / (C11 - C12) = 8 (no density)",
    "Al_2D": "Chen (2015), eq. 3.3.14: in-plane (hexagonal lattice) aluminium stiffness, square symmetric; "
             "density of aluminium as in Table 2.2.2",
    "composite_matrix": "Chen (2015), Table 4.5.1: matrix of the bi-phase particulate composite (no density given)",
    "composite_particle": "Chen (2015), Table 4.5.1: particles of the bi-phase composite (no density given)",
    "carbon_epoxy_ply": "generic unidirectional carbon-epoxy ply used in the tests, README and benchmarks, close "
                        "to Chen (2015) Table 3.2.2 (E1 144, E2 = E3 9.7, G12 = G13 4.5, G23 3.4 GPa, "
                        "nu12 = nu13 0.35, nu23 0.43); no density",
})


def material(name: str) -> Material:
    """The named material of the library (module table; SI units).

    Parameters
    ----------
    name : str
        One of ``MATERIALS`` (case sensitive): 'Cu', 'Al', 'Fe', 'W', 'Zener8', 'Al_2D',
        'composite_matrix', 'composite_particle', 'carbon_epoxy_ply'.

    Returns
    -------
    Material
        The (immutable) library instance; ``SOURCES[name]`` says where its constants come from.

    Raises
    ------
    TypeError
        If ``name`` is not a string.
    rve.errors.InputError
        (a ValueError) for an unknown name; the message lists the known ones.
    """
    if not isinstance(name, str):
        raise TypeError(f"`name` must be a string; got {type(name).__name__} {name!r}.")
    try:
        return MATERIALS[name]
    except KeyError:
        known = ", ".join(repr(k) for k in MATERIALS)
        raise InputError(f"`name` must be one of {known}; got {name!r}. Define other materials with "
                         "rve.Isotropic, Cubic, Orthotropic or Anisotropic.") from None

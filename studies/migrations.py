"""Case-key migrations: how the parameters of a case become what its key hashes.

A case key (``studies.spec``) is the SHA-256 of the case's parameters: the resolved scene, every
field of the lattice and solver options, the computations and the code version. Options and
behaviours added after the first stores were written would change the keys of every stored case,
or (worse) keep the keys of cases whose results changed. Each such change is one entry of
:data:`MIGRATIONS`: a version, what changed, and a pure function from the parameters in the form
before the change to the form after it. :func:`migrate` applies every entry in version order, so
the keys of stores written before an entry stay valid exactly where the results did not change.

The parameters are a dict ``{"scene": {...}, "lattice": {...}, "solve": {...}, "compute": [...]}``
(``lattice`` and ``solve`` with every field, defaults filled in); a section that is absent is
left alone (``LatticeOptions.canonical`` migrates its section by itself).

Adding an option with a default that keeps results unchanged: an entry that drops the option at
that default. Changing results of existing parameters: an entry that marks the affected cases
(an extra key), so their old results are not reused.

Stored results
--------------
A computation that changes its columns bumps its version (part of the case key, so a study run
again recomputes its cases) and adds an entry to :data:`RESULT_MIGRATIONS`: a stored record of an
earlier version is brought into the current columns when a store is read (:func:`migrate_record`,
used by ``studies.store.Store.load``), so old stores still load and report with the current
names. Version 2 of ``C``, ``KG``, ``bounds``, ``estimates`` and ``strength`` moved the columns
from GPa and MPa to SI (``K_GPa`` -> ``K_Pa``, ``strength_MPa`` -> ``strength_Pa``, ...).
"""

from __future__ import annotations

import copy
import json
import re
from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["Migration", "MIGRATIONS", "migrate", "ResultMigration", "RESULT_MIGRATIONS", "migrate_record"]


@dataclass(frozen=True, slots=True)
class Migration:
    """One change of the case-key form: ``apply(params) -> params`` (pure; gets a copy)."""

    version: int
    description: str
    apply: Callable[[dict], dict]


def _boundaries(params: dict) -> dict | None:
    lat = params.get("lattice")
    return None if lat is None else lat.get("boundaries")


def _drop_later_boundary_fields(params: dict) -> dict:
    gb = _boundaries(params)
    if gb is not None and gb.get("lattice") == "rotated":
        del gb["lattice"]
    return params


def _mark_boundary_lines(params: dict) -> dict:
    gb = _boundaries(params)
    if gb is not None and gb.get("lattice") == "global":
        gb["boundary_lines"] = 1
    return params


def _drop_default_boundary_correction(params: dict) -> dict:
    solve = params.get("solve")
    if solve is not None and solve.get("boundary_correction") is True:
        del solve["boundary_correction"]
    return params


def _mark_default_grain_lattice(params: dict) -> dict:
    scene, lat = params.get("scene"), params.get("lattice")
    if scene is None or lat is None or scene.get("scene", {}).get("type") != "polycrystal":
        return params
    gb = lat.get("boundaries")
    if gb is None or gb.get("lattice") == "auto":
        lat["grain_lattice"] = "auto"
    return params


#: The migrations, in the order they apply (strictly increasing ``version``).
MIGRATIONS: tuple[Migration, ...] = (
    Migration(1, "[lattice.boundaries] `lattice` was added with 'rotated' the behaviour before it: left out at "
                 "'rotated'", _drop_later_boundary_fields),
    Migration(2, "homogenize adds the boundary-line energy of global-lattice models: their cases get "
                 "`boundary_lines = 1`, so results stored without it are not reused", _mark_boundary_lines),
    Migration(3, "[solve] `boundary_correction` was added (on: only global-lattice results change, marked by "
                 "entry 2): left out when on", _drop_default_boundary_correction),
    Migration(4, "the default lattice of a 3D cubic polycrystal became the global one: polycrystal cases with the "
                 "default (`lattice` 'auto' or no [lattice.boundaries]) get `grain_lattice = 'auto'`",
              _mark_default_grain_lattice),
)


def migrate(params: dict, migrations: tuple[Migration, ...] = MIGRATIONS) -> dict:
    """``params`` in the current case-key form: every migration applied in version order (a copy)."""
    out = copy.deepcopy(params)
    last = None
    for m in migrations:
        if last is not None and m.version <= last:
            raise ValueError(f"migrations must have increasing versions; got {m.version} after {last}.")
        out = m.apply(out)
        last = m.version
    return out


# ------------------------------------------------------------------------------------------------
# stored results


@dataclass(frozen=True, slots=True)
class ResultMigration:
    """Records of ``computation`` stored before its ``version``: ``apply(record) -> record`` (pure)."""

    computation: str
    version: int
    description: str
    apply: Callable[[dict], dict]


#: Columns of the homogenization computations (C, KG, bounds, estimates) that were stored in GPa.
_MODULUS_GPA = re.compile(r"^[KGEC]\w*_GPa$")


def _scaled(value, factor: float):
    if value is None or isinstance(value, (bool, str)):
        return value
    return value * factor


def _moduli_to_pa(rec: dict) -> dict:
    return {(k[:-4] + "_Pa" if _MODULUS_GPA.match(k) else k): (_scaled(v, 1e9) if _MODULUS_GPA.match(k) else v)
            for k, v in rec.items()}


#: Strength columns before version 2 of the computation: (SI name, factor).
_STRENGTH_V1 = {"strength_MPa": ("strength_Pa", 1e6), "first_break_MPa": ("first_break_Pa", 1e6),
                "E_path_GPa": ("initial_stiffness_Pa", 1e9), "dissipated_J_m3": ("dissipated_energy_J_m3", 1.0),
                "curve_stress_MPa": ("curve_stress_Pa", 1e6)}


def _strength_to_si(rec: dict) -> dict:
    return {_STRENGTH_V1.get(k, (k,))[0]: (_scaled(v, _STRENGTH_V1[k][1]) if k in _STRENGTH_V1 else v)
            for k, v in rec.items()}


_SI = "columns in SI (units in the names) instead of GPa"
RESULT_MIGRATIONS: tuple[ResultMigration, ...] = (
    # strength first: its E_path_GPa is not a modulus column of the homogenizations
    ResultMigration("strength", 2, "FractureResult.to_record names in SI: strength_Pa, first_break_Pa, "
                    "initial_stiffness_Pa (was E_path_GPa), dissipated_energy_J_m3 (was dissipated_J_m3), "
                    "curve_stress_Pa", _strength_to_si),
    ResultMigration("C", 2, _SI + ": K_Pa, G_Pa, E_Pa, C11_Pa ..., the array C_Pa", _moduli_to_pa),
    ResultMigration("KG", 2, _SI + ": K_Pa, G_Pa, E_Pa", _moduli_to_pa),
    ResultMigration("bounds", 2, _SI + ": K_voigt_Pa, ..., the arrays C_voigt_Pa, C_reuss_Pa, C_exact_Pa",
                    _moduli_to_pa),
    ResultMigration("estimates", 2, _SI + ": K_mt_Pa, G_sc_Pa, ...", _moduli_to_pa),
)


def _computation_versions(rec: dict) -> dict:
    try:
        compute = json.loads(rec["params_json"])["compute"]
        return {c[0]: int(c[1]) for c in compute}
    except (KeyError, TypeError, ValueError, IndexError):
        return {}


def migrate_record(rec: dict, migrations: tuple[ResultMigration, ...] = RESULT_MIGRATIONS) -> dict:
    """A stored case record in the current columns of its computations: every entry whose
    computation the case ran at an earlier version, applied in order (the record itself when none
    applies; records without ``params_json`` are left alone)."""
    versions = _computation_versions(rec)
    for m in migrations:
        if m.computation in versions and versions[m.computation] < m.version:
            rec = m.apply(rec)
    return rec

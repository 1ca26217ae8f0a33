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
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["Migration", "MIGRATIONS", "migrate"]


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

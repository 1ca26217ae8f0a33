"""Polycrystal studies (Chen 2015, Secs. 3.3 and 3.5): validation, 2D grain-boundary rules, texture.

Each study is a pure ``run_case(params) -> dict`` mapped over a grid with ``studies.sweeps.sweep``
and returns a DataFrame (moduli in Pa, the unit in the name, errors in %); ``print_table`` prints
it (moduli in GPa). Models are
homogenized by CG with the ``solvers.grain_preconditioner.GrainAMGPreconditioner`` (sparse direct factorization of
off-lattice models fills in badly).

* :func:`validation` -- random 3D polycrystals: ``K`` against the exact ``(C11 + 2 C12) / 3`` and
  ``G`` against the Hashin-Shtrikman bounds, per crystal, resolution, grain count and seed, with
  :func:`summarize` giving the mean and spread over seeds and :func:`summarize_limits` the
  Richardson limits from the two finest resolutions.
* :func:`resolution` -- one scene at several resolutions with the first-order Richardson limit of
  ``K`` and ``G`` (the boundary zone's volume fraction falls as ``1 / cells``).
* :func:`gb_rules_2d` -- the hex-lattice aluminium polycrystal of eq. 3.3.14, two-step ``K`` and
  ``G`` (``only="KG"``) normalized by the exact 2D ``K = (C11 + C12) / 2`` and the 2D HS bounds,
  for the three grain-boundary rules (Fig. 3.3.6).
* :func:`texture` -- ``C11`` and ``C66`` against the texture degree (Fig. 3.3.7); at 100 % the
  model is the rotated single crystal (one lattice), so its ``C`` matches the rotated ``C``.
* :func:`seam` -- error of a single rotated grain against the rotated crystal versus ``cells``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd

import lattice
import lattice.build
import rve
import solvers
from lattice.options import GB_RULES
from rve.errors import InputError
from rve.polycrystal import polycrystal
from solvers.convergence import observed_order, richardson
from solvers.grain_preconditioner import GrainAMGPreconditioner

from ._cases import case_from_mapping, check_choice, check_positive_int
from .sweeps import grid, sweep
from .units import display_frame

__all__ = ["CRYSTALS", "AL_2D", "PolycrystalCaseError", "ValidationCase", "GrainBoundary2DCase", "TextureCase",
           "SeamCase", "validation", "summarize", "summarize_limits", "resolution", "gb_rules_2d", "texture", "seam",
           "print_table"]

#: Single crystals of the studies (``rve.library``: Table 3.5.3 metals and the Zener-8 test crystal).
CRYSTALS = {name: rve.material(name) for name in ("Cu", "Al", "Fe", "W", "Zener8")}
#: In-plane aluminium of eq. 3.3.14 (``rve.material("Al_2D")``, a square-symmetric (3, 3) stiffness).
AL_2D = rve.material("Al_2D")


class PolycrystalCaseError(InputError):
    """The parameters of a polycrystal study case are not valid."""


def _check_crystal(name) -> None:
    check_choice(name, "crystal", tuple(CRYSTALS), PolycrystalCaseError)


@dataclass(frozen=True, slots=True)
class ValidationCase:
    """One random 3D polycrystal of :func:`validation` (bcc lattice, ``hard_core`` seeds)."""

    crystal: str
    grains: int
    seed: int
    cells: int
    hard_core: float = 0.3

    def __post_init__(self) -> None:
        _check_crystal(self.crystal)
        check_positive_int(self, ("grains", "cells"), PolycrystalCaseError)


@dataclass(frozen=True, slots=True)
class GrainBoundary2DCase:
    """One 2D hex aluminium polycrystal of :func:`gb_rules_2d` (``gb_rule``: the boundary rule)."""

    gb_rule: str
    cells: int
    grains: int
    seed: int

    def __post_init__(self) -> None:
        check_choice(self.gb_rule, "gb_rule", GB_RULES, PolycrystalCaseError)
        check_positive_int(self, ("grains", "cells"), PolycrystalCaseError)


@dataclass(frozen=True, slots=True)
class TextureCase:
    """One textured polycrystal of :func:`texture` (``fraction`` of the grains at ``orientation``)."""

    fraction: float
    crystal: str
    grains: int
    cells: int
    seed: int
    orientation: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        _check_crystal(self.crystal)
        check_positive_int(self, ("grains", "cells"), PolycrystalCaseError)
        object.__setattr__(self, "orientation", tuple(float(a) for a in self.orientation))


@dataclass(frozen=True, slots=True)
class SeamCase:
    """One rotated single grain of :func:`seam` (Bunge ``angles`` [rad])."""

    cells: int
    crystal: str
    angles: tuple

    def __post_init__(self) -> None:
        _check_crystal(self.crystal)
        check_positive_int(self, ("cells",), PolycrystalCaseError)
        object.__setattr__(self, "angles", tuple(float(a) for a in self.angles))


#: The rotated grain lattices of the dissertation (Secs. 3.3-3.5), which the validation, texture and
#: seam studies measure; 3D cubic polycrystals are on the global lattice by default.
ROTATED = {"lattice": "rotated"}


def _homogenize(model, only=None, rtol=1e-6):
    M = GrainAMGPreconditioner(model)
    return solvers.homogenize(model, only=only, method="cg", preconditioner=M, rtol=rtol)


def _run_validation(p) -> dict:
    c = case_from_mapping(ValidationCase, p, PolycrystalCaseError, "validation case")
    crystal = CRYSTALS[c.crystal]
    scene = polycrystal(c.grains, crystal, seed=c.seed, hard_core=c.hard_core)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        # the dissertation's construction (one rotated lattice per grain), which this study validates
        model = lattice.discretize(scene, "bcc", c.cells, boundaries=ROTATED)
    h = _homogenize(model, only="KG")
    b = rve.bounds(scene)
    K0, lo, hi = b["K_exact_cubic"], b["G_hs_lower"], b["G_hs_upper"]
    return {
        "particles": model.n_particles,
        "gb_fraction": model.info["gb_fraction"],
        "grain_size_spacings": model.info["grain_size_spacings"],
        "K_Pa": float(h.K), "K_exact_Pa": K0, "K_err_pct": 100 * (h.K / K0 - 1),
        "G_Pa": float(h.G), "G_hs_lower_Pa": lo, "G_hs_upper_Pa": hi, "G_sc_Pa": b["G_sc"],
        "G_vs_hs_pct": 100 * (h.G / lo - 1 if h.G < lo else (h.G / hi - 1 if h.G > hi else 0.0)),
        "cg_iterations": h.solve_info.n_iter,
    }


def validation(crystals=("Cu", "Al", "Fe", "W"), cells=(12, 20), grains=(4, 8), seeds=(0, 1, 2), *,
               progress=False) -> pd.DataFrame:
    """Random 3D polycrystals on bcc: one row per crystal x cells x grains x seed."""
    return sweep(grid(crystal=crystals, cells=cells, grains=grains, seed=seeds), _run_validation, progress=progress)


def summarize(df: pd.DataFrame) -> pd.DataFrame:
    """Mean and standard deviation over seeds of the validation errors."""
    keys = ["crystal", "cells", "grains"]
    agg = df.groupby(keys).agg(
        K_err_mean_pct=("K_err_pct", "mean"), K_err_std_pct=("K_err_pct", "std"),
        G_mean_Pa=("G_Pa", "mean"), G_std_Pa=("G_Pa", "std"),
        G_hs_lower_Pa=("G_hs_lower_Pa", "first"), G_hs_upper_Pa=("G_hs_upper_Pa", "first"),
        G_vs_hs_mean_pct=("G_vs_hs_pct", "mean"), gb_fraction=("gb_fraction", "mean"),
    )
    return agg.reset_index()


def _run_resolution(p: dict) -> dict:
    scene = p.pop("scene")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        model = lattice.discretize(scene, p["structure"], p["cells"], **p.pop("discretize_kw"))
    rec = _homogenize(model, only=p["only"], rtol=p["rtol"]).to_record()
    out = {"particles": model.n_particles, "gb_fraction": model.info.get("gb_fraction", 0.0),
           "gb_compensation": model.info.get("gb_compensation", ""), "K_Pa": rec["K_Pa"], "G_Pa": rec["G_Pa"],
           "K_lattice_Pa": rec.get("K_lattice_Pa", rec["K_Pa"]), "G_lattice_Pa": rec.get("G_lattice_Pa", rec["G_Pa"])}
    if "C_Pa" in rec:
        out["C_Pa"] = rec["C_Pa"].tolist()
    return out


def resolution(scene, cells=(12, 24), *, structure: str = "bcc", only=None, rtol: float = 1e-8,
               progress: bool = False, **discretize_kw) -> pd.DataFrame:
    """One scene at several resolutions, with the first-order Richardson limit of K and G.

    The boundary zone of a polycrystal (and the seam of a rotated grain) is a layer of fixed
    thickness in lattice spacings, so its volume fraction and the error it causes fall as
    ``1 / cells``; ``solvers.convergence`` removes that term.

    Parameters
    ----------
    scene : rve scene
        Usually ``rve.polycrystal(...)``; any scene ``lattice.discretize`` takes.
    cells : sequence of int
        Two or more resolutions (cells per box edge), sorted here.
    structure, discretize_kw
        Passed to ``lattice.discretize``.
    only : None or 'KG'
        Full C (K and G its isotropic projections) or the two loadings of eq. 4.5.4.
    rtol : float
        CG tolerance (tight by default: the limit ``(c2 X2 - c1 X1) / (c2 - c1)`` amplifies
        solver noise by up to ``(c2 + c1) / (c2 - c1)``, 3 for 12 and 24 cells).

    Returns
    -------
    pandas.DataFrame
        One row per resolution, in SI (from ``Homogenization.to_record()``): ``cells``,
        ``particles``, ``gb_fraction``, ``K_Pa``, ``G_Pa`` (``C_Pa`` as nested lists for the full
        C), ``K_lattice_Pa``, ``G_lattice_Pa`` (the lattice's own values: equal to ``K_Pa``,
        ``G_Pa`` except on a global-lattice polycrystal, whose ``G_Pa`` has the boundary correction
        of ``solvers.homogenize``, which removes the first-order term itself); from the second row
        on ``K_limit_Pa``, ``G_limit_Pa`` (limit of the lattice's own values from this row and the
        one before) and ``K_err_Pa``, ``G_err_Pa`` (``|limit - this row's lattice value|``); from
        the third on ``K_limit_change_Pa``, ``G_limit_change_Pa`` (change of the limit from the
        previous pair) and ``G_order`` (observed order of the last three rows, 1 for a first-order
        error). The last row's ``*_limit_Pa`` is the estimate.

    Raises
    ------
    ValueError
        Fewer than two distinct resolutions.
    """
    cells = sorted({int(c) for c in cells})
    if len(cells) < 2:
        raise ValueError(f"`cells` needs at least two distinct resolutions for a limit; got {cells}.")
    cases = [{"cells": c, "structure": structure, "only": only, "rtol": rtol, "scene": scene,
              "discretize_kw": dict(discretize_kw)} for c in cells]
    df = sweep(cases, _run_resolution, progress=progress).drop(columns=["scene", "discretize_kw"], errors="ignore")
    for m in ("K", "G"):
        x = df[f"{m}_lattice_Pa"].to_numpy()
        lim = np.full(len(df), np.nan)
        err = np.full(len(df), np.nan)
        for i in range(1, len(df)):
            lim[i], err[i] = richardson(x[i - 1], x[i], cells[i - 1], cells[i])
        df[f"{m}_limit_Pa"] = lim
        df[f"{m}_err_Pa"] = err
        df[f"{m}_limit_change_Pa"] = np.r_[np.nan, np.nan, np.abs(np.diff(lim[1:]))] if len(df) > 2 else np.nan
    order = np.full(len(df), np.nan)
    for i in range(2, len(df)):
        order[i] = observed_order(df["G_lattice_Pa"].to_numpy()[i - 2:i + 1], cells[i - 2:i + 1])
    df["G_order"] = order
    return df


def summarize_limits(df: pd.DataFrame) -> pd.DataFrame:
    """Richardson limits of a :func:`validation` table, per crystal and grain count.

    For each seed the limit of K and G comes from the two finest resolutions in ``df``
    (``solvers.convergence.richardson``); the table gives their mean and spread over seeds, the K
    error against the exact value and the distance of the mean G limit outside the HS bounds.
    """
    c1, c2 = sorted(df["cells"].unique())[-2:] if df["cells"].nunique() >= 2 else (None, None)
    if c1 is None:
        raise ValueError("`summarize_limits` needs a validation table with at least two resolutions.")
    keys = ["crystal", "grains", "seed"]
    piv = df.pivot_table(index=keys, columns="cells", values=["K_Pa", "G_Pa"])
    first = df.groupby(keys)[["K_exact_Pa", "G_hs_lower_Pa", "G_hs_upper_Pa"]].first()
    t = pd.DataFrame({
        "K_limit_Pa": richardson(piv[("K_Pa", c1)], piv[("K_Pa", c2)], c1, c2)[0],
        "G_limit_Pa": richardson(piv[("G_Pa", c1)], piv[("G_Pa", c2)], c1, c2)[0],
        "G_fine": piv[("G_Pa", c2)],
    }, index=piv.index).join(first).reset_index()
    t["K_limit_err_pct"] = 100 * (t.K_limit_Pa / t.K_exact_Pa - 1)
    agg = t.groupby(["crystal", "grains"]).agg(
        K_limit_err_mean_pct=("K_limit_err_pct", "mean"), G_fine_mean_Pa=("G_fine", "mean"),
        G_limit_mean_Pa=("G_limit_Pa", "mean"), G_limit_std_Pa=("G_limit_Pa", "std"),
        G_hs_lower_Pa=("G_hs_lower_Pa", "first"), G_hs_upper_Pa=("G_hs_upper_Pa", "first"),
    ).reset_index()
    g, lo, hi = agg.G_limit_mean_Pa, agg.G_hs_lower_Pa, agg.G_hs_upper_Pa
    agg["G_limit_vs_hs_pct"] = np.where(g < lo, 100 * (g / lo - 1), np.where(g > hi, 100 * (g / hi - 1), 0.0))
    agg.insert(2, "cells", f"{c1}->{c2}")
    return agg


def _run_gb_2d(p) -> dict:
    c = case_from_mapping(GrainBoundary2DCase, p, PolycrystalCaseError, "2D grain-boundary case")
    scene = polycrystal(c.grains, AL_2D, dim=2, seed=c.seed, hard_core=0.4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        model = lattice.discretize(scene, "hex", c.cells, boundaries={"rule": c.gb_rule})
    h = _homogenize(model, only="KG")
    b = rve.bounds(scene)
    return {
        "particles": model.n_particles, "gb_fraction": model.info["gb_fraction"],
        "K_Pa": float(h.K), "G_Pa": float(h.G),
        "K_over_exact": h.K / b["K_exact_cubic"],
        "G_over_hs_lower": h.G / b["G_hs_lower"], "G_over_hs_upper": h.G / b["G_hs_upper"],
    }


def gb_rules_2d(cells=(24, 48), grains=(20,), seeds=(0,), rules=("mean", "min", "max"), *,
                progress=False) -> pd.DataFrame:
    """2D hex aluminium (eq. 3.3.14): K, G normalized by the 2D bounds for the three GB rules."""
    return sweep(grid(gb_rule=rules, cells=cells, grains=grains, seed=seeds), _run_gb_2d, progress=progress)


def _run_texture(p) -> dict:
    c = case_from_mapping(TextureCase, p, PolycrystalCaseError, "texture case")
    crystal = CRYSTALS[c.crystal]
    o = c.orientation
    scene = polycrystal(c.grains, crystal, seed=c.seed, orientations={"fraction": c.fraction, "orientation": o})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        model = lattice.discretize(scene, "bcc", c.cells, boundaries=ROTATED)  # Fig. 3.3.7: rotated lattices
    h = _homogenize(model)
    b = rve.bounds(scene)
    C_rot = rve.tensors.rotate_stiffness(crystal.stiffness, rve.tensors.rotation_matrix(np.asarray(o)))
    return {
        "C11_Pa": h.C[0, 0], "C66_Pa": h.C[5, 5],
        "C11_voigt_Pa": b["C_voigt"][0, 0], "C11_reuss_Pa": b["C_reuss"][0, 0],
        "C66_voigt_Pa": b["C_voigt"][5, 5], "C66_reuss_Pa": b["C_reuss"][5, 5],
        "C11_crystal_Pa": C_rot[0, 0], "C66_crystal_Pa": C_rot[5, 5],
        "C_err_vs_crystal_pct": 100 * float(np.abs(h.C - C_rot).max() / np.abs(C_rot).max()),
    }


def texture(fractions=(0.0, 0.25, 0.5, 0.75, 1.0), crystal="Cu", grains=8, cells=12, seed=0,
            orientation=(0.0, 0.0, 0.0), *, progress=False) -> pd.DataFrame:
    """C11 and C66 against the texture degree (Fig. 3.3.7); default texture: the cube orientation."""
    cases = grid(fraction=fractions, crystal=[crystal], grains=[grains], cells=[cells], seed=[seed],
                 orientation=[tuple(orientation)])
    return sweep(cases, _run_texture, progress=progress)


def _run_seam(p) -> dict:
    c = case_from_mapping(SeamCase, p, PolycrystalCaseError, "seam case")
    crystal = CRYSTALS[c.crystal]
    scene = polycrystal(1, crystal, orientations=np.asarray(c.angles, float)[None])
    # the seam of one rotated lattice against its own image (lattice.discretize builds one grain on the
    # crystal's own lattice instead, which has none)
    model = lattice.build.discretize_grains(scene, "bcc", c.cells, boundaries=ROTATED)
    h = _homogenize(model)
    C_rot = scene.phases[0].stiffness(3)
    return {"particles": model.n_particles, "irregular_fraction": model.info["irregular_fraction"],
            "C_err_pct": 100 * float(np.abs(h.C - C_rot).max() / np.abs(C_rot).max()),
            "K_err_pct": 100 * (h.K / crystal.bulk_modulus - 1)}


def seam(cells=(6, 8, 12, 16), crystal="Cu", angles=(0.3, 0.7, 1.1), *, progress=False) -> pd.DataFrame:
    """Single rotated grain: error against the rotated crystal C versus resolution."""
    return sweep(grid(cells=cells, crystal=[crystal], angles=[tuple(angles)]), _run_seam, progress=progress)


def print_table(df: pd.DataFrame, columns=None) -> None:
    """Print ``df`` (selected ``columns``) with 3 decimals, moduli in GPa (``K_Pa`` as ``K_GPa``)."""
    cols = [c for c in (columns or df.columns) if c not in ("vcpm_version",)]
    with pd.option_context("display.width", 200, "display.max_columns", 40):
        print(display_frame(df[cols]).to_string(index=False, float_format=lambda v: f"{v:.3f}"))


if __name__ == "__main__":  # pragma: no cover
    print_table(seam())

"""Sphere-composite studies of Chen (2015), section 4.5, as pandas tables.

Every study is a pure ``run_composite_case(params) -> dict`` mapped over a parameter grid with
:func:`studies.sweeps.sweep`; the functions print a summary table and return the full DataFrame
(one row per run, results in SI with the unit in the name (``K_Pa``), ``seed`` and
``vcpm_version`` recorded; the printed tables are in GPa).

* :func:`validation_study` - the dissertation's phases (matrix E = 70 GPa, nu = 0.3; spheres
  E = 450 GPa, nu = 0.17), volume fractions 0.1-0.5, 30 and 50 spheres, several seeds and two
  resolutions: K and G against the Hashin-Shtrikman bounds, the change with resolution and the
  spread over seeds.
* :func:`dilute_study` - one sphere at phi = 0.01 against the Eshelby dilute estimate, with the
  discretization error estimated from successive resolutions (Richardson, error ~ h).
* :func:`interface_study` - the interface rules (series, arithmetic eq. 4.5.1, harmonic
  eq. 4.5.2) against volume fraction (Fig. 4.5.4).
* :func:`inclusion_property_study` - the effect of the inclusion's relative Young's modulus
  ``E_i / E_m`` and relative Poisson ratio ``nu_i / nu_m`` at fixed volume fraction (Fig. 4.5.6).

K and G come from the two loadings of eq. 4.5.4 (``only="KG"``) unless ``only=None`` is passed,
in which case they are the Voigt isotropic projections of the full C.

Richardson estimate
-------------------
With a discretization error ``e(h) ~ c h`` (staircase interface, ``h = box / cells``), two
resolutions ``h1 > h2`` give the limit ``X_limit ~ X2 + (X2 - X1) h2 / (h1 - h2)`` and the error
estimate of the finer run ``|X_limit - X2|``.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd

import lattice
import rve
import solvers
from lattice.options import INTERFACE_RULES
from rve.composite import spheres
from rve.errors import InputError
from solvers.convergence import richardson

from ._cases import case_from_mapping, check_positive_int
from .sweeps import grid, sweep
from .units import display_frame

__all__ = [
    "MATRIX",
    "PARTICLE",
    "CompositeCase",
    "CompositeCaseError",
    "run_composite_case",
    "model_summary",
    "estimate_columns",
    "validation_study",
    "validation_summary",
    "dilute_study",
    "interface_study",
    "inclusion_property_study",
]

#: Table 4.5.1 of the dissertation.
MATRIX = {"E_m_GPa": 70.0, "nu_m": 0.3}
PARTICLE = {"E_i_GPa": 450.0, "nu_i": 0.17}

_BOUND_KEYS = ("K_hs_lower", "K_hs_upper", "G_hs_lower", "G_hs_upper", "K_mt", "G_mt", "K_sc", "G_sc",
               "K_dilute", "G_dilute")


@dataclass(frozen=True, slots=True)
class CompositeCase:
    """Typed, frozen parameters of one sphere-composite case (see :func:`run_composite_case`).

    Either ``phi`` and ``n`` (spheres packed with ``seed``) or ``centers`` and ``radii`` (given
    spheres, box 1). Moduli in GPa (Table 4.5.1 by default).
    """

    cells: int
    phi: float | None = None
    n: int | None = None
    seed: int = 0
    centers: tuple | None = None
    radii: float | tuple | None = None
    structure: str = "bcc"
    interface: str = "series"
    only: str | None = "KG"
    E_m_GPa: float = MATRIX["E_m_GPa"]
    nu_m: float = MATRIX["nu_m"]
    E_i_GPa: float = PARTICLE["E_i_GPa"]
    nu_i: float = PARTICLE["nu_i"]
    void: bool = False
    mc_sweeps: int = 1000
    min_gap_spacings: float | None = None
    gap_cells: int | None = None

    def __post_init__(self) -> None:
        check_positive_int(self, ("cells", "mc_sweeps") + (("n",) if self.n is not None else ()) + (
            ("gap_cells",) if self.gap_cells is not None else ()), CompositeCaseError)
        if self.only not in (None, "KG"):
            raise CompositeCaseError(f"`only` must be None (full C) or 'KG'; got {self.only!r}.")
        if (self.centers is None) == (self.phi is None):
            raise CompositeCaseError("give either `phi` (with `n` and `seed`) or `centers` and `radii`; "
                                     f"got phi={self.phi!r}, centers={'given' if self.centers is not None else None}.")
        if self.phi is not None and self.n is None:
            raise CompositeCaseError("`phi` needs `n`, the number of spheres.")
        if self.centers is not None:
            object.__setattr__(self, "centers", tuple(tuple(float(x) for x in c) for c in self.centers))
            r = self.radii
            object.__setattr__(self, "radii", float(r) if np.ndim(r) == 0 else tuple(float(x) for x in r))

    @classmethod
    def from_dict(cls, params: Mapping) -> CompositeCase:
        """Parameters from a dict; unknown keys are refused with the valid ones listed."""
        return case_from_mapping(cls, params, CompositeCaseError, "composite case")

    def scene(self):
        """The ``rve.spheres`` scene of this case."""
        mat = rve.Isotropic(E=self.E_m_GPa * 1e9, nu=self.nu_m)
        inc = None if self.void else rve.Isotropic(E=self.E_i_GPa * 1e9, nu=self.nu_i)
        if self.centers is not None:
            return spheres(centers=np.asarray(self.centers), radii=np.asarray(self.radii), matrix=mat, inclusion=inc)
        gap = self.min_gap_spacings is not None
        return spheres(self.phi, n=self.n, matrix=mat, inclusion=inc, seed=self.seed, mc_sweeps=self.mc_sweeps,
                       min_gap_spacings=self.min_gap_spacings,
                       cells=(self.gap_cells or self.cells) if gap else None, structure=self.structure)


class CompositeCaseError(InputError):
    """The parameters of a composite case are not valid."""


def model_summary(scene, model) -> dict:
    """Discretization diagnostics of a sphere-composite model (flat dict).

    ``phi_exact`` (analytic sphere fraction), ``phi_discrete`` (particle fraction of the
    inclusions; for voids ``1 - particles / sites``), ``particles``, ``removed_floating``
    (particles of clusters not connected to the matrix), ``components``.
    """
    fr = model.info["phase_fractions_discrete"]
    void = all(p is None for p in scene.phases[1:])
    return {
        "phi_exact": scene.volume_fraction,
        "phi_discrete": (1.0 - model.n_particles / model.info["sites"]) if void else float(sum(fr[1:])),
        "particles": model.n_particles,
        "removed_floating": model.info["removed_floating"],
        "components": model.info["components"],
    }


def estimate_columns(b: dict) -> dict:
    """The bound and estimate entries of ``rve.bounds`` that a composite table carries, in Pa."""
    return {f"{k}_Pa": float(b[k]) for k in _BOUND_KEYS if k in b}


def _print_table(df: pd.DataFrame, cols, digits: int) -> None:
    """Print columns ``cols`` of an SI table in the presentation units (``K_Pa`` as ``K_GPa``)."""
    shown = display_frame(df[list(cols)])
    print(shown.to_string(index=False, float_format=lambda v: f"{v:.{digits}f}"))


def run_composite_case(params) -> dict:
    """Build, discretize and homogenize one sphere composite; a flat dict of results.

    Parameters
    ----------
    params : CompositeCase or dict
        ``phi``, ``n``, ``seed`` (or ``centers`` and ``radii``), ``cells``; optional
        ``structure`` ('bcc'), ``interface`` ('series'), ``only`` ('KG' or None), ``E_m_GPa``,
        ``nu_m``, ``E_i_GPa``, ``nu_i`` (Table 4.5.1 by default), ``void`` (inclusions are voids),
        ``mc_sweeps`` (1000), ``min_gap_spacings`` (with ``gap_cells``, default ``cells``). A dict
        with any other key is refused (:class:`CompositeCaseError` lists the valid keys).

    Returns
    -------
    dict
        ``K_Pa``, ``G_Pa`` (from ``Homogenization.to_record()``), the bounds and estimates in Pa
        (``K_hs_lower_Pa``, ..., ``K_mt_Pa``, ``K_sc_Pa``, ``K_dilute_Pa``, ...), ``phi_exact``, ``phi_discrete``,
        ``particles``, ``removed_floating``, ``components``, ``n_iter``, ``build_s``, ``solve_s``.
    """
    import time

    case = CompositeCase.from_dict(params)
    scene = case.scene()
    b = rve.bounds(scene)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # floating clusters: counted in model.info
        model = lattice.discretize(scene, case.structure, cells=case.cells, interface=case.interface)
    t1 = time.perf_counter()
    h = solvers.homogenize(model, only=case.only)
    t2 = time.perf_counter()
    rec = h.to_record()
    out = {
        "K_Pa": rec["K_Pa"],
        "G_Pa": rec["G_Pa"],
        **model_summary(scene, model),
        "n_iter": int(np.max(h.solve_info.n_iter)) if h.solve_info.n_iter is not None else 0,
        "build_s": t1 - t0,
        "solve_s": t2 - t1,
    }
    out.update(estimate_columns(b))
    return out


def validation_summary(df: pd.DataFrame) -> pd.DataFrame:
    """Per (phi, n, cells): mean and spread over seeds of K and G, HS bounds (Pa), inside flags."""
    keys = ["phi", "n", "cells"] + (["interface"] if "interface" in df else [])
    g = df.groupby(keys)
    s = g.agg(
        K_mean_Pa=("K_Pa", "mean"), K_std_Pa=("K_Pa", "std"), G_mean_Pa=("G_Pa", "mean"), G_std_Pa=("G_Pa", "std"),
        K_lo_Pa=("K_hs_lower_Pa", "mean"), K_hi_Pa=("K_hs_upper_Pa", "mean"),
        G_lo_Pa=("G_hs_lower_Pa", "mean"), G_hi_Pa=("G_hs_upper_Pa", "mean"),
        seeds=("seed", "nunique"), phi_discrete=("phi_discrete", "mean"),
    ).reset_index()
    s["K_in_HS"] = [bool(all(lo <= k <= hi for k in grp["K_Pa"])) for (_, grp), lo, hi in
                    zip(g, s["K_lo_Pa"], s["K_hi_Pa"])]
    s["G_in_HS"] = [bool(all(lo <= x <= hi for x in grp["G_Pa"])) for (_, grp), lo, hi in
                    zip(g, s["G_lo_Pa"], s["G_hi_Pa"])]
    return s


def _print_validation(df: pd.DataFrame, structure: str, interface: str, seeds, cells) -> None:
    """The summary table of :func:`validation_study` and the change with resolution (GPa)."""
    s = validation_summary(df)
    cols = ["phi", "n", "cells", "K_mean_Pa", "K_std_Pa", "K_lo_Pa", "K_hi_Pa", "K_in_HS", "G_mean_Pa", "G_std_Pa",
            "G_lo_Pa", "G_hi_Pa", "G_in_HS"]
    print(f"Validation ({structure}, interface={interface!r}, {len(seeds)} seeds; GPa)")
    _print_table(s, cols, 2)
    if len(cells) < 2:
        return
    c1, c2 = sorted(cells)[-2:]
    a = s[s.cells == c1].set_index(["phi", "n"])
    b = s[s.cells == c2].set_index(["phi", "n"])
    conv = pd.DataFrame({
        f"dK_{c1}->{c2}_Pa": b.K_mean_Pa - a.K_mean_Pa, f"dG_{c1}->{c2}_Pa": b.G_mean_Pa - a.G_mean_Pa,
        "K_limit_Pa": b.K_mean_Pa + (b.K_mean_Pa - a.K_mean_Pa) * c1 / (c2 - c1),
        "G_limit_Pa": b.G_mean_Pa + (b.G_mean_Pa - a.G_mean_Pa) * c1 / (c2 - c1),
        "K_lo_Pa": b.K_lo_Pa, "K_hi_Pa": b.K_hi_Pa, "G_lo_Pa": b.G_lo_Pa, "G_hi_Pa": b.G_hi_Pa,
    }).reset_index()
    print("Change with resolution and O(h) Richardson limit (GPa)")
    _print_table(conv, conv.columns, 2)


def validation_study(phis=(0.1, 0.2, 0.3, 0.4, 0.5), n_spheres=(30, 50), seeds=(0, 1, 2), cells=(16, 32), *,
                     structure="bcc", interface="series", only="KG", mc_sweeps=1000, verbose=True,
                     progress=False) -> pd.DataFrame:
    """K and G of the Table 4.5.1 composite against HS bounds, resolutions and seeds.

    Parameters
    ----------
    phis, n_spheres, seeds, cells : sequences
        Volume fractions, sphere counts, packing seeds and lattice cells per box edge (two or more
        resolutions for the convergence columns).
    structure, interface, only, mc_sweeps
        Passed to :func:`run_composite_case`.
    verbose : bool
        Print the summary table (mean, std over seeds, bounds) and the change with resolution.

    Returns
    -------
    pandas.DataFrame
        One row per run (see :func:`run_composite_case`).
    """
    cases = grid(phi=phis, n=n_spheres, seed=seeds, cells=cells, structure=[structure], interface=[interface],
                 only=[only], mc_sweeps=[mc_sweeps])
    df = sweep(cases, run_composite_case, progress=progress)
    if verbose:
        _print_validation(df, structure, interface, seeds, cells)
    return df


def dilute_study(phi=0.01, cells=(16, 24, 32), interfaces=("series", "harmonic"), *, structure="bcc",
                 center=(0.5, 0.5, 0.5), verbose=True, progress=False) -> pd.DataFrame:
    """One sphere at volume fraction ``phi`` against the Eshelby dilute estimate.

    The sphere (radius ``(3 phi / 4 pi)**(1/3)`` of a unit box) sits at ``center``. Columns add
    ``dK_Pa = K - K_m`` and ``dG_Pa``, their Eshelby values and, per interface rule, the
    Richardson limit and error estimate from each pair of successive resolutions.
    """
    R = (3.0 * phi / (4.0 * np.pi)) ** (1.0 / 3.0)
    cases = grid(centers=[[list(center)]], radii=[R], cells=cells, interface=interfaces, structure=[structure])
    df = sweep(cases, run_composite_case, progress=progress).drop(columns=["centers", "radii"])
    df.insert(0, "phi", phi)
    df.insert(1, "n", 1)
    matrix = rve.Isotropic(MATRIX["E_m_GPa"] * 1e9, MATRIX["nu_m"])
    Km, Gm = matrix.K, matrix.G
    df["dK_Pa"] = df.K_Pa - Km
    df["dG_Pa"] = df.G_Pa - Gm
    df["dK_eshelby_Pa"] = df.K_dilute_Pa - Km
    df["dG_eshelby_Pa"] = df.G_dilute_Pa - Gm
    for col in ("K_limit_Pa", "K_err_Pa", "G_limit_Pa", "G_err_Pa"):
        df[col] = np.nan
    for _rule, grp in df.groupby("interface"):
        grp = grp.sort_values("cells")
        idx = grp.index.to_list()
        for a, b in zip(idx[:-1], idx[1:]):
            for m in ("K", "G"):
                lim, err = richardson(df.at[a, f"{m}_Pa"], df.at[b, f"{m}_Pa"], df.at[a, "cells"], df.at[b, "cells"])
                df.at[b, f"{m}_limit_Pa"] = lim
                df.at[b, f"{m}_err_Pa"] = err
    if verbose:
        print(f"Dilute limit: one sphere, phi = {phi}, R = {R:.4f} box ({structure}); GPa")
        cols = ["interface", "cells", "phi_discrete", "dK_Pa", "dK_eshelby_Pa", "K_limit_Pa", "K_err_Pa",
                "K_dilute_Pa", "dG_Pa", "dG_eshelby_Pa", "G_limit_Pa", "G_err_Pa", "G_dilute_Pa"]
        _print_table(df, cols, 4)
    return df


def interface_study(phis=(0.1, 0.2, 0.3, 0.4, 0.5), interfaces=tuple(INTERFACE_RULES), cells=(16, 24), *,
                    n=30, seed=0, structure="bcc", verbose=True, progress=False) -> pd.DataFrame:
    """Fig. 4.5.4: K and G against volume fraction for each interface rule, with HS bounds."""
    cases = grid(phi=phis, interface=interfaces, cells=cells, n=[n], seed=[seed], structure=[structure])
    df = sweep(cases, run_composite_case, progress=progress)
    if verbose:
        print(f"Interface rules ({n} spheres, seed {seed}, {structure}); GPa")
        shown = display_frame(df)
        t = shown.pivot_table(index=["phi", "cells"], columns="interface", values=["K_GPa", "G_GPa"])
        t.columns = [f"{a[0]}_{b}" for a, b in t.columns]
        bnd = shown.groupby(["phi", "cells"])[["K_hs_lower_GPa", "K_hs_upper_GPa", "G_hs_lower_GPa",
                                               "G_hs_upper_GPa"]].first()
        print(t.join(bnd).reset_index().to_string(index=False, float_format=lambda v: f"{v:.2f}"))
    return df


def inclusion_property_study(phi=0.3, E_ratios=(1.0, 2.0, 4.0, 6.43, 10.0), nu_ratios=(0.567, 0.833, 1.0, 1.333),
                             *, cells=24, n=30, seed=0, structure="bcc", interface="series", verbose=True,
                             progress=False) -> pd.DataFrame:
    """Fig. 4.5.6: K and G against ``E_i / E_m`` (at ``nu_i = 0.17``) and ``nu_i / nu_m`` (at ``E_i = 450 GPa``).

    ``nu_ratios`` multiply the matrix Poisson ratio 0.3 (0.567 is the dissertation's 0.17).
    """
    Em, num = MATRIX["E_m_GPa"], MATRIX["nu_m"]
    rows = [dict(E_i_GPa=r * Em, nu_i=PARTICLE["nu_i"], varied="E_ratio", ratio=r) for r in E_ratios]
    rows += [dict(E_i_GPa=PARTICLE["E_i_GPa"], nu_i=r * num, varied="nu_ratio", ratio=r) for r in nu_ratios]
    for r in rows:
        r.update(phi=phi, n=n, seed=seed, cells=cells, structure=structure, interface=interface)
    labels = ("varied", "ratio")
    df = sweep(rows, lambda p: run_composite_case({k: v for k, v in p.items() if k not in labels}), progress=progress)
    if verbose:
        print(f"Inclusion properties (phi = {phi}, {n} spheres, cells {cells}, {interface!r}); GPa")
        cols = ["varied", "ratio", "E_i_GPa", "nu_i", "K_Pa", "K_hs_lower_Pa", "K_hs_upper_Pa", "G_Pa",
                "G_hs_lower_Pa", "G_hs_upper_Pa"]
        _print_table(df, cols, 3)
    return df

"""Interface rules: the parameters of a bond between two phases on one global lattice.

A rule is a function ``rule(graph, ib, ctx)`` that writes ``graph.k``, ``graph.tau`` and
``graph.w`` of the interface bonds ``ib`` (a bond whose ends lie in different phases or that
crosses a third phase); ``RULES`` maps the names of ``lattice.options.INTERFACE_RULES`` to them.

``"series"`` (default)
    the bond is a chain of springs, one per phase it crosses, each as long as the part of the bond
    inside that phase: ``1/k = sum_p f_p / k_p`` with ``f_p`` the length fraction in phase ``p``
    (sampled at 16 points along the bond). A bond through a void gets ``k = 0`` and is removed.
    Each end weighs the bond in its volumetric term by the spring's softening
    ``w_end = k / k_phase(end)`` (``tau_end = tau_phase(end) w_end``), so that an interface
    particle's volumetric energy ``1/2 T (sum w dl)^2`` is softened with its springs and stays
    positive semi-definite (a per-bond tau alone would make the bilinear form indefinite).
``"particle"``
    each end keeps its own phase's parameters: the spring is the mean of the two ends' springs
    (each end stores half of the bond's energy with its own spring) and each end's volumetric
    term is its own phase's (``w = 1``). Every particle then stores exactly its own material's
    energy under a uniform strain, so the lattice's affine energy is the Voigt energy at the
    model's particle fractions (``ModelBounds.model_fractions``) and the relaxed ``K`` and ``C_ii``
    can never exceed those Voigt bounds, whatever the phases (the one rule with that guarantee;
    bonds into a void still remove springs and volumetric terms together). It converges from
    above at first order to the same limit as ``series``, more slowly
    (8 spheres at 30 %, nu 0.3 / 0.17, bcc: K 11 / 4 % and G 22 / 8 % above ``series`` at 12 /
    32 cells, where ``series`` is within 0.2 % of its limit), but stays bounded where ``series``
    does not: a phase with a strongly
    negative volumetric term (auxetic) loses more of it than of its springs at a ``series``
    interface, and the composite's K then exceeds Voigt (nu = -0.95 matrix: +50 % at 12 cells,
    +17 % at 24; at nu = -0.99 the model is indefinite, while 'particle' is inside the bounds at 24
    cells; ``benchmarks/bench_interface_poisson.py``).
``"arithmetic"`` / ``"harmonic"``
    dissertation eqs. 4.5.1-4.5.2: the arithmetic or harmonic mean of the two end phases' ``k``
    (and of their ``tau``).

The series rule is best or tied best in all five laminates of ``benchmarks/bench_interface_rules.py``
(first-order convergence to the exact laminate stiffness, including contrast 1e3 and a
nu = 0.4999 phase, where the arithmetic and harmonic rules of the dissertation fail), which is
why it is the default; see BENCHMARKS.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rve.errors import InputError

from .options import INTERFACE_RULES

__all__ = ["InterfaceContext", "RULES", "series", "particle", "arithmetic", "harmonic"]

#: Points sampled along a bond by the series rule.
SERIES_SAMPLES = 16


@dataclass(frozen=True, eq=False)
class InterfaceContext:
    """What a rule may read: the scene's phase map, the model box (lattice frame), the scale to
    the scene box, the per-phase, per-lattice-group parameters and the void phases."""

    scene: object
    box: np.ndarray
    scale: np.ndarray
    Kp: np.ndarray
    Tp: np.ndarray
    void_phases: tuple

    def phase_at(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(self.scene.phase_at((x % self.box) * self.scale), dtype=np.int64)


def _end_values(graph, ib, ctx):
    pi, pj, g = graph.phase[graph.i[ib]], graph.phase[graph.j[ib]], graph.group[ib]
    return ctx.Kp[pi, g], ctx.Kp[pj, g], ctx.Tp[pi, g], ctx.Tp[pj, g]


def series(graph, ib, ctx) -> None:
    """Springs in series by the length of bond inside each phase (module docstring)."""
    d = graph.positions.shape[1]
    ki, kj, ti, tj = _end_values(graph, ib, ctx)
    s = (np.arange(SERIES_SAMPLES) + 0.5) / SERIES_SAMPLES
    pts = graph.positions[graph.i[ib]][:, None, :] + s[None, :, None] * graph.vectors[ib][:, None, :]
    ph_s = ctx.phase_at(pts.reshape(-1, d)).reshape(len(ib), SERIES_SAMPLES)
    is_void = (ph_s < 0) | np.isin(ph_s, ctx.void_phases) if ctx.void_phases else (ph_s < 0)
    kk = ctx.Kp[np.where(is_void, 0, ph_s), graph.group[ib][:, None]]
    if np.any(kk[~is_void] <= 0):
        raise InputError(
            "the 'series' interface rule needs positive springs in every phase, but a phase has a "
            "spring <= 0 on this lattice; use interface='arithmetic'."
        )
    with np.errstate(divide="ignore"):
        comp = np.where(is_void, np.inf, 1.0 / np.where(is_void, 1.0, kk)).sum(axis=1) / SERIES_SAMPLES
    k = np.where(np.isfinite(comp), 1.0 / comp, 0.0)
    # Each end weighs the bond in its volumetric sums by the spring's softening w = k/k_end: the
    # volumetric term 1/2 T (sum w dl)^2 of an interface particle is softened with its springs and
    # stays positive semi-definite (a negative tau of a nu < 1/4 phase would otherwise eat the bulk
    # stiffness of interface particles, and an unweighted sum with a per-bond tau is an indefinite
    # bilinear form), and no huge tau of a nearly incompressible phase is spread onto its
    # compressible neighbours.
    with np.errstate(divide="ignore", invalid="ignore"):
        wi = np.where(ki != 0, k / ki, 1.0)
        wj = np.where(kj != 0, k / kj, 1.0)
    graph.k[ib] = k
    graph.w[ib, 0], graph.w[ib, 1] = wi, wj
    graph.tau[ib, 0], graph.tau[ib, 1] = ti * wi, tj * wj


def particle(graph, ib, ctx) -> None:
    """Each end its own phase's spring half and volumetric term (module docstring)."""
    ki, kj, ti, tj = _end_values(graph, ib, ctx)
    graph.k[ib] = 0.5 * (ki + kj)
    graph.tau[ib, 0], graph.tau[ib, 1] = ti, tj
    graph.w[ib] = 1.0


def arithmetic(graph, ib, ctx) -> None:
    """Arithmetic mean of the two end phases' ``k`` and ``tau`` (eq. 4.5.1)."""
    ki, kj, ti, tj = _end_values(graph, ib, ctx)
    graph.k[ib] = 0.5 * (ki + kj)
    graph.tau[ib, 0] = graph.tau[ib, 1] = 0.5 * (ti + tj)


def harmonic(graph, ib, ctx) -> None:
    """Harmonic mean of the two end phases' ``k`` and ``tau`` (eq. 4.5.2)."""
    ki, kj, ti, tj = _end_values(graph, ib, ctx)
    with np.errstate(divide="ignore", invalid="ignore"):
        kh = 2.0 * ki * kj / (ki + kj)
        th = 2.0 * ti * tj / (ti + tj)
    if not (np.all(np.isfinite(kh)) and np.all(np.isfinite(th))):
        raise InputError(
            "the 'harmonic' interface rule is undefined here (two phases have opposite parameters "
            "summing to zero); use interface='series' or 'arithmetic'."
        )
    graph.k[ib] = kh
    graph.tau[ib, 0] = graph.tau[ib, 1] = th


RULES = {"series": series, "particle": particle, "arithmetic": arithmetic, "harmonic": harmonic}
if tuple(RULES) != INTERFACE_RULES:  # pragma: no cover - a registry and its public names must agree
    raise RuntimeError("lattice.interfaces.RULES and lattice.options.INTERFACE_RULES disagree")

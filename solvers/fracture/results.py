"""The outcome of a fracture run: curve, events, broken bonds, strength (``solvers.fracture``)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lattice.model import BOND_KINDS

from .events import FractureState
from .settings import STATUS_TEXT

__all__ = ["FractureResult", "result"]


@dataclass(frozen=True, eq=False)
class FractureResult:
    """Outcome of a run.

    Attributes
    ----------
    curve : pandas DataFrame, one row for the unloaded state and two per event (stage 'critical':
        the load at which the event's first bond reaches its threshold; 'relaxed': after the
        avalanche at the same load). Columns: point, event, stage, strain (the path's lambda),
        stress (work-conjugate path stress [Pa]), e_* and s_* (Voigt strain and stress), broken
        (in the event), broken_total, stored_energy [J], dissipated_energy [J] (cumulative),
        solves, iterations.
    events : pandas DataFrame, one row per event (the raw records).
    broken : pandas DataFrame, one row per broken bond: bond, event, kind, i, j, phase_i, phase_j.
    strength : peak path stress [Pa]; strain_at_peak : the path strain there.
    first_break : path stress [Pa] at which the first bond broke (the critical stress of event 1;
        ``TensileStrength(calibrate='first')`` sets it on the perfect lattice, ``'peak'`` sets
        ``strength``).
    initial_stiffness : slope ``e_hat . C e_hat`` of the intact RVE along the path [Pa].
    dissipated_energy : [J]; damage : (n,) fraction of each particle's bonds that broke.
    status : why the run stopped (``STATUSES``), with ``status_text``.
    info : counters (events, solves, iterations, preconditioner builds, wall time, ...).
    """

    curve: object
    events: object
    broken: object
    strength: float
    strain_at_peak: float
    initial_stiffness: float
    dissipated_energy: float
    damage: np.ndarray
    status: str
    info: dict = field(default_factory=dict)
    first_break: float = float("nan")

    @property
    def status_text(self) -> str:
        return STATUS_TEXT[self.status]

    def to_record(self) -> dict:
        """The one flat record of this run (SI units in the key names): ``strength_Pa`` (the peak),
        ``first_break_Pa`` (the path stress at the first break), ``strain_at_peak``,
        ``initial_stiffness_Pa``, ``dissipated_energy_J`` and per volume ``dissipated_energy_J_m3``,
        the broken bonds by kind, the stop (``status``), the solver's counters and the model's size.
        The curve stays in :attr:`curve`."""
        i = self.info
        kinds = self.broken["kind"].value_counts() if len(self.broken) else {}
        volume = float(i.get("volume", 1.0))
        return {
            "strength_Pa": float(self.strength), "strain_at_peak": float(self.strain_at_peak),
            "first_break_Pa": float(self.first_break),
            "initial_stiffness_Pa": float(self.initial_stiffness), "dissipated_energy_J": float(self.dissipated_energy),
            "dissipated_energy_J_m3": float(self.dissipated_energy) / volume,
            "broken": int(len(self.broken)), **{f"broken_{k.replace(' ', '_')}": int(kinds.get(k, 0))
                                                 for k in BOND_KINDS},
            "n_floating": int(i.get("n_floating", 0)), "status": self.status, "path": i.get("path", ""),
            "measure": i.get("measure", ""), "events": int(i.get("events", 0)), "solves": int(i.get("solves", 0)),
            "solver_iterations": int(i.get("iterations", 0)), "solver_method": i.get("method", ""),
            "solver_preconditioner": i.get("preconditioner") or "", "particles": int(i.get("particles", 0)),
            "bonds": int(i.get("bonds", 0)), "wall_time_s": float(i.get("wall_time", 0.0)),
        }

    def summary(self) -> str:
        i = self.info
        kinds = self.broken["kind"].value_counts().to_dict() if len(self.broken) else {}
        ktxt = ", ".join(f"{v} {k}" for k, v in kinds.items()) or "none"
        return "\n".join([
            f"path: {i.get('path', '')}",
            f"strength (peak stress) = {self.strength / 1e6:.4f} MPa at strain {self.strain_at_peak:.6g}",
            f"first break at stress = {self.first_break / 1e6:.4f} MPa",
            f"initial stiffness along the path = {self.initial_stiffness / 1e9:.4f} GPa",
            f"dissipated energy = {self.dissipated_energy:.6g} J ({self.dissipated_energy / i.get('volume', 1.0):.6g} "
            "J/m^3)",
            f"broken bonds: {len(self.broken)} of {i.get('bonds', 0)} ({ktxt}); floating particles: "
            f"{i.get('n_floating', 0)}",
            f"events: {i.get('events', 0)}, solves: {i.get('solves', 0)}, CG iterations: {i.get('iterations', 0)} "
            f"({i.get('method', '')}{'/' + i['preconditioner'] if i.get('preconditioner') else ''}), "
            f"wall time {i.get('wall_time', 0.0):.2f} s",
            f"stopped: {self.status_text}",
        ])


def result(state: FractureState) -> FractureResult:
    """The :class:`FractureResult` of a (finished or interrupted) state."""
    import pandas as pd

    pb = state.problem
    model = pb.model
    nv = pb.nv
    names = ["11", "22", "33", "23", "13", "12"] if nv == 6 else ["11", "22", "12"]
    pts = [dict(point=0, event=0, stage="start", strain=0.0, stress=0.0, **{f"e_{c}": 0.0 for c in names},
                **{f"s_{c}": 0.0 for c in names}, broken=0, broken_total=0, stored_energy=0.0, dissipated_energy=0.0,
                solves=0, iterations=0)]
    prev_D = 0.0
    for row in state.rows:
        for stage in ("critical", "relaxed"):
            e = row[f"strain_{stage}"]
            s = row[f"stress_voigt_{stage}"]
            D = prev_D if stage == "critical" else row["dissipated_total"]
            pts.append(dict(point=len(pts), event=row["event"], stage=stage, strain=row["load"],
                            stress=row[f"stress_{stage}"], **{f"e_{c}": e[k] for k, c in enumerate(names)},
                            **{f"s_{c}": s[k] for k, c in enumerate(names)},
                            broken=row["broken"] if stage == "relaxed" else 0,
                            broken_total=(row["broken_total"] if stage == "relaxed"
                                          else row["broken_total"] - row["broken"]),
                            stored_energy=row[f"energy_{stage}"], dissipated_energy=D,
                            solves=row["solves"] if stage == "relaxed" else 0,
                            iterations=row["iterations"] if stage == "relaxed" else 0))
        prev_D = row["dissipated_total"]
    curve = pd.DataFrame(pts)
    events = pd.DataFrame([{k: v for k, v in r.items() if not isinstance(v, list)} for r in state.rows])
    idx = np.flatnonzero(state.broken_at >= 0)
    order = np.lexsort((idx, state.broken_at[idx]))
    idx = idx[order]
    bi, bj = model.bonds[idx, 0], model.bonds[idx, 1]
    broken = pd.DataFrame({"bond": idx, "event": state.broken_at[idx], "kind": [BOND_KINDS[k] for k in model.kind[idx]],
                           "i": bi, "j": bj, "phase_i": model.phase[bi], "phase_j": model.phase[bj]})
    deg = np.bincount(model.bonds.ravel(), minlength=model.n_particles).astype(float)
    nb = np.bincount(np.concatenate([bi, bj]), minlength=model.n_particles).astype(float)
    damage = np.divide(nb, deg, out=np.zeros_like(nb), where=deg > 0)
    crit = curve[curve.stage == "critical"]
    if len(crit):
        k = int(crit.stress.values.argmax())
        peak, at = float(crit.stress.values[k]), float(crit.strain.values[k])
    else:
        peak, at = 0.0, 0.0
    info = {
        "path": pb.path.describe(), "measure": pb.measure, "events": state.event, "solves": state.solves,
        "iterations": state.iterations, "method": pb.method, "preconditioner": pb.preconditioner_name,
        "preconditioner_builds": state.pc_builds, "wall_time": state.wall_time, "bonds": model.n_bonds,
        "particles": model.n_particles, "n_floating": int(np.count_nonzero(state.floating)), "volume": model.volume,
        "rtol": pb.settings.rtol, "tie_tol": pb.settings.tie_tol, "stop_ratio": pb.settings.stop_ratio,
    }
    first = float(crit.stress.values[0]) if len(crit) else float("nan")
    return FractureResult(curve, events, broken, peak, at, state.initial_stiffness,
                          float(state.rows[-1]["dissipated_total"]) if state.rows else 0.0, damage, state.status, info,
                          first)


# -- checkpoints -----------------------------------------------------------------------------------------

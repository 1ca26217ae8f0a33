"""``vcpm dynamics SPEC``: explicit dynamics with bond breaking on a finite specimen.

::

    vcpm dynamics SPEC.toml -o history.csv [--crack crack.csv] [--figure crack.png] [--vtk damage.vtp]
                            [--checkpoint FILE.npz] [--checkpoint-every N] [--resume] [--max-steps N]
                            [--progress] [--force]

``SPEC`` is a dynamics file (``studies.dynamicsfile``: the specimen, its loads, the failure
criterion and the run settings). Outputs: ``-o`` the time series of ``solvers.dynamics.run`` (one
row per record: energies, broken bonds, the reaction of each kinematic load, the crack tip and its
speed); ``--crack`` one row per broken bond (its particles, the midpoint ``x_m``, ``y_m`` (,
``z_m``) and the step and time at which it broke: the crack path); ``--figure`` the broken bonds
coloured by the time they broke (3D: seen along z); ``--vtk`` the particles of the final state
with the displacement, velocity and damage (the fraction of each particle's bonds that broke), for
ParaView. Every output is checked before any work and written atomically (``studies.outputs``).

Checkpoints. The run proceeds in segments of ``--checkpoint-every`` records (default a tenth of
the run) and writes a checkpoint (default ``<output>.ckpt.npz``: the state of
``solvers.dynamics_checkpoints`` and the time series so far) after each. It is checked with the
outputs (as for ``vcpm strength``, whose helpers it uses): an existing file is continued
(``--resume``) or replaced (``--force``) only if it is a checkpoint of ``vcpm dynamics``, and only
one written for the same file content (``studies.dynamicsfile``'s fingerprint). ``--max-steps``
stops early (rounded up to a whole record) and keeps the checkpoint; a run that completes deletes
it. A resumed run gives the same time series, bit for bit, as one that was never stopped.

Every error is one line on stderr with exit code 2 for bad input (``studies.cli``).
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from .cli_strength import _image_suffixes, _integer_at_least

__all__ = ["register", "run_dynamics", "main", "dynamics_checkpoint_meta", "CHECKPOINT_FORMAT"]

#: ``format`` of the meta entry of a ``vcpm dynamics`` checkpoint.
CHECKPOINT_FORMAT = "vcpm dynamics checkpoint/1"
_META_KEYS = ("format", "fingerprint", "step", "steps", "status", "columns", "integer_columns")


def register(subparsers):
    """Add the ``dynamics`` subcommand to an ``argparse`` subparsers object; returns its parser."""
    from .outputs import add_output_argument

    p = subparsers.add_parser("dynamics", help="explicit dynamics with bond breaking on a specimen (crack paths)",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("spec", help="dynamics file (.toml / .json, see studies.dynamicsfile)")
    add_output_argument(p, "-o", "--output", suffixes=(".csv",), help="time series")
    add_output_argument(p, "--crack", suffixes=(".csv",), help="broken bonds: the crack path")
    add_output_argument(p, "--figure", suffixes=_image_suffixes, help="figure of the broken bonds")
    add_output_argument(p, "--vtk", suffixes=(".vtp", ".vtu", ".vtk"), help="final state with damage (ParaView)")
    p.add_argument("--checkpoint", default=None, metavar="FILE",
                   help="checkpoint file (.npz; default: <output>.ckpt.npz); only a vcpm dynamics checkpoint is "
                        "ever replaced")
    p.add_argument("--checkpoint-every", type=_integer_at_least(1), default=None, metavar="N",
                   help="records between checkpoints (default: a tenth of the run)")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint")
    p.add_argument("--max-steps", type=_integer_at_least(1), default=None, metavar="N",
                   help="stop after this many steps (rounded up to a record; the checkpoint is kept for --resume)")
    p.add_argument("--progress", action="store_true", help="show a progress bar")
    p.set_defaults(func=run_dynamics, inputs=("spec",))
    return p


# -- checkpoints ----------------------------------------------------------------------------------------

def dynamics_checkpoint_meta(path) -> dict | None:
    """The meta entry of the ``vcpm dynamics`` checkpoint ``path``, or None when ``path`` is not one.
    Raises ``OSError`` when the file cannot be read."""
    import zipfile

    import numpy as np

    try:
        z = np.load(path, allow_pickle=False)
    except (ValueError, EOFError, zipfile.BadZipFile):
        return None
    if not hasattr(z, "files"):
        return None
    try:
        if "cli_meta" not in z.files or "history" not in z.files:
            return None
        meta = json.loads(str(z["cli_meta"]))
    except (ValueError, EOFError, zipfile.BadZipFile, KeyError, TypeError):
        return None
    finally:
        z.close()
    if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT or any(k not in meta for k in _META_KEYS):
        return None
    return meta


def _check_checkpoint(args, out: Path, inputs: tuple, fingerprint: str) -> tuple[Path, dict | None]:
    """The checkpoint path, checked with the outputs and inputs, and the meta of the file there (or None)."""
    from .outputs import OutputError, check_location, claimed_files, file_key

    ck = Path(args.checkpoint) if args.checkpoint is not None else Path(f"{out}.ckpt.npz")
    option = "--checkpoint" if args.checkpoint is not None else "--checkpoint` (default `<output>.ckpt.npz)"
    clash = claimed_files(args, inputs).get(file_key(ck))
    if clash is not None:
        raise OutputError(f"`{option}` {str(ck)!r} is also {clash}; give distinct files.")
    if ck.suffix.lower() != ".npz":
        raise OutputError(f"`{option}` must be a file name ending in .npz; got {str(ck)!r}.")
    check_location(ck, option=option)
    if not ck.exists():
        if args.resume:
            raise OutputError(f"--resume: there is no checkpoint {str(ck)!r}; drop --resume or give its "
                              "`--checkpoint`.")
        return ck, None
    if not ck.is_file():
        raise OutputError(f"`{option}` {str(ck)!r} exists and is not a regular file; give another file.")
    try:
        meta = dynamics_checkpoint_meta(ck)
    except OSError as exc:
        raise OutputError(f"`{option}` {str(ck)!r} cannot be read ({exc.strerror}); give another file.") from None
    if meta is None:
        raise OutputError(f"`{option}` {str(ck)!r} exists and is not a vcpm dynamics checkpoint; it is never "
                          "replaced or deleted (not even with --force): give another file.")
    if not args.resume and not args.force:
        raise OutputError(f"`{option}` {str(ck)!r} holds a run stopped at step {meta['step']} of {meta['steps']}; "
                          "pass --resume to continue it or --force to start over.")
    if args.resume and meta["fingerprint"] != fingerprint:
        raise OutputError(f"--resume: the checkpoint {str(ck)!r} was written for another content of "
                          f"{args.spec!r}; restore that file, or start over with --force.")
    return ck, meta


def _save_checkpoint(ck: Path, state, model, history, meta: dict) -> None:
    import numpy as np

    from solvers.dynamics_checkpoints import save_state

    ints = [c for c in history.columns if history[c].dtype.kind in "iu"]
    meta = dict(meta, format=CHECKPOINT_FORMAT, step=int(state.step), columns=list(history.columns),
                integer_columns=ints)
    save_state(state, model, ck, extra={"cli_meta": np.asarray(json.dumps(meta)),
                                        "history": history.to_numpy(dtype=np.float64)})


def _load_checkpoint(ck: Path, model):
    """(state, history) of a checkpoint (``--resume``)."""
    import numpy as np
    import pandas as pd

    from solvers.dynamics_checkpoints import load_state

    meta = dynamics_checkpoint_meta(ck)
    with np.load(ck, allow_pickle=False) as z:
        table = z["history"]
    history = pd.DataFrame(table, columns=meta["columns"])
    for c in meta["integer_columns"]:
        history[c] = history[c].astype(np.int64)
    return load_state(ck, model), history


# -- the run --------------------------------------------------------------------------------------------

def _with_speeds(history):
    """The crack speed recomputed over the whole series (the segments' first rows have no predecessor)."""
    if "crack_tip_m" in history:
        history = history.copy()
        tip, t = history["crack_tip_m"].to_numpy(), history["time_s"].to_numpy()
        speed = [math.nan] + [(tip[k] - tip[k - 1]) / (t[k] - t[k - 1]) if t[k] > t[k - 1] else math.nan
                              for k in range(1, len(t))]
        history["crack_speed_m_s"] = speed
    return history


def _simulate(spec, sp, plan, args, ck, resumed):
    """Run the segments from ``resumed`` ((state, history) or None); (state, history, last step, steps/s)."""
    import pandas as pd

    from solvers.dynamics import run

    dt, steps, every = plan
    r = spec.run
    last = steps if args.max_steps is None else min(steps, every * math.ceil(args.max_steps / every))
    segment = every * (args.checkpoint_every or max(1, math.ceil(steps / every / 10)))
    state, parts = (None, []) if resumed is None else (resumed[0], [resumed[1]])
    kw = dict(every=every, loads=spec.loads(), criteria=spec.criteria(), stretch=spec.stretch, damping=r["damping"],
              crack_direction=r["crack_direction"], crack_region=r["crack_region"], crack_origin=r["crack_origin"],
              threads=r["threads"])
    bar = None
    if args.progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=last, initial=0 if state is None else min(state.step, last), desc="dynamics", unit="step")
    done, wall = 0, 0.0
    try:
        while (0 if state is None else state.step) < last:
            n = min(segment, last - (0 if state is None else state.step))
            res = run(sp, dt, n, start=state, **kw)
            parts.append(res.history if state is None else res.history.iloc[1:])
            state, done, wall = res.state, done + n, wall + res.wall_time_s
            history = pd.concat(parts, ignore_index=True)
            _save_checkpoint(ck, state, sp.model, history,
                             dict(fingerprint=spec.fingerprint, steps=steps, status="running"))
            if bar is not None:
                bar.update(n)
                bar.set_postfix(broken=state.n_broken)
    finally:
        if bar is not None:
            bar.close()
    history = pd.concat(parts, ignore_index=True) if parts else None
    rate = sp.model.n_particles * done / wall if wall > 0 else math.nan
    return state, _with_speeds(history), last, rate


# -- outputs --------------------------------------------------------------------------------------------

def _midpoints(model):
    return model.positions[model.bonds[:, 0]] + 0.5 * model.vectors


def crack_table(model, state, dt: float):
    """One row per broken bond: ``bond``, ``i``, ``j``, the midpoint ``x_m``, ``y_m`` (, ``z_m``),
    ``step`` and ``time_s`` at which it broke, in the order they broke."""
    import numpy as np
    import pandas as pd

    broken = np.flatnonzero(state.broken_at >= 0)
    broken = broken[np.argsort(state.broken_at[broken], kind="stable")]
    mid = _midpoints(model)[broken]
    table = {"bond": broken, "i": model.bonds[broken, 0], "j": model.bonds[broken, 1]}
    table.update({f"{ax}_m": mid[:, k] for k, ax in enumerate("xyz"[: model.dim])})
    table.update(step=state.broken_at[broken], time_s=state.broken_at[broken] * dt)
    return pd.DataFrame(table)


def damage(model, state):
    """(n,) the fraction of each particle's bonds that broke."""
    import numpy as np

    n = model.n_particles
    ends = model.bonds[state.broken_at >= 0].ravel()
    return np.bincount(ends, minlength=n) / np.maximum(np.bincount(model.bonds.ravel(), minlength=n), 1)


def plot_crack(sp, crack, title: str, path) -> None:
    """The broken bonds' midpoints coloured by the time they broke, in the specimen's box (3D: along z)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    W, H = sp.size[0] * 1e3, sp.size[1] * 1e3
    fig, ax = plt.subplots(figsize=(6.0, max(2.5, 6.0 * H / W)))
    x = sp.model.positions
    ax.plot(x[:, 0] * 1e3, x[:, 1] * 1e3, ",", color="0.85", rasterized=True)
    if len(crack):
        sc = ax.scatter(crack["x_m"] * 1e3, crack["y_m"] * 1e3, c=crack["time_s"] * 1e6, s=2, cmap="viridis",
                        rasterized=True)
        fig.colorbar(sc, ax=ax, label="time broken [us]")
    ax.set(xlim=(0, W), ylim=(0, H), aspect="equal", xlabel="x [mm]", ylabel="y [mm]", title=title)
    ax.title.set_fontsize(8)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def _write_outputs(args, spec, sp, state, history, dt) -> None:
    from .outputs import atomic_output, write_text

    write_text(args.output, history.to_csv(index=False), force=args.force, option="-o/--output")
    print(f"wrote {args.output}")
    crack = crack_table(sp.model, state, dt)
    if args.crack:
        write_text(args.crack, crack.to_csv(index=False), force=args.force, option="--crack")
        print(f"wrote {args.crack}")
    if args.figure:
        m = sp.model
        title = (f"{Path(args.spec).name}: {m.structure}, {m.shells} shell(s), t = {state.time * 1e6:.1f} us, "
                 f"{state.n_broken:,} broken")
        with atomic_output(args.figure, force=args.force, option="--figure") as tmp:
            plot_crack(sp, crack, title, tmp)
        print(f"wrote {args.figure}")
    if args.vtk:
        from lattice.io import save_vtk

        with atomic_output(args.vtk, force=args.force, option="--vtk") as tmp:
            save_vtk(sp.model, tmp, point_data={"u": state.u, "v": state.v, "damage": damage(sp.model, state)})
        print(f"wrote {args.vtk}")


def _summary(spec, sp, state, history, plan, rate: float) -> str:
    import numpy as np

    dt, steps, _ = plan
    m = sp.model
    how = "" if spec.run["dt"] is not None else f" ({spec.run['dt_fraction']:g} x stable)"
    lines = [f"{m.n_particles:,} particles, {m.n_bonds:,} bonds ({m.structure}, {m.shells} shell(s)); dt = {dt:.4g} s"
             f"{how}, {steps:,} steps",
             f"t = {state.time * 1e6:.2f} us (step {state.step:,}): {state.n_broken:,} broken bonds"]
    if "crack_tip_m" in history:
        tip, t = history["crack_tip_m"].to_numpy(), history["time_s"].to_numpy()
        ok = np.isfinite(tip)
        if ok.sum() >= 2:
            k0 = int(np.flatnonzero(ok)[0])
            k1 = int(np.flatnonzero(ok & (tip >= np.nanmax(tip)))[0])  # the first record at the farthest tip
            speed = (tip[k1] - tip[k0]) / (t[k1] - t[k0]) if t[k1] > t[k0] else math.nan
            lines.append(f"crack tip at {tip[k1] * 1e3:.2f} mm along crack_direction at {t[k1] * 1e6:.1f} us; from "
                         f"{t[k0] * 1e6:.1f} us it moved at {speed:.0f} m/s on average")
        else:
            lines.append("no crack tip (no broken bond where the tip is tracked)")
    if math.isfinite(rate):
        lines.append(f"{rate:.3g} particle-steps/s")
    return "\n".join(lines)


def run_dynamics(args) -> int:
    """Handler of ``vcpm dynamics`` (``args`` from the parser of :func:`register`)."""
    from solvers.dynamics import specimen_masses
    from solvers.explicit import stable_time_step

    from .dynamicsfile import read_dynamics_file, run_plan
    from .outputs import OutputError

    if args.output is None:
        raise OutputError("`vcpm dynamics` needs `-o history.csv` (the time series).")
    path, out = Path(args.spec), Path(args.output)
    spec = read_dynamics_file(path)
    ck, meta = _check_checkpoint(args, out, (path,), spec.fingerprint)
    t0 = time.perf_counter()
    sp = spec.build()
    plan = run_plan(spec, stable_time_step(sp.model, specimen_masses(sp)))
    resumed = _load_checkpoint(ck, sp.model) if args.resume else None
    print(f"{path.name}: " + (f"resuming at step {resumed[0].step:,}" if resumed else "starting") +
          f" (built in {time.perf_counter() - t0:.1f} s)")
    state, history, last, rate = _simulate(spec, sp, plan, args, ck, resumed)
    print(_summary(spec, sp, state, history, plan, rate))
    _write_outputs(args, spec, sp, state, history, plan[0])
    if state.step < plan[1]:
        _save_checkpoint(ck, state, sp.model, history, dict(fingerprint=spec.fingerprint, steps=plan[1],
                                                             status="limit"))
        print(f"stopped at step {state.step:,} of {plan[1]:,} (--max-steps); the checkpoint {ck} is kept: continue "
              "with --resume (and --force to replace these outputs)")
    else:
        from ._cli_common import remove_checkpoint

        remove_checkpoint(ck, dynamics_checkpoint_meta)
    return 0


def main(argv=None) -> int:
    """Run ``dynamics`` alone (``python -m studies.cli_dynamics SPEC ...``), with the ``vcpm`` error handling."""
    from ._cli_common import make_parser, run_main

    return run_main(make_parser([register]), ["dynamics", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

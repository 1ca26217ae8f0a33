"""Checkpoints of a fracture run: written atomically, checked for form and for the problem before
any solve, resumed exactly (``solvers.fracture``)."""

from __future__ import annotations

import contextlib
import json
import math
import os
from dataclasses import replace

import numpy as np

from lattice.state import BondState
from rve.errors import InputError

from .events import ROW_KEYS, FractureState, freeze
from .problem import FractureProblem
from .settings import STATUSES
from .system import Solution, solve_state

__all__ = ["CheckpointError", "save_checkpoint", "load_checkpoint", "checkpoint_path", "CHECKPOINT_VERSION"]

#: Format of a checkpoint's metadata (``meta['version']``). Version 1 (no version key) stored no
#: settings, so a resume cannot check them; version 2 stores ``FractureProblem.checkpoint_settings``.
CHECKPOINT_VERSION = 2
_CHECKPOINT_ARRAYS = ("intact", "broken_at", "responses", "beta", "path_solve", "pc_built_on", "meta")
_META_COUNTS = ("event", "solves", "iterations", "pc_base_iters", "pc_builds")
_META_NUMBERS = ("load", "peak", "wall_time", "initial_stiffness")


class CheckpointError(InputError):
    """A checkpoint path or file that cannot be used: a directory, a missing directory, not a
    checkpoint, damaged, or written for another problem or other settings (the message says which)."""


def checkpoint_path(path) -> str:
    """``path`` as a string, refused when it is a directory or its directory does not exist."""
    if isinstance(path, bytes) or not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"`checkpoint` must be a file path (str or os.PathLike); got {type(path).__name__} {path!r}.")
    p = os.fspath(path)
    if not p:
        raise CheckpointError("`checkpoint` must be a file path; got ''.")
    if os.path.isdir(p):
        raise CheckpointError(f"`checkpoint` {p!r} is a directory; give a file in it, e.g. "
                              f"{os.path.join(p, 'fracture.ckpt.npz')!r}.")
    parent = os.path.dirname(os.path.abspath(p))
    if not os.path.isdir(parent):
        raise CheckpointError(f"`checkpoint` {p!r} is in a directory that does not exist ({parent!r}); create it "
                              "first.")
    return p


def save_checkpoint(state: FractureState, path) -> None:
    """Write ``state`` to ``path`` (.npz) atomically (a temporary file, then ``os.replace``).

    A failed write (a full disk, an interruption) leaves ``path`` as it was and no temporary file.
    """
    if not isinstance(state, FractureState):
        raise TypeError(f"`state` must be a FractureState; got {type(state).__name__}.")
    path = checkpoint_path(path)
    tmp = f"{path}.tmp-{os.getpid()}"
    meta = {
        "version": CHECKPOINT_VERSION, "fingerprint": state.problem.fingerprint,
        "settings": state.problem.checkpoint_settings(), "load": state.load, "event": state.event,
        "status": state.status, "peak": state.peak, "solves": state.solves, "iterations": state.iterations,
        "pc_base_iters": state.pc_base_iters, "pc_builds": state.pc_builds, "wall_time": state.wall_time,
        "initial_stiffness": state.initial_stiffness, "rows": list(state.rows),
    }
    beta = state.solution.beta
    arrays = {"intact": state.bonds.intact, "broken_at": state.broken_at, "responses": state.responses,
              "beta": np.zeros(0) if beta is None else beta, "path_solve": np.array(beta is not None),
              "pc_built_on": state.pc_built_on if state.pc_built_on is not None else np.zeros(0, bool),
              "meta": np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)}
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise


def _read_checkpoint(path: str) -> tuple[dict, dict]:
    """The arrays and the metadata of the checkpoint file ``path``, checked for form (not for a problem)."""
    def bad(what: str) -> CheckpointError:
        return CheckpointError(f"the checkpoint {path!r} {what}; delete it, or start again without `resume`.")

    if not os.path.isfile(path):
        raise bad("is not a file")
    try:
        z = np.load(path, allow_pickle=False)
    except Exception:  # not a zip / .npy (numpy then suggests allow_pickle), truncated, unreadable
        raise bad("is not a checkpoint (.npz) file written by solvers.fracture, or it is truncated") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise bad("holds one array (.npy), not a checkpoint (.npz)")
    arrays = {}
    with z:
        required = [k for k in _CHECKPOINT_ARRAYS if k not in ("beta", "path_solve")]  # version 1 may lack these
        missing = [k for k in required if k not in z.files]
        if missing:
            raise bad(f"lacks the array(s) {missing} (it has {sorted(z.files)})")
        for k in _CHECKPOINT_ARRAYS:
            if k not in z.files:
                continue
            try:
                arrays[k] = z[k]
            except ValueError as exc:
                if "allow_pickle" in str(exc):
                    raise bad(f"holds an object array {k!r} (pickled data, which is never loaded)") from None
                raise bad(f"has a damaged array {k!r} ({exc})") from None
            except Exception as exc:  # a bad CRC or a truncated member
                raise bad(f"has a damaged array {k!r} ({type(exc).__name__}: {exc})") from None
    return arrays, _read_meta(arrays["meta"], bad)


def _read_meta(raw: np.ndarray, bad) -> dict:
    """The checkpoint's metadata decoded and checked for form (``bad(what)`` makes the error)."""
    try:
        if raw.dtype != np.uint8 or raw.ndim != 1:
            raise ValueError
        meta = json.loads(raw.tobytes().decode("utf-8"))
    except ValueError:  # includes UnicodeDecodeError and JSONDecodeError
        raise bad("has unreadable metadata (`meta` must be JSON bytes)") from None
    if not isinstance(meta, dict):
        raise bad(f"has metadata of type {type(meta).__name__}, not a JSON object")
    version = meta.get("version", 1)
    if version not in (1, CHECKPOINT_VERSION):
        raise bad(f"has format version {version!r}; this vcpm reads versions 1 and {CHECKPOINT_VERSION}")
    keys = ("fingerprint", "status", "rows", *_META_COUNTS, *_META_NUMBERS) + (("settings",) if version > 1 else ())
    missing = [k for k in keys if k not in meta]
    if missing:
        raise bad(f"lacks the metadata {missing}")
    for k in _META_COUNTS:
        if isinstance(meta[k], bool) or not isinstance(meta[k], int) or meta[k] < 0:
            raise bad(f"has metadata `{k}` = {meta[k]!r}, not an integer >= 0")
    for k in _META_NUMBERS:
        v = meta[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (k != "initial_stiffness"
                                                                                          and v < 0):
            raise bad(f"has metadata `{k}` = {v!r}, not a finite "
                      "number" + (" >= 0" if k != "initial_stiffness" else ""))
    if not isinstance(meta["fingerprint"], str) or meta["status"] not in STATUSES:
        raise bad(f"has metadata fingerprint {meta['fingerprint']!r} / status {meta['status']!r} of the wrong kind")
    rows = meta["rows"]
    if (not isinstance(rows, list) or len(rows) != meta["event"]
            or not all(isinstance(r, dict) and all(k in r for k in ROW_KEYS) for r in rows)):
        raise bad(f"has {meta['event']} event(s) but not as many complete event records")
    if version > 1 and not isinstance(meta["settings"], dict):
        raise bad("has metadata `settings` that is not a table")
    return meta


def _check_checkpoint(path: str, arrays: dict, meta: dict, problem: FractureProblem) -> bool:
    """Refuse a checkpoint of another problem or other settings, or with arrays that do not fit;
    returns whether it holds a path solve."""
    if meta["fingerprint"] != problem.fingerprint:
        raise CheckpointError(f"the checkpoint {path!r} belongs to another model, criteria or path; delete it or "
                              "start again without `resume`.")
    if "settings" in meta:
        now = problem.checkpoint_settings()
        changed = [f"{k} = {meta['settings'].get(k)!r} in the checkpoint but {v!r} now" for k, v in now.items()
                   if meta["settings"].get(k) != v]
        if changed:
            raise CheckpointError(f"the checkpoint {path!r} was written with other settings ({'; '.join(changed)}): "
                                  "resume with the settings it was written with, or start again without `resume` "
                                  "(limits such as max_events, max_load, max_seconds, maxiter and threads may change).")
    m, n, d = problem.model.n_bonds, problem.model.n_particles, problem.model.dim

    def bad(name: str, want: str) -> CheckpointError:
        a = arrays[name]
        return CheckpointError(f"the checkpoint {path!r} has `{name}` of dtype {a.dtype} and shape {a.shape}; this "
                               f"problem needs {want}. It is damaged or of another problem: delete it, or start "
                               "again without `resume`.")

    path_solve = arrays.get("path_solve", np.array(False))
    arrays["path_solve"] = path_solve
    if path_solve.dtype != bool or path_solve.shape != ():
        raise bad("path_solve", "a bool scalar")
    path_solve = bool(path_solve)
    intact, broken_at = arrays["intact"], arrays["broken_at"]
    if intact.dtype != bool or intact.shape != (m,):
        raise bad("intact", f"bool ({m},)")
    if broken_at.dtype.kind != "i" or broken_at.shape != (m,) or not (
            np.all((broken_at >= -1) & (broken_at <= meta["event"])) and np.array_equal(broken_at < 0, intact)):
        raise bad("broken_at", f"integers ({m},) in [-1, {meta['event']}], -1 exactly on the intact bonds")
    nr = 1 if path_solve or problem.path.strain_controlled else len(problem.cases)
    resp = arrays["responses"]
    if resp.dtype != np.float64 or resp.shape != (nr, n, d) or not np.all(np.isfinite(resp)):
        raise bad("responses", f"finite float64 ({nr}, {n}, {d})")
    if path_solve:
        if not problem.path_rhs:
            raise bad("path_solve", "False (this run solves the unit responses: rhs='unit' or the direct solver)")
        beta, nq = arrays.get("beta", np.zeros(0)), problem.Q.shape[0]
        arrays["beta"] = beta
        if beta.dtype != np.float64 or beta.shape != (nq,) or not np.all(np.isfinite(beta)):
            raise bad("beta", f"finite float64 ({nq},)")
    built = arrays["pc_built_on"]
    if built.dtype != bool or built.shape not in ((0,), (m,)):
        raise bad("pc_built_on", f"bool (0,) or ({m},)")
    return path_solve


def load_checkpoint(path, problem: FractureProblem) -> FractureState:
    """The state saved by :func:`save_checkpoint` for ``problem``.

    Raises
    ------
    CheckpointError
        ``path`` is not a checkpoint file (a directory, another format, truncated, pickled arrays,
        missing keys, arrays that do not fit the problem), or it was written for another problem
        or with other :meth:`FractureProblem.checkpoint_settings`. Nothing is solved before these checks.
    """
    if not isinstance(problem, FractureProblem):
        raise TypeError(f"`problem` must be a FractureProblem; got {type(problem).__name__}.")
    path = checkpoint_path(path)
    arrays, meta = _read_checkpoint(path)
    path_solve = _check_checkpoint(path, arrays, meta, problem)
    intact, broken_at = arrays["intact"], arrays["broken_at"]
    responses, built = arrays["responses"], arrays["pc_built_on"]
    broken_at = broken_at.astype(np.int64)
    beta = arrays["beta"] if path_solve else None
    bonds = BondState(intact)
    built = built if built.size else None
    warm = Solution(responses, None, None, None, None, None, 0, beta=beta,
                    along_path=path_solve or problem.path.strain_controlled)
    # the same kind of solve as the one saved (a state after init or a final check holds unit responses)
    solved, built2, base, _ = solve_state(problem, bonds, warm, built, meta["pc_base_iters"], unit=not path_solve)
    # the re-solve only recomputes derived arrays: its warm start is already converged
    freeze(broken_at, built)
    solved = replace(solved, responses=responses, beta=beta).freeze()
    return FractureState(problem, bonds, broken_at, solved, load=float(meta["load"]), event=meta["event"],
                         status=meta["status"], peak=float(meta["peak"]), rows=tuple(meta["rows"]),
                         solves=meta["solves"], iterations=meta["iterations"], pc_built_on=built,
                         pc_base_iters=meta["pc_base_iters"], pc_builds=meta["pc_builds"],
                         wall_time=float(meta["wall_time"]), initial_stiffness=float(meta["initial_stiffness"]))


# -- drivers ---------------------------------------------------------------------------------------------

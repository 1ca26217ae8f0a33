"""Running a fracture problem to the end: limits, progress, checkpoints, threads (``solvers.fracture``)."""

from __future__ import annotations

import os
import time
from dataclasses import replace

import numpy as np

from lattice.model import ParticleModel
from rve.errors import InputError

from .._validation import as_count, as_flag, as_real_in
from ..loading import LoadPath
from .checkpoints import checkpoint_path, load_checkpoint, save_checkpoint
from .events import start, step
from .problem import _check_model, _check_settings, make_problem
from .results import FractureResult, result
from .settings import SERIAL_MAX_DOF, FractureSettings

__all__ = ["run", "strength"]


def run(model: ParticleModel, criteria, path: LoadPath, *, materials=None, settings: FractureSettings | None = None,
        thresholds: np.ndarray | None = None, checkpoint=None, checkpoint_every: int = 50,
        checkpoint_seconds: float = 60.0, resume: bool = False, progress: bool = False, callback=None,
        max_seconds: float | None = None) -> FractureResult:
    """Run events until complete failure or a limit; returns the :class:`FractureResult`.

    Parameters
    ----------
    model, criteria, path, materials, settings, thresholds : as :func:`init`.
    checkpoint : file (.npz) written atomically every ``checkpoint_every`` events or
        ``checkpoint_seconds`` seconds, whichever comes first, and at the end. A directory, or a
        file in a directory that does not exist, is refused before anything is solved.
    checkpoint_every : integer >= 1; checkpoint_seconds : number > 0 [s].
    resume : continue from ``checkpoint`` if it exists. It must belong to the same problem and
        have been written with the same :meth:`FractureProblem.checkpoint_settings` (stop_ratio,
        tie_tol, rtol, rebuild_factor, solver, right-hand sides, preconditioner, measure); the
        limits may change. A run stopped at a limit (status 'limit') continues under the current
        limits, so that resuming with a larger ``max_events`` / ``max_load`` / ``max_seconds`` goes on
        exactly as a run that was never stopped.
    progress : tqdm progress bar (events, broken bonds, stress).
    callback : optional ``callback(state)`` after every event.
    max_seconds : stop (status 'limit') once this call's wall time exceeds it (checked between
        events; a resumed run gets the budget afresh). None: no limit.

    Raises
    ------
    TypeError, InputError
        A bad argument (named in the message), before any solve.
    CheckpointError
        An unusable checkpoint path, or a checkpoint that cannot be resumed (:func:`load_checkpoint`).
    """
    _check_model(model)
    settings = FractureSettings() if settings is None else settings
    _check_settings(settings)
    if checkpoint is not None:
        checkpoint = checkpoint_path(checkpoint)
    checkpoint_every = as_count(checkpoint_every, "checkpoint_every")
    checkpoint_seconds = as_real_in(checkpoint_seconds, "checkpoint_seconds", 0.0)
    resume, progress = as_flag(resume, "resume"), as_flag(progress, "progress")
    if resume and checkpoint is None:
        raise InputError("`resume` needs a `checkpoint` file.")
    if callback is not None and not callable(callback):
        raise TypeError(f"`callback` must be None or a callable callback(state); got {type(callback).__name__}.")
    if max_seconds is not None:
        max_seconds = as_real_in(max_seconds, "max_seconds", 0.0)
    threads = settings.threads
    if threads == "auto":
        threads = 1 if model.n_dof <= SERIAL_MAX_DOF else None
    args = (model, criteria, path, materials, settings, thresholds, checkpoint, checkpoint_every, checkpoint_seconds,
            resume, progress, callback, max_seconds)
    if threads is None:
        return _run(*args)
    import numba

    old = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        return _run(*args)
    finally:
        numba.set_num_threads(old)


def _run(model, criteria, path, materials, settings, thresholds, checkpoint, checkpoint_every, checkpoint_seconds,
         resume, progress, callback, max_seconds) -> FractureResult:
    pb = make_problem(model, criteria, path, materials, settings, thresholds)
    if resume and os.path.exists(checkpoint):
        state = load_checkpoint(checkpoint, pb)
        if state.status == "limit":  # the limits are the current run's: checked below
            state = replace(state, status="loading")
    else:
        state = start(pb)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(desc="fracture", unit="event", initial=state.event)
    last_save, last_event = time.monotonic(), state.event
    t_start = time.monotonic()
    while not state.done:
        if ((settings.max_events is not None and state.event >= settings.max_events)
                or (max_seconds is not None and time.monotonic() - t_start > max_seconds)):
            state = replace(state, status="limit")
            break
        state = step(state)
        if callback is not None:
            callback(state)
        if bar is not None:
            bar.update(1)
            if state.rows:
                bar.set_postfix(broken=state.n_broken, stress=f"{state.rows[-1]['stress_critical'] / 1e6:.4g} MPa",
                                refresh=False)
        if checkpoint is not None and (state.event - last_event >= checkpoint_every
                                       or time.monotonic() - last_save >= checkpoint_seconds):
            save_checkpoint(state, checkpoint)
            last_save, last_event = time.monotonic(), state.event
    if bar is not None:
        bar.close()
    if checkpoint is not None:
        save_checkpoint(state, checkpoint)
    return result(state)


def strength(model: ParticleModel, criteria, path: LoadPath, **kwargs) -> float:
    """Peak path stress [Pa] of :func:`run` (all keyword arguments passed on)."""
    return run(model, criteria, path, **kwargs).strength

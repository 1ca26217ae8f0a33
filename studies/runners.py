"""Running a study: one case (on the driver or a Dask worker) and the serial and Dask drivers.

:func:`execute_case` runs every computation of one case into a flat record and never raises for
a failing case; :func:`run_study` runs the cases a store does not hold yet, serially or on Dask,
and only the driver writes the store, each case as soon as it finishes, so results are identical
whether the cases ran serially or on Dask. A Dask worker that dies loses only its case, which the
scheduler reruns on another worker (a case that kills workers repeatedly is recorded as failed
with ``KilledWorker``).
"""

from __future__ import annotations

import json
import math
import numbers
import os
import sys
import time
import traceback
import warnings
from collections.abc import Callable, Mapping

import numpy as np

from rve.errors import InputError

from .computations import CaseContext, computations
from .provenance import peak_rss_mib, provenance, reset_peak_rss
from .spec import Case, StudyError, canonical_json, load_study
from .store import Store, StoreCorruptError, check_value

__all__ = ["run_study", "execute_case", "SchedulerError"]


class SchedulerError(InputError):
    """The Dask scheduler cannot be reached or a local cluster cannot be started."""


def _solver_columns(diag: list[dict]) -> dict:
    if not diag:
        return {"solver_method": None, "solver_preconditioner": None, "solver_iterations": None,
                "solver_residual": None, "solver_converged": None}
    return {
        "solver_method": ",".join(sorted({d["method"] for d in diag})),
        "solver_preconditioner": ",".join(sorted({d["preconditioner"] for d in diag})),
        "solver_iterations": int(sum(d["iterations"] for d in diag)),
        "solver_residual": float(max(d["residual"] for d in diag)),
        "solver_converged": bool(all(d["converged"] for d in diag)),
    }


_WARM: set = set()



def _warm_up(case: Case) -> float:
    """Compile (or load from numba's cache) the kernels of this lattice and solver once per process.

    Without it the first case of every process would carry seconds of JIT time in its
    ``wall_s``; the warm-up homogenizes a 4-cell homogeneous block with the case's structure and
    solver options and returns its duration (stored as ``warmup_s``, not part of ``wall_s``).
    """
    sig = (case.lattice.structure, case.solve.method, case.solve.preconditioner)
    if sig in _WARM:
        return 0.0
    _WARM.add(sig)
    import lattice
    import rve
    import solvers

    t0 = time.perf_counter()
    dim = 2 if case.lattice.structure in ("hex", "square") else 3
    model = lattice.discretize(rve.homogeneous(rve.Isotropic(70e9, 0.3), dim=dim), case.lattice.structure, cells=4)
    opts = {**case.solve.kwargs(), "rtol": 1e-3, "maxiter": None}
    if opts["method"] == "auto":
        opts["method"] = "cg"  # the path of every model above a few thousand particles
    for only in (None, "KG"):
        solvers.homogenize(model, only=only, **opts)
    return time.perf_counter() - t0


def _short_traceback(err: BaseException, frames: int = 6) -> str:
    lines = traceback.format_exception(err)
    return "".join(lines[:1] + (["  ...\n"] if len(lines) > frames + 1 else []) + lines[1:][-frames:])


def _check_result(name: str, out) -> None:
    """Refuse a computation result the store could not give back exactly (the case then fails)."""
    if not isinstance(out, Mapping):
        raise TypeError(f"computation {name!r} must return a dict; got {type(out).__name__}.")
    for k, v in out.items():
        if not isinstance(k, str) or not k:
            raise TypeError(f"computation {name!r} must return a dict with non-empty string keys; got key {k!r}.")
        try:
            check_value(k, v)
        except TypeError as exc:
            raise TypeError(f"computation {name!r} returned an unstorable value: {exc}") from None


def _error_columns(err: BaseException) -> dict:
    return {"status": "failed", "error_type": type(err).__name__, "error_message": str(err) or repr(err),
            "error_traceback": _short_traceback(err)}


def _same_value(a, b) -> bool:
    try:
        return bool(np.all(np.asarray(a) == np.asarray(b)))
    except Exception:  # noqa: BLE001 - values that cannot be compared are not the same
        return False


def execute_case(case: Case, comps: tuple) -> dict:
    """Run every computation of ``case``; a flat record (never raises for a failing case).

    The record holds the axis values, the results, ``status`` ('ok' or 'failed' with
    ``error_type``, ``error_message``, ``error_traceback``), timings, peak memory, solver
    diagnostics, warnings raised during the case and the provenance columns.

    ``peak_rss_MiB`` is the resident high-water mark of the process during the case (Linux:
    ``VmHWM`` after resetting it through ``/proc/self/clear_refs``; elsewhere the process
    maximum so far). It is per process: on a Dask worker with several threads, cases running at
    the same time share it (``workers=N`` starts one thread per worker process for this reason).
    """
    try:
        warmup = _warm_up(case)
    except Exception:  # noqa: BLE001 - best effort: the case itself reports any real problem
        warmup = float("nan")
    reset = reset_peak_rss()
    started = time.time()
    t0 = time.perf_counter()
    ctx = CaseContext(case)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        results, origin, err = _run_computations(ctx, case, comps)
    head = {"case_index": case.index, "study": case.study, **dict(case.values)}
    tail = {
        "wall_s": time.perf_counter() - t0, "scene_s": ctx.timings["scene_s"], "build_s": ctx.timings["build_s"],
        "solve_s": ctx.timings["solve_s"], "warmup_s": warmup, "peak_rss_MiB": peak_rss_mib(reset),
        "warnings": "; ".join(sorted({f"{w.category.__name__}: {w.message}" for w in caught})) or None,
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(started)),
        "params_json": canonical_json(case.params()),
        **_solver_columns(ctx.diagnostics), **provenance(),
    }
    err = err or _column_clash(results, origin, dict(case.values), tail)
    rec = {**head, **results, **_OK} if err is None else {**head, **_error_columns(err)}
    rec.update(tail)
    return rec


_OK = {"status": "ok", "error_type": None, "error_message": None, "error_traceback": None}


def _run_computations(ctx: CaseContext, case: Case, comps: tuple) -> tuple[dict, dict, BaseException | None]:
    """(results, computation of each result column, the error that stopped the case or None)."""
    results: dict = {}
    origin: dict = {}
    try:
        for comp, (name, _, opts) in zip(comps, case.compute):
            out = comp.func(ctx, **json.loads(opts))
            _check_result(name, out)
            clash = sorted(set(out) & set(results))
            if clash:
                raise StudyError(f"computations {origin[clash[0]]!r} and {name!r} both return {clash}.")
            results.update(out)
            origin.update(dict.fromkeys(out, name))
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:  # a failing case is recorded, the sweep goes on
        return results, origin, exc
    return results, origin, None


def _column_clash(results: dict, origin: dict, axes: dict, tail: dict) -> StudyError | None:
    """The error of results that would replace a column the runner writes or change an axis value."""
    clash = sorted(set(results) & {"case_index", "study", *_OK, *tail, "key"})
    if clash:
        return StudyError(f"computation {origin[clash[0]]!r} returns {clash}, column(s) the runner writes itself; "
                          "rename them.")
    # a result named like an axis column may repeat its value (`estimates` gives `n_grains` again), never change it
    changed = sorted(k for k in set(results) & set(axes) if not _same_value(results[k], axes[k]))
    if changed:
        return StudyError(f"computation {origin[changed[0]]!r} returns {changed}, the column(s) of an axis, with "
                          f"another value ({results[changed[0]]!r} against the axis value {axes[changed[0]]!r}); "
                          "rename the result.")
    return None


# ------------------------------------------------------------------------------------------------
# driver


def _failure_record(case: Case, exc: BaseException) -> dict:
    """Record for a case whose task died outside :func:`execute_case` (e.g. a Dask KilledWorker)."""
    return {"case_index": case.index, "study": case.study, **dict(case.values), "status": "failed",
            "error_type": type(exc).__name__, "error_message": str(exc) or repr(exc), "error_traceback": None,
            "params_json": canonical_json(case.params()), **provenance()}


def _store_case(st: Store, case: Case, rec: dict) -> dict:
    """Write ``rec``; a record the store refuses (a value :func:`execute_case` did not see, e.g.
    from a replaced computation wrapper) is stored as the failure it is. Returns what was stored."""
    try:
        st.write_case(case.key, rec)
    except TypeError as exc:
        keep = {k: rec[k] for k in ("wall_s", "peak_rss_MiB", "started_utc") if k in rec}
        rec = {**_failure_record(case, exc), **keep, "error_traceback": _short_traceback(exc)}
        st.write_case(case.key, rec)
    return rec


class _Progress:
    def __init__(self, total: int, initial: int, enabled: bool, workers: int):
        self.done = self.failed = 0
        self.workers = workers
        self.todo = total - initial
        self.bar = None
        if enabled:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, initial=initial, unit="case", desc="cases", dynamic_ncols=True,
                            file=sys.stderr)
            self._postfix()

    def _postfix(self):
        running = min(self.workers, self.todo - self.done)
        self.bar.set_postfix_str(f"failed={self.failed} running={running}")

    def update(self, rec: dict):
        self.done += 1
        self.failed += rec["status"] == "failed"
        if self.bar is not None:
            self._postfix()
            self.bar.update(1)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _check_run_options(client, scheduler, workers, connect_timeout) -> None:
    """Refuse bad runner options before the store is touched."""
    given = [n for n, v in (("client", client), ("scheduler", scheduler), ("workers", workers)) if v is not None]
    if len(given) > 1:
        raise StudyError(f"give at most one of `client`, `scheduler` and `workers`; got {given}.")
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler):
        raise StudyError(f"`scheduler` must be an address such as 'tcp://host:8786'; got {scheduler!r}.")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, numbers.Integral) or workers < 1):
        raise StudyError(f"`workers` must be a positive integer; got {workers!r}.")
    t = connect_timeout
    if isinstance(t, bool) or not isinstance(t, numbers.Real) or not (math.isfinite(t) and t > 0):
        raise StudyError(f"`connect_timeout` must be a positive number of seconds; got {t!r}.")


def _connect(client, scheduler, workers, connect_timeout):
    """(client, owned objects to close) for the Dask options, or (None, []) for a serial run."""
    if client is not None:
        return client, []
    if scheduler is None and workers is None:
        return None, []
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - dask is a dependency
        raise SchedulerError("running on Dask needs `dask[distributed]`: pip install 'dask[distributed]'.") from None
    if scheduler is not None:
        try:
            c = Client(scheduler, timeout=connect_timeout)
        except (OSError, TimeoutError) as exc:
            raise SchedulerError(f"cannot reach the Dask scheduler at {scheduler!r} within {connect_timeout} s "
                                 f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}).") from None
        return c, [c]
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0")
    c = Client(cluster)
    return c, [c, cluster]


def run_study(study, store, *, client=None, scheduler: str | None = None, workers: int | None = None,
              retry_failed: bool = False, progress: bool = True, log: Callable[[str], None] | None = None,
              connect_timeout: float = 10.0):
    """Run the cases of ``study`` that ``store`` does not hold yet; return the study's table.

    Parameters
    ----------
    study : path, dict or Study
        A study file (TOML/JSON), its dict, or a :class:`Study`.
    store : path-like
        Store directory (created if missing; see :mod:`studies.store`).
    client : dask.distributed.Client, optional
        Run cases on this cluster.
    scheduler : str, optional
        Address of a Dask scheduler to connect to (``tcp://host:8786``).
    workers : int, optional
        Start a local Dask cluster with this many worker processes (one thread each).
    retry_failed : bool
        Rerun cases recorded as failed (otherwise they are kept and skipped).
    progress : bool
        Show a tqdm bar (cases done, failed, running, ETA) on stderr.
    log : callable, optional
        Receives one-line summaries (cases to run, reused, the end result); e.g. ``print``.
    connect_timeout : float
        Seconds to wait for ``scheduler``.

    Returns
    -------
    pandas.DataFrame
        One row per case of the study, in case order (see :func:`studies.store.load`).

    Raises
    ------
    StudyError
        Invalid study or runner options (before the store is touched and any case runs).
    SchedulerError
        ``scheduler`` cannot be reached.
    studies.store.StoreError
        A store file is damaged, the store has another format or another run holds it.
    """
    _check_run_options(client, scheduler, workers, connect_timeout)
    study = load_study(study)
    say, cases = log or (lambda s: None), study.cases()
    comps = tuple(computations()[n] for n, _ in study.compute)
    st = Store(store, create=True)
    with st.writing():
        st.write_study(study.to_json())
        todo = _plan(st, study, cases, retry_failed, say)
        t0 = time.perf_counter()
        dask_client, owned = _connect(client, scheduler, workers, connect_timeout) if todo else (None, [])
        try:
            _run_cases(st, cases, todo, comps, dask_client, progress, say)
        finally:
            for o in owned:
                o.close()
        df = st.load([c.key for c in cases])
    n_fail = int((df["status"] == "failed").sum()) if len(df) else 0
    say(f"done in {time.perf_counter() - t0:.1f} s: {len(todo)} computed, {n_fail} failed, "
        f"{len(cases) - len(todo)} reused; {len(df)} rows in {st.path}")
    return df


def _plan(st: Store, study, cases: list, retry_failed: bool, say) -> list:
    """The cases to run (a damaged file of this study is reported, never recomputed silently)."""
    status = st.status()
    corrupt = []
    for c in cases:
        if c.key in status:
            try:
                st.read_case(c.key)
            except StoreCorruptError as exc:
                corrupt.append(str(exc))
    if corrupt:
        raise StoreCorruptError(corrupt[0] + (f" ({len(corrupt) - 1} more damaged files)" if len(corrupt) > 1 else ""))
    todo = [c for c in cases if status.get(c.key) is None or (retry_failed and status[c.key] == "failed")]
    n_ok = sum(status.get(c.key) == "ok" for c in cases)
    n_failed_kept = sum(status.get(c.key) == "failed" for c in cases) - (
        sum(status.get(c.key) == "failed" for c in todo))
    say(f"study {study.name!r}: {len(cases)} cases; {n_ok} already in {st.path}"
        + (f", {n_failed_kept} failed kept (--retry-failed reruns them)" if n_failed_kept else "")
        + f"; {len(todo)} to run")
    return todo


def _run_cases(st: Store, cases: list, todo: list, comps: tuple, dask_client, progress: bool, say) -> None:
    """Run ``todo`` serially (``dask_client`` None) or on Dask, storing each case as it finishes."""
    nw = 1 if dask_client is None else max(1, sum(dask_client.nthreads().values()))
    if dask_client is not None:
        say(f"running on Dask: {dask_client.scheduler.address if hasattr(dask_client, 'scheduler') else ''} "
            f"({nw} worker threads)")
    bar = _Progress(len(cases), len(cases) - len(todo), progress and bool(todo), nw)
    try:
        if dask_client is None:
            for c in todo:
                rec = _store_case(st, c, execute_case(c, comps))
                bar.update(rec)
        else:
            _run_dask(dask_client, todo, comps, st, bar)
    finally:
        bar.close()


def _run_dask(client, todo, comps, st: Store, bar: _Progress) -> None:
    from dask.distributed import as_completed

    futures = {}
    for c in todo:
        fut = client.submit(execute_case, c, comps, pure=False, key=f"vcpm-case-{c.key}-{os.getpid()}-{time.time_ns()}")
        futures[fut] = c
    try:
        for fut in as_completed(futures):
            c = futures[fut]
            try:
                rec = fut.result()
            except (KeyboardInterrupt, SystemExit):
                raise
            except BaseException as exc:  # the task itself died (KilledWorker, a lost connection)
                rec = _failure_record(c, exc)
            bar.update(_store_case(st, c, rec))
    finally:
        client.cancel(list(futures))

"""Parameter sweeps: a pure ``run_case(params) -> dict`` mapped over a grid into a DataFrame."""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterable, Mapping

import pandas as pd

from .provenance import vcpm_version

__all__ = ["grid", "sweep"]


def grid(**axes: Iterable) -> list[dict]:
    """Cartesian product of keyword axes: ``grid(phi=[0.1, 0.2], seed=[0, 1])`` -> 4 dicts."""
    for k, v in axes.items():
        if isinstance(v, (str, bytes)) or not isinstance(v, Iterable):
            raise TypeError(f"axis `{k}` must be an iterable of values; got {type(v).__name__}.")
    keys = list(axes)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(list(axes[k]) for k in keys))]


def sweep(cases: Iterable[Mapping], run_case: Callable[[dict], dict], *, progress: bool = True,
          client=None) -> pd.DataFrame:
    """Run ``run_case`` on every parameter dict and return one row per run.

    Each row holds the parameters, the returned values, ``wall_time_s`` and ``vcpm_version``.
    ``client`` (a ``dask.distributed.Client``) runs the cases on a cluster instead of in-process;
    results keep the input order either way.
    """
    ver = vcpm_version()
    cases = [dict(c) for c in cases]

    def _one(params):
        t0 = time.perf_counter()
        out = run_case(dict(params))
        if not isinstance(out, Mapping):
            raise TypeError(f"`run_case` must return a dict; got {type(out).__name__}.")
        return {**params, **out, "wall_time_s": time.perf_counter() - t0, "vcpm_version": ver}

    if client is not None:
        futures = client.map(_one, cases, pure=False)
        rows = client.gather(futures)
    else:
        it = cases
        if progress:
            from tqdm.auto import tqdm

            it = tqdm(cases, desc="cases", leave=False)
        rows = [_one(c) for c in it]
    return pd.DataFrame(rows)

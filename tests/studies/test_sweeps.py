"""studies.sweeps.sweep: the in-memory map of a pure run_case over a parameter grid."""

import pandas as pd
import pytest

from studies.sweeps import grid, sweep


def test_grid_is_the_cartesian_product_in_axis_order():
    cases = grid(phi=[0.1, 0.2], seed=[0, 1, 2])
    assert len(cases) == 6
    assert cases[0] == {"phi": 0.1, "seed": 0} and cases[1] == {"phi": 0.1, "seed": 1} and cases[-1] == {"phi": 0.2, "seed": 2}


@pytest.mark.parametrize("bad", ["abc", 3, None])
def test_grid_refuses_an_axis_that_is_not_a_list_of_values(bad):
    with pytest.raises(TypeError, match="axis `x` must be an iterable of values"):
        grid(x=bad)


def _square(p):
    return {"y": p["x"] ** 2}


def test_sweep_keeps_order_and_adds_parameters_time_and_version():
    df = sweep(grid(x=[3, 1, 2]), _square, progress=False)
    assert isinstance(df, pd.DataFrame) and df.x.tolist() == [3, 1, 2] and df.y.tolist() == [9, 1, 4]
    assert (df.wall_time_s >= 0).all() and df.vcpm_version.nunique() == 1


def test_sweep_does_not_let_run_case_change_the_parameters():
    def mutate(p):
        p["x"] = -1
        return {"y": 0}

    df = sweep([{"x": 5}], mutate, progress=False)
    assert df.x.tolist() == [5]


def test_run_case_must_return_a_mapping():
    with pytest.raises(TypeError, match="must return a dict; got int"):
        sweep([{"x": 1}], lambda p: 1, progress=False)


class _FakeClient:
    """The two methods of dask.distributed.Client that sweep uses, run in process (in reverse, to
    show the result order does not depend on completion order)."""

    def map(self, f, cases, pure=False):
        return [(f, c) for c in cases]

    def gather(self, futures):
        done = {id(fc): fc[0](fc[1]) for fc in reversed(futures)}
        return [done[id(fc)] for fc in futures]


def test_sweep_through_a_client_keeps_the_input_order():
    df = sweep(grid(x=[4, 2, 7]), _square, client=_FakeClient())
    assert df.x.tolist() == [4, 2, 7] and df.y.tolist() == [16, 4, 49]

"""Studies on Dask: a LocalCluster gives the serial results, a dying worker loses only its case."""

import pandas as pd
import pytest

from studies.cli_studies import main as cli_main
from studies.runners import SchedulerError, run_study
from tests.studies import study_helpers as H

# local Dask clusters (2-46 s per test in the full run on 2 shared cores)
pytestmark = pytest.mark.slow

VALUE_COLUMNS = ["volume_fraction", "seed", "cells", "K_Pa", "G_Pa", "E_Pa", "nu", "particles", "bonds",
                 "phi_discrete", "K_hs_lower_Pa", "K_mt_Pa", "status", "key"]


@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("dask.distributed")
    import cloudpickle

    cloudpickle.register_pickle_by_value(H)  # the test computations travel with the tasks
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def test_dask_equals_serial_and_a_dying_worker_loses_only_its_case(client, tmp_path):
    marks = tmp_path / "marks"
    marks.mkdir()
    log = tmp_path / "count.log"
    study = H.tiny_study(phis=(0.1, 0.2), seeds=(0, 1), cells=(4,),
                         compute={"KG": {}, "bounds": {}, "estimates": {}, "count": {"log": str(log)},
                                  "crash_once": {"marker_dir": str(marks), "index": 1}})
    dist = run_study(study, tmp_path / "dask", client=client, progress=False)
    assert (marks / "crashed1").exists()  # case 1 killed its worker once ...
    assert (dist.status == "ok").all() and len(dist) == 4  # ... and was rerun on a live worker
    # case 1 started twice (the attempt that died, then the rerun); every other case ran once
    assert sorted(int(x) for x in log.read_text().split()) == [0, 1, 1, 2, 3]
    serial = run_study(study, tmp_path / "serial", progress=False)
    pd.testing.assert_frame_equal(dist[VALUE_COLUMNS], serial[VALUE_COLUMNS])
    assert set(dist.pid) != set(serial.pid)  # really computed elsewhere


def test_unreachable_scheduler_is_a_one_line_error(tmp_path, capsys):
    study = H.tiny_study(phis=(0.1,))
    with pytest.raises(SchedulerError, match="cannot reach the Dask scheduler at 'tcp://127.0.0.1:9'"):
        run_study(study, tmp_path / "s", scheduler="tcp://127.0.0.1:9", connect_timeout=1, progress=False)
    import json

    f = tmp_path / "study.json"
    f.write_text(json.dumps(study))
    code = cli_main(["sweep", str(f), "--store", str(tmp_path / "s2"), "--scheduler", "tcp://127.0.0.1:9",
                     "--connect-timeout", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("error: cannot reach the Dask scheduler")


def test_workers_option_starts_a_local_cluster_and_closes_it(tmp_path, capsys):
    import json

    study = H.tiny_study(phis=(0.1, 0.2), compute=("KG", "bounds", "estimates"))
    f = tmp_path / "study.json"
    f.write_text(json.dumps(study))
    assert cli_main(["sweep", str(f), "--store", str(tmp_path / "s"), "--workers", "2"]) == 0
    out = capsys.readouterr().out
    assert "running on Dask" in out and "2 computed, 0 failed" in out
    serial = run_study(study, tmp_path / "serial", progress=False)
    dist = run_study(study, tmp_path / "s", progress=False)  # nothing left to run
    pd.testing.assert_frame_equal(dist[VALUE_COLUMNS], serial[VALUE_COLUMNS])
    assert not set(dist.pid) & set(serial.pid)

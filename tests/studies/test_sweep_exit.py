"""`vcpm sweep` exit codes are exact, run after run (issue 18: exit 134 after the work was done).

The abort came from an Arrow pool thread of ``pq.read_table`` that still released the Python buffer
it had read from while the interpreter finalized ("terminate called without an active exception",
SIGABRT, exit 134). It hit 2 of 15 resumes after SIGKILL and 9 of 30 runs on a store with a
truncated case file: every scenario where the store is read just before the process exits. The
deterministic guard is ``test_store.py::test_store_reads_and_writes_start_no_arrow_thread``; this
file runs the failing scenarios through the real command line, repeatedly, and checks each exit
code exactly.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from studies.runners import run_study
from tests.studies import study_helpers as H

# 2 x RUNS interpreter starts per test (81-95 s per test at RUNS = 6 in the full run on 2 shared cores)
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
#: `vcpm` with the test computations registered (for the hanging case of the SIGKILL scenario)
CLI = ("import sys, tests.studies.study_helpers; from studies.cli import main; sys.exit(main(sys.argv[1:]))",)
RUNS = 3


def _sweep(study: Path, store: Path, timeout=300):
    return subprocess.run([sys.executable, "-c", *CLI, "sweep", str(study), "--store", str(store)], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("exit")
    study = tmp / "study.json"
    study.write_text(json.dumps(H.tiny_study(phis=(0.1, 0.2))))
    run_study(study, tmp / "complete", progress=False)
    shutil.copytree(tmp / "complete", tmp / "truncated")
    victim = sorted((tmp / "truncated" / "cases").glob("*.parquet"))[0]
    victim.write_bytes(victim.read_bytes()[:100])
    return study, tmp / "complete", tmp / "truncated", victim


def test_sweep_exit_codes_are_exact_run_after_run(stores):
    study, complete, truncated, victim = stores
    for i in range(RUNS):
        bad = _sweep(study, truncated)
        assert bad.returncode == 2, (i, bad.returncode, bad.stderr)
        assert bad.stderr.splitlines() == [bad.stderr.strip()], bad.stderr  # one line, no abort message
        assert bad.stderr.startswith("error: store file "), bad.stderr
        assert victim.name in bad.stderr and "terminate called" not in bad.stderr
        good = _sweep(study, complete)
        assert good.returncode == 0, (i, good.returncode, good.stderr)
        assert good.stderr == "" and "2 reused" in good.stdout, (good.stdout, good.stderr)


def test_a_resume_after_sigkill_exits_0(tmp_path):
    marks = tmp_path / "marks"
    marks.mkdir()
    study = tmp_path / "study.json"
    study.write_text(json.dumps(H.tiny_study(phis=(0.1, 0.2, 0.3), compute={
        "KG": {}, "hang": {"marker_dir": str(marks), "index": 1}})))
    (marks / "hang").touch()
    proc = subprocess.Popen([sys.executable, "-c", *CLI, "sweep", str(study), "--store", str(tmp_path / "st")],
                            cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    H.sigkill_when(proc, marks / "started", "the hanging case")
    (marks / "hang").unlink()
    for i in range(3):  # the first resume computes the killed case and the rest, the others reuse all
        r = _sweep(study, tmp_path / "st")
        assert r.returncode == 0 and r.stderr == "", (i, r.returncode, r.stderr)
        assert ("2 computed" if i == 0 else "3 reused") in r.stdout, r.stdout

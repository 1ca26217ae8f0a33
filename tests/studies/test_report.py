"""Study reports: the HTML parses, every figure exists, the tables equal the store, Chromium renders it."""

import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import solvers
import studies
from studies.cli_studies import main as cli_main
from studies.report import scalar_columns
from studies.runners import run_study
from studies.units import display_frame
from tests.studies import study_helpers as H

CHROMIUM = next((p for p in ("/usr/bin/chromium", shutil.which("chromium") or "", shutil.which("chromium-browser") or "")
                 if p and Path(p).exists()), None)


class _Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.images, self.links, self.tables, self.stack = [], [], 0, []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.images.append(a["src"])
        elif tag == "a":
            self.links.append(a["href"])
        elif tag == "table":
            self.tables += 1
        if tag not in ("img", "meta", "br"):
            self.stack.append(tag)

    def handle_endtag(self, tag):
        assert self.stack and self.stack[-1] == tag, f"</{tag}> closes <{self.stack[-1] if self.stack else None}>"
        self.stack.pop()


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    study = H.tiny_study(compute={"KG": {}, "bounds": {}, "estimates": {}, "s2": {"grid": 24}},
                         phis=(0.1, 0.2), seeds=(0, 1), cells=(4, 6, 8))
    study["report"] = {"reference": [{"label": "external", "wall_time_s": 0.5, "K_Pa": 70e9}]}
    run_study(study, tmp / "store", progress=False)
    assert cli_main(["report", str(tmp / "store"), "-o", str(tmp / "out"), "--markdown"]) == 0
    return tmp / "store", tmp / "out"


@pytest.mark.slow  # the module fixture runs a 12-case study (about 5-12 s)
def test_html_parses_and_every_referenced_file_exists(report):
    store, out = report
    page = _Page()
    page.feed((out / "index.html").read_text())
    page.close()
    assert not page.stack
    assert set(page.images) == {"bounds_volume_fraction.png", "resolution.png", "speed_vs_error.png", "s2.png"}
    for ref in page.images + [h for h in page.links if not h.startswith("#")]:
        assert (out / ref).is_file() and (out / ref).stat().st_size > 0, ref
        assert "/" not in ref  # relative, next to the page
    assert page.tables >= 6
    md = (out / "report.md").read_text()
    assert "![" in md and "| volume_fraction |" in md and "## Speed against error" in md


@pytest.mark.slow
def test_report_tables_equal_the_store(report):
    """The tables show the store's SI columns in GPa (studies.units: the one conversion)."""
    store, out = report
    df = display_frame(studies.load(store))
    cases = pd.read_csv(out / "cases.csv")
    cols = scalar_columns(df)
    assert list(cases.columns) == cols and len(cases) == len(df) == 12
    for c in cols:
        if pd.api.types.is_float_dtype(df[c]):
            np.testing.assert_array_equal(cases[c].to_numpy(float), df[c].to_numpy(float), err_msg=c)
        else:
            # a CSV cannot tell an empty string from a missing value (bounds_violation is '' inside the bounds)
            assert list(cases[c].astype(str)) == list(df[c].mask(df[c] == "").astype(str)), c
    b = pd.read_csv(out / "bounds.csv")
    for (phi, cells), g in df.groupby(["volume_fraction", "cells"]):
        row = b[(b.volume_fraction == phi) & (b.cells == cells)].iloc[0]
        assert row.K_GPa_mean == pytest.approx(g.K_GPa.mean(), rel=1e-14)
        assert row.G_GPa_min == g.G_GPa.min() and row.n == 2
        assert row.K_hs_lower_GPa == pytest.approx(g.K_hs_lower_GPa.mean(), rel=1e-14)
    r = pd.read_csv(out / "resolution.csv")
    one = df[(df.volume_fraction == 0.2) & (df.seed == 1)].sort_values("cells")
    lim, err = solvers.richardson(one.G_GPa.iloc[1], one.G_GPa.iloc[2], 6, 8)
    row = r[(r.volume_fraction == 0.2) & (r.seed == 1) & (r.quantity == "G_GPa")].iloc[0]
    assert row["cells=4"] == one.G_GPa.iloc[0] and row.limit == pytest.approx(lim, rel=1e-14)
    assert row.error_estimate == pytest.approx(err, rel=1e-12)
    s2 = pd.read_csv(out / "s2_curves.csv")
    first = df[(df.volume_fraction == 0.1) & (df.seed == 0)].iloc[0]
    got = s2[s2.key == first.key]
    np.testing.assert_array_equal(got.S2.to_numpy(), first.s2)
    np.testing.assert_array_equal(got.S2_PY.to_numpy(), first.s2_py)
    sp = pd.read_csv(out / "speed_vs_error.csv")
    assert list(sp.cells) == [4, 6, 8]
    assert sp.wall_s.iloc[0] == pytest.approx(df[df.cells == 4].wall_s.mean(), rel=1e-14)
    refs = pd.read_csv(out / "references.csv")
    assert refs.label[0] == "external" and refs.K_err_pct[0] > 0


def test_report_of_a_missing_store_is_a_one_line_error(tmp_path, capsys):
    assert cli_main(["report", str(tmp_path / "nothing"), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not a vcpm study store" in err[0]


_CHECK = """
<script>
window.addEventListener('load', function () {
  var imgs = document.images, broken = 0;
  for (var i = 0; i < imgs.length; i++) { if (!imgs[i].complete || imgs[i].naturalWidth === 0) broken++; }
  document.body.setAttribute('data-images', imgs.length);
  document.body.setAttribute('data-broken', broken);
});
</script>
"""


def _chromium(args, tmp):
    base = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync",
            f"--user-data-dir={tmp / 'profile'}", "--virtual-time-budget=5000"]
    return subprocess.run(base + args, capture_output=True, text=True, timeout=120)


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="no chromium binary (.ci/run installs Debian's chromium)")
def test_report_renders_in_headless_chromium_with_no_broken_image(report, tmp_path):
    _, out = report
    page = out / "check.html"
    page.write_text((out / "index.html").read_text().replace("</body>", _CHECK + "</body>"))
    dom = _chromium(["--dump-dom", page.as_uri()], tmp_path)
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert 'data-images="4"' in dom.stdout and 'data-broken="0"' in dom.stdout, dom.stdout[:500]
    # a broken reference is caught by the same check (the test can fail)
    bad = out / "bad.html"
    bad.write_text(page.read_text().replace("s2.png", "missing.png"))
    dom = _chromium(["--dump-dom", bad.as_uri()], tmp_path)
    assert 'data-broken="1"' in dom.stdout
    shot = tmp_path / "shot.png"
    r = _chromium([f"--screenshot={shot}", "--window-size=1200,2400", (out / "index.html").as_uri()], tmp_path)
    assert r.returncode == 0 and shot.exists(), r.stderr[-2000:]
    import matplotlib.image as mpimg

    img = mpimg.imread(shot)
    assert img.shape[0] == 2400 and img.shape[1] == 1200
    assert float(img[..., :3].std()) > 0.05  # text and figures, not a blank page


# -- the report directory is written atomically, never into the store (issue 18) ---------------------

import os  # noqa: E402 - grouped with the tests that use them
import sys  # noqa: E402

import studies.report as R  # noqa: E402

REPORT_MARKER = ".vcpm-report"  # spelled out: the tests define the file name users may rely on

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def small_store(tmp_path_factory):
    store = tmp_path_factory.mktemp("small") / "store"
    run_study(H.tiny_study(phis=(0.1, 0.2)), store, progress=False)
    return store


def _snapshot(d: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir())}


@pytest.mark.slow
def test_an_existing_report_is_replaced_only_with_force_and_as_a_whole(small_store, tmp_path, capsys):
    out = tmp_path / "rep"
    assert cli_main(["report", str(small_store), "-o", str(out), "--markdown"]) == 0
    first = _snapshot(out)
    assert {"index.html", "report.md", REPORT_MARKER} <= set(first)
    assert cli_main(["report", str(small_store), "-o", str(out)]) == 2
    assert "already holds a report; pass --force to replace it" in capsys.readouterr().err
    assert _snapshot(out) == first  # untouched
    (out / "stale.png").write_bytes(b"not from this run")
    assert cli_main(["report", str(small_store), "-o", str(out), "--force"]) == 0
    assert "stale.png" not in os.listdir(out) and "report.md" not in os.listdir(out)  # the new report only
    assert (out / "index.html").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["rep"]  # no temporary directory left beside it


@pytest.mark.slow
def test_a_directory_that_is_not_a_report_is_never_replaced(small_store, tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("keep")
    for extra in ([], ["--force"]):
        assert cli_main(["report", str(small_store), "-o", str(mine), *extra]) == 2
        assert "holds files that are not a vcpm report" in capsys.readouterr().err
    assert os.listdir(mine) == ["thesis.tex"]
    empty = tmp_path / "empty"
    empty.mkdir()
    assert cli_main(["report", str(small_store), "-o", str(empty)]) == 0  # an empty directory is fine
    legacy = tmp_path / "legacy"  # a report written before the marker existed
    legacy.mkdir()
    (legacy / "index.html").write_text("<html></html>")
    (legacy / "cases.csv").write_text("a\n1\n")
    assert cli_main(["report", str(small_store), "-o", str(legacy)]) == 2
    assert cli_main(["report", str(small_store), "-o", str(legacy), "--force"]) == 0
    assert (legacy / REPORT_MARKER).exists()


@pytest.mark.parametrize("where, text", [
    ("{store}", "is the store"),
    ("{store}/report", "is inside the store"),
    ("{store}/cases/report", "is inside the store"),
    ("{store}/..", "contains the store"),
])
def test_a_report_is_never_written_into_the_store(small_store, where, text, capsys):
    before = sorted(p.relative_to(small_store) for p in small_store.rglob("*"))
    out = where.format(store=small_store)
    assert cli_main(["report", str(small_store), "-o", out, "--force"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and text in err[0], err
    with pytest.raises(R.ReportOutputError, match=text):
        R.write_report(small_store, out, force=True)
    assert sorted(p.relative_to(small_store) for p in small_store.rglob("*")) == before


_HANG = """
import sys, time
from pathlib import Path
from studies.report import register_report_section

def hang(ctx):  # after the built-in sections wrote their figures and tables
    Path(sys.argv[3]).touch()
    time.sleep(120)

register_report_section("hang", hang)
from studies.cli_studies import main
sys.exit(main(["report", sys.argv[1], "-o", sys.argv[2], *sys.argv[4:]]))
"""


def _killed_report(store, out, marker, *extra):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", _HANG, str(store), str(out), str(marker), *extra], env=env)
    H.sigkill_when(proc, marker, "the hanging report section")


@pytest.mark.slow  # two SIGKILLed report processes (about 10 s each)
def test_a_killed_report_leaves_no_partial_report_and_an_old_one_intact(small_store, tmp_path):
    out = tmp_path / "rep"
    _killed_report(small_store, out, tmp_path / "m1")
    assert not out.exists()  # figures were written, but not here: no PNG without its index.html
    assert len(list(tmp_path.glob(".rep.tmp-*"))) == 1  # the half-built report, hidden beside it
    R.write_report(small_store, out, markdown=False)  # not "already holds a report": there is none
    assert not list(tmp_path.glob(".rep.*"))  # the dead run's directory was removed
    first = _snapshot(out)
    _killed_report(small_store, out, tmp_path / "m2", "--force")
    assert _snapshot(out) == first  # the old report, untouched by the killed replacement


@pytest.mark.slow
def test_an_old_report_set_aside_by_a_killed_swap_comes_back(small_store, tmp_path):
    """Killed between moving the old report aside and moving the new one in: the next run restores it."""
    out = tmp_path / "rep"
    R.write_report(small_store, out, markdown=False)
    first = _snapshot(out)
    dead = subprocess.Popen(["true"])
    dead.wait()
    os.replace(out, tmp_path / f".rep.old-{dead.pid}-abcd1234")
    with pytest.raises(R.ReportOutputError, match="already holds a report"):
        R.write_report(small_store, out, markdown=False)  # restored first, then refused without force
    assert _snapshot(out) == first and not list(tmp_path.glob(".rep.*"))

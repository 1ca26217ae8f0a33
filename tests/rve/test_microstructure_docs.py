"""docs/microstructures.md runs: each Python block prints what the page shows (the README rule of
``tests/test_docs.py``)."""

from pathlib import Path

import pytest

from ..test_docs import SLOW, assert_output_matches, examples

PAGE = Path(__file__).resolve().parents[2] / "docs" / "microstructures.md"
CASES = [pytest.param(code, out, id=f"microstructures.md:{line}",
                      marks=[pytest.mark.slow] if any(s in code for s in SLOW) else [])
         for line, code, out in examples(PAGE)]


def test_the_page_has_an_example_with_output():
    assert any(c.values[1] is not None for c in CASES)


@pytest.mark.parametrize("code,expected", CASES)
def test_microstructures_example(code, expected, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    exec(compile(code, str(PAGE), "exec"), {"__name__": "__docs__"})
    if expected is not None:
        assert_output_matches(expected, capsys.readouterr().out)

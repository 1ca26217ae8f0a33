"""The documentation runs: every Python example of the README prints what the README shows, and
docs/api.md matches the docstrings.

A ```python block of README.md followed by a ```text block (only prose in between) is an example
with its printed output. The output is compared line by line, numbers to the last printed digit
(two units of slack) and timings (a number followed by ``s``) not at all.
"""

import contextlib
import importlib.util
import io
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
FENCE = re.compile(r"^```(\w*)\n(.*?)^```\n", re.M | re.S)
NUMBER = re.compile(r"[-+]?(?:\d[\d,]*\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
TIMING = re.compile(r"\b\d+(?:\.\d+)? s\b")
#: examples that build and solve a model: slow (2.6-37 s each in the full run on 2 shared cores)
SLOW = ("lattice.discretize(", "fracture.run")


def examples(path: Path) -> list[tuple[int, str, str | None]]:
    """(line, code, expected output or None) of every ```python block of a markdown file."""
    text = path.read_text()
    blocks = [(text.count("\n", 0, m.start()) + 1, m.group(1), m.group(2)) for m in FENCE.finditer(text)]
    out = []
    for i, (line, lang, body) in enumerate(blocks):
        if lang != "python":
            continue
        nxt = blocks[i + 1] if i + 1 < len(blocks) else None
        out.append((line, body, nxt[2] if nxt and nxt[1] == "text" else None))
    return out


def _numbers_match(expected: str, actual: str) -> bool:
    a, b = NUMBER.findall(expected), NUMBER.findall(actual)
    if NUMBER.sub("#", expected) != NUMBER.sub("#", actual) or len(a) != len(b):
        return False
    for x, y in zip(a, b):
        decimals = len(x.split(".")[1].split("e")[0].split("E")[0]) if "." in x else 0
        xv, yv = float(x.replace(",", "")), float(y.replace(",", ""))
        if "e" in x.lower():
            if abs(xv - yv) > 2 * 10.0 ** -decimals * abs(xv):
                return False
        elif abs(xv - yv) > 2 * 10.0 ** -decimals:
            return False
    return True


def assert_output_matches(expected: str, actual: str) -> None:
    exp = [TIMING.sub("<time> s", ln.rstrip()) for ln in expected.strip("\n").splitlines()]
    act = [TIMING.sub("<time> s", ln.rstrip()) for ln in actual.strip("\n").splitlines()]
    assert len(act) == len(exp), f"{len(act)} lines printed, the README shows {len(exp)}:\n{actual}"
    for e, a in zip(exp, act):
        assert " ".join(e.split()) == " ".join(a.split()) or _numbers_match(e, a), f"README: {e}\nprinted: {a}"


def _param(line, code, expected):
    marks = [pytest.mark.slow] if any(s in code for s in SLOW) else []
    return pytest.param(code, expected, id=f"README.md:{line}", marks=marks)


README_EXAMPLES = [_param(*e) for e in examples(README)]


def test_readme_has_three_examples_with_output():
    assert sum(e.values[1] is not None for e in README_EXAMPLES) >= 3


@pytest.mark.parametrize("code,expected", README_EXAMPLES)
def test_readme_example(code, expected, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # figures and files an example writes stay out of the tree
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(compile(code, str(README), "exec"), {"__name__": "__readme__"})
    if expected is not None:
        assert_output_matches(expected, buf.getvalue())


def test_output_check_is_strict_enough():
    assert_output_matches("K = 81.96 GPa, wall time 9.76 s", "K = 81.97 GPa, wall time 45.73 s")
    with pytest.raises(AssertionError):
        assert_output_matches("K = 81.96 GPa", "K = 82.96 GPa")
    with pytest.raises(AssertionError):
        assert_output_matches("K = 81.96 GPa", "G = 81.96 GPa")


def test_links_in_docs_exist():
    """Relative links of README.md and docs/*.md point at files of the tree."""
    for page in [README, *sorted((ROOT / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if not re.match(r"\w+://", target):
                assert (page.parent / target).exists(), f"{page.name}: {target}"


def _api_tool():
    spec = importlib.util.spec_from_file_location("make_api_docs", ROOT / "tools" / "make_api_docs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_api_reference_is_up_to_date():
    tool = _api_tool()
    assert (ROOT / "docs" / "api.md").read_text() == tool.render(), (
        "docs/api.md is out of date: run python tools/make_api_docs.py")

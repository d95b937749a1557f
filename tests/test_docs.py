"""Every Python block in the README and docs/ runs (examples in docs are tests)."""

from __future__ import annotations

import contextlib
import io
import re
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


#: A page whose blocks are steps of one session (a tutorial building on its earlier steps)
#: says so with this comment; its blocks then run in order, in one namespace, as one test.
SHARED = "<!-- the code blocks of this page run in order, in one namespace -->"


def blocks():
    for path in DOCS:
        text = path.read_text()
        found = re.findall(r"```python\n(.*?)```", text, re.S)
        if SHARED in text:
            yield pytest.param("\n".join(found), id=f"{path.name}#all")
            continue
        for i, block in enumerate(found):
            yield pytest.param(block, id=f"{path.name}#{i}")


_PRINTED: dict[str, str] = {}


def run_block(code: str) -> str:
    """Run a documentation block in a fresh namespace; what it prints. A block that ran once
    (README blocks are run here and again by the test of what they print) is not run again."""
    if code not in _PRINTED:
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            exec(compile(code, "<doc>", "exec"), {"__name__": "__doc_example__"})
        _PRINTED[code] = out.getvalue()
    return _PRINTED[code]


@pytest.fixture
def temporary_files_in(tmp_path, monkeypatch):
    """The pages' tempfile.mkdtemp() folders inside the test's tmp_path (pytest keeps the last
    few runs' and removes older ones), not left in /tmp by every run of the suite."""
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))


@pytest.mark.parametrize("code", list(blocks()))
def test_doc_block_runs(code, temporary_files_in):
    run_block(code)


def test_docs_have_blocks():
    assert len(list(blocks())) >= 4


def _readme_block(i: int) -> str:
    return re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)[i]


#: What the README says its blocks print (block index: (the comment as written there, the line
#: printed, as a regular expression)), in print order.
README_PRINTS = {
    0: [("# Derivation(C → E: C→E [proximity], utility=...)",
         r"Derivation\(C → E: C→E \[proximity\], utility=-[0-9.]+e-\d+\)"),
        ("# ('C', 'B', 'A', 'E'): T_B_C⁻¹ @ T_A_B⁻¹ @ T_A_E", r"\('C', 'B', 'A', 'E'\)")],
    1: [("# (100000,) and the camera's velocity relative to Mars",
         r"\(100000,\) \[ *0\. +3400\. +200\.\]")],
}


@pytest.mark.parametrize("i", sorted(README_PRINTS))
def test_readme_prints_what_it_says(i, temporary_files_in):
    """The README's ``print(...)  # ...`` comments are what the blocks print: the comment is in
    the block as written, and the printed line matches it."""
    code = _readme_block(i)
    claims = README_PRINTS[i]
    printing = [line for line in code.splitlines() if line.startswith("print(")]
    assert len(printing) == len(claims)
    for line, (comment, _) in zip(printing, claims, strict=True):
        assert line.endswith(comment), (line, comment)
    lines = run_block(code).splitlines()
    assert len(lines) == len(claims)
    for line, (_, pattern) in zip(lines, claims, strict=True):
        assert re.fullmatch(pattern, line), (line, pattern)


def test_readme_claims_about_the_repository():
    """The README's statements about versions and the demo are true of the files."""
    import tomllib

    text = (ROOT / "README.md").read_text()
    said = re.search(r"constraints-min\.txt\): numpy ([0-9.]+), SciPy ([0-9.]+)\)", text)
    assert said is not None
    pins = (ROOT / "constraints-min.txt").read_text().split()
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    for name, version in zip(("numpy", "scipy"), said.groups(), strict=True):
        assert f"{name}=={version}" in pins  # the README's minimums are those tested
        assert f"{name}>={version}" in deps  # and those declared

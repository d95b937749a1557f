"""The documentation site's sources hang together (cheap; `make docs` builds the site itself,
warnings as errors, in CI): every page is in the index's toctrees, the API page documents the
public facade, and the Makefile, CI and packaging know about the build."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"


def _toctree_entries() -> list[str]:
    text = (DOCS / "index.md").read_text()
    entries: list[str] = []
    for body in re.findall(r"```\{toctree\}\n(.*?)```", text, re.S):
        entries += [line.strip() for line in body.splitlines()
                    if line.strip() and not line.lstrip().startswith(":")]
    return entries


def test_conf_exists_and_uses_myst():
    conf = (DOCS / "conf.py").read_text()
    assert '"myst_parser"' in conf
    assert '"sphinx.ext.autodoc"' in conf


def test_every_page_is_in_the_index():
    pages = sorted(p.stem for p in DOCS.glob("*.md") if p.stem != "index")
    entries = _toctree_entries()
    assert sorted(entries) == pages, "docs/index.md's toctrees and docs/*.md differ"
    assert len(entries) == len(set(entries))


def test_toctree_entries_exist():
    for entry in _toctree_entries():
        assert (DOCS / f"{entry}.md").is_file(), entry


def test_api_page_documents_the_facade():
    import gsv

    api = (DOCS / "api.md").read_text()
    documented = set(re.findall(r"\.\. auto(?:class|exception|function):: (\w+)", api))
    public = {name for name in gsv.__all__ if isinstance(getattr(gsv, name), type)
              or callable(getattr(gsv, name))}
    assert public - documented == set(), "gsv names missing from docs/api.md"
    for module in ("gsv.io", "gsv.deploy", "gsv.time", "gsv.covariance"):
        assert f".. automodule:: {module}" in api, module


def test_links_between_pages_resolve():
    for page in DOCS.glob("*.md"):
        for target in re.findall(r"\]\(([\w.-]+\.md)(?:#[\w-]*)?\)", page.read_text()):
            assert (DOCS / target).is_file(), f"{page.name} links to missing {target}"


def test_build_is_wired():
    makefile = (ROOT / "Makefile").read_text()
    assert re.search(r"^docs:", makefile, re.M)
    assert "sphinx -E -W --keep-going -b html docs docs/_build/html" in makefile
    assert "make docs" in (ROOT / ".ci" / "run").read_text()
    assert "docs/_build/" in (ROOT / ".gitignore").read_text().splitlines()
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    docs = {re.split(r"[<>=!~ \[]", req)[0].lower() for req in extras["docs"]}
    assert {"sphinx", "myst-parser"} <= docs
    pins = {line.split("==")[0].lower() for line in (ROOT / "constraints.txt").read_text()
            .splitlines() if "==" in line}
    assert docs <= pins, "docs packages not pinned in constraints.txt"
    test_extra = {re.split(r"[<>=!~ \[]", req)[0].lower() for req in extras["test"]}
    assert not docs & test_extra, "docs packages belong in the docs extra, not the test extra"

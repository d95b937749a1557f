"""Sphinx extension: the benchmark tables of docs/benchmarks.md, rendered from the results
files (benchmarks/results/*.json) by benchmarks/tables.py at every build.

On ``builder-inited`` it writes ``docs/_generated/benchmark-tables-<table>.md`` (one per entry
of ``tables.TABLES``; the folder is gitignored), which benchmarks.md pulls in with MyST
``{include}`` directives. The folder is added to ``exclude_patterns`` so that Sphinx does not
read the generated files as pages of their own. A malformed results file fails the build with
the file and key it names.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

DOCS = Path(__file__).resolve().parent.parent
BENCHMARKS = DOCS.parent / "benchmarks"
GENERATED = "_generated"


def _tables() -> ModuleType:
    """benchmarks/tables.py (the benchmarks folder is not a package)."""
    spec = importlib.util.spec_from_file_location("gsv_benchmark_tables",
                                                  BENCHMARKS / "tables.py")
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {BENCHMARKS / 'tables.py'}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _exclude_generated(app: Any, config: Any) -> None:
    if GENERATED not in config.exclude_patterns:
        config.exclude_patterns.append(GENERATED)


def write_tables(app: Any) -> None:
    """Write the tables into ``<srcdir>/_generated``; an unchanged file is left untouched."""
    tables = _tables()
    tables.write_all(Path(app.srcdir) / GENERATED, BENCHMARKS / "results")


def setup(app: Any) -> dict[str, Any]:
    app.connect("config-inited", _exclude_generated)
    app.connect("builder-inited", write_tables)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}

"""Docstring examples of the exported classes' methods run as tests.

Exported classes report ``gsv`` as their module, so pytest's ``--doctest-modules`` finds their
own docstrings through ``gsv/__init__.py`` but skips their methods (whose globals belong to the
private module). This finder takes every member defined in the class's own source file."""

from __future__ import annotations

import doctest
import inspect
import sys
from types import ModuleType

import pytest

import gsv


class _OwnFileFinder(doctest.DocTestFinder):
    def _from_module(self, module, object):
        try:
            return inspect.getsourcefile(object) == inspect.getsourcefile(module)
        except TypeError:
            return super()._from_module(module, object)


def _home(cls: type) -> ModuleType | None:
    """The private module that defines ``cls`` (its methods' globals)."""
    for v in vars(cls).values():
        g = getattr(getattr(v, "__func__", v), "__globals__", None)
        if g is not None and g.get("__name__") in sys.modules:
            return sys.modules[g["__name__"]]
    return None


def _method_tests() -> list[doctest.DocTest]:
    found = []
    for name in gsv.__all__:
        cls = getattr(gsv, name)
        if not isinstance(cls, type):
            continue
        home = _home(cls)
        if home is None:
            continue
        for t in _OwnFileFinder().find(cls, name, module=home, globs=vars(home)):
            if t.examples and t.name != name:  # the class docstring itself pytest runs already
                found.append(t)
    return found


TESTS = _method_tests()


def test_some_method_examples_exist():
    assert any(t.name == "Transform.from_components" for t in TESTS)


@pytest.mark.parametrize("test", TESTS, ids=[t.name for t in TESTS])
def test_method_docstring_example(test: doctest.DocTest) -> None:
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    runner.run(test)
    assert runner.failures == 0, f"{test.name}: {runner.failures} failing examples"

"""The slow tier (tests/conftest.py SLOW) names tests that exist: a renamed or removed test
cannot leave a stale entry, and every entry says why it is slow."""

from __future__ import annotations

import re
from pathlib import Path

from conftest import SLOW

ROOT = Path(__file__).resolve().parent.parent


def test_every_slow_entry_names_a_test_and_a_reason():
    assert SLOW
    for key, why in SLOW.items():
        file, _, name = key.partition("::")
        path = ROOT / file
        assert path.is_file(), key
        if name:
            assert re.search(rf"^def {re.escape(name)}\w*\(", path.read_text(), re.M), key
        assert why.strip(), key


def test_slow_tests_are_marked(request):
    """This test is not in the slow tier, so it carries no slow marker; collection marks the
    listed ones (checked on this module's neighbours by node id)."""
    assert request.node.get_closest_marker("slow") is None
    items = request.session.items
    marked = {i.nodeid for i in items if i.get_closest_marker("slow") is not None}
    for i in items:
        listed = any(i.nodeid.startswith(k) for k in SLOW)
        assert (i.nodeid in marked) == listed, i.nodeid

"""The bad-input catalogue, part one: queries and graph structure (see ``catalogue.py``)."""

from __future__ import annotations

from catalogue import Row, World, check, rows_params

import gsv

ROWS: list[Row] = [
    Row("unknown node", lambda w: w.g.relationship("A", "Z", t=1.0), gsv.UnknownNodeError,
        "unknown node 'Z'", KeyError),
    Row("unknown node typo suggests", lambda w: w.g.relationship("A", "DD", t=1.0),
        gsv.UnknownNodeError, "did you mean 'D'", KeyError),
    Row("time outside coverage", lambda w: w.sv.at(50.0),
        gsv.TimelineForwardError, "after its coverage", ValueError),
]


@rows_params(ROWS)
def test_bad_input(row: Row) -> None:
    check(row)


def test_snapshot_sees_changes() -> None:
    """The harness can fail: a snapshot is stable, and each kind of change alters it."""
    w = World()
    assert w.snapshot() == w.snapshot()
    before = w.snapshot()
    w.sv.update(11.0, w.sv.latest())
    assert w.snapshot() != before
    before = w.snapshot()
    w.g.add_node("lonely")
    assert w.snapshot() != before
    before = w.snapshot()
    w.links.remove_edge(w.links.edges[-1])
    assert w.snapshot() != before


def test_errors_carry_structured_attributes() -> None:
    w = World()
    try:
        w.g.relationship("A", "DD", t=1.0)
    except gsv.UnknownNodeError as e:
        assert e.node == "DD"
        assert "D" in e.suggestions
    try:
        w.sv.at([1.0, 50.0, 60.0])
    except gsv.TimelineRangeError as e:
        assert e.coverage == (0.0, 10.0)
        assert e.timeline is not None and "shoulder" in e.timeline
        assert list(e.times) == [50.0, 60.0]

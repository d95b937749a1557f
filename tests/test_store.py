"""A deployment's SQLite store (gsv.deploy.Store): samples by sequence number survive a restart
and a ``kill -9`` once committed, the epoch is kept, duplicates are idempotent, overlaps add
only what is new, foreign files are refused."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from gsv.deploy import Store, StoreError


def _rows(n: int, start: int = 1, cov: bool = True) -> dict[str, object]:
    rng = np.random.default_rng(start)
    return {
        "seqs": np.arange(start, start + n), "times": 0.01 * np.arange(start, start + n),
        "params": rng.normal(size=(n, 4, 4)),
        "covariances": rng.normal(size=(n, 6, 6)) if cov else None,
        "derivatives": rng.normal(size=(n, 6)) if cov else None,
    }


def test_samples_survive_a_restart_bit_for_bit(tmp_path: Path) -> None:
    path = tmp_path / "rover.sqlite"
    rows = _rows(50)
    with Store(path) as s:
        s.declare("arm", "Transform", (4, 4), 6)
        assert s.record("arm", **rows) == 50  # type: ignore[arg-type]
        s.commit()
        epoch = s.epoch
    with Store(path) as s:
        assert s.epoch == epoch and s.last_seq("arm") == 50
        assert s.state_variables() == {"arm": ("Transform", (4, 4), 6)}
        got = s.samples("arm")
        np.testing.assert_array_equal(got.seqs, rows["seqs"])
        np.testing.assert_array_equal(got.params, rows["params"])
        np.testing.assert_array_equal(got.covariances, rows["covariances"])
        np.testing.assert_array_equal(got.derivatives, rows["derivatives"])
        later = s.samples("arm", since=45)
        np.testing.assert_array_equal(later.seqs, [46, 47, 48, 49, 50])
    assert Store(tmp_path / "other.sqlite").epoch != epoch  # a new store, a new epoch


def test_duplicates_are_idempotent_and_overlaps_add_only_what_is_new(tmp_path: Path) -> None:
    with Store(tmp_path / "s.sqlite", durability="off") as s:
        s.declare("arm", "Transform", (4, 4), 6, role="proxy")
        rows = _rows(10)
        assert s.record("arm", **rows) == 10  # type: ignore[arg-type]
        assert s.record("arm", **rows) == 0  # type: ignore[arg-type]
        s.commit()
        overlap = _rows(5, start=8)  # 8..12: 8..10 are there, 11 and 12 are new
        assert s.record("arm", **overlap) == 2  # type: ignore[arg-type]
        assert s.last_seq("arm") == 12
        got = s.samples("arm")
        np.testing.assert_array_equal(got.seqs, np.arange(1, 13))
        np.testing.assert_array_equal(got.params[:10], rows["params"])  # the first stands
        np.testing.assert_array_equal(got.params[10:], overlap["params"][3:])
        np.testing.assert_array_equal(s.samples("arm", since=9, limit=2).seqs, [10, 11])
        with pytest.raises(StoreError, match="must increase"):
            s.record("arm", [20, 19], [1.0, 2.0], np.zeros((2, 4, 4)))
        with pytest.raises(StoreError, match="stored as Transform"):
            s.declare("arm", "Offset", (1,), 1)
        with pytest.raises(StoreError, match="not declared"):
            s.record("rock", **rows)  # type: ignore[arg-type]
        with pytest.raises(StoreError, match="role must be"):
            s.declare("rock", "Transform", (4, 4), 6, role="estimator")
    with pytest.raises(StoreError, match="durability must be one of"):
        Store(tmp_path / "x.sqlite", durability="sometimes")


def test_foreign_files_are_refused(tmp_path: Path) -> None:
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"not a database at all" * 100)
    with pytest.raises(StoreError, match="not a gsv store"):
        Store(junk)
    import sqlite3

    other = tmp_path / "other.sqlite"
    db = sqlite3.connect(other)
    db.executescript("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);"
                     "INSERT INTO meta VALUES ('schema', '99'), ('epoch', '5');")
    db.commit()
    db.close()
    with pytest.raises(StoreError, match="schema '99'"):
        Store(other)


def test_kill_9_keeps_every_commit(tmp_path: Path) -> None:
    """A writer process commits batches of 100 samples, reports each commit, and is killed
    with SIGKILL mid-stream: every reported commit is in the store, and only whole batches are
    (a batch recorded but not committed when the kill came is not)."""
    path = tmp_path / "basis.sqlite"
    code = textwrap.dedent(f"""
        import sys, time, numpy as np
        from gsv.deploy import Store
        s = Store({str(path)!r})
        s.declare("arm", "Transform", (4, 4), 6)
        p = np.zeros((100, 4, 4))
        for k in range(10_000):
            seqs = np.arange(100 * k + 1, 100 * k + 101)
            s.record("arm", seqs, seqs * 0.01, p + k)
            s.commit()
            print(100 * k + 100, flush=True)
            time.sleep(0.002)
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    acknowledged = 0
    for _ in range(30):  # bounded: 30 commits, then the kill
        line = proc.stdout.readline()
        if not line:
            break
        acknowledged = int(line)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    proc.stdout.close()
    assert acknowledged >= 100
    with Store(path) as s:
        last = s.last_seq("arm")
        assert acknowledged <= last and last % 100 == 0
        got = s.samples("arm")
        np.testing.assert_array_equal(got.seqs, np.arange(1, last + 1))
        np.testing.assert_array_equal(got.params[-1], np.full((4, 4), last // 100 - 1))


def test_superseded_names_the_samples_replaced_later_in_a_range(tmp_path: Path) -> None:
    with Store(tmp_path / "s.db") as s:
        s.declare("x", "Offset", (1,), 1)
        s.record("x", [1, 2, 3], [0.0, 1.0, 2.0], [[0.0], [1.0], [2.0]])
        s.record("x", [4], [1.0], [[10.0]])  # t=1 again: seq 2 replaced
        s.record("x", [5, 6], [3.0, 1.0], [[3.0], [11.0]])  # t=1 again: seq 4 replaced
        s.commit()
        assert list(s.superseded("x", 0, 6)) == [2, 4]
        assert list(s.superseded("x", 0, 6, committed=True)) == [2, 4]
        assert list(s.superseded("x", 0, 5)) == [2]  # seq 6 is not in (0, 5]
        assert list(s.superseded("x", 2, 6)) == [4]  # seq 2 is not after since
        assert list(s.superseded("x", 6, 6)) == []
        with pytest.raises(StoreError, match="not declared"):
            s.superseded("y", 0, 1)


def test_recent_reads_what_a_window_keeps_and_after_seeks(tmp_path: Path) -> None:
    with Store(tmp_path / "s.db") as s:
        s.declare("x", "Offset", (1,), 1)
        for i in range(1, 101):  # one chunk per sample, as commit_every=1 records them
            s.record("x", [i], [float(i)], [[float(i)]])
        s.record("x", [101, 102, 103], [101.0, 102.0, 103.0], [[1.0], [2.0], [3.0]])
        got = s.recent("x", 5.0)
        assert list(got.seqs) == [98, 99, 100, 101, 102, 103]
        assert list(got.times) == [98.0, 99.0, 100.0, 101.0, 102.0, 103.0]
        assert list(s.recent("x", 0.5).seqs) == [103]
        assert len(s.recent("x", 1e9).seqs) == 103
        for since in (0, 1, 50, 100, 101, 102, 103):  # the seek finds the chunk holding since+1
            assert list(s.samples("x", since).seqs) == list(range(since + 1, 104))
        assert list(s.samples("x", 101, limit=1).seqs) == [102]
        s.declare("empty", "Offset", (1,), 1)
        assert len(s.recent("empty", 1.0).seqs) == 0
        with pytest.raises(StoreError, match="not declared"):
            s.recent("y", 1.0)

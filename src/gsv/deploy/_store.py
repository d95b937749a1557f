"""A deployment's durable store: SQLite (stdlib ``sqlite3``) in WAL mode.

It holds the samples of state variables by sequence number (the basis state variables this
deployment estimates, and what its proxies received), so that a deployment restarted, even
after ``kill -9``, resumes from it: every committed sample is there, and sequence numbers
continue from the last committed one. A basis commits each sample before publishing it; a
commit is the unit of durability.

- ``epoch``: chosen once, when the store file is created (nanoseconds since 1970, so a basis
  that lost its store starts another epoch), then kept across restarts.
- ``record(...)`` adds samples (in the open transaction); ``commit()`` makes them durable.
  ``durability``: ``"full"`` (SQLite ``synchronous=FULL``: a commit survives power loss),
  ``"normal"`` (the default, ``synchronous=NORMAL`` in WAL mode: a commit survives the process
  being killed; the last commits may be lost on power loss), ``"off"`` (tests only).
- Samples are stored in chunks, one row per ``record`` (a sample, or a batch of them), so that
  a catch-up of 100 000 samples reads and writes a few rows, not 100 000. A sequence number is
  stored once per state variable: recording one the store already reached is a no-op
  (idempotent, as a proxy applying a duplicated message).
"""

from __future__ import annotations

import math
import os
import sqlite3
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._arrays import FloatArray, IntArray
from ..errors import GSVError

__all__ = ["Store", "StoreError", "StoredSamples"]

_LE = np.dtype("<f8")
_LEI = np.dtype("<i8")
_DURABILITY = {"full": "FULL", "normal": "NORMAL", "off": "OFF"}
_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS state_variables (
    name TEXT PRIMARY KEY, relation TEXT NOT NULL, shape TEXT NOT NULL, dof INTEGER NOT NULL,
    role TEXT NOT NULL, through INTEGER NOT NULL DEFAULT 0, source TEXT,
    source_epoch INTEGER);
CREATE TABLE IF NOT EXISTS chunks (
    sv TEXT NOT NULL, first INTEGER NOT NULL, last INTEGER NOT NULL, n INTEGER NOT NULL,
    seqs BLOB NOT NULL, times BLOB NOT NULL, params BLOB NOT NULL, cov BLOB, rate BLOB,
    PRIMARY KEY (sv, first)) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS graphs (
    name TEXT NOT NULL, source TEXT NOT NULL, tseq INTEGER NOT NULL, epoch INTEGER NOT NULL,
    snapshot BLOB NOT NULL, PRIMARY KEY (source, name));
"""
#: the sequence number a state variable reached: its recorded mark (set only when later
#: samples were replaced before they were recorded) or its last sample's
_THROUGH = ("SELECT MAX(through, COALESCE((SELECT last FROM chunks WHERE sv = ?1 ORDER BY first "
            "DESC LIMIT 1), 0)) FROM state_variables WHERE name = ?1")
#: the chunks holding sequence numbers after ?2: chunks hold disjoint, increasing ranges
#: [first, last] (a sequence number is stored once), so they are those from the one holding
#: ?2 + 1 on: a seek of the primary key (sv, first), not a scan of every chunk (``last`` has no
#: index; one would cost every record a second b-tree insert)
_AFTER = ("sv = ?1 AND first >= COALESCE((SELECT MAX(first) FROM chunks WHERE sv = ?1 AND "
          "first <= ?2), 0) AND last > ?2")
#: the schema version this code writes and reads
SCHEMA_VERSION = "2"


class StoreError(GSVError, ValueError):
    """A store that cannot be used as asked: another schema, a state variable declared twice
    with different types, a sequence number recorded again with other numbers."""


@dataclass(frozen=True)
class StoredSamples:
    """Samples of one state variable read back, in sequence order."""

    name: str
    relation: str
    seqs: IntArray
    times: FloatArray
    params: FloatArray
    covariances: FloatArray | None
    derivatives: FloatArray | None


class Store:
    """One deployment's SQLite store at ``path`` (created if missing)."""

    def __init__(self, path: Any, *, durability: str = "normal") -> None:
        if durability not in _DURABILITY:
            raise StoreError(f"durability must be one of {', '.join(_DURABILITY)}; got "
                             f"{durability!r}")
        self.path = os.fspath(path)
        self.durability = durability
        self._lock = threading.Lock()
        self._read_db: sqlite3.Connection | None = None
        self._owner: int | None = None
        try:
            self._db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
        except sqlite3.Error as exc:
            raise self._unopenable(exc) from None
        try:
            tables = {r[0] for r in self._db.execute(  # (opens the file: errors come here)
                "SELECT name FROM sqlite_master WHERE type = 'table'")}
            if tables and "meta" not in tables:  # another program's database: left alone
                raise StoreError(f"{self.path}: not a gsv store (it holds another program's "
                                 f"tables: {', '.join(sorted(tables)[:5])})")
        except sqlite3.OperationalError as exc:
            self._db.close()
            raise self._unopenable(exc) from None
        except sqlite3.Error as exc:
            self._db.close()
            raise StoreError(f"{self.path}: not a gsv store ({exc})") from None
        except StoreError:
            self._db.close()
            raise
        try:
            self._owner = _own(self.path)
        except StoreError:
            self._db.close()
            raise
        try:
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute(f"PRAGMA synchronous={_DURABILITY[durability]}")
            self._db.executescript(_SCHEMA)
            self._db.execute("BEGIN IMMEDIATE")
            got = dict(self._db.execute("SELECT key, value FROM meta").fetchall())
            if not got:
                self._db.executemany("INSERT INTO meta VALUES (?, ?)", [
                    ("schema", SCHEMA_VERSION), ("epoch", str(time.time_ns()))])
                got = dict(self._db.execute("SELECT key, value FROM meta").fetchall())
            self._db.execute("COMMIT")
        except sqlite3.Error as exc:
            self._release()
            raise StoreError(f"{self.path}: not a gsv store ({exc})") from None
        if got.get("schema") != SCHEMA_VERSION:
            self._release()
            raise StoreError(f"{self.path}: store schema {got.get('schema')!r}; this gsv reads "
                             f"schema {SCHEMA_VERSION}")
        if not str(got.get("epoch", "")).isdigit():
            self._release()
            raise StoreError(f"{self.path}: not a gsv store (its meta table has no epoch)")
        #: the store's epoch (see the module docstring)
        self.epoch = int(got["epoch"])
        self._open = False
        self._shapes: dict[str, tuple[str, tuple[int, ...], int]] = {}
        self._through: dict[str, int] = {}
        self._roles: dict[str, str] = {}
        try:
            self._reload()
        except sqlite3.Error as exc:  # gsv's table names, another program's columns
            self._release()
            raise StoreError(f"{self.path}: not a gsv store ({exc})") from None
        self._read_lock = threading.Lock()

    def _unopenable(self, exc: Exception) -> StoreError:
        where = os.path.dirname(os.path.abspath(self.path))
        return StoreError(f"{self.path}: cannot open the store ({exc}); its directory ({where}) "
                          "must exist and be writable, and the path must not be a directory")

    # ------------------------------------------------------------------ state variables
    def declare(self, name: str, relation: str, shape: tuple[int, ...], dof: int,
                role: str = "basis") -> None:
        """Declare state variable ``name`` (its type's name, parameter shape, tangent
        dimension, and role ``"basis"`` or ``"proxy"``); declaring it again with the same
        type is a no-op."""
        if role not in ("basis", "proxy"):
            raise StoreError(f"role must be 'basis' or 'proxy'; got {role!r}")
        have = self._shapes.get(name)
        want = (relation, tuple(int(x) for x in shape), int(dof))
        if have is not None:
            if have != want:
                raise StoreError(f"{self.path}: state variable {name!r} is stored as {have[0]} "
                                 f"{have[1]}; cannot declare it as {relation} {want[1]}")
            held = self._roles.get(name, role)
            if held != role:
                # its rows are another history (its own estimates, or a mirror of another
                # deployment's, numbered by that deployment): mixing them would be wrong data
                what = ("the history this deployment estimated" if held == "basis" else
                        "a mirror of another deployment's history")
                raise StoreError(
                    f"{self.path}: state variable {name!r} is stored here as a {held} ({what}); "
                    f"it cannot become a {role} in this store: give the deployment another "
                    "store (or move this one away) when a state changes hands")
            return
        with self._lock:
            self._begin()
            self._db.execute(
                "INSERT INTO state_variables (name, relation, shape, dof, role) VALUES "
                "(?, ?, ?, ?, ?)", (name, relation, ",".join(map(str, want[1])), want[2], role))
            self._shapes[name] = want
            self._roles[name] = role
            self._through[name] = 0

    def state_variables(self) -> dict[str, tuple[str, tuple[int, ...], int]]:
        """Every declared state variable: name -> (type name, parameter shape, dof)."""
        return dict(self._shapes)

    def role(self, name: str) -> str | None:
        """``"basis"`` or ``"proxy"``: how state variable ``name`` is stored here (None: not
        declared)."""
        return self._roles.get(name)

    # ------------------------------------------------------------------ samples
    def record(self, name: str, seqs: Any, times: Any, params: Any, covariances: Any = None,
               derivatives: Any = None, *, through: int | None = None) -> int:
        """Add samples of ``name`` (declared first) in the open transaction, as one chunk;
        returns how many were new. Samples whose sequence numbers the store already reached
        are skipped (a proxy applying a batch that overlaps what it has). ``through``: the
        sequence number the state variable reached with them (default: the last of ``seqs``;
        more when later ones were replaced before they were recorded)."""
        if name not in self._shapes:
            raise StoreError(f"{self.path}: state variable {name!r} is not declared")
        _, shape, dof = self._shapes[name]
        q = np.asarray(seqs, dtype=np.int64).reshape(-1)
        n = len(q)
        t = np.asarray(times, dtype=np.float64).reshape(n)
        p = np.asarray(params, dtype=np.float64).reshape((n, math.prod(shape)))
        c = None if covariances is None else np.asarray(covariances, np.float64).reshape(
            n, dof * dof)
        r = None if derivatives is None else np.asarray(derivatives, np.float64).reshape(n, dof)
        if n > 1 and (q[1:] <= q[:-1]).any():
            raise StoreError(f"{self.path}: sequence numbers of {name!r} must increase")
        with self._lock:
            mark = self._through.get(name, 0)
            new = q > mark
            k = int(np.count_nonzero(new))
            if k < n:  # already there (recorded before): skip them
                q, t, p = q[new], t[new], p[new]
                c = None if c is None else c[new]
                r = None if r is None else r[new]
            last = int(q[-1]) if k else 0
            top = max(last, mark if through is None else int(through))
            if not k and top <= mark:
                return 0
            self._begin()
            if k:
                self._db.execute(
                    "INSERT INTO chunks VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (name, int(q[0]), last, k, q.astype(_LEI).tobytes(),
                     t.astype(_LE).tobytes(), np.ascontiguousarray(p, _LE).tobytes(),
                     None if c is None else np.ascontiguousarray(c, _LE).tobytes(),
                     None if r is None else np.ascontiguousarray(r, _LE).tobytes()))
            if top > last:  # the samples alone do not say it (later ones were replaced)
                self._db.execute("UPDATE state_variables SET through = ? WHERE name = ?",
                                 (top, name))
            self._through[name] = top
        return k

    def commit(self) -> None:
        """Make everything recorded since the last commit durable (see ``durability``)."""
        with self._lock:
            if self._open:
                self._db.execute("COMMIT")
                self._open = False

    def last_seq(self, name: str) -> int:
        """The sequence number ``name`` reached, as recorded (committed or not; 0: none)."""
        return self._through.get(name, 0)

    def committed_seq(self, name: str) -> int:
        """The sequence number ``name`` reached, as committed (what a restart would see)."""
        with self._read_lock:
            got = self._reader().execute(_THROUGH, (name,)).fetchone()
        return 0 if got is None else int(got[0])

    def source(self, name: str) -> tuple[str | None, int | None]:
        """Where a proxy's samples came from: the basis deployment and its store epoch."""
        got = self._db.execute("SELECT source, source_epoch FROM state_variables WHERE name = ?",
                               (name,)).fetchone()
        return (None, None) if got is None else (got[0], got[1])

    def set_source(self, name: str, source: str, epoch: int) -> None:
        """Record the basis deployment and store epoch a proxy's samples come from."""
        with self._lock:
            self._begin()
            self._db.execute(
                "UPDATE state_variables SET source = ?, source_epoch = ? WHERE name = ?",
                (source, int(epoch), name))

    def forget(self, name: str) -> None:
        """Delete every sample of ``name`` (a proxy whose basis started another epoch)."""
        with self._lock:
            self._begin()
            self._db.execute("DELETE FROM chunks WHERE sv = ?", (name,))
            self._db.execute("UPDATE state_variables SET through = 0 WHERE name = ?", (name,))
            self._through[name] = 0

    # ------------------------------------------------------------------ graphs
    def put_graph(self, source: str, name: str, tseq: int, epoch: int, snapshot: bytes) -> None:
        """Keep the latest topology snapshot of graph ``name`` of deployment ``source``."""
        with self._lock:
            self._begin()
            self._db.execute("INSERT OR REPLACE INTO graphs VALUES (?, ?, ?, ?, ?)",
                             (name, source, int(tseq), int(epoch), bytes(snapshot)))

    def graph(self, source: str, name: str) -> tuple[int, int, bytes] | None:
        """``(tseq, epoch, snapshot)`` of the kept topology, or None."""
        got = self._db.execute("SELECT tseq, epoch, snapshot FROM graphs WHERE source = ? AND "
                               "name = ?", (source, name)).fetchone()
        return None if got is None else (int(got[0]), int(got[1]), bytes(got[2]))

    # ------------------------------------------------------------------ reading samples
    def samples(self, name: str, since: int = 0, *, committed: bool = False,
                limit: int | None = None) -> StoredSamples:
        """The stored samples of ``name`` with sequence numbers after ``since`` (at most
        ``limit``); ``committed=True`` reads only what is committed (through a second
        connection: what a catch-up answer may send), else also what is recorded."""
        if name not in self._shapes:
            raise StoreError(f"{self.path}: state variable {name!r} is not declared")
        rel, shape, dof = self._shapes[name]
        sql = f"SELECT n, seqs, times, params, cov, rate FROM chunks WHERE {_AFTER} ORDER BY first"
        rows: list[Any] = []
        held = 0
        lock, db = ((self._read_lock, self._reader) if committed
                    else (self._lock, lambda: self._db))
        with lock:
            for row in db().execute(sql, (name, int(since))):
                rows.append(row)
                held += row[0]
                if limit is not None and held >= limit + rows[0][0]:
                    break  # enough after since (the first chunk may hold older ones)
        seqs = np.frombuffer(b"".join(r[1] for r in rows), _LEI).astype(np.int64)
        sel: Any = seqs > since
        if limit is not None:
            sel = np.flatnonzero(sel)[:limit]
        return _decoded(name, rel, shape, dof, rows, seqs, sel)

    def recent(self, name: str, window: float) -> StoredSamples:
        """The stored samples of ``name`` (recorded, also uncommitted) whose times are within
        ``window`` seconds of the latest one, in sequence order: what a state variable with
        that window keeps, read from the newest chunk backwards, so that a restart does not
        read a long history to keep its last seconds. Exact when times increase with sequence
        numbers (a basis that refuses duplicates); the reading stops at the first chunk (going
        back) that ends before the window."""
        if name not in self._shapes:
            raise StoreError(f"{self.path}: state variable {name!r} is not declared")
        rel, shape, dof = self._shapes[name]
        sql = "SELECT n, seqs, times, params, cov, rate FROM chunks WHERE sv = ? ORDER BY " \
              "first DESC"
        rows: list[Any] = []
        latest = -math.inf
        with self._lock:
            for row in self._db.execute(sql, (name,)):
                tt = np.frombuffer(row[2], _LE)
                if len(tt):
                    if rows and float(tt.max()) < latest - window:
                        break
                    latest = max(latest, float(tt.max()))
                rows.append(row)
        rows.reverse()
        seqs = np.frombuffer(b"".join(r[1] for r in rows), _LEI).astype(np.int64)
        times = np.frombuffer(b"".join(r[2] for r in rows), _LE).astype(np.float64)
        return _decoded(name, rel, shape, dof, rows, seqs, times >= latest - window)

    def superseded(self, name: str, since: int, through: int, *,
                   committed: bool = False) -> IntArray:
        """The sequence numbers in ``(since, through]`` of samples of ``name`` that a later
        sample in that range replaced (the same time: a basis with ``on_duplicate="replace"``),
        in increasing order: what a catch-up answer after ``since`` leaves out, since the
        replacement goes with it. Reads only the chunks' sequence numbers and times."""
        if name not in self._shapes:
            raise StoreError(f"{self.path}: state variable {name!r} is not declared")
        sql = f"SELECT seqs, times FROM chunks WHERE {_AFTER} AND first <= ?3 ORDER BY first"
        lock, db = ((self._read_lock, self._reader) if committed
                    else (self._lock, lambda: self._db))
        with lock:
            rows = db().execute(sql, (name, int(since), int(through))).fetchall()
        seqs = np.frombuffer(b"".join(r[0] for r in rows), _LEI).astype(np.int64)
        times = np.frombuffer(b"".join(r[1] for r in rows), _LE)
        inside = (seqs > since) & (seqs <= through)
        q, t = seqs[inside], times[inside]
        order = np.lexsort((q, t))  # by time, then sequence number
        st = t[order]
        later = np.zeros(len(st), dtype=bool)
        later[:-1] = st[1:] == st[:-1]  # another sample at this time comes after it
        out: IntArray = np.sort(q[order][later])
        return out

    def close(self) -> None:
        """Commit and close (a store that is not closed keeps what was committed)."""
        self.commit()
        self._release()

    def abandon(self) -> None:
        """Close without committing: what was recorded since the last commit is lost, as when
        the process is killed."""
        with self._lock:
            self._release()

    def _release(self) -> None:
        """Close the connections, then give up the ownership of the file."""
        self._db.close()
        if self._read_db is not None:
            self._read_db.close()
        fd, self._owner = self._owner, None
        if fd is not None:
            os.close(fd)  # (releases the lock; the .lock file stays, as SQLite's -wal does)

    def _reader(self) -> sqlite3.Connection:
        if self._read_db is None:
            self._read_db = sqlite3.connect(self.path, isolation_level=None,
                                            check_same_thread=False)
        return self._read_db

    def _reload(self) -> None:
        """The declarations and marks as stored (at opening, and after a rollback)."""
        rows = self._db.execute(
            "SELECT name, relation, shape, dof, MAX(through, COALESCE((SELECT last FROM chunks "
            "WHERE sv = name ORDER BY first DESC LIMIT 1), 0)), role FROM state_variables"
        ).fetchall()  # (the last chunk's last: chunks hold disjoint increasing ranges)
        self._shapes = {name: (rel, tuple(int(x) for x in shape.split(",") if x), dof)
                        for name, rel, shape, dof, _, _ in rows}
        self._through = {name: int(th) for name, _, _, _, th, _ in rows}
        self._roles = {name: str(role) for name, _, _, _, _, role in rows}

    def _begin(self) -> None:
        if not self._open:
            self._db.execute("BEGIN")
            self._open = True

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Store({self.path!r}, epoch={self.epoch}, {len(self._shapes)} state variables)"


def _own(path: str) -> int | None:
    """Take the store at ``path`` for this Store object alone: an exclusive lock on
    ``path + ".lock"``, held until the store is closed (the OS releases it when the process
    dies, ``kill -9`` included). A second Store on the same file (another process, or this
    one) is refused: two writers would mix their rows. None where there is no POSIX ``flock``
    (the lock is then not taken)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows
        return None
    try:
        fd = os.open(path + ".lock", os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise StoreError(f"{path}: cannot create its lock file ({exc})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise StoreError(f"{path}: the store is in use by another open Store (another "
                         "deployment, or one not closed yet: two writers would mix their "
                         "rows); close it first, or give this deployment its own store") from None
    return fd


def _decoded(name: str, rel: str, shape: tuple[int, ...], dof: int, rows: list[Any],
             seqs: IntArray, sel: Any) -> StoredSamples:
    """The samples ``sel`` picks of the chunk rows ``(n, seqs, times, params, cov, rate)``
    (``seqs``: their sequence numbers, decoded already)."""
    times = np.frombuffer(b"".join(r[2] for r in rows), _LE).astype(np.float64)
    size = math.prod(shape)
    params = np.frombuffer(b"".join(r[3] for r in rows), _LE).astype(np.float64).reshape(
        (len(seqs), *shape) if size else (len(seqs), 0))
    cov = _column(rows, 4, (dof, dof))
    rate = _column(rows, 5, (dof,))
    return StoredSamples(name, rel, seqs[sel], times[sel], params[sel],
                         None if cov is None else cov[sel], None if rate is None else rate[sel])


def _column(rows: list[Any], k: int, shape: tuple[int, ...]) -> FloatArray | None:
    """Column ``k`` (covariances or rates) of chunks ``rows``; a chunk without it among chunks
    with it: zeros, as a sample buffer holds it."""
    if not any(r[k] is not None for r in rows):
        return None
    size = 8 * math.prod(shape)
    joined = b"".join(bytes(size * r[0]) if r[k] is None else r[k] for r in rows)
    out: FloatArray = np.frombuffer(joined, _LE).astype(np.float64).reshape(-1, *shape)
    return out

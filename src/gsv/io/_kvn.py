"""A small streaming parser of CCSDS Navigation Data Message KVN (keyword = value notation), the
text form of OEM and AEM, and the helpers that turn its pieces into arrays.

The structure read (blank lines anywhere; ``COMMENT text`` lines kept where they stand)::

    CCSDS_OEM_VERS = 2.0        header: KEY = value [unit] lines, first the version keyword
    META_START                  per segment: metadata block ...
    KEY = value
    META_STOP
    [DATA_START]                ... data lines (``epoch n n n ...``; AEM brackets them)
    epoch x y z ...
    [DATA_STOP]
    [COVARIANCE_START           ... OEM covariance blocks
     EPOCH = ...
     [COV_REF_FRAME = ...]
     6 lower-triangular rows
     COVARIANCE_STOP]

The file is read line by line in binary (never whole); ``progress(done, total)`` is called with
bytes read, at most ~100 times.
"""

from __future__ import annotations

import itertools
import os
import re
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._arrays import FloatArray
from ..errors import ArgumentTypeError
from ._ccsds_time import TIME_SYSTEMS, EpochError, to_et
from ._format import FormatError

Progress = Callable[[int, int], Any] | None

KEY_VALUE = re.compile(r"^([A-Z][A-Z0-9_]*)\s*=\s*(.*?)\s*(?:\[([^\]]*)\])?\s*$")


@dataclass
class Entry:
    """One ``KEY = value [unit]`` line."""

    value: str
    unit: str | None
    line: int


@dataclass
class Block:
    """One raw block: its keyword lines, comments, and (for data and covariance) raw lines."""

    line: int
    keys: dict[str, Entry] = field(default_factory=dict)
    comments: list[str] = field(default_factory=list)


@dataclass
class RawSegment:
    """A metadata block and what follows it until the next META_START."""

    index: int
    meta: Block
    data: list[tuple[int, str]] = field(default_factory=list)
    data_comments: list[str] = field(default_factory=list)
    covariance: list[tuple[int, str]] = field(default_factory=list)
    covariance_line: int | None = None


@dataclass
class RawMessage:
    path: str
    header: Block
    segments: list[RawSegment]
    last_line: int


def check_progress(progress: Any) -> Progress:
    if progress is not None and not callable(progress):
        raise ArgumentTypeError(
            f"progress must be None or a callable progress(done, total); got "
            f"{type(progress).__name__}"
        )
    out: Progress = progress
    return out


def parse(path: Any, version_key: str, progress: Progress = None) -> RawMessage:
    """Read a KVN message whose first keyword is ``version_key`` (FormatError otherwise)."""
    progress = check_progress(progress)
    p = os.fspath(path)
    total = os.path.getsize(p)
    step = max(total // 100, 1 << 16)
    next_report = step
    done = 0
    header = Block(line=1)
    segments: list[RawSegment] = []
    state = "start"
    seg: RawSegment | None = None
    lineno = 0

    def fail(msg: str, line: int | None = None) -> FormatError:
        return FormatError(msg, path=p, line=lineno if line is None else line)

    with open(p, "rb") as f:
        for raw in f:
            lineno += 1
            done += len(raw)
            if progress is not None and done >= next_report:
                progress(done, total)
                next_report = done + step
            try:
                text = raw.decode("utf-8").strip()
            except UnicodeDecodeError:
                raise fail("not UTF-8 text; expected a KVN line") from None
            if not text:
                continue
            if text.startswith("COMMENT"):
                if text != "COMMENT" and not text[7].isspace():
                    raise fail(f"expected 'COMMENT text', got {text[:40]!r}")
                comment = text[8:].strip() if len(text) > 7 else ""
                if state in ("start", "header"):
                    header.comments.append(comment)
                elif state == "meta":
                    assert seg is not None
                    seg.meta.comments.append(comment)
                elif state in ("data", "covariance"):
                    assert seg is not None
                    seg.data_comments.append(comment)
                continue
            if state == "start":
                m = KEY_VALUE.match(text)
                if m is None or m.group(1) != version_key:
                    xml = (" (an XML message: this reader takes the KVN form only; convert it "
                           "to KVN)" if text.startswith("<") else "")
                    raise fail(f"expected the first line to be '{version_key} = <version>', got "
                               f"{text[:60]!r}{xml}")
                header.keys[version_key] = Entry(m.group(2), m.group(3), lineno)
                header.line = lineno
                state = "header"
                continue
            if text == "META_START":
                if state == "meta":
                    raise fail("META_START inside a metadata block; expected META_STOP first")
                if state == "covariance":
                    raise fail("META_START inside a covariance block; expected COVARIANCE_STOP")
                seg = RawSegment(index=len(segments) + 1, meta=Block(line=lineno))
                segments.append(seg)
                state = "meta"
                continue
            if state == "header":
                m = KEY_VALUE.match(text)
                if m is None:
                    raise fail(f"expected a header line 'KEY = value' or META_START, got "
                               f"{text[:60]!r}")
                if m.group(1) in header.keys:
                    raise fail(f"{m.group(1)} given twice in the header (first on line "
                               f"{header.keys[m.group(1)].line})")
                header.keys[m.group(1)] = Entry(m.group(2), m.group(3), lineno)
                continue
            assert seg is not None
            if state == "meta":
                if text == "META_STOP":
                    state = "data"
                    continue
                m = KEY_VALUE.match(text)
                if m is None:
                    raise fail(f"expected a metadata line 'KEY = value' or META_STOP, got "
                               f"{text[:60]!r}")
                if m.group(1) in seg.meta.keys:
                    raise fail(f"{m.group(1)} given twice in segment {seg.index}'s metadata "
                               f"(first on line {seg.meta.keys[m.group(1)].line})")
                seg.meta.keys[m.group(1)] = Entry(m.group(2), m.group(3), lineno)
                continue
            if state == "data":
                if text in ("DATA_START", "DATA_STOP"):
                    continue
                if text == "COVARIANCE_START":
                    state = "covariance"
                    seg.covariance_line = lineno
                    continue
                if text == "COVARIANCE_STOP" or text == "META_STOP":
                    raise fail(f"{text} without its START")
                seg.data.append((lineno, text))
                continue
            # covariance
            if text == "COVARIANCE_STOP":
                state = "data"
                continue
            seg.covariance.append((lineno, text))
    if state == "start":
        raise FormatError(f"empty file; expected '{version_key} = <version>'", path=p,
                          line=max(lineno, 1))
    if state == "meta":
        raise FormatError("the file ends inside a metadata block (truncated?); expected "
                          "META_STOP", path=p, line=lineno)
    if state == "covariance":
        raise FormatError("the file ends inside a covariance block (truncated?); expected "
                          "COVARIANCE_STOP", path=p, line=lineno)
    if not segments:
        raise FormatError("no segment: expected META_START after the header", path=p,
                          line=lineno)
    if progress is not None:
        progress(total, total)
    return RawMessage(p, header, segments, lineno)


# ---------------------------------------------------------------------- helpers for readers


def require(block: Block, keys: Sequence[str], what: str, path: str) -> None:
    missing = [k for k in keys if k not in block.keys]
    if missing:
        raise FormatError(
            f"{what} lacks {', '.join(missing)}; expected the keys {', '.join(keys)}",
            path=path, line=block.line,
        )
    for k in keys:
        entry = block.keys[k]
        if not str(entry.value).strip():
            raise FormatError(f"{k} is empty; {what} needs a value for it", path=path,
                              line=entry.line)


def time_system(block: Block, path: str) -> str:
    e = block.keys["TIME_SYSTEM"]
    ts = e.value.upper()
    if ts == "UT1":
        raise FormatError("TIME_SYSTEM = UT1 is not read: UT1 follows the Earth's rotation, "
                          "and converting it needs Earth orientation data (UT1 - UTC from IERS "
                          "bulletins) that gsv does not hold; give the epochs in UTC, TT or TDB",
                          path=path, line=e.line)
    if ts not in TIME_SYSTEMS:
        raise FormatError(f"unsupported TIME_SYSTEM {e.value!r}; supported: "
                          f"{', '.join(TIME_SYSTEMS)}", path=path, line=e.line)
    return ts


def epoch(entry: Entry, ts: str, path: str) -> float:
    try:
        return float(to_et([entry.value], ts)[0])
    except EpochError as exc:
        raise FormatError(str(exc), path=path, line=entry.line) from None


def integer(entry: Entry, key: str, path: str, minimum: int = 1) -> int:
    try:
        value = int(entry.value)
    except ValueError:
        raise FormatError(f"{key} must be an integer, got {entry.value!r}", path=path,
                          line=entry.line) from None
    if value < minimum:
        raise FormatError(f"{key} must be at least {minimum}, got {value}", path=path,
                          line=entry.line)
    return value


def data_table(
    lines: list[tuple[int, str]], columns: Sequence[int], ts: str, path: str, what: str
) -> tuple[FloatArray, FloatArray]:
    """Epochs (TDB s past J2000, strictly increasing) and numbers ``(n, k)`` of data lines
    ``epoch v1 ... vk``, every line with the same ``k`` from ``columns``."""
    if not lines:
        raise FormatError(f"{what} has no data lines; expected 'epoch' followed by "
                          f"{' or '.join(map(str, columns))} numbers", path=path)
    n = len(lines)
    heads = [text.split(None, 1) for _, text in lines]
    k = len(lines[0][1].split()) - 1
    if k not in columns:
        raise FormatError(f"expected an epoch and {' or '.join(map(str, columns))} numbers, "
                          f"got {k + 1} fields", path=path, line=lines[0][0])
    values = _numbers(heads, n, k)
    if values is None:  # a line of another length or a bad number: find it
        for ln, text in lines:
            row = text.split()
            if len(row) != k + 1:
                raise FormatError(f"expected an epoch and {k} numbers (as the segment's "
                                  f"first data line), got {len(row)} fields", path=path,
                                  line=ln)
            for tok in row[1:]:
                try:
                    float(tok)
                except ValueError:
                    raise FormatError(f"bad number {tok!r}; expected a decimal number",
                                      path=path, line=ln) from None
        values = np.array([text.split()[1:] for _, text in lines], dtype=np.float64)
    if not np.all(np.isfinite(values)):
        i = int(np.flatnonzero(~np.all(np.isfinite(values), axis=1))[0])
        raise FormatError("expected finite numbers, got NaN or inf", path=path,
                          line=lines[i][0])
    try:
        et = to_et([h[0] for h in heads], ts)
    except EpochError as exc:
        raise FormatError(str(exc), path=path, line=lines[exc.index][0]) from None
    back = np.flatnonzero(np.diff(et) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise FormatError(f"epochs must increase; {heads[i][0]} does not follow "
                          f"{heads[i - 1][0]} (line {lines[i - 1][0]})", path=path,
                          line=lines[i][0])
    return et, values


def _numbers(heads: list[list[str]], n: int, k: int) -> FloatArray | None:
    """The numbers after the epochs as (n, k), parsed in one call; None when a line has
    another count or a token is not a number (then the caller finds which)."""
    if k == 0:
        return np.zeros((n, 0)) if all(len(h) == 1 for h in heads) else None
    if any(len(h) != 2 for h in heads):
        return None
    text = " ".join([h[1] for h in heads])
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # numpy < 2.3 warns where newer ones raise
            flat = np.fromstring(text, dtype=np.float64, sep=" ")
    except (ValueError, DeprecationWarning):
        return None
    if flat.size != n * k:
        return None
    # the same total could hide a short line and a long one: count each line's numbers (by
    # its single spaces, or by splitting where it is spaced otherwise)
    sep = k - 1
    for h in heads:
        rest = h[1]
        if (rest.count(" ") != sep or "\t" in rest) and len(rest.split()) != k:
            return None
    out: FloatArray = flat.reshape(n, k)
    return out


# ---------------------------------------------------------------------- NDM/XML


_COV_KEYS = ("CX_X", "CY_X", "CY_Y", "CZ_X", "CZ_Y", "CZ_Z", "CX_DOT_X", "CX_DOT_Y", "CX_DOT_Z",
             "CX_DOT_X_DOT", "CY_DOT_X", "CY_DOT_Y", "CY_DOT_Z", "CY_DOT_X_DOT", "CY_DOT_Y_DOT",
             "CZ_DOT_X", "CZ_DOT_Y", "CZ_DOT_Z", "CZ_DOT_X_DOT", "CZ_DOT_Y_DOT", "CZ_DOT_Z_DOT")
_STATE_KEYS = ("X", "Y", "Z", "X_DOT", "Y_DOT", "Z_DOT", "X_DDOT", "Y_DDOT", "Z_DDOT")


def is_xml(path: Any) -> bool:
    """Whether the file's first non-blank character opens an XML tag."""
    with open(os.fspath(path), "rb") as f:
        head = f.read(512).lstrip(b"\xef\xbb\xbf \t\r\n")
    return head.startswith(b"<")


def _tag(e: Any) -> str:
    return str(e.tag).rpartition("}")[2]


def parse_oem_xml(path: Any) -> tuple[RawMessage, dict[int, str]]:
    """An OEM in NDM/XML, parsed safely (defusedxml: no entity expansion, no external
    entities) into the KVN reader's raw form. Its "lines" are numbered records; the map says
    which element each is, for errors (``FormatError.record``)."""
    try:
        from defusedxml import ElementTree  # type: ignore[import-untyped]
    except ModuleNotFoundError:  # pragma: no cover - depends on the environment
        raise ModuleNotFoundError("reading XML OEMs needs defusedxml: pip install "
                                  "'graph-state-variables[io]'") from None
    p = os.fspath(path)
    where: dict[int, str] = {}
    counter = itertools.count(1)

    def record(what: str) -> int:
        k = next(counter)
        where[k] = what
        return k

    try:
        root = ElementTree.parse(p).getroot()
    except ElementTree.ParseError as exc:
        line = exc.position[0] if hasattr(exc, "position") else None
        raise FormatError(f"not well-formed XML ({exc}); expected an NDM/XML OEM", path=p,
                          line=line) from None
    except Exception as exc:  # defusedxml's refusals: entities, external references
        raise FormatError(f"refused XML: {type(exc).__name__}: {exc}", path=p,
                          record="document") from None
    if _tag(root) != "oem":
        raise FormatError(f"expected an <oem> root element, got <{_tag(root)}>", path=p,
                          record="root")
    header = Block(line=record("<oem> element"))
    header.keys["CCSDS_OEM_VERS"] = Entry(str(root.attrib.get("version", "")), None,
                                          header.line)
    parts = {_tag(c): c for c in root}
    if "header" not in parts or "body" not in parts:
        raise FormatError("expected <header> and <body> in <oem>", path=p, record="root")

    def fill(block: Block, element: Any, what: str) -> None:
        for c in element:
            name = _tag(c)
            text = (c.text or "").strip()
            if name == "COMMENT":
                block.comments.append(text)
            else:
                block.keys[name] = Entry(text, c.attrib.get("units"),
                                         record(f"{what} <{name}>"))

    fill(header, parts["header"], "header")
    segments: list[RawSegment] = []
    for s, seg_el in enumerate((c for c in parts["body"] if _tag(c) == "segment"), 1):
        kids = {_tag(c): c for c in seg_el}
        if "metadata" not in kids or "data" not in kids:
            raise FormatError(f"segment {s} needs <metadata> and <data>", path=p,
                              record=f"segment {s}")
        seg = RawSegment(index=s, meta=Block(line=record(f"segment {s} <metadata>")))
        fill(seg.meta, kids["metadata"], f"segment {s} metadata")
        n_state = n_cov = 0
        for c in kids["data"]:
            name = _tag(c)
            if name == "COMMENT":
                seg.data_comments.append((c.text or "").strip())
            elif name == "stateVector":
                n_state += 1
                values = {_tag(x): (x.text or "").strip() for x in c}
                keys = ["EPOCH", *_STATE_KEYS[: 9 if "X_DDOT" in values else 6]]
                seg.data.append((record(f"segment {s} stateVector {n_state}"),
                                 " ".join(values.get(k, "?") for k in keys)))
            elif name == "covarianceMatrix":
                n_cov += 1
                what = f"segment {s} covarianceMatrix {n_cov}"
                values = {_tag(x): (x.text or "").strip() for x in c}
                if seg.covariance_line is None:
                    seg.covariance_line = record(what)
                seg.covariance.append((record(what), f"EPOCH = {values.get('EPOCH', '')}"))
                if "COV_REF_FRAME" in values:
                    seg.covariance.append((record(what),
                                           f"COV_REF_FRAME = {values['COV_REF_FRAME']}"))
                nums = [values.get(k, "?") for k in _COV_KEYS]
                at = 0
                for row in range(6):
                    seg.covariance.append((record(what), " ".join(nums[at:at + row + 1])))
                    at += row + 1
        segments.append(seg)
    if not segments:
        raise FormatError("no <segment> in <body>", path=p, record="body")
    return RawMessage(p, header, segments, next(counter)), where

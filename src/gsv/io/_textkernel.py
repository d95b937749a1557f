"""SPICE text kernels (FK, SCLK, LSK, ...): the kernel pool's assignments, with line numbers.

The format (NAIF's Kernel Required Reading): text outside ``\\begindata`` ... ``\\begintext``
blocks is commentary; inside, assignments ``NAME = value`` or ``NAME += value`` (appends),
a value being one item or a parenthesised list spanning lines, items separated by blanks or
commas. Items are numbers (``1.5``, ``-2D-3``, ``1.0E+4``: Fortran ``D`` exponents welcome),
strings in single quotes (``''`` is a quote inside) or ``@`` dates (``@2000-JAN-01T12:00:00``,
``@2001-01-01``), read as TDB seconds past J2000 (a formal calendar: no leap seconds). One
variable holds numbers or strings, not both.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

from ._format import FormatError

__all__ = ["TextKernel", "parse_text_kernel", "read_text_kernel"]

Value = list[float] | list[str]
_NAME = re.compile(r"[^\s=+()',]+")
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([EeDd][+-]?\d+)?")
_MONTHS = {m: i + 1 for i, m in enumerate(
    ["JAN", "FEB", "MAR", "APR", "MAY", "JUN", "JUL", "AUG", "SEP", "OCT", "NOV", "DEC"])}
_DATE = re.compile(
    r"(\d{4})-(\d{1,2}|[A-Za-z]{3})-(\d{1,2})(?:[T/ ](\d{1,2}):(\d{2})(?::(\d{2}(?:\.\d*)?))?)?$"
)
_J2000 = datetime(2000, 1, 1, 12)


@dataclass
class TextKernel:
    """The variables of one or more text kernels, in the order first assigned.

    ``values[name]`` is a list of floats or of strings; ``lines[name]`` the (file, line) of
    its last assignment, for error messages."""

    values: dict[str, Value] = field(default_factory=dict)
    lines: dict[str, tuple[str, int]] = field(default_factory=dict)

    def __contains__(self, name: object) -> bool:
        return name in self.values

    def get(self, name: str, default: Any = None) -> Any:
        return self.values.get(name, default)

    def error(self, name: str, message: str) -> FormatError:
        """A FormatError at the line that assigned ``name``."""
        path, line = self.lines.get(name, (None, None))
        return FormatError(f"{name}: {message}", path=path, line=line)

    def numbers(self, name: str, count: int | None = None, *, where: str = "",
                anchor: str | None = None) -> list[float]:
        """The numbers of ``name`` (exactly ``count`` of them when given); a missing variable
        is reported at the line of ``anchor`` (the variable that declared what needs it)."""
        v = self.values.get(name)
        if v is None:
            raise self.missing(name, where, anchor)
        if not all(isinstance(x, float) for x in v):
            raise self.error(name, "expected numbers, got strings")
        if count is not None and len(v) != count:
            raise self.error(name, f"expected {count} numbers, got {len(v)}")
        return list(v)  # type: ignore[arg-type]

    def strings(self, name: str) -> list[str] | None:
        v = self.values.get(name)
        if v is None:
            return None
        if not all(isinstance(x, str) for x in v):
            raise self.error(name, "expected strings in quotes, got numbers")
        return list(v)  # type: ignore[arg-type]

    def missing(self, name: str, where: str = "", anchor: str | None = None) -> FormatError:
        """The error for a missing variable, at ``anchor``'s line (else the first
        assignment's)."""
        path, line = self.lines.get(anchor or "", next(iter(self.lines.values()), (None, 1)))
        return FormatError(f"missing variable {name}{where}", path=path, line=line)


def _date(text: str, path: str, line: int) -> float:
    m = _DATE.match(text)
    if m is None:
        raise FormatError(f"bad @ date {text!r}: expected @YYYY-MON-DD[THH:MM[:SS]] or "
                          "@YYYY-MM-DD...", path=path, line=line)
    y, mo, d, hh, mi, ss = m.groups()
    month = _MONTHS.get(mo.upper()) if mo.isalpha() else int(mo)
    try:
        if month is None:
            raise ValueError(mo)
        day = datetime(int(y), month, int(d), int(hh or 0), int(mi or 0))
    except ValueError:
        raise FormatError(f"bad @ date {text!r}: no such calendar date", path=path,
                          line=line) from None
    return (day - _J2000).total_seconds() + float(ss or 0.0)


def _tokens(text: str, path: str, line: int) -> list[tuple[str, Any]]:
    """The tokens of one data line: ('(' | ')' | '=' | '+=' | 'name' | 'num' | 'str' | 'date')."""
    out: list[tuple[str, Any]] = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c in " \t,\r\f\v":
            i += 1
        elif c in "()":
            out.append((c, c))
            i += 1
        elif c == "=":
            out.append(("=", "="))
            i += 1
        elif text.startswith("+=", i):
            out.append(("=", "+="))
            i += 2
        elif c == "'":
            j, chunks = i + 1, []
            while True:
                k = text.find("'", j)
                if k < 0:
                    raise FormatError("unterminated string: expected a closing quote (')",
                                      path=path, line=line)
                chunks.append(text[j:k])
                if text.startswith("''", k):
                    chunks.append("'")
                    j = k + 2
                    continue
                i = k + 1
                break
            out.append(("str", "".join(chunks)))
        elif c == "@":
            m = re.compile(r"@(\S+?)(?=[\s,)]|$)").match(text, i)
            assert m is not None
            out.append(("date", _date(m.group(1), path, line)))
            i = m.end()
        else:
            m = _NUMBER.match(text, i)
            end = m.end() if m else i
            if m and (end == n or text[end] in " \t,)\r"):
                out.append(("num", float(m.group(0).replace("D", "E").replace("d", "e"))))
                i = end
                continue
            nm = _NAME.match(text, i)
            if nm is None:
                raise FormatError(f"unexpected character {c!r}", path=path, line=line)
            out.append(("name", nm.group(0)))
            i = nm.end()
    return out


def parse_text_kernel(
    text: str, path: str = "<text kernel>", kernel: TextKernel | None = None
) -> TextKernel:
    """The assignments of a text kernel's data blocks (see the module docstring), added to
    ``kernel`` when given (``+=`` then appends to what earlier kernels assigned)."""
    kernel = TextKernel() if kernel is None else kernel
    data = False
    pending: list[tuple[str, Any, int]] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        stripped = raw.strip()
        if stripped == "\\begindata":
            data = True
            continue
        if stripped == "\\begintext":
            if pending:
                _assign(kernel, pending, path, closing=True)
                pending = []
            data = False
            continue
        if not data:
            continue
        pending.extend((kind, value, number) for kind, value in _tokens(raw, path, number))
        pending = _assign(kernel, pending, path, closing=False)
    if pending:
        _assign(kernel, pending, path, closing=True)
    return kernel


def _assign(kernel: TextKernel, toks: list[tuple[str, Any, int]], path: str,
            closing: bool) -> list[tuple[str, Any, int]]:
    """Apply the complete assignments at the front of ``toks``; return what is left (an
    assignment whose parenthesised list continues on the next lines)."""
    i = 0
    while i < len(toks):
        kind, name, line = toks[i]
        if kind != "name":
            raise FormatError(f"expected a variable name, got {name!r}", path=path, line=line)
        if len(name) > 32:
            raise FormatError(f"variable name {name!r} is longer than 32 characters",
                              path=path, line=line)
        if i + 1 >= len(toks):
            if closing:
                raise FormatError(f"{name}: expected '=' or '+=' and a value", path=path,
                                  line=line)
            return toks[i:]
        kind, op, line2 = toks[i + 1]
        if kind != "=":
            raise FormatError(f"{name}: expected '=' or '+=' after the name, got {op!r}",
                              path=path, line=line2)
        if i + 2 >= len(toks):
            if closing:
                raise FormatError(f"{name}: expected a value after {op!r}", path=path,
                                  line=line2)
            return toks[i:]
        kind, first, line3 = toks[i + 2]
        if kind == "(":
            j = i + 3
            while j < len(toks) and toks[j][0] != ")":
                if toks[j][0] not in ("num", "str", "date"):
                    raise FormatError(
                        f"{name}: expected numbers, strings or dates in the list opened at "
                        f"line {line3}, got {toks[j][1]!r} (unbalanced parentheses?)",
                        path=path, line=toks[j][2])
                j += 1
            if j >= len(toks):
                if closing:
                    raise FormatError(f"{name}: unbalanced parentheses: the list opened at "
                                      f"line {line3} is not closed", path=path, line=line3)
                return toks[i:]
            items = toks[i + 3 : j]
            end = j + 1
        elif kind in ("num", "str", "date"):
            items = [toks[i + 2]]
            end = i + 3
        else:
            raise FormatError(f"{name}: expected a value (a number, a string, a date or a "
                              f"list in parentheses), got {first!r}", path=path, line=line3)
        if not items:
            raise FormatError(f"{name}: an empty list; expected at least one value", path=path,
                              line=line3)
        values: list[Any] = [v for _, v, _ in items]
        strs = {k == "str" for k, _, _ in items}
        old = kernel.values.get(name) if op == "+=" else None
        if old:
            strs.add(isinstance(old[0], str))
        if len(strs) > 1:
            raise FormatError(f"{name}: mixes strings and numbers; expected one kind",
                              path=path, line=line3)
        kernel.values[name] = (list(old) if old else []) + values  # type: ignore[assignment]
        kernel.lines[name] = (path, line)
        i = end
    return []


def read_text_kernel(paths: Any) -> TextKernel:
    """The variables of one text kernel file, or of several (later assignments win, ``+=``
    appends across files as in the kernel pool). ``FileNotFoundError`` passes through."""
    files = [paths] if isinstance(paths, str | bytes | os.PathLike) else list(paths)
    out = TextKernel()
    for p in files:
        path = os.fsdecode(p)
        with open(path, encoding="latin-1") as f:
            text = f.read()
        if "\\begindata" not in text:
            raise FormatError("no \\begindata line: not a SPICE text kernel (expected "
                              "assignments after a line holding \\begindata)", path=path, line=1)
        parse_text_kernel(text, path, out)
    return out

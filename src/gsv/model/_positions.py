"""Where things are in a TOML file: the line and column of every table header, key and
inline-table array item, so that a problem found after parsing (``tomllib`` reports positions
only for syntax errors) names ``file:line:column``.

A light scanner over the text, not a second parser: it follows table headers (``[a.b]``,
``[[a]]``, quoted keys), ``key = value`` lines (also dotted keys), and the ``{`` of inline
tables inside arrays, counting them per array, which is what a model file holds.
"""

from __future__ import annotations

import re

__all__ = ["Positions"]

_BARE = r"[A-Za-z0-9_-]+"
_QUOTED = r'"(?:[^"\\]|\\.)*"|\'[^\']*\''
_KEY = rf"(?:{_BARE}|{_QUOTED})"
_DOTTED = rf"{_KEY}(?:\s*\.\s*{_KEY})*"
_HEADER = re.compile(rf"^\s*(\[\[?)\s*({_DOTTED})\s*\]\]?")
_ASSIGN = re.compile(rf"^\s*({_DOTTED})\s*=")
_PART = re.compile(rf"{_BARE}|{_QUOTED}")


def _parts(dotted: str) -> tuple[str, ...]:
    out = []
    for m in _PART.finditer(dotted):
        t = m.group(0)
        if t[0] in "\"'":
            t = t[1:-1].encode().decode("unicode_escape") if t[0] == '"' else t[1:-1]
        out.append(t)
    return tuple(out)


class Positions:
    """``where(path)``: ``(line, column)`` (1-based) of the key or table at ``path`` (a tuple of
    keys and, for array items, indices), or of its nearest ancestor found."""

    def __init__(self, text: str) -> None:
        self._at: dict[tuple[object, ...], tuple[int, int]] = {}
        counts: dict[tuple[object, ...], int] = {}
        table: tuple[object, ...] = ()
        lines = text.splitlines()
        for i, line in enumerate(lines, start=1):
            stripped = line.split("#", 1)[0] if '"' not in line else line
            h = _HEADER.match(stripped)
            if h:
                path: tuple[object, ...] = _parts(h.group(2))
                if h.group(1) == "[[":
                    k = counts.get(path, 0)
                    counts[path] = k + 1
                    path = (*path, k)
                table = path
                # the table and each table it implies ([a.b] defines a too, first here)
                for k in range(1, len(table) + 1):
                    self._at.setdefault(table[:k], (i, h.start(2) + 1))
                continue
            a = _ASSIGN.match(stripped)
            if a:
                key = (*table, *_parts(a.group(1)))
                self._at.setdefault(key, (i, a.start(1) + 1))
                self._items(key, lines, i - 1, a.end())

    def _items(self, key: tuple[object, ...], lines: list[str], row: int, col: int) -> None:
        """The ``{`` of each inline table directly inside an array value starting at
        ``lines[row][col:]`` (array items: ``key + (index,)``)."""
        depth = 0
        index = 0
        in_str: str | None = None
        for r in range(row, min(len(lines), row + 10_000)):
            text = lines[r]
            start = col if r == row else 0
            for c in range(start, len(text)):
                ch = text[c]
                if in_str:
                    if ch == in_str and text[c - 1] != "\\":
                        in_str = None
                    continue
                if ch in "\"'":
                    in_str = ch
                elif ch == "#":
                    break
                elif ch == "[":
                    depth += 1
                elif ch == "]":
                    depth -= 1
                    if depth <= 0:
                        return
                elif ch == "{":
                    if depth == 1:
                        self._at.setdefault((*key, index), (r + 1, c + 1))
                    depth += 1
                elif ch == "}":
                    depth -= 1
                elif ch == "," and depth == 1:
                    index += 1
                elif depth == 0 and not ch.isspace():
                    return  # not an array
            if depth == 0 and r > row:
                return

    def where(self, path: tuple[object, ...]) -> tuple[int, int]:
        p = tuple(path)
        while p:
            if p in self._at:
                return self._at[p]
            p = p[:-1]
        return (1, 1)

"""The one error every reader raises for a bad file, and the helpers that build its message."""

from __future__ import annotations

import os
from typing import Any

from ..errors import GSVError

__all__ = ["FormatError", "FormatWarning"]


class FormatError(GSVError, ValueError):
    """A file a reader cannot accept: truncated, a bad number, times going backwards, an
    unknown segment type, missing metadata. The message names the file, the line or record,
    and what was expected; :attr:`path`, :attr:`line` and :attr:`record` hold them (None where
    they do not apply). A reader that raises it has built nothing."""

    def __init__(
        self,
        message: str,
        *,
        path: Any = None,
        line: int | None = None,
        record: int | str | None = None,
    ) -> None:
        self.path = None if path is None else os.fspath(path)
        self.line = line
        self.record = record
        self.reason = message
        where = []
        if self.path is not None:
            where.append(str(self.path))
        if line is not None:
            where.append(f"line {line}")
        if record is not None:
            where.append(f"record {record}")
        super().__init__(f"{', '.join(where)}: {message}" if where else message)


class FormatWarning(UserWarning):
    """A file a reader accepts, but not quite as it is written: what it changed is in the
    message (the file, the segment, what was used instead), e.g. an OEM segment with fewer
    states than its ``INTERPOLATION_DEGREE`` needs, interpolated with a lower degree."""

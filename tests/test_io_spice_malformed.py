"""The SPICE part of the malformed-file catalogue: broken SPK, CK and text kernels, each raising
gsv.io.FormatError (a ValueError) with its record or line number and what was expected, and
leaving nothing built (an ``into=`` graph unchanged)."""

from __future__ import annotations

import struct
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import spiceypy as sp

import gsv
from gsv.io import FormatError, read_ck, read_fk, read_sclk, read_spk

REC = 1024


def good_spk(path: Path) -> Path:
    """A small valid SPK (spiceypy): one type 2 segment, one type 3 segment, one type 9, one
    type 18 (subtype 0, window 4), one type 20 (3 records of degree 2), one type 5 (4
    states)."""
    rng = np.random.default_rng(0)
    h = sp.spkopn(str(path), "gsv malformed", 0)
    try:
        sp.spkw02(h, -700, 10, "J2000", 0.0, 4000.0, "two", 1000.0, 4, 3,
                  rng.normal(size=4 * 3 * 4) * 1e3, 0.0)
        sp.spkw03(h, -701, 10, "J2000", 0.0, 4000.0, "three", 2000.0, 2, 3,
                  rng.normal(size=2 * 6 * 4) * 1e3, 0.0)
        sp.spkw09(h, -702, 10, "J2000", 0.0, 900.0, "nine", 3, 10,
                  rng.normal(size=(10, 6)) * 1e3, np.arange(10) * 100.0)
        sp.spkw18(h, 0, -703, 10, "J2000", 0.0, 900.0, "eighteen", 7,
                  rng.normal(size=(10, 12)) * 1e3, np.arange(10) * 100.0)
        sp.spkw20(h, -704, 10, "J2000", 0.0, 3 * 86400.0, "twenty", 1.0, 3, 2,
                  rng.normal(size=3 * 3 * 4), 1.0, 1.0, 2451545.0, 0.0)
        sp.spkw05(h, -705, 10, "J2000", 0.0, 900.0, "five", 1.327e11, 4,
                  [[1.5e8, 0, 0, 0, 30.0, 0], [1.5e8, 9e3, 0, -1.8e-3, 30.0, 0],
                   [1.5e8, 1.8e4, 0, -3.6e-3, 30.0, 0], [1.5e8, 2.7e4, 10, -5.4e-3, 30.0, 0]],
                  [0.0, 300.0, 600.0, 900.0])
    finally:
        sp.spkcls(h)
    return path


class Daf:
    """Byte-level edits of a little-endian DAF."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.raw = bytearray(path.read_bytes())

    @property
    def fward(self) -> int:
        return struct.unpack_from("<i", self.raw, 76)[0]

    def summary(self, k: int) -> int:
        """Byte offset of descriptor k of the first summary record."""
        return (self.fward - 1) * REC + 24 + 40 * k

    def ints(self, k: int) -> list[int]:
        return list(struct.unpack_from("<6i", self.raw, self.summary(k) + 16))

    def set_int(self, k: int, i: int, value: int) -> None:
        struct.pack_into("<i", self.raw, self.summary(k) + 16 + 4 * i, value)

    def set_double(self, offset: int, value: float) -> None:
        struct.pack_into("<d", self.raw, offset, value)

    def address(self, a: int) -> int:
        return (a - 1) * 8

    def save(self) -> Path:
        self.path.write_bytes(bytes(self.raw))
        return self.path


def edit(fn: Callable[[Daf], None]) -> Callable[[Path], Path]:
    def make(tmp: Path) -> Path:
        d = Daf(good_spk(tmp / "bad.bsp"))
        fn(d)
        return d.save()
    return make


def _truncate_header(d: Daf) -> None:
    del d.raw[700:]


def _truncate_data(d: Daf) -> None:
    del d.raw[d.address(d.ints(1)[4]) + 100 :]


def _id_word(d: Daf) -> None:
    d.raw[0:8] = b"DAF/CK  "


def _not_daf(d: Daf) -> None:
    d.raw[0:8] = b"KPL/FK  "


def _ftp(d: Daf) -> None:
    i = d.raw.index(b"FTPSTR")
    d.raw[i + 7 : i + 9] = b"\n:"  # a \r lost in a text-mode transfer


def _format_word(d: Daf) -> None:
    d.raw[88:96] = b"VAX-GFLT"


def _nd_ni(d: Daf) -> None:
    struct.pack_into("<ii", d.raw, 8, 200, 6)


def _spk_summary_format(d: Daf) -> None:
    struct.pack_into("<ii", d.raw, 8, 3, 6)


def _fward_outside(d: Daf) -> None:
    struct.pack_into("<i", d.raw, 76, 999)


def _summary_loop(d: Daf) -> None:
    d.set_double((d.fward - 1) * REC, float(d.fward))


def _summary_count(d: Daf) -> None:
    d.set_double((d.fward - 1) * REC + 16, 1e6)


def _address_outside(d: Daf) -> None:
    d.set_int(0, 5, 10**8)


def _type5_end(d: Daf) -> int:
    """Byte offset of the last double (N) of the type 5 segment (the sixth)."""
    return d.address(d.ints(5)[5])


def _type5_gm(d: Daf) -> None:
    d.set_double(_type5_end(d) - 8, -1.0)


def _type5_count(d: Daf) -> None:
    d.set_double(_type5_end(d), 3.0)


def _type5_line(d: Daf) -> None:
    start = d.address(d.ints(5)[4])  # state 2 (x, y, z, vx, vy, vz): velocity along position
    for k, v in enumerate([1.5e8, 9e3, 0.0, 1.5, 9e-5, 0.0]):
        d.set_double(start + 8 * (6 + k), v)


def _unknown_type(d: Daf) -> None:
    d.set_int(1, 3, 17)  # equinoctial elements: not read


def _backwards(d: Daf) -> None:
    d.set_double(d.summary(0), 5000.0)


def _nan_window(d: Daf) -> None:
    d.set_double(d.summary(0) + 8, float("nan"))


def _record_count(d: Daf) -> None:
    last = d.ints(0)[5]
    d.set_double(d.address(last), 5.0)  # N: 5 records, the segment holds 4


def _record_size(d: Daf) -> None:
    last = d.ints(0)[5]
    d.set_double(d.address(last - 1), 15.0)  # RSIZE 15 = 2 + 13: not 2 + 3 k


def _intlen(d: Daf) -> None:
    last = d.ints(0)[5]
    d.set_double(d.address(last - 2), -1000.0)


def _window_beyond_records(d: Daf) -> None:
    d.set_double(d.summary(0) + 8, 9000.0)


def _record_mid(d: Daf) -> None:
    first = d.ints(0)[4]
    d.set_double(d.address(first), 123.0)  # MID of record 1 should be 500


def _epochs_backwards(d: Daf) -> None:
    first = d.ints(2)[4]
    d.set_double(d.address(first + 60 + 4), 50.0)  # epoch 5 before epoch 4


def _state_count(d: Daf) -> None:
    d.set_double(d.address(d.ints(2)[5]), 12.0)  # N: 12 states, the segment holds 10


def _window_too_big(d: Daf) -> None:
    d.set_double(d.address(d.ints(2)[5] - 1), 11.0)  # degree 11: a window of 12 > 10 states


def _type18_subtype(d: Daf) -> None:
    d.set_double(d.address(d.ints(3)[5] - 2), 2.0)  # subtype 2: CSPICE has 0 and 1


def _type18_window(d: Daf) -> None:
    d.set_double(d.address(d.ints(3)[5] - 1), 3.0)  # an odd window


def _type18_count(d: Daf) -> None:
    d.set_double(d.address(d.ints(3)[5]), 11.0)  # N: 11 packets, the segment holds 10


def _type18_epochs(d: Daf) -> None:
    d.set_double(d.address(d.ints(3)[4] + 120 + 6), 450.0)  # epoch 7 before epoch 6


def _type20_record_size(d: Daf) -> None:
    d.set_double(d.address(d.ints(4)[5] - 1), 10.0)  # RSIZE 10: not 3 (coefficients + 1)


def _type20_count(d: Daf) -> None:
    d.set_double(d.address(d.ints(4)[5]), 4.0)  # N: 4 records, the segment holds 3


def _type20_scale(d: Daf) -> None:
    d.set_double(d.address(d.ints(4)[5] - 6), 0.0)  # DSCALE 0


def _type20_window(d: Daf) -> None:
    d.set_double(d.summary(4) + 8, 4 * 86400.0)  # beyond the 3 one-day records


def _body_fixed_frame(d: Daf) -> None:
    d.set_int(0, 2, 10013)  # IAU_EARTH: not inertial


SPK_CASES = {
    "truncated file record": (_truncate_header, 1, "at least one 1024-byte file record"),
    "truncated data": (_truncate_data, 2, "outside the file"),
    "wrong id word": (_id_word, 1, "expected a DAF/SPK file"),
    "not a DAF": (_not_daf, 1, "not a DAF file"),
    "damaged FTP string": (_ftp, 1, "FTP validation string is damaged"),
    "unknown binary format": (_format_word, 1, "expected 'LTL-IEEE' or 'BIG-IEEE'"),
    "bad ND/NI": (_nd_ni, 1, "bad summary format"),
    "SPK summary format": (_spk_summary_format, 1, "expected ND=2, NI=6"),
    "first summary outside file": (_fward_outside, 999, "outside the file"),
    "summary records loop": (_summary_loop, 2, "loop back"),
    "summary count": (_summary_count, 2, "a count of 0 to"),
    "summary points outside file": (_address_outside, 2, "outside the file"),
    "unknown segment type": (_unknown_type, 2, "SPK type 17; supported types: 2, 3, 5, 8, 9"),
    "interval backwards": (_backwards, 2, "goes backwards"),
    "window not finite": (_nan_window, 2, "not finite"),
    "record counts inconsistent": (_record_count, 2, "record counts inconsistent"),
    "record size": (_record_size, 2, "does not fit type 2"),
    "non-positive INTLEN": (_intlen, 2, "INTLEN > 0"),
    "window beyond records": (_window_beyond_records, 2, "outside its records' coverage"),
    "record MID": (_record_mid, None, "MID"),
    "body-fixed frame": (_body_fixed_frame, 2, "supported: J2000"),
    "type 9 epochs backwards": (_epochs_backwards, None, "epochs go backwards"),
    "type 9 state count": (_state_count, 2, "record counts inconsistent"),
    "type 9 window too big": (_window_too_big, 2, "a window of 12 states"),
    "type 18 subtype": (_type18_subtype, 2, "expected 0 (Hermite, 12-element packets) or 1"),
    "type 5 GM": (_type5_gm, 2, "GM -1.0 km^3/s^2; expected a finite number > 0"),
    "type 5 state count": (_type5_count, 2, "3 states make 23 double words in a type 5"),
    "type 5 rectilinear": (_type5_line, None, "state 2 is rectilinear or at the center"),
    "type 18 odd window": (_type18_window, 2, "window size 3; expected an even number"),
    "type 18 packet count": (_type18_count, 2, "11 packets of 12 doubles"),
    "type 18 epochs backwards": (_type18_epochs, None, "epochs go backwards at packet 7"),
    "type 20 record size": (_type20_record_size, 2, "does not fit type 20"),
    "type 20 record count": (_type20_count, 2, "4 records of 12 doubles + 7"),
    "type 20 scale": (_type20_scale, 2, "DSCALE, TSCALE and INTLEN > 0"),
    "type 20 window": (_type20_window, 2, "outside its records' coverage"),
}


def check(exc: FormatError, path: Path, record: int | None, fragment: str) -> None:
    assert isinstance(exc, ValueError) and isinstance(exc, gsv.GSVError)
    assert exc.path == str(path)
    assert exc.record is not None or exc.line is not None
    if record is not None:
        assert exc.record == record
    assert fragment in str(exc) and str(path) in str(exc)


@pytest.mark.parametrize("case", sorted(SPK_CASES))
def test_broken_spk(tmp_path, case):
    fn, record, fragment = SPK_CASES[case]
    path = edit(fn)(tmp_path)
    into = gsv.BasisGSV("kept", gsv.Transform)
    into.add_edge("A", "B", gsv.Transform.identity())
    before = (into.nodes, into.edges, into._version_key())
    with pytest.raises(FormatError) as info:
        read_spk(path, into=into)
    check(info.value, path, record, fragment)
    assert (into.nodes, into.edges, into._version_key()) == before


def test_the_good_file_reads(tmp_path):
    g = read_spk(good_spk(tmp_path / "good.bsp"))
    assert len(g.edges) == 6


def test_unknown_type_can_be_skipped(tmp_path):
    path = edit(_unknown_type)(tmp_path)
    g = read_spk(path, unsupported="skip")
    assert sorted(e.to for e in g.edges) == ["-700", "-702", "-703", "-704", "-705"]


# ---------------------------------------------------------------------------- CK
SCLK = r"""KPL/SCLK
\begindata
SCLK_KERNEL_ID           = ( @2000-01-01/00:00 )
SCLK_DATA_TYPE_999       = ( 1 )
SCLK01_TIME_SYSTEM_999   = ( 1 )
SCLK01_N_FIELDS_999      = ( 2 )
SCLK01_MODULI_999        = ( 4294967296 256 )
SCLK01_OFFSETS_999       = ( 0 0 )
SCLK01_OUTPUT_DELIM_999  = ( 1 )
SCLK_PARTITION_START_999 = ( 0.0 )
SCLK_PARTITION_END_999   = ( 1.0995116277750E+12 )
SCLK01_COEFFICIENTS_999  = ( 0.0  1.0E+04  1.0
                             2.56E+05  1.1E+04  1.00001 )
\begintext
"""


def good_ck(path: Path) -> Path:
    """A small valid CK (spiceypy): one type 3 segment of 10 instances in 2 intervals, with
    angular velocities."""
    rng = np.random.default_rng(1)
    q = rng.normal(size=(10, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    ticks = np.arange(10) * 1000.0 + 100.0
    h = sp.ckopn(str(path), "gsv malformed", 0)
    try:
        sp.ckw03(h, 100.0, 9100.0, -999000, "J2000", True, "att", 10, ticks, q,
                 rng.normal(size=(10, 3)) * 1e-3, 2, np.array([100.0, 5100.0]))
    finally:
        sp.ckcls(h)
    return path


def ck_edit(fn: Callable[[Daf], None]) -> Callable[[Path], Path]:
    def make(tmp: Path) -> Path:
        d = Daf(good_ck(tmp / "bad.bc"))
        fn(d)
        return d.save()
    return make


def _ck_type(d: Daf) -> None:
    d.set_int(0, 2, 5)


def _ck_counts(d: Daf) -> None:
    d.set_double(d.address(d.ints(0)[5]), 11.0)  # N: 11 instances, the segment holds 10


def _ck_times_backwards(d: Daf) -> None:
    first = d.ints(0)[4]
    d.set_double(d.address(first + 70 + 5), 50.0)  # instance 6's time before instance 5's


def _ck_quaternion(d: Daf) -> None:
    d.set_double(d.address(d.ints(0)[4]), 3.0)


def _ck_interval_start(d: Daf) -> None:
    first = d.ints(0)[4]
    d.set_double(d.address(first + 80 + 1), 5150.0)  # not an instance time


def _ck_window(d: Daf) -> None:
    d.set_double(d.summary(0), 1e7)


CK_CASES = {
    "CK: an SPK given": (None, 1, "expected a DAF/CK file"),
    "CK: unknown type": (_ck_type, 2, "supported types: 2, 3"),
    "CK: record counts": (_ck_counts, 2, "record counts inconsistent"),
    "CK: times backwards": (_ck_times_backwards, None, "go backwards"),
    "CK: quaternion norm": (_ck_quaternion, None, "expected unit quaternions"),
    "CK: interval start": (_ck_interval_start, None, "must be pointing instance times"),
    "CK: window backwards": (_ck_window, 2, "goes backwards"),
}


@pytest.mark.parametrize("case", sorted(CK_CASES))
def test_broken_ck(tmp_path, case):
    fn, record, fragment = CK_CASES[case]
    path = good_spk(tmp_path / "x.bsp") if fn is None else ck_edit(fn)(tmp_path)
    sclk = tmp_path / "sc.tsc"
    sclk.write_text(SCLK)
    into = gsv.BasisGSV("kept", gsv.Transform)
    into.add_edge("A", "B", gsv.Transform.identity())
    before = (into.nodes, into.edges, into._version_key())
    with pytest.raises(FormatError) as info:
        read_ck(path, sclk=sclk, into=into)
    check(info.value, path, record, fragment)
    assert (into.nodes, into.edges, into._version_key()) == before


def test_the_good_ck_reads(tmp_path):
    sclk = tmp_path / "sc.tsc"
    sclk.write_text(SCLK)
    g = read_ck(good_ck(tmp_path / "good.bc"), sclk=sclk)
    assert g.nodes == ("J2000", "-999000")


# ---------------------------------------------------------------------------- text kernels
FK_HEAD = """KPL/FK
\\begindata
FRAME_CAM = -999100
FRAME_-999100_NAME = 'CAM'
FRAME_-999100_CLASS = 4
FRAME_-999100_CLASS_ID = -999100
FRAME_-999100_CENTER = -999
TKFRAME_-999100_RELATIVE = 'J2000'
"""

TEXT_CASES = {
    # name: (kernel text, reader ('fk' or 'sclk'), line, fragment)
    "unterminated string": ("\\begindata\nA = 'abc\n", "fk", 2, "unterminated string"),
    "missing =": ("\\begindata\nA 1\n", "fk", 2, "expected '=' or '+='"),
    "unbalanced parentheses": ("\\begindata\nA = ( 1 2\nB = 3\n", "fk", 3,
                               "unbalanced parentheses"),
    "unclosed list": ("\\begindata\nA = ( 1 2\n", "fk", 2, "is not closed"),
    "mixed kinds": ("\\begindata\nA = ( 1 'x' )\n", "fk", 2, "mixes strings and numbers"),
    "bad date": ("\\begindata\nA = @2000-FOO-01\n", "fk", 2, "bad @ date"),
    "long name": ("\\begindata\n" + "A" * 33 + " = 1\n", "fk", 2, "longer than 32"),
    "empty list": ("\\begindata\nA = ( )\n", "fk", 2, "an empty list"),
    "no begindata": ("KPL/FK\nA = 1\n", "fk", 1, "no \\begindata line"),
    "TK unknown spec": (FK_HEAD + "TKFRAME_-999100_SPEC = 'EULER'\n", "fk", 9,
                        "supported: 'MATRIX', 'ANGLES', 'QUATERNION'"),
    "TK not a rotation": (FK_HEAD + "TKFRAME_-999100_SPEC = 'MATRIX'\n"
                          "TKFRAME_-999100_MATRIX = ( 1 0 0 0 1 0 0 0 2 )\n", "fk", 10,
                          "not a rotation matrix"),
    "TK bad units": (FK_HEAD + "TKFRAME_-999100_SPEC = 'ANGLES'\nTKFRAME_-999100_ANGLES = "
                     "( 1 2 3 )\nTKFRAME_-999100_AXES = ( 1 2 3 )\nTKFRAME_-999100_UNITS = "
                     "'FURLONGS'\n", "fk", 12, "expected one of RADIANS"),
    "TK missing spec": (FK_HEAD, "fk", 4, "missing variable TKFRAME_-999100_SPEC"),
    "frame missing class": ("\\begindata\nFRAME_-5_NAME = 'X'\n", "fk", 2,
                            "missing variable FRAME_-5_CLASS"),
    "SCLK backwards": (SCLK.replace("2.56E+05  1.1E+04", "-2.56E+05  1.1E+04"), "sclk", 12,
                       "times go backwards"),
    "SCLK rate": (SCLK.replace("1.00001", "-1.0"), "sclk", 12, "rate is not positive"),
    "SCLK missing moduli": (SCLK.replace("SCLK01_MODULI_999", "SCLK01_MODULX_999"), "sclk", 4,
                            "missing variable SCLK01_MODULI_999"),
    "SCLK no clock": (SCLK.replace("_999 ", "_998 "), "sclk", 3, "no clock for spacecraft"),
}


@pytest.mark.parametrize("case", sorted(TEXT_CASES))
def test_broken_text_kernel(tmp_path, case):
    text, reader, line, fragment = TEXT_CASES[case]
    path = tmp_path / "bad.tk"
    path.write_text(text)
    with pytest.raises(FormatError) as info:
        if reader == "fk":
            read_fk(path)
        else:
            read_sclk(path, -999)
    exc = info.value
    assert isinstance(exc, ValueError)
    assert exc.path == str(path) and exc.line == line, str(exc)
    assert fragment in str(exc), str(exc)


def test_catalogue_size():
    assert len(SPK_CASES) + len(CK_CASES) + len(TEXT_CASES) >= 30

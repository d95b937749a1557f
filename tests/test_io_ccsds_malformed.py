"""The CCSDS part of the malformed-file catalogue: broken OEM and AEM files, each refused with a
gsv.io.FormatError (a ValueError) that names the file and the line, and says what was
expected. The readers build their graph only after the whole file is checked, so a refused file
leaves nothing behind."""

from __future__ import annotations

import numpy as np
import pytest

import gsv

OEM = """CCSDS_OEM_VERS = 2.0
COMMENT a good file, broken below one way at a time
CREATION_DATE = 2020-01-01T00:00:00
ORIGINATOR = TEST

META_START
OBJECT_NAME = SAT
OBJECT_ID = 2020-001A
CENTER_NAME = EARTH
REF_FRAME = EME2000
TIME_SYSTEM = UTC
START_TIME = 2020-01-01T00:00:00
USEABLE_START_TIME = 2020-01-01T00:00:00
USEABLE_STOP_TIME = 2020-01-01T00:04:00
STOP_TIME = 2020-01-01T00:04:00
INTERPOLATION = LAGRANGE
INTERPOLATION_DEGREE = 3
META_STOP
2020-01-01T00:00:00 7000.0 0.0 0.0 0.0 7.5 0.0
2020-01-01T00:01:00 6995.9 450.0 0.0 -0.14 7.49 0.0
2020-01-01T00:02:00 6983.9 899.0 0.0 -0.28 7.47 0.0
2020-01-01T00:03:00 6963.9 1346.0 0.0 -0.42 7.44 0.0
2020-01-01T00:04:00 6935.8 1790.0 0.0 -0.56 7.40 0.0
COVARIANCE_START
EPOCH = 2020-01-01T00:00:00
1.0
0.1 2.0
0.0 0.0 3.0
0.0 0.0 0.0 1e-6
0.0 0.0 0.0 0.0 1e-6
0.0 0.0 0.0 0.0 0.0 1e-6
COVARIANCE_STOP
"""

AEM = """CCSDS_AEM_VERS = 1.0
CREATION_DATE = 2020-01-01T00:00:00
ORIGINATOR = TEST
META_START
OBJECT_NAME = SC
OBJECT_ID = 2020-001A
REF_FRAME_A = EME2000
REF_FRAME_B = SC_BODY
ATTITUDE_DIR = A2B
TIME_SYSTEM = TDB
START_TIME = 2020-01-01T00:00:00
STOP_TIME = 2020-01-01T00:00:20
ATTITUDE_TYPE = QUATERNION
QUATERNION_TYPE = LAST
INTERPOLATION_METHOD = LINEAR
META_STOP
DATA_START
2020-01-01T00:00:00 0.0 0.0 0.0 1.0
2020-01-01T00:00:10 0.0 0.0 0.0499792 0.9987503
2020-01-01T00:00:20 0.0 0.0 0.0998334 0.9950042
DATA_STOP
"""


def _long_oem(n=200):
    """OEM with n states one minute apart (long enough for the readers' bulk paths)."""
    head = OEM.split("META_STOP")[0].replace("USEABLE_STOP_TIME = 2020-01-01T00:04:00\n", "")
    head = head.replace("STOP_TIME = 2020-01-01T00:04:00",
                        f"STOP_TIME = 2020-01-0{1 + (n - 1) // 1440}T"
                        f"{(n - 1) % 1440 // 60:02d}:{(n - 1) % 60:02d}:00")
    rows = [f"2020-01-01T{k // 60:02d}:{k % 60:02d}:00.000 {7000.0 + k} {k * 1.0} 0.0 0.0 7.5 0.0"
            for k in range(n)]
    return head + "META_STOP\n" + "\n".join(rows) + "\n"


LONG = _long_oem()


def _line(text, prefix):
    """1-based number of the first line of ``text`` starting with ``prefix``."""
    for i, line in enumerate(text.splitlines(), 1):
        if line.startswith(prefix):
            return i
    raise AssertionError(prefix)


def sub(base, old, new, count=1):
    assert old in base, old
    return base.replace(old, new, count)


# (name, reader, file text, expected line (int, or a line prefix of the text), message part)
CASES = [
    ("oem empty file", "oem", "", 1, "expected 'CCSDS_OEM_VERS"),
    ("oem wrong first keyword", "oem", sub(OEM, "CCSDS_OEM_VERS", "CCSDS_OPM_VERS"), 1,
     "expected the first line to be 'CCSDS_OEM_VERS"),
    ("oem unsupported version", "oem", sub(OEM, "= 2.0", "= 9.0"), 1,
     "supported: 1.0, 2.0, 3.0"),
    ("oem truncated in metadata", "oem", OEM.split("INTERPOLATION =")[0], 15,
     "ends inside a metadata block"),
    ("oem truncated in covariance", "oem", OEM.split("0.0 0.0 0.0 0.0 1e-6")[0], 29,
     "ends inside a covariance block"),
    ("oem covariance rows missing", "oem",
     sub(OEM, "0.0 0.0 0.0 0.0 0.0 1e-6\n", ""), 30, "ends after 5 of its 6 rows"),
    ("oem bad number", "oem", sub(OEM, "6983.9", "6983,9"), "2020-01-01T00:02:00",
     "bad number '6983,9'"),
    ("oem NaN", "oem", sub(OEM, "6983.9", "NaN"), "2020-01-01T00:02:00", "finite"),
    ("oem times going backwards", "oem",
     sub(OEM, "2020-01-01T00:02:00 6983.9", "2020-01-01T00:00:30 6983.9"),
     "2020-01-01T00:00:30", "epochs must increase"),
    ("oem duplicate epoch", "oem",
     sub(OEM, "2020-01-01T00:02:00 6983.9", "2020-01-01T00:01:00 6983.9"), 21,
     "does not follow"),
    ("oem bad epoch", "oem", sub(OEM, "2020-01-01T00:03:00 6963.9", "2020-13-01T00:03:00 6963.9"),
     "2020-13-01", "date out of range"),
    ("oem no such date", "oem", sub(OEM, "START_TIME = 2020-01-01T00:00:00",
                                    "START_TIME = 2020-02-30T00:00:00"), "START_TIME",
     "no such date"),
    ("oem missing META keys", "oem", sub(sub(OEM, "CENTER_NAME = EARTH\n", ""),
                                         "REF_FRAME = EME2000\n", ""), 6,
     "lacks CENTER_NAME, REF_FRAME"),
    ("oem empty OBJECT_NAME", "oem", sub(OEM, "OBJECT_NAME = SAT", "OBJECT_NAME ="),
     "OBJECT_NAME", "OBJECT_NAME is empty"),
    ("oem empty CENTER_NAME", "oem", sub(OEM, "CENTER_NAME = EARTH", "CENTER_NAME =   "),
     "CENTER_NAME", "CENTER_NAME is empty"),
    ("oem unknown TIME_SYSTEM", "oem", sub(OEM, "TIME_SYSTEM = UTC", "TIME_SYSTEM = MET"),
     "TIME_SYSTEM", "supported: TDB, TT, TAI, UTC, GPS, TCB, TCG"),
    ("oem TIME_SYSTEM = UT1", "oem", sub(OEM, "TIME_SYSTEM = UTC", "TIME_SYSTEM = UT1"),
     "TIME_SYSTEM", "needs Earth orientation data"),
    ("oem unknown interpolation", "oem", sub(OEM, "= LAGRANGE", "= CUBIC_SPLINE"),
     "INTERPOLATION =", "supported: LAGRANGE, HERMITE, LINEAR"),
    ("oem degree missing", "oem", sub(OEM, "INTERPOLATION_DEGREE = 3\n", ""),
     "INTERPOLATION =", "needs INTERPOLATION_DEGREE"),
    ("oem degree not an integer", "oem", sub(OEM, "INTERPOLATION_DEGREE = 3",
                                             "INTERPOLATION_DEGREE = 3.5"),
     "INTERPOLATION_DEGREE", "must be an integer"),
    ("oem covariance not PSD", "oem", sub(OEM, "0.1 2.0", "5.0 2.0"), "EPOCH =",
     "not positive semi-definite"),
    ("oem covariance row of the wrong length", "oem", sub(OEM, "0.0 0.0 3.0", "0.0 3.0"), 28,
     "expected 3 numbers in row 3"),
    ("oem data outside START/STOP", "oem",
     sub(OEM, "STOP_TIME = 2020-01-01T00:04:00\nINTERP", "STOP_TIME = 2020-01-01T00:03:30\n"
         "INTERP"), "2020-01-01T00:04:00 6935.8", "outside the segment's [START_TIME, STOP_TIME]"),
    ("oem useable window beyond the data", "oem",
     sub(OEM, "USEABLE_STOP_TIME = 2020-01-01T00:04:00", "USEABLE_STOP_TIME = 2020-01-01T00:05:00"),
     "USEABLE_STOP_TIME", "lies outside the data"),
    ("oem wrong column count", "oem", sub(OEM, "-0.42 7.44 0.0", "-0.42 7.44"),
     "2020-01-01T00:03:00", "expected an epoch and 6 numbers"),
    ("oem accelerations in 1.0", "oem",
     sub(sub(OEM, "= 2.0", "= 1.0"), "0.0 7.5 0.0\n", "0.0 7.5 0.0 0.0 0.0 0.0\n"),
     "2020-01-01T00:00:00 7000", "expected an epoch and 6 numbers, got 10"),
    ("oem header line garbage", "oem", sub(OEM, "ORIGINATOR = TEST", "ORIGINATOR TEST"), 4,
     "expected a header line"),
    ("oem duplicate metadata key", "oem", sub(OEM, "OBJECT_ID = 2020-001A",
                                              "OBJECT_ID = 2020-001A\nOBJECT_ID = X"), 9,
     "OBJECT_ID given twice"),
    ("oem unsupported covariance frame", "oem",
     sub(OEM, "EPOCH = 2020-01-01T00:00:00\n1.0", "EPOCH = 2020-01-01T00:00:00\n"
         "COV_REF_FRAME = TNW\n1.0"), "COV_REF_FRAME", "unsupported COV_REF_FRAME 'TNW'"),
    ("oem segments overlapping", "oem", OEM + OEM.split("\n", 5)[5], 33,
     "overlap in their useable windows"),
    ("oem no segment", "oem", OEM.split("META_START")[0], 5, "no segment"),
    ("oem long file, bad number deep inside", "oem", sub(LONG, " 7150.0 ", " 7150.x "),
     "2020-01-01T02:30:00.000", "bad number '7150.x'"),
    ("oem long file, short line deep inside", "oem", sub(LONG, " 7150.0 150.0 0.0 0.0 7.5 0.0",
                                                         " 7150.0 150.0 0.0 0.0 7.5"),
     "2020-01-01T02:30:00.000", "expected an epoch and 6 numbers"),
    ("oem long file, bad epoch deep inside", "oem", sub(LONG, "2020-01-01T02:30:00.000",
                                                        "2020-01-01T02:61:00.000"),
     "2020-01-01T02:61:00.000", "time of day out of range"),
    ("oem long file, epochs going back", "oem", sub(LONG, "2020-01-01T02:30:00.000",
                                                    "2020-01-01T02:28:30.000"),
     "2020-01-01T02:28:30.000", "epochs must increase"),
    ("aem missing ATTITUDE_DIR in 1.0", "aem", sub(AEM, "ATTITUDE_DIR = A2B\n", ""), 4,
     "lacks ATTITUDE_DIR"),
    ("aem unknown attitude type", "aem", sub(AEM, "= QUATERNION\n", "= SPIN/NUTATION\n"),
     "ATTITUDE_TYPE", "supported: QUATERNION, QUATERNION/DERIVATIVE"),
    ("aem bad QUATERNION_TYPE", "aem", sub(AEM, "QUATERNION_TYPE = LAST",
                                           "QUATERNION_TYPE = MIDDLE"), "QUATERNION_TYPE",
     "FIRST or LAST"),
    ("aem empty REF_FRAME_B", "aem", sub(AEM, "REF_FRAME_B = SC_BODY", "REF_FRAME_B ="),
     "REF_FRAME_B", "REF_FRAME_B is empty"),
    ("aem bad ATTITUDE_DIR", "aem", sub(AEM, "= A2B", "= B2C"), "ATTITUDE_DIR", "A2B or B2A"),
    ("aem not a unit quaternion", "aem", sub(AEM, "0.0 0.0 0.0499792 0.9987503",
                                             "0.0 0.0 0.5 0.5"), "2020-01-01T00:00:10",
     "expected a unit quaternion"),
    ("aem wrong column count", "aem", sub(AEM, "0.0 0.0 0.0499792 0.9987503",
                                          "0.0 0.0499792 0.9987503"), "2020-01-01T00:00:10",
     "expected an epoch and 4 numbers"),
    ("aem times going backwards", "aem", sub(AEM, "2020-01-01T00:00:20 0.0",
                                             "2020-01-01T00:00:05 0.0"), "2020-01-01T00:00:05",
     "epochs must increase"),
    ("aem truncated", "aem", AEM.split("META_STOP")[0], 15, "ends inside a metadata block"),
    ("aem unsupported version", "aem", sub(AEM, "= 1.0", "= 3.0"), 1, "supported: 1.0, 2.0"),
    ("aem same frame twice", "aem", sub(AEM, "REF_FRAME_B = SC_BODY", "REF_FRAME_B = EME2000"),
     "REF_FRAME_B", "the same frame"),
]


@pytest.mark.parametrize(("name", "reader", "text", "line", "fragment"), CASES,
                         ids=[c[0] for c in CASES])
def test_malformed_file_is_refused_with_its_line(tmp_path, name, reader, text, line, fragment):
    path = tmp_path / f"broken.{reader}"
    path.write_text(text)
    read = gsv.io.read_oem if reader == "oem" else gsv.io.read_aem
    with pytest.raises(gsv.io.FormatError) as info:
        read(path)
    err = info.value
    assert isinstance(err, ValueError) and isinstance(err, gsv.GSVError)
    expected = line if isinstance(line, int) else _line(text, line)
    assert err.line == expected, (err.line, expected, str(err))
    assert err.path == str(path) and str(path) in str(err) and f"line {expected}" in str(err)
    assert fragment in str(err), str(err)


def test_the_catalogue_is_big_enough():
    assert len(CASES) + len(XML_CASES) >= 12


def test_the_base_files_are_good(tmp_path):
    """The unbroken files read; the long one also with tabs and runs of spaces (the bulk
    paths' fallbacks), to the same numbers."""
    (tmp_path / "long.oem").write_text(LONG)
    a = gsv.io.read_oem(tmp_path / "long.oem").segments[0]
    (tmp_path / "spaced.oem").write_text(LONG.replace(" 0.0 7.5", "\t0.0   7.5"))
    b = gsv.io.read_oem(tmp_path / "spaced.oem").segments[0]
    assert a.times.shape == (200,) and np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.times, b.times) and a.positions[150, 0] == 7150.0e3
    (tmp_path / "a.oem").write_text(OEM)
    (tmp_path / "a.aem").write_text(AEM)
    assert len(gsv.io.read_oem(tmp_path / "a.oem").edges) == 1
    assert len(gsv.io.read_aem(tmp_path / "a.aem").edges) == 1


XML = """<?xml version="1.0" encoding="UTF-8"?>
<oem id="CCSDS_OEM_VERS" version="2.0">
  <header><CREATION_DATE>2020-01-01T00:00:00</CREATION_DATE><ORIGINATOR>T</ORIGINATOR></header>
  <body><segment>
    <metadata><OBJECT_NAME>SAT</OBJECT_NAME><OBJECT_ID>1</OBJECT_ID>
      <CENTER_NAME>EARTH</CENTER_NAME><REF_FRAME>EME2000</REF_FRAME>
      <TIME_SYSTEM>TDB</TIME_SYSTEM><START_TIME>2020-01-01T00:00:00</START_TIME>
      <STOP_TIME>2020-01-01T00:02:00</STOP_TIME>
      <INTERPOLATION>LAGRANGE</INTERPOLATION><INTERPOLATION_DEGREE>2</INTERPOLATION_DEGREE>
    </metadata>
    <data>
      <stateVector><EPOCH>2020-01-01T00:00:00</EPOCH><X>7000</X><Y>0</Y><Z>0</Z>
        <X_DOT>0</X_DOT><Y_DOT>7.5</Y_DOT><Z_DOT>0</Z_DOT></stateVector>
      <stateVector><EPOCH>2020-01-01T00:01:00</EPOCH><X>6996</X><Y>450</Y><Z>0</Z>
        <X_DOT>-0.1</X_DOT><Y_DOT>7.5</Y_DOT><Z_DOT>0</Z_DOT></stateVector>
      <stateVector><EPOCH>2020-01-01T00:02:00</EPOCH><X>6984</X><Y>899</Y><Z>0</Z>
        <X_DOT>-0.3</X_DOT><Y_DOT>7.5</Y_DOT><Z_DOT>0</Z_DOT></stateVector>
    </data>
  </segment></body>
</oem>
"""

BOMB = """<?xml version="1.0"?>
<!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;">]>
<oem id="CCSDS_OEM_VERS" version="2.0"><header>&lol2;</header><body/></oem>
"""

XML_CASES = [
    ("xml not well-formed", XML.replace("</body>", ""), None, "not well-formed XML"),
    ("xml entity expansion", BOMB, "document", "refused XML"),
    ("xml wrong root", XML.replace("<oem ", "<opm ").replace("</oem>", "</opm>"), "root",
     "expected an <oem> root"),
    ("xml bad number", XML.replace("<Y>450</Y>", "<Y>4S0</Y>"), "segment 1 stateVector 2",
     "bad number '4S0'"),
    ("xml missing number", XML.replace("<Z_DOT>0</Z_DOT></stateVector>\n      <stateVector>"
                                       "<EPOCH>2020-01-01T00:02:00", "</stateVector>\n"
                                       "      <stateVector><EPOCH>2020-01-01T00:02:00", 1),
     "segment 1 stateVector 2", "bad number '?'"),
    ("xml times going backwards", XML.replace("T00:02:00</EPOCH>", "T00:00:30</EPOCH>"),
     "segment 1 stateVector 3", "epochs must increase"),
    ("xml unknown time system", XML.replace(">TDB<", ">LST<"),
     "segment 1 metadata <TIME_SYSTEM>", "supported: TDB"),
]


@pytest.mark.parametrize(("name", "text", "record", "fragment"), XML_CASES,
                         ids=[c[0] for c in XML_CASES])
def test_malformed_xml_is_refused_with_its_element(tmp_path, name, text, record, fragment):
    """NDM/XML OEMs (parsed with defusedxml): the error names the element as its record (the
    parser's line where the XML itself is broken)."""
    path = tmp_path / "broken.xml"
    path.write_text(text)
    with pytest.raises(gsv.io.FormatError) as info:
        gsv.io.read_oem(path)
    err = info.value
    assert isinstance(err, ValueError) and fragment in str(err), str(err)
    if record is None:
        assert err.line is not None and f"line {err.line}" in str(err)
    else:
        assert err.record == record and f"record {record}" in str(err), str(err)


def test_the_xml_base_file_is_good(tmp_path):
    (tmp_path / "a.xml").write_text(XML)
    assert gsv.io.read_oem(tmp_path / "a.xml").segments[0].positions[1, 1] == 450e3

"""Measured roads from files: OpenCRG (text and binary) and CSV, written by hand from the
specifications; a file road reproduces its elevation; every bad file gets a one-line error."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest

from semiactive.errors import UserError
from semiactive.hil_sim import road_files
from semiactive.hil_sim.road_files import load_road_file, read_csv, read_opencrg, write_opencrg
from semiactive.hil_sim.roads import scenario_tracks
from semiactive.hil_sim.scenario import ScenarioError, parse_scenario

# ASAM OpenCRG 1.2, section "Road data": LRFI = 10-character real fields, 8 per record; a row of
# 9 channels wraps onto a second line; "*missing*" (leading asterisk) is NaN. Long sections by
# number: v = LONG_SECTION_V_RIGHT + (N - 1) LONG_SECTION_V_INCREMENT.
LRFI = """\
* block comment before the header
$CT                                    ! comment text block
hand-made test road, 4 cross sections every 0.5 m, 8 long sections -1.75 .. 1.75 m
$!*********************************************
$ROAD_CRG
REFERENCE_LINE_START_U   = 10.0
REFERENCE_LINE_END_U     = 11.5
REFERENCE_LINE_INCREMENT = 0.5        ! 50 cm between cross sections
LONG_SECTION_V_RIGHT     = -1.75
LONG_SECTION_V_LEFT      = 1.75
LONG_SECTION_V_INCREMENT = 0.5
REFERENCE_LINE_START_X   = 0.0
$!*********************************************
$ROAD_CRG_OPTS
BORDER_MODE_U = 2
$
$KD_Definition
#:LRFI
U:reference line u,m,10.0,0.5
D:reference line phi,rad
D:long section 1,m
D:long section 2,m
D:long section 3,m
D:long section 4,m
D:long section 5,m
D:long section 6,m
D:long section 7,m
D:long section 8,m
$!*********************************************
$$$$$$$$10$$$$$$$$20$$$$$$$$30$$$$$$$$40$$$$$$$$50$$$$$$$$60$$$$$$$$70$$$$$$$$80
 0.0000000 0.0010000 0.0020000 0.0030000 0.0040000 0.0050000 0.0060000 0.0070000
 0.0080000
 0.0000000 0.0110000 0.0120000 0.0130000 0.0140000 0.0150000 0.0160000 0.0170000
-0.0180000
 0.0000000 *missing* 0.0220000 0.0230000 0.0240000 0.0250000 0.0260000 0.0270000
 *missing*
 0.0000000 0.0310000 0.0320000-0.0330000 0.0340000 0.0350000 0.0360000 0.0370000
 0.0380000
"""
LRFI_Z = np.array(
    [
        [0.001, 0.002, 0.003, 0.004, 0.005, 0.006, 0.007, 0.008],
        [0.011, 0.012, 0.013, 0.014, 0.015, 0.016, 0.017, -0.018],
        [0.022, 0.022, 0.023, 0.024, 0.025, 0.026, 0.027, 0.027],  # NaNs: nearest valid value
        [0.031, 0.032, -0.033, 0.034, 0.035, 0.036, 0.037, 0.038],
    ]
)


def _binary_file(
    path: Path,
    fmt: str,
    v: list[float],
    rows: list[list[float]],
    mods: str = "",
    end_u: float | None = None,
) -> None:
    """KRBI/KDBI as the specification defines it: IEEE 754 big-endian, rows back to back,
    the last 80-byte record padded with NaN."""
    code, size = (">f", 4) if fmt == "KRBI" else (">d", 8)
    head = [
        "$CT",
        "hand-made binary test road",
        "$",
        "$ROAD_CRG",
        "REFERENCE_LINE_INCREMENT = 0.25",
    ]
    if end_u is not None:
        head.append(f"REFERENCE_LINE_END_U = {end_u}")
    head += ["$", mods, "$KD_DEFINITION", f"#:{fmt}"]
    head += [f"D:long section at v = {x},m" for x in v]
    head += ["$", "$" * 72]
    values = [x for r in rows for x in r]
    values += [math.nan] * ((-len(values) * size) % 80 // size)
    data = b"".join(struct.pack(code, x) for x in values)
    path.write_bytes(("\n".join(h for h in head if h) + "\n").encode("latin-1") + data)


def test_text_opencrg_by_hand(tmp_path: Path) -> None:
    f = tmp_path / "road.crg"
    f.write_text(LRFI, encoding="latin-1")
    grid = read_opencrg(f)
    np.testing.assert_allclose(grid.u, [10.0, 10.5, 11.0, 11.5])
    np.testing.assert_allclose(grid.v, np.arange(8) * 0.5 - 1.75)
    np.testing.assert_allclose(grid.z, LRFI_Z, atol=1e-12)
    # wheel tracks at +-0.5 m around v = 0.25: linear across the long sections
    road = load_road_file(f, "opencrg", offset=0.25, track_width=1.0)
    np.testing.assert_allclose(road.distance, [0.0, 0.5, 1.0, 1.5])
    np.testing.assert_allclose(road.left, LRFI_Z[:, 5])  # v = 0.75 m is long section 6
    np.testing.assert_allclose(road.right, LRFI_Z[:, 3])  # v = -0.25 m: long section 4
    road = load_road_file(f, "opencrg", offset=0.0, track_width=1.0)  # v = +-0.5 m: between
    np.testing.assert_allclose(road.left, 0.5 * (LRFI_Z[:, 4] + LRFI_Z[:, 5]))
    np.testing.assert_allclose(road.right, 0.5 * (LRFI_Z[:, 2] + LRFI_Z[:, 3]))


@pytest.mark.parametrize("fmt", ["KRBI", "KDBI"])
def test_binary_opencrg_by_hand(tmp_path: Path, fmt: str) -> None:
    f = tmp_path / "road.crg"
    # long sections given out of order: the grid is sorted by v (+ = left)
    rows = [[0.5, -0.5, 0.0], [1.5, -1.5, 0.25], [2.5, -2.5, 0.75], [3.5, -3.5, 1.25]]
    _binary_file(f, fmt, [1.0, -1.0, 0.0], rows, end_u=0.75)
    grid = read_opencrg(f)
    np.testing.assert_allclose(grid.v, [-1.0, 0.0, 1.0])
    np.testing.assert_allclose(grid.u, [0.0, 0.25, 0.5, 0.75])
    np.testing.assert_allclose(grid.z, [[r[1], r[2], r[0]] for r in rows])
    road = load_road_file(f, "opencrg", track_width=1.0)
    np.testing.assert_allclose(road.left, [0.25, 0.875, 1.625, 2.375])  # v = +0.5
    np.testing.assert_allclose(road.right, [-0.25, -0.625, -0.875, -1.125])  # v = -0.5


def test_binary_padding_rows_are_dropped(tmp_path: Path) -> None:
    # 2 channels of float32: 3 rows = 24 bytes, padded with 14 NaN to one 80-byte record
    f = tmp_path / "road.crg"
    _binary_file(f, "KRBI", [-1.0, 1.0], [[0.0, 0.0], [1.0, 2.0], [3.0, 4.0]])
    assert read_opencrg(f).z.shape == (3, 2)


def test_nan_modes(tmp_path: Path) -> None:
    rows = [[0.1, 0.2, 0.3], [math.nan, 0.2, math.nan], [0.1, 0.2, 0.3]]
    f = tmp_path / "nan.crg"
    _binary_file(f, "KDBI", [-1.0, 0.0, 1.0], rows)  # no $ROAD_CRG_MODS: GRID_NAN_MODE 2
    np.testing.assert_allclose(read_opencrg(f).z[1], [0.2, 0.2, 0.2])
    _binary_file(
        f,
        "KDBI",
        [-1.0, 0.0, 1.0],
        rows,
        "$ROAD_CRG_MODS\nGRID_NAN_MODE = 1\nGRID_NAN_OFFSET = 0.05\n$",
    )
    np.testing.assert_allclose(read_opencrg(f).z[1], [0.05, 0.2, 0.05])
    # a MODS section without GRID_NAN_MODE replaces the default: NaN kept, the track refused
    _binary_file(f, "KDBI", [-1.0, 0.0, 1.0], rows, "$ROAD_CRG_MODS\nSCALE_Z_GRID = 2\n$")
    grid = read_opencrg(f)
    assert np.isnan(grid.z[1, 0]) and grid.z[0, 1] == pytest.approx(0.4)
    with pytest.raises(ScenarioError, match=r"meets a NaN elevation at u = 0.25 m"):
        load_road_file(f, "opencrg", track_width=1.0)
    np.testing.assert_allclose(load_road_file(f, "opencrg", track_width=0.0).left, 0.4)


def test_csv_one_and_two_tracks(tmp_path: Path) -> None:
    one = tmp_path / "one.csv"
    one.write_text("# a comment\ndistance [m], elevation [m]\n5.0, 0.0\n5.5, 0.01\n\n6.0, 0.02\n")
    road = read_csv(one)
    np.testing.assert_allclose(road.distance, [0.0, 0.5, 1.0])
    np.testing.assert_allclose(road.left, [0.0, 0.01, 0.02])
    np.testing.assert_array_equal(road.left, road.right)
    two = tmp_path / "two.csv"
    two.write_text("0,0,0\n1,0.01,-0.01\n2,0.02,-0.02\n")
    road = read_csv(two)
    np.testing.assert_allclose(road.right, [0.0, -0.01, -0.02])


def _sine(x: np.ndarray) -> np.ndarray:
    return 0.012 * np.sin(2 * np.pi * x / 2.7) + 0.004 * np.cos(2 * np.pi * x / 0.61)


@pytest.mark.parametrize("fmt", ["csv", "LDFI", "KDBI", "KRBI", "LRFI"])
def test_a_file_road_reproduces_its_elevation(tmp_path: Path, fmt: str) -> None:
    """Analytical: a profile written on the grid comes back at the grid points (within 1e-9
    for the double formats; float32 and 7-decimal LRFI within their own rounding)."""
    dx = 0.01
    x = np.arange(3001) * dx
    left, right = _sine(x), -0.5 * _sine(x + 0.3)
    if fmt == "csv":
        f = tmp_path / "road.csv"
        lines = [
            f"{float(a)!r},{float(b)!r},{float(c)!r}"
            for a, b, c in zip(x, left, right, strict=True)
        ]
        f.write_text("\n".join(lines) + "\n")
        seg = {"format": "csv"}
    else:
        f = tmp_path / "road.crg"
        write_opencrg(f, dx, np.array([-0.79, 0.79]), np.column_stack([right, left]), fmt)
        seg = {"format": "opencrg", "track_width": 1.58}
    sc = parse_scenario(
        {
            "speed": 10.0,
            "road": {
                "dx": dx,
                "segments": [
                    {"kind": "flat", "length": 2.0},
                    {"kind": "profile", "file": f.name, "start": 1.0, "length": 20.0, **seg},
                ],
            },
        },
        source=str(tmp_path / "s.yaml"),
    )
    lt, rt = scenario_tracks(sc)
    k0 = round(2.0 / dx)
    got_l = lt.heights[k0 : k0 + 2001]
    got_r = rt.heights[k0 : k0 + 2001]
    want_l, want_r = left[100:2101], right[100:2101]
    # concatenate level-matches the segment to the flat road before it (zero here)
    tol = {"KRBI": 1e-8, "LRFI": 5.1e-8}.get(fmt, 1e-9)
    np.testing.assert_allclose(got_l - got_l[0], want_l - want_l[0], atol=2 * tol)
    np.testing.assert_allclose(got_r - got_r[0], want_r - want_r[0], atol=2 * tol)


def test_a_coarser_file_is_interpolated_linearly(tmp_path: Path) -> None:
    f = tmp_path / "coarse.csv"
    f.write_text("0,0\n0.1,0.01\n0.2,0.0\n")
    sc = parse_scenario(
        {"speed": 5.0, "road": {"segments": [{"kind": "profile", "file": str(f), "format": "csv"}]}}
    )
    left, _ = scenario_tracks(sc)
    np.testing.assert_allclose(
        left.heights,
        [
            0,
            0.001,
            0.002,
            0.003,
            0.004,
            0.005,
            0.006,
            0.007,
            0.008,
            0.009,
            0.01,
            0.009,
            0.008,
            0.007,
            0.006,
            0.005,
            0.004,
            0.003,
            0.002,
            0.001,
            0.0,
        ],
        atol=1e-12,
    )


def test_a_changed_file_is_read_again(tmp_path: Path) -> None:
    f = tmp_path / "r.csv"
    f.write_text("0,0\n1,0.01\n")
    assert load_road_file(f, "csv").left[1] == pytest.approx(0.01)
    f.write_text("0,0\n1,0.02\n2,0\n")
    assert load_road_file(f, "csv").left[1] == pytest.approx(0.02)


# ------------------------------------------------------------------------------ bad files

BAD_CSV = [
    ("empty", "", "the road file is empty"),
    ("header only", "distance,left\n", "at least two rows, found 0"),
    ("one row", "0,0\n", "at least two rows, found 1"),
    ("text", "0,0\n1,abc\n", "line 2: 'abc' is not a number"),
    ("nan", "0,0\n1,nan\n", "line 2: 'nan' is not a finite number"),
    ("inf", "0,0\n1,0\n2,inf\n", "line 3: 'inf' is not a finite number"),
    ("not increasing", "0,0\n1,0\n1,0\n", "line 3: distance 1 m does not increase (after 1 m)"),
    ("decreasing", "0,0\n2,0\n1,0\n", "line 3: distance 1 m does not increase"),
    ("one column", "0\n1\n", "line 1: expected 'distance, left[, right]'"),
    ("four columns", "0,0,0,0\n", "line 1: expected 'distance, left[, right]' (2 or 3 columns)"),
    ("ragged", "0,0,0\n1,0\n", "line 2: 2 columns, the rows above have 3"),
]


@pytest.mark.parametrize(("text", "message"), [b[1:] for b in BAD_CSV], ids=[b[0] for b in BAD_CSV])
def test_bad_csv(tmp_path: Path, text: str, message: str) -> None:
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_road_file(f, "csv")
    msg = str(err.value)
    assert msg.startswith(f"{f}: ") and message in msg, msg
    assert "\n" not in msg and isinstance(err.value, UserError)


def test_bad_paths_and_format(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="road file not found"):
        load_road_file(tmp_path / "nope.csv", "csv")
    with pytest.raises(ScenarioError, match="not a regular file"):
        load_road_file(tmp_path, "csv")
    f = tmp_path / "r.csv"
    f.write_text("0,0\n1,0\n")
    with pytest.raises(ScenarioError, match="unknown road file format 'xml'"):
        load_road_file(f, "xml")
    f.write_bytes(b"0,0\n1,\xff\n")
    with pytest.raises(ScenarioError, match="not a UTF-8 text file"):
        read_csv(f)


def test_too_long_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(road_files, "MAX_ROAD_POINTS", 3)
    f = tmp_path / "r.csv"
    f.write_text("0,0\n1,0\n2,0\n3,0\n")
    with pytest.raises(ScenarioError, match="line 4: more than 3e\\+00 rows"):
        read_csv(f)
    g = tmp_path / "r.crg"
    _binary_file(g, "KDBI", [-1.0, 1.0], [[0.0, 0.0]] * 4)
    with pytest.raises(ScenarioError, match="4 cross sections, more than 3e\\+00"):
        read_opencrg(g)
    g.write_text(LRFI, encoding="latin-1")
    with pytest.raises(ScenarioError, match="4 cross sections, more than"):
        read_opencrg(g)
    monkeypatch.setattr(road_files, "MAX_ROAD_FILE_BYTES", 10)
    with pytest.raises(ScenarioError, match="more than the 10 bytes a road file may have"):
        read_csv(f)


def _lrfi(old: str, new: str) -> str:
    assert old in LRFI
    return LRFI.replace(old, new, 1)


BAD_CRG = [
    ("no CT", _lrfi("$CT ", "$ROAD_CRG_MPRO "), "bad header: the first section must be $CT"),
    ("text first", "hello\n" + LRFI, "line 1: bad header: the file must start with $CT"),
    ("unknown section", _lrfi("$ROAD_CRG_OPTS", "$ROAD_PARAMS"), "unknown section '$ROAD_PARAMS'"),
    ("no data", LRFI.split("$$$$")[0], "no road data: the line starting with $$$$ is missing"),
    ("format", _lrfi("#:LRFI", "#:XYZW"), "data format 'XYZW' is not an OpenCRG format"),
    ("file ref", _lrfi("$ROAD_CRG_OPTS", "$ROAD_CRG_FILE"), "$ROAD_CRG_FILE (references"),
    (
        "slope",
        _lrfi("D:reference line phi,rad", "D:reference line slope,m/m"),
        "reference line slope channels are not supported",
    ),
    (
        "start slope",
        _lrfi("REFERENCE_LINE_START_X   = 0.0", "REFERENCE_LINE_START_S = 0.01"),
        "REFERENCE_LINE_START_S = 0.01: slope and banking",
    ),
    (
        "unknown key",
        _lrfi("REFERENCE_LINE_START_X", "REFERENCE_LINE_START_Q"),
        "unknown $ROAD_CRG key 'REFERENCE_LINE_START_Q'",
    ),
    (
        "no value",
        _lrfi("REFERENCE_LINE_START_X   = 0.0", "REFERENCE_LINE_START_X"),
        "expected 'KEY = value'",
    ),
    ("bad value", _lrfi("= 0.5        !", "= half       !"), "'half' is not a number"),
    (
        "no increment",
        _lrfi("REFERENCE_LINE_INCREMENT = 0.5", ""),
        "REFERENCE_LINE_INCREMENT is required",
    ),
    (
        "rows",
        _lrfi("REFERENCE_LINE_END_U     = 11.5", "REFERENCE_LINE_END_U     = 12.0"),
        "u from 10 to 12 m every 0.5 m is 5 cross sections, the data hold 4",
    ),
    (
        "left border",
        _lrfi("LONG_SECTION_V_LEFT      = 1.75", "LONG_SECTION_V_LEFT      = 2.0"),
        "end at 1.75 m, not at LONG_SECTION_V_LEFT = 2 m",
    ),
    (
        "numbering",
        _lrfi("D:long section 3,m", "D:long section 9,m"),
        "long sections must be numbered 1, 2, 3",
    ),
    (
        "mixed",
        _lrfi("D:long section 3,m", "D:long section at v = 0.1,m"),
        "by position (at v = X) and by number mixed",
    ),
    ("unit", _lrfi("D:long section 3,m", "D:long section 3,mm"), "long section unit must be m"),
    ("channel", _lrfi("D:long section 3,m", "D:friction 3,-"), "unknown channel definition"),
    ("kd line", _lrfi("#:LRFI", "#:LRFI\nX:what"), "bad $KD_Definition line 'X:what'"),
    (
        "mods key",
        _lrfi("$ROAD_CRG_OPTS\nBORDER_MODE_U = 2", "$ROAD_CRG_MODS\nGRID_NAN_MODUS = 2"),
        "unknown $ROAD_CRG_MODS key 'GRID_NAN_MODUS'",
    ),
    (
        "scale length",
        _lrfi("$ROAD_CRG_OPTS\nBORDER_MODE_U = 2", "$ROAD_CRG_MODS\nSCALE_LENGTH = 2"),
        "modifier SCALE_LENGTH is not supported",
    ),
    (
        "nan mode",
        _lrfi("$ROAD_CRG_OPTS\nBORDER_MODE_U = 2", "$ROAD_CRG_MODS\nGRID_NAN_MODE = 7"),
        "GRID_NAN_MODE must be 0, 1 or 2",
    ),
    ("field", _lrfi(" 0.0110000", " 0.01x0000"), "line 33: '0.01x0000' is not a number"),
    (
        "width",
        _lrfi(" 0.0110000 0.0120000", " 0.0110000  0.0120000"),
        "line 33: expected 8 numbers of 10 characters, got 81 characters",
    ),
    ("short row", LRFI.rstrip("\n").rsplit("\n", 1)[0] + "\n", "the data end inside a row"),
]


@pytest.mark.parametrize(("text", "message"), [b[1:] for b in BAD_CRG], ids=[b[0] for b in BAD_CRG])
def test_bad_opencrg_text(tmp_path: Path, text: str, message: str) -> None:
    f = tmp_path / "bad.crg"
    f.write_text(text, encoding="latin-1")
    with pytest.raises(ScenarioError) as err:
        read_opencrg(f)
    msg = str(err.value)
    assert msg.startswith(f"{f}: ") and message in msg, msg
    assert "\n" not in msg


def test_bad_opencrg_binary_and_tracks(tmp_path: Path) -> None:
    f = tmp_path / "bad.crg"
    _binary_file(f, "KRBI", [-1.0, 1.0], [[0.0, 0.0], [1.0, 1.0]])
    f.write_bytes(f.read_bytes()[:-3])
    with pytest.raises(ScenarioError, match="not a whole number of 4-byte values"):
        read_opencrg(f)
    _binary_file(f, "KDBI", [-1.0, 1.0], [[0.0, 0.0], [1.0, 1.0]], end_u=0.25)
    f.write_bytes(f.read_bytes()[:-8] + struct.pack(">d", 5.0))  # padding that is not NaN
    with pytest.raises(ScenarioError, match="6 values after the last cross section are not NaN"):
        read_opencrg(f)
    _binary_file(f, "KDBI", [-1.0, 1.0], [[0.0, 0.0], [1.0, 1.0]], end_u=2.0)
    with pytest.raises(ScenarioError, match=r"hold 5 cross sections of 2 values, .* says 9"):
        read_opencrg(f)
    _binary_file(f, "KDBI", [-1.0, 1.0], [[0.0, 0.0], [1.0, 1.0]], end_u=0.3)
    with pytest.raises(ScenarioError, match=r"not a whole number of 0.25 m increments"):
        read_opencrg(f)
    _binary_file(f, "KDBI", [0.0], [[0.0], [1.0]])
    with pytest.raises(ScenarioError, match="at least two long sections needed, found 1"):
        read_opencrg(f)
    _binary_file(f, "KDBI", [0.5, 0.5], [[0.0, 0.0], [1.0, 1.0]])
    with pytest.raises(ScenarioError, match="two long sections at the same v"):
        read_opencrg(f)
    _binary_file(f, "KDBI", [-1.0, 1.0], [[0.0, 0.0]])
    with pytest.raises(ScenarioError, match="at least two cross sections, found 1"):
        read_opencrg(f)
    _binary_file(f, "KDBI", [-1.0, 0.0, 1.0], [[0.0, 0.0, 0.0], [math.nan] * 3, [0.0] * 3])
    with pytest.raises(ScenarioError, match="cross section 2 has no valid elevation"):
        read_opencrg(f)
    _binary_file(f, "KDBI", [-0.5, 0.5], [[0.0, 0.0], [1.0, 1.0]])
    with pytest.raises(
        ScenarioError,
        match=r"track at v = 0.79 m is outside the road's long sections \(-0.5 .. 0.5 m\)",
    ):
        load_road_file(f, "opencrg")


def test_scenario_names_the_segment_and_the_file(tmp_path: Path) -> None:
    f = tmp_path / "r.csv"
    f.write_text("0,0\n1,0\n2,x\n")
    data = {
        "speed": 5.0,
        "road": {"segments": [{"kind": "profile", "file": "r.csv", "format": "csv"}]},
    }
    with pytest.raises(ScenarioError) as err:
        parse_scenario(data, source=str(tmp_path / "s.yaml"))
    assert (
        str(err.value)
        == f"{tmp_path / 's.yaml'}: road.segments.0: {f}: line 3: 'x' is not a number"
    )
    f.write_text("0,0\n1,0\n2,0\n")
    too_long = {**data["road"]["segments"][0], "start": 0.5, "length": 2.0}  # type: ignore[index]
    with pytest.raises(ScenarioError, match=r"2 m from 0.5 m is longer than the file.s road"):
        parse_scenario({**data, "road": {"segments": [too_long]}}, source=str(tmp_path / "s.yaml"))
    beyond = {**data["road"]["segments"][0], "start": 2.0}  # type: ignore[index]
    with pytest.raises(ScenarioError, match=r"start 2 m is not before the end of the file's"):
        parse_scenario({**data, "road": {"segments": [beyond]}}, source=str(tmp_path / "s.yaml"))
    with pytest.raises(ScenarioError, match="offset applies to OpenCRG files only"):
        parse_scenario(
            {**data, "road": {"segments": [{**too_long, "length": 1.0, "offset": 0.2}]}},
            source=str(tmp_path / "s.yaml"),
        )
    with pytest.raises(ScenarioError, match="format: Input should be 'opencrg' or 'csv'"):
        parse_scenario(
            {**data, "road": {"segments": [{"kind": "profile", "file": "r.csv", "format": "xls"}]}},
            source=str(tmp_path / "s.yaml"),
        )

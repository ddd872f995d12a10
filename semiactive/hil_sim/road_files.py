"""Measured roads from files: ASAM OpenCRG and a plain CSV, as (left, right) wheel tracks.

**OpenCRG** (ASAM OpenCRG 1.2, "OpenCRG data format", the specification's sections 3.2-3.4):
a curved regular grid of elevations ``z(u, v)``: cross sections every
``REFERENCE_LINE_INCREMENT`` metres along the reference line (``u``), long sections at lateral
positions ``v`` (+ = left). A file is a sequence of plain-text data sections, each opened by a
``$KEYWORD`` line and closed by a line starting with ``$``; ``*`` in column 1 starts a block
comment and ``!`` an inline comment. The road data follow the line starting with ``$$$$`` (the
marker of the reference reader and of every sample file of the ASAM package) and are:

* ``LRFI`` / ``LDFI`` (text): each row starts a new line; numbers are fixed-width fields of 10
  (real) or 20 (double) characters, 8 or 4 per 80-character record, a longer row wraps onto the
  next line; a field with a leading ``*`` (e.g. ``*missing*``) is NaN;
* ``KRBI`` / ``KDBI`` (binary): IEEE 754 big-endian float32 / float64, the rows one after the
  other with no separator, the last 80-byte record padded with NaN.

Supported: ``$CT``; ``$ROAD_CRG`` (``REFERENCE_LINE_START_U/END_U/INCREMENT``,
``LONG_SECTION_V_RIGHT/LEFT/INCREMENT``; the x/y/phi/z/WGS 84 placement keys are read and not
needed, since the car follows ``u``); ``$KD_Definition`` with ``#:`` format, channels
``D:long section at v = X,m`` or ``D:long section N,m`` (v from the road parameters),
``D:reference line u,m`` (explicit u per row), ``D:reference line phi,rad`` (read, not needed:
the heading bends the road in x/y, not the elevation along u; the longer path of an outer wheel
track on a curve is neglected); ``U:`` virtual channels (ignored, as the specification allows);
``$ROAD_CRG_OPTS`` and ``$ROAD_CRG_MPRO`` (evaluation options and map projection: ignored, as
the specification allows for options); ``$ROAD_CRG_MODS`` ``GRID_NAN_MODE``,
``GRID_NAN_OFFSET``, ``SCALE_Z_GRID`` and the relocation modifiers (``REFPOINT_*``,
``REFLINE_*``: placement only, ignored).

Refused with a clear error (not supported here): ``$ROAD_CRG_FILE`` references, reference line
``x``/``y``/``slope``/``banking`` channels and non-zero start/end slope or banking (the
reference line elevation would have to be integrated), the ``SCALE_LENGTH``, ``SCALE_WIDTH``,
``SCALE_CURVATURE``, ``SCALE_SLOPE`` and ``SCALE_BANKING`` modifiers, any other data format.

NaN elevations: with no ``$ROAD_CRG_MODS`` section this reader's default is
``GRID_NAN_MODE = 2`` (each NaN takes the nearest valid value of its cross section, first from
the right, then from the left, plus ``GRID_NAN_OFFSET``); ``1`` sets NaN to the offset; ``0``
keeps them, and a wheel track that meets one is refused. A file with a ``$ROAD_CRG_MODS``
section and no ``GRID_NAN_MODE`` keeps NaNs (the specification: the file's modifiers replace the
application's defaults). A cross section with no valid value at all is refused.

Each wheel track is the elevation at its ``v`` (linear between the two nearest long sections);
a track outside the long sections is refused.

**CSV**: ``distance [m], left elevation [m][, right elevation [m]]`` per line, comma separated,
an optional header line (first line not numeric), ``#`` comment lines and blank lines skipped,
strictly increasing distances, at least two rows; one elevation column drives both tracks.

Both are resampled onto the scenario grid by :mod:`semiactive.hil_sim.roads` (linear
interpolation in distance). Every bad file raises :class:`ScenarioError` with one line naming
the file and the line or key.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from semiactive.atomic import atomic_path
from semiactive.hil_sim.scenario import MAX_ROAD_POINTS, ScenarioError

FloatArray = npt.NDArray[np.float64]

MAX_ROAD_FILE_BYTES = 2 << 30
"""Largest road file read [bytes] (2 GiB)."""

ROAD_FILE_FORMATS = ("opencrg", "csv")

_SECTIONS = (
    "$CT",
    "$ROAD_CRG",
    "$ROAD_CRG_OPTS",
    "$ROAD_CRG_MODS",
    "$ROAD_CRG_FILE",
    "$ROAD_CRG_MPRO",
    "$KD_DEFINITION",
)
_DATA_FORMATS = {"LRFI": ("text", 10), "LDFI": ("text", 20), "KRBI": (">f4", 4), "KDBI": (">f8", 8)}
_ROAD_KEYS = {
    f"REFERENCE_LINE_{k}"
    for k in [
        "START_U",
        "END_U",
        "INCREMENT",
        "START_S",
        "END_S",
        "START_B",
        "END_B",
        "START_X",
        "START_Y",
        "END_X",
        "END_Y",
        "OFFSET_X",
        "OFFSET_Y",
        "START_PHI",
        "END_PHI",
        "OFFSET_PHI",
        "START_Z",
        "END_Z",
        "OFFSET_Z",
        "START_LON",
        "START_LAT",
        "END_LON",
        "END_LAT",
        "START_ALT",
        "END_ALT",
    ]
} | {"LONG_SECTION_V_RIGHT", "LONG_SECTION_V_LEFT", "LONG_SECTION_V_INCREMENT"}
_UNSUPPORTED_ROAD_KEYS = (
    "REFERENCE_LINE_START_S",
    "REFERENCE_LINE_END_S",
    "REFERENCE_LINE_START_B",
    "REFERENCE_LINE_END_B",
)
_MOD_KEYS_USED = {"GRID_NAN_MODE", "GRID_NAN_OFFSET", "SCALE_Z_GRID"}
_MOD_KEYS_PLACEMENT = {
    "REFPOINT_U",
    "REFPOINT_V",
    "REFPOINT_U_FRACTION",
    "REFPOINT_U_OFFSET",
    "REFPOINT_V_FRACTION",
    "REFPOINT_V_OFFSET",
    "REFPOINT_X",
    "REFPOINT_Y",
    "REFPOINT_Z",
    "REFPOINT_PHI",
    "REFLINE_ROTCENTER_X",
    "REFLINE_ROTCENTER_Y",
    "REFLINE_OFFSET_PHI",
    "REFLINE_OFFSET_X",
    "REFLINE_OFFSET_Y",
    "REFLINE_OFFSET_Z",
}
_MOD_KEYS_UNSUPPORTED = {
    "SCALE_LENGTH",
    "SCALE_WIDTH",
    "SCALE_CURVATURE",
    "SCALE_SLOPE",
    "SCALE_BANKING",
}


@dataclass(frozen=True)
class CrgGrid:
    """An OpenCRG elevation grid: ``z[i, j]`` [m] at ``u[i]`` along, ``v[j]`` across [m]."""

    u: FloatArray
    v: FloatArray
    z: FloatArray
    source: str

    def track(self, v_track: float) -> FloatArray:
        """Elevation [m] along the long cut at ``v_track`` [m], linear across the sections."""
        v = self.v
        if not v[0] - 1e-9 <= v_track <= v[-1] + 1e-9:
            raise ScenarioError(
                f"{self.source}: the wheel track at v = {v_track:g} m is outside the road's "
                f"long sections ({v[0]:g} .. {v[-1]:g} m); change offset or track_width"
            )
        j = int(np.clip(np.searchsorted(v, v_track, side="right") - 1, 0, v.size - 2))
        w = (v_track - v[j]) / (v[j + 1] - v[j])
        if w <= 1e-12:
            z = self.z[:, j].copy()
        elif w >= 1.0 - 1e-12:
            z = self.z[:, j + 1].copy()
        else:
            z = (1.0 - w) * self.z[:, j] + w * self.z[:, j + 1]
        bad = np.flatnonzero(np.isnan(z))
        if bad.size:
            raise ScenarioError(
                f"{self.source}: the wheel track at v = {v_track:g} m meets a NaN elevation at "
                f"u = {self.u[bad[0]]:g} m (cross section {bad[0] + 1}); set GRID_NAN_MODE "
                "1 or 2 in $ROAD_CRG_MODS to fill it"
            )
        return np.asarray(z, dtype=float)


@dataclass(frozen=True)
class FileRoad:
    """A measured road: elevations [m] of the two wheel tracks at ``distance`` [m] from 0."""

    distance: FloatArray
    left: FloatArray
    right: FloatArray
    source: str

    @property
    def length(self) -> float:
        return float(self.distance[-1])

    def heights(self, start: float, n: int, dx: float) -> tuple[FloatArray, FloatArray]:
        """(left, right) heights [m] at ``start + k dx``, ``k < n`` (linear interpolation)."""
        x = start + np.arange(n) * dx
        x = np.minimum(x, self.distance[-1])  # the last sample may overshoot by rounding
        return (
            np.asarray(np.interp(x, self.distance, self.left), dtype=float),
            np.asarray(np.interp(x, self.distance, self.right), dtype=float),
        )


def _check_file(path: Path) -> int:
    if not path.exists():
        raise ScenarioError(f"{path}: road file not found")
    if not path.is_file():
        raise ScenarioError(f"{path}: not a regular file")
    size = path.stat().st_size
    if size == 0:
        raise ScenarioError(f"{path}: the road file is empty")
    if size > MAX_ROAD_FILE_BYTES:
        raise ScenarioError(
            f"{path}: {size} bytes, more than the {MAX_ROAD_FILE_BYTES} bytes a road file may have"
        )
    return size


def load_road_file(
    path: Path, fmt: str, offset: float = 0.0, track_width: float = 1.58
) -> FileRoad:
    """Read a road file (cached per path, modification time and size) as two wheel tracks.

    OpenCRG: left track at ``v = offset + track_width / 2``, right at ``offset - track_width/2``.
    """
    if fmt not in ROAD_FILE_FORMATS:
        raise ScenarioError(
            f"{path}: unknown road file format {fmt!r}: "
            f"expected one of {', '.join(ROAD_FILE_FORMATS)}"
        )
    _check_file(path)
    st = path.stat()
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    if fmt == "csv":
        return _read_csv_cached(*key, str(path))
    grid = _read_opencrg_cached(*key, str(path))
    left = grid.track(offset + 0.5 * track_width)
    right = grid.track(offset - 0.5 * track_width)
    return FileRoad(grid.u - grid.u[0], left, right, str(path))


# ---------------------------------------------------------------------------------------- CSV


@functools.lru_cache(maxsize=16)
def _read_csv_cached(resolved: str, mtime: int, size: int, shown: str) -> FileRoad:
    return read_csv(Path(shown))


def _number(text: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ScenarioError(f"{where}: {text.strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise ScenarioError(f"{where}: {text.strip()!r} is not a finite number")
    return value


def read_csv(path: Path) -> FileRoad:
    """``distance, left[, right]`` rows [m] -> :class:`FileRoad` (see the module docstring)."""
    _check_file(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not a UTF-8 text file ({exc.reason})") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror}") from None
    rows: list[list[float]] = []
    width = 0
    first = True
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = [f.strip() for f in line.split(",")]
        if first:
            first = False
            try:
                float(fields[0])
            except ValueError:
                continue  # a header line
        where = f"{path}: line {lineno}"
        if len(fields) not in (2, 3):
            raise ScenarioError(
                f"{where}: expected 'distance, left[, right]' (2 or 3 columns), got {len(fields)}"
            )
        if width and len(fields) != width:
            raise ScenarioError(f"{where}: {len(fields)} columns, the rows above have {width}")
        width = len(fields)
        values = [_number(f, where) for f in fields]
        if rows and values[0] <= rows[-1][0]:
            raise ScenarioError(
                f"{where}: distance {values[0]:g} m does not increase (after {rows[-1][0]:g} m)"
            )
        rows.append(values)
        if len(rows) > MAX_ROAD_POINTS:
            raise ScenarioError(f"{where}: more than {MAX_ROAD_POINTS:.0e} rows")
    if len(rows) < 2:
        raise ScenarioError(f"{path}: a road needs at least two rows, found {len(rows)}")
    data = np.array(rows, dtype=float)
    right = data[:, 2] if width == 3 else data[:, 1]
    return FileRoad(data[:, 0] - data[0, 0], data[:, 1].copy(), right.copy(), str(path))


# ------------------------------------------------------------------------------------ OpenCRG


@functools.lru_cache(maxsize=16)
def _read_opencrg_cached(resolved: str, mtime: int, size: int, shown: str) -> CrgGrid:
    return read_opencrg(Path(shown))


@dataclass
class _Header:
    road: dict[str, float]
    mods: dict[str, float] | None
    data_format: str
    channels: list[tuple[str, float | None]]  # (kind, v or section number) per column
    data_offset: int
    data_line: int  # line number of the first data line


_LONG_AT = re.compile(r"^long section at v\s*=\s*([^,]+),\s*(\S+)$", re.IGNORECASE)
_LONG_N = re.compile(r"^long section\s+([^,]+),\s*(\S+)$", re.IGNORECASE)
_REFLINE = re.compile(r"^reference line\s+(\w+)\s*,\s*(\S+)", re.IGNORECASE)


def _key_value(line: str, where: str) -> tuple[str, float]:
    if "=" not in line:
        raise ScenarioError(f"{where}: expected 'KEY = value', got {line!r}")
    key, _, value = line.partition("=")
    return key.strip().upper(), _number(value.replace("d", "e").replace("D", "E"), where)


def _parse_header(path: Path, blob: bytes) -> _Header:
    road: dict[str, float] = {}
    mods: dict[str, float] | None = None
    data_format: str | None = None
    channels: list[tuple[str, float | None]] = []
    section: str | None = None
    seen_first = False
    pos = 0
    lineno = 0
    while pos < len(blob):
        end = blob.find(b"\n", pos)
        nxt = len(blob) if end < 0 else end + 1
        raw = blob[pos:nxt].decode("latin-1").rstrip("\r\n")
        pos = nxt
        lineno += 1
        where = f"{path}: line {lineno}"
        if raw.startswith("*"):
            continue  # block comment
        if raw.startswith("$"):
            token = raw.split("!", 1)[0].strip()
            if token.startswith("$$$$"):
                if not seen_first:
                    raise ScenarioError(f"{where}: bad header: the file must start with $CT")
                if data_format is None:
                    data_format = "KRBI"  # the specification's default
                return _Header(road, mods, data_format, channels, pos, lineno + 1)
            keyword = token.upper()
            if keyword == "$":
                section = None
                continue
            if keyword not in _SECTIONS:
                raise ScenarioError(f"{where}: bad header: unknown section {token!r}")
            if not seen_first and keyword != "$CT":
                raise ScenarioError(f"{where}: bad header: the first section must be $CT")
            seen_first = True
            if keyword == "$ROAD_CRG_FILE":
                raise ScenarioError(
                    f"{where}: $ROAD_CRG_FILE (references to other files) is not supported"
                )
            if keyword == "$ROAD_CRG_MODS":
                mods = {} if mods is None else mods
            section = keyword
            continue
        if not seen_first:
            if raw.strip():
                raise ScenarioError(f"{where}: bad header: the file must start with $CT")
            continue
        line = raw.split("!", 1)[0].strip()
        if section == "$CT" or not line or section in ("$ROAD_CRG_OPTS", "$ROAD_CRG_MPRO"):
            continue
        if section is None:
            raise ScenarioError(f"{where}: bad header: {line!r} outside any section")
        if section == "$ROAD_CRG":
            key, value = _key_value(line, where)
            if key not in _ROAD_KEYS:
                raise ScenarioError(f"{where}: unknown $ROAD_CRG key {key!r}")
            if key in _UNSUPPORTED_ROAD_KEYS and value != 0.0:
                raise ScenarioError(
                    f"{where}: {key} = {value:g}: slope and banking of the reference line are "
                    "not supported"
                )
            road[key] = value
        elif section == "$ROAD_CRG_MODS":
            key, value = _key_value(line, where)
            if key in _MOD_KEYS_UNSUPPORTED:
                if value not in (0.0, 1.0):
                    raise ScenarioError(f"{where}: modifier {key} is not supported")
            elif key not in _MOD_KEYS_USED | _MOD_KEYS_PLACEMENT:
                raise ScenarioError(f"{where}: unknown $ROAD_CRG_MODS key {key!r}")
            assert mods is not None
            mods[key] = value
        elif section == "$KD_DEFINITION":
            if line.startswith("#:"):
                fmt = line[2:].strip().upper()[:4]
                if fmt not in _DATA_FORMATS:
                    raise ScenarioError(
                        f"{where}: data format {fmt!r} is not an OpenCRG format "
                        f"({', '.join(_DATA_FORMATS)})"
                    )
                data_format = fmt
            elif line.upper().startswith("U:"):
                continue  # virtual channel: "may safely be ignored"
            elif line.upper().startswith("D:"):
                channels.append(_channel(line[2:].strip(), where))
            else:
                raise ScenarioError(f"{where}: bad $KD_Definition line {line!r}")
    if not seen_first:
        raise ScenarioError(f"{path}: bad header: no $CT section (not an OpenCRG file)")
    raise ScenarioError(f"{path}: no road data: the line starting with $$$$ is missing")


def _channel(text: str, where: str) -> tuple[str, float | None]:
    m = _LONG_AT.match(text) or _LONG_N.match(text)
    if m:
        if m.group(2).lower() != "m":
            raise ScenarioError(f"{where}: long section unit must be m, got {m.group(2)!r}")
        number = _number(m.group(1), where)
        return ("v" if m.re is _LONG_AT else "n", number)
    m = _REFLINE.match(text)
    if m:
        name = m.group(1).lower()
        if name == "phi":
            return ("phi", None)
        if name == "u":
            if m.group(2).lower() != "m":
                raise ScenarioError(f"{where}: reference line u unit must be m")
            return ("u", None)
        if name in ("x", "y", "slope", "banking"):
            raise ScenarioError(
                f"{where}: reference line {name} channels are not supported (only u and phi)"
            )
    raise ScenarioError(f"{where}: unknown channel definition {text!r}")


def _text_rows(path: Path, body: str, n_ch: int, width: int, first_line: int) -> FloatArray:
    per_line = 80 // width
    lines_per_row = -(-n_ch // per_line)
    lines = body.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if len(lines) % lines_per_row:
        raise ScenarioError(
            f"{path}: line {first_line + len(lines) - 1}: the data end inside a row "
            f"({n_ch} values per row, {per_line} per line)"
        )
    n_rows = len(lines) // lines_per_row
    if n_rows > MAX_ROAD_POINTS:
        raise ScenarioError(f"{path}: {n_rows} cross sections, more than {MAX_ROAD_POINTS:.0e}")
    out = np.empty((n_rows, n_ch))
    for r in range(n_rows):
        col = 0
        for li in range(lines_per_row):
            k = r * lines_per_row + li
            line = lines[k].rstrip()
            count = min(per_line, n_ch - col)
            if len(line) > count * width or len(line) <= (count - 1) * width:
                raise ScenarioError(
                    f"{path}: line {first_line + k}: expected {count} numbers of {width} "
                    f"characters, got {len(line)} characters"
                )
            for f in range(count):
                field = line[f * width : (f + 1) * width]
                if field.strip().startswith("*"):
                    out[r, col] = math.nan
                else:
                    text = field.replace("d", "e").replace("D", "E")
                    try:
                        out[r, col] = float(text)
                    except ValueError:
                        raise ScenarioError(
                            f"{path}: line {first_line + k}: {field.strip()!r} is not a number"
                        ) from None
                col += 1
    return out


def _binary_rows(
    path: Path, data: bytes, n_ch: int, dtype: str, size: int, expected: int | None
) -> FloatArray:
    """Rows of a KRBI/KDBI data block; ``expected`` cross sections if the header says so."""
    if len(data) % size:
        raise ScenarioError(
            f"{path}: the binary data ({len(data)} bytes) are not a whole number of "
            f"{size}-byte values (truncated?)"
        )
    values = np.frombuffer(data, dtype=dtype).astype(float)
    if expected is not None:
        n_rows = expected
        if values.size < n_rows * n_ch:
            raise ScenarioError(
                f"{path}: the binary data hold {values.size // n_ch} cross sections of "
                f"{n_ch} values, $ROAD_CRG says {expected} (truncated?)"
            )
    else:
        n_rows = values.size // n_ch
        # the last 80-byte record is padded with NaN: whole rows of NaN inside it are padding
        pad_values = 80 // size
        while (
            n_rows
            and np.isnan(values[(n_rows - 1) * n_ch : n_rows * n_ch]).all()
            and values.size - (n_rows - 1) * n_ch <= pad_values
        ):
            n_rows -= 1
    rest = values[n_rows * n_ch :]
    if not np.isnan(rest).all():
        raise ScenarioError(
            f"{path}: {rest.size} values after the last cross section are not NaN padding "
            "(truncated, or a wrong channel count or REFERENCE_LINE_END_U?)"
        )
    if n_rows > MAX_ROAD_POINTS:
        raise ScenarioError(f"{path}: {n_rows} cross sections, more than {MAX_ROAD_POINTS:.0e}")
    return values[: n_rows * n_ch].reshape(n_rows, n_ch)


def _fill_nans(path: Path, z: FloatArray, mode: int, offset: float) -> FloatArray:
    """GRID_NAN_MODE of $ROAD_CRG_MODS on the long sections (columns ascending in v)."""
    nan = np.isnan(z)
    if not nan.any() or mode == 0:
        return z
    empty = np.flatnonzero(nan.all(axis=1))
    if empty.size:
        raise ScenarioError(
            f"{path}: cross section {empty[0] + 1} has no valid elevation (all NaN)"
        )
    if mode == 1:
        return np.where(nan, offset, z)
    # mode 2: the last valid value towards the left (from the right border), then from the left
    idx = np.where(~nan, np.arange(z.shape[1]), 0)
    np.maximum.accumulate(idx, axis=1, out=idx)
    filled = np.take_along_axis(z, idx, axis=1)
    still = np.isnan(filled)  # NaNs at the right border: take the first valid value
    first_valid = np.argmax(~nan, axis=1)
    filled[still] = z[np.nonzero(still)[0], first_valid[np.nonzero(still)[0]]]
    return np.where(nan, filled + offset, z)


def _numbered_positions(path: Path, road: dict[str, float], n: int) -> FloatArray:
    """v [m] of ``n`` numbered long sections from LONG_SECTION_V_RIGHT/LEFT/INCREMENT: the
    increment, or the border distance over ``n - 1``; without a border the grid is centred on
    the reference line (the ASAM minimalist sample is equivalent to its -1.5 .. 1.5 m one)."""
    right = road.get("LONG_SECTION_V_RIGHT")
    left = road.get("LONG_SECTION_V_LEFT")
    inc = road.get("LONG_SECTION_V_INCREMENT")
    if inc is None:
        if right is None or left is None:
            raise ScenarioError(
                f"{path}: $ROAD_CRG: numbered long sections need LONG_SECTION_V_INCREMENT or "
                "both LONG_SECTION_V_RIGHT and LONG_SECTION_V_LEFT"
            )
        inc = (left - right) / (n - 1)
    if not inc > 0.0:
        raise ScenarioError(f"{path}: $ROAD_CRG: the long section increment must be > 0")
    if right is None:
        right = left - inc * (n - 1) if left is not None else -0.5 * inc * (n - 1)
    return np.asarray(right + inc * np.arange(n), dtype=float)


def read_opencrg(path: Path) -> CrgGrid:
    """Read an OpenCRG file (text or binary data) as a :class:`CrgGrid`; see the module doc."""
    _check_file(path)
    try:
        blob = path.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror}") from None
    hdr = _parse_header(path, blob)
    road = hdr.road
    kinds = [k for k, _ in hdr.channels]
    long_idx = [i for i, k in enumerate(kinds) if k in ("v", "n")]
    if len(long_idx) < 2:
        raise ScenarioError(
            f"{path}: $KD_Definition: at least two long sections needed, found {len(long_idx)}"
        )
    if "v" in kinds and "n" in kinds:
        raise ScenarioError(
            f"{path}: $KD_Definition: long sections by position (at v = X) and by number mixed"
        )
    if kinds.count("u") > 1 or kinds.count("phi") > 1:
        raise ScenarioError(f"{path}: $KD_Definition: a reference line channel is defined twice")
    numbers = np.array([hdr.channels[i][1] for i in long_idx], dtype=float)
    if "n" in kinds:
        if not np.array_equal(numbers, np.arange(1, numbers.size + 1)):
            raise ScenarioError(
                f"{path}: $KD_Definition: long sections must be numbered 1, 2, 3, ... in order"
            )
        v = _numbered_positions(path, road, numbers.size)
        left = road.get("LONG_SECTION_V_LEFT")
        inc = float(v[1] - v[0])
        if left is not None and abs(v[-1] - left) > 1e-6 * max(1.0, abs(left)):
            raise ScenarioError(
                f"{path}: $ROAD_CRG: {numbers.size} long sections every {inc:g} m from "
                f"{v[0]:g} m end at {v[-1]:g} m, not at LONG_SECTION_V_LEFT = {left:g} m"
            )
    else:
        v = numbers
    order = np.argsort(v, kind="stable")
    v_sorted = v[order]
    if np.any(np.diff(v_sorted) < 1e-6):
        raise ScenarioError(f"{path}: $KD_Definition: two long sections at the same v")

    expected: int | None = None  # cross sections from REFERENCE_LINE_START_U/END_U/INCREMENT
    if "u" not in kinds:
        if "REFERENCE_LINE_INCREMENT" not in road:
            raise ScenarioError(f"{path}: $ROAD_CRG: REFERENCE_LINE_INCREMENT is required")
        inc = road["REFERENCE_LINE_INCREMENT"]
        if not inc > 0.0:
            raise ScenarioError(f"{path}: $ROAD_CRG: REFERENCE_LINE_INCREMENT must be > 0")
        u0 = road.get("REFERENCE_LINE_START_U", 0.0)
        end = road.get("REFERENCE_LINE_END_U")
        if end is not None:
            expected = round((end - u0) / inc) + 1
            if abs((end - u0) / inc + 1 - expected) > 1e-6 or expected < 1:
                raise ScenarioError(
                    f"{path}: $ROAD_CRG: u from {u0:g} to {end:g} m is not a whole number of "
                    f"{inc:g} m increments"
                )

    how, width = _DATA_FORMATS[hdr.data_format]
    body = blob[hdr.data_offset :]
    n_ch = len(hdr.channels)
    if how == "text":
        rows = _text_rows(path, body.decode("latin-1"), n_ch, width, hdr.data_line)
        if expected is not None and rows.shape[0] != expected:
            raise ScenarioError(
                f"{path}: $ROAD_CRG: u from {u0:g} to {end:g} m every {inc:g} m is "
                f"{expected} cross sections, the data hold {rows.shape[0]}"
            )
    else:
        rows = _binary_rows(path, body, n_ch, how, width, expected)
    n_rows = rows.shape[0]
    if n_rows < 2:
        raise ScenarioError(f"{path}: a road needs at least two cross sections, found {n_rows}")

    if "u" in kinds:
        u = rows[:, kinds.index("u")].copy()
        bad = np.flatnonzero(~(np.diff(u) > 0.0))
        if np.isnan(u).any() or bad.size:
            k = int(bad[0]) + 2 if bad.size else int(np.flatnonzero(np.isnan(u))[0]) + 1
            raise ScenarioError(f"{path}: reference line u does not increase at cross section {k}")
    else:
        u = u0 + inc * np.arange(n_rows)

    z = rows[:, [long_idx[i] for i in order]]
    mods = hdr.mods
    mode = 2 if mods is None else int(mods.get("GRID_NAN_MODE", 0))
    if mode not in (0, 1, 2) or (mods is not None and mods.get("GRID_NAN_MODE", 0) != mode):
        raise ScenarioError(f"{path}: $ROAD_CRG_MODS: GRID_NAN_MODE must be 0, 1 or 2")
    offset = 0.0 if mods is None else mods.get("GRID_NAN_OFFSET", 0.0)
    z = _fill_nans(path, z, mode, offset)
    scale = 0.0 if mods is None else mods.get("SCALE_Z_GRID", 0.0)
    if scale != 0.0:  # "a factor of 0 ... is ignored"
        z = z * scale
    return CrgGrid(u, v_sorted, np.ascontiguousarray(z, dtype=float), str(path))


# ------------------------------------------------------------------------------------ writers


def _field(value: float, width: int) -> str:
    """One fixed-width number: fixpoint with as many decimals as fit, else scientific."""
    if math.isnan(value):
        return "*missing*".rjust(width)
    text = f"{value:{width}.{width - 3}f}"
    if len(text) > width:
        text = f"{value:{width}.{width - 8}e}"
    if len(text) > width:
        raise ValueError(f"{value} does not fit {width} characters")
    return text


def write_opencrg(
    path: Path,
    u_increment: float,
    v: FloatArray,
    z: FloatArray,
    data_format: str = "LDFI",
    u_start: float = 0.0,
    comment: str = "written by semiactive.hil_sim.road_files",
) -> None:
    """Write an elevation grid ``z[i, j]`` at ``u_start + i u_increment``, ``v[j]`` (positions
    given explicitly) in one of the four OpenCRG data formats."""
    how, width = _DATA_FORMATS[data_format]
    n_u = z.shape[0]
    head = ["$CT", *comment.splitlines(), "$", "$ROAD_CRG"]
    head += [
        f"REFERENCE_LINE_START_U   = {float(u_start)!r}",
        f"REFERENCE_LINE_END_U     = {float(u_start + u_increment * (n_u - 1))!r}",
        f"REFERENCE_LINE_INCREMENT = {float(u_increment)!r}",
        "$",
        "$KD_Definition",
        f"#:{data_format}",
    ]
    head += [f"D:long section at v = {float(vj)!r},m" for vj in v]
    head += ["$", "$" * 80]
    out = ("\n".join(head) + "\n").encode("latin-1")
    if how == "text":
        per_line = 80 // width
        lines = []
        for row in z:
            for k in range(0, row.size, per_line):
                lines.append("".join(_field(float(x), width) for x in row[k : k + per_line]))
        out += ("\n".join(lines) + "\n").encode("latin-1")
    else:
        flat = np.asarray(z, dtype=float).ravel()
        pad = (-flat.size * width) % 80 // width
        flat = np.concatenate([flat, np.full(pad, math.nan)])
        out += flat.astype(how).tobytes()
    with atomic_path(path) as tmp, tmp.open("wb") as fh:
        fh.write(out)

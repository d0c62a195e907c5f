"""Recordings: joint logs and folders of frames, from real arms or from the rigs.

Joint logs (``read_joint_log``)
-------------------------------
A CSV (``.csv`` comma-separated, or semicolon- or tab-separated when its
first line has no comma -- with semicolons, a comma in a number is its
decimal mark; ``.tsv`` tab-separated; ``.txt`` any of these,
detected; with or without a header line; ``#`` comments skipped) or parquet file, one row per logged sample, irregular sampling allowed. The reader takes
an explicit **column map** -- which column holds what -- and **units**:

========================  =========================================================
role                      meaning
========================  =========================================================
``time``                  (required) the host's clock when the row was logged
``commanded``             (required) the position command sent at ``time``
``reported``              (required) the joint position the arm reported
``reported_stamp``        (optional) the reading's own stamp, if it differs
                          from ``time``; default: ``time``
========================  =========================================================

Columns are named by header name, or by 0-based index for a file without a
header (``{"time": 0, "commanded": 2, "reported": 3}``; on the command line
``--columns time=0,commanded=2,reported=3``). An empty cell means "no sample
of this signal in this row" (logs that interleave streams): each signal keeps
the rows where it is present. Units: ``time`` in ``s``, ``ms``, ``us`` or
``ns``; ``position`` in ``rad``, ``deg`` or ``mrad``. Times must increase
(strictly, per signal). Anything missing or malformed is a ``ValueError``
naming the column, the row (0-based, data rows; a header is not counted) and
the value.

Example (``tests/fixtures/sway_log.csv``, header, time in ms, positions in deg)::

    t_ms,cmd_deg,pos_deg
    1000.0000,0.0000,8.2851
    1004.0000,-0.2160,8.1156
    1008.0000,-0.4320,
    ...

(read with ``read_joint_log(path, "time=t_ms,commanded=cmd_deg,reported=pos_deg",
"time=ms,position=deg")``; the third row has a command but no reading).

Folders of frames (``read_frames``)
-----------------------------------
A folder with one image file per frame (PNG, BMP, JPEG or ``.npy``; grey
or RGB, all the same size) and an index ``frames.csv`` with a header and the
columns ``file`` (the file name, relative to the folder), ``stamp`` (the
camera's stamp) and optionally ``t_available`` (when the host received the
frame), both in seconds unless told otherwise (``stamp_unit``, ``rtvla
calibrate --stamp-unit``), one row per frame in time order. An optional
``layout.yaml`` in the folder says what was filmed; without it, the
simulated rig's layout is assumed. ``write_frames`` writes this format.

``layout.yaml`` (``load_layout``), one of:

- ``kind: led`` -- the strip: ``n_bits``, ``bit_period``, ``vernier`` (4 or
  0), ``vernier_period``, the simulated geometry (``led_px``, ``gap_px``,
  levels, ``exposure_time``) and, for a real recording, ``boxes``: each LED's
  pixel box ``[row0, row1, col0, col1]`` (half-open), most significant code
  LED first, then the four phase LEDs (``LedLayoutFile``);
- ``kind: sway`` -- ``frequency`` (Hz), ``servo_period`` (s), ``time_phase``
  (rad) and, per track (``time``, ``command``, ``reported``, ``tip``), the
  line of pixels to read: ``row``, ``channel`` (0-2, -1 = mean of the
  channels), ``col0``/``col1`` (0 = to the end), ``sign`` (-1 if the marker
  moves the other way) (``SwayLayoutFile``).

Example (``tests/fixtures/led_frames/frames.csv``)::

    file,stamp,t_available
    frame_00000.png,0.064697684,0.094112402
    frame_00001.png,0.097761498,0.127800750
    ...
"""


import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Optional, Union

import numpy as np
import pandas as pd

from rtvla.analysis.calibration.sway import TrackLine
from rtvla.models.servo.lag import DEFAULT_SERVO_PERIOD
from rtvla.systems.rigs.led_strip import LedStripLayout, LedStripLayout as _LEDSTRIP

_LED = _LEDSTRIP()

TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
POSITION_UNITS = {"rad": 1.0, "deg": math.pi / 180.0, "mrad": 1e-3}
# How the errors count rows (the module docstring): said in each message that names a row.
ROWS = "0-based data rows, a header not counted"
ROLES = ("time", "commanded", "reported", "reported_stamp")
REQUIRED = ("time", "commanded", "reported")
INDEX_FILE = "frames.csv"
LAYOUT_FILE = "layout.yaml"
IMAGE_SUFFIXES = (".png", ".bmp", ".jpg", ".jpeg", ".tif", ".tiff", ".npy")


@dataclass(frozen=True)
class JointLog:
    """One joint's commanded and reported positions, in s and rad.

    Attributes:
        t_commanded, commanded: when each command was sent, and its value.
        t_reported, reported: each reading's stamp, and its value.
        source: where it was read from.
    """

    t_commanded: np.ndarray
    commanded: np.ndarray
    t_reported: np.ndarray
    reported: np.ndarray
    source: str = ""


@dataclass(frozen=True)
class FrameSet:
    """Frames with their times.

    Attributes:
        images: (N, H, W) or (N, H, W, 3) uint8.
        stamps: (N,) the camera's stamps (s).
        t_available: (N,) arrival times (s), or None.
        index: (N,) frame numbers, or None.
        files: the image files, if read from a folder.
    """

    images: np.ndarray
    stamps: np.ndarray
    t_available: Optional[np.ndarray] = None
    index: Optional[np.ndarray] = None
    files: tuple = ()

    def __len__(self) -> int:
        return int(self.stamps.size)


# ------------------------------------------------------------------ parsing

def parse_mapping(text: Union[str, Mapping, None], what: str) -> dict:
    """``"a=1,b=x"`` -> ``{"a": 1, "b": "x"}`` (integers become ints)."""
    if text is None:
        return {}
    if isinstance(text, Mapping):
        return dict(text)
    out = {}
    for part in filter(None, (p.strip() for p in str(text).split(","))):
        if "=" not in part:
            raise ValueError(f"{what}: expected ROLE=VALUE pairs separated by commas, got {part!r} in {text!r}")
        k, v = (s.strip() for s in part.split("=", 1))
        out[k] = int(v) if v.lstrip("-").isdigit() else v
    return out


def check_file(path: Path, what: str) -> None:
    """A ``ValueError`` unless ``path`` is a file: saying it is a folder, or does not exist."""
    if path.is_dir():
        raise ValueError(f"{what} {str(path)!r} is a folder, not a file")
    if not path.is_file():
        raise ValueError(f"{what} {str(path)!r} does not exist")


def check_folder(path: Path, what: str) -> None:
    """A ``ValueError`` unless ``path`` is a folder: saying it is a file, or does not exist."""
    if path.exists() and not path.is_dir():
        raise ValueError(f"{what} {str(path)!r} is a file, not a folder")
    if not path.is_dir():
        raise ValueError(f"{what} {str(path)!r} does not exist")


def _unit(units: Mapping, key: str, table: dict, default: str) -> float:
    u = units.get(key, default)
    if u not in table:
        raise ValueError(f"joint log: unknown {key} unit {u!r}; use one of {', '.join(table)}")
    return table[u]


def text_separator(path: Path):
    """The column separator of a text log: tab for ``.tsv``; for ``.csv`` a
    comma, unless its first line (not a ``#`` comment, not blank) has no
    comma but a semicolon or a tab (CSV as written where the decimal mark is
    a comma, or tab-separated text saved as .csv); None for ``.txt``
    (pandas sniffs it)."""
    suffix = path.suffix.lower()
    if suffix == ".tsv":
        return "\t"
    if suffix != ".csv":
        return None
    with open(path, encoding="utf-8-sig", errors="replace") as f:
        first = next((line for line in f if line.strip() and not line.lstrip().startswith("#")), "")
    if "," not in first:
        for sep in (";", "\t"):
            if sep in first:
                return sep
    return ","


def _read_table(path: Path, header, what: str = "joint log") -> tuple[pd.DataFrame, bool]:
    suffix = path.suffix.lower()
    if suffix not in (".parquet", ".pq", ".csv", ".tsv", ".txt"):
        raise ValueError(f"{what} {str(path)!r}: unknown format {suffix!r}; use .csv, .tsv, .txt or .parquet")
    # The parser's own message ("Expected 3 fields in line 3, saw 4", "No
    # columns to parse from file", a UTF-8 decode error) does not say which
    # file it means: say it, as for every other problem with the file.
    try:
        if suffix in (".parquet", ".pq"):
            return pd.read_parquet(path), True
        sep = text_separator(path)
        raw = pd.read_csv(path, header=None, sep=sep, engine="python", dtype=str, skip_blank_lines=True,
                          comment="#")
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, ValueError, OSError) as e:
        raise ValueError(f"{what} {str(path)!r}: not a readable table: {' '.join(str(e).split())}") from None
    if raw.empty:
        raise ValueError(f"{what} {str(path)!r}: the file has no rows")
    if header == "auto":
        first = raw.iloc[0].tolist()
        header = any(_not_number(c) for c in first if isinstance(c, str) and c.strip())
    if header:
        first = raw.iloc[0].tolist()
        names = [c.strip() if isinstance(c, str) else "" for c in first]
        cells = [n for n in names if n]
        if header is True and cells and not any(_not_number(n) for n in cells):
            raise ValueError(f"{what} {str(path)!r}: read with a header line (--header yes), but the first line "
                             f"is all numbers, i.e. data, not column names; read it without one (--header no or "
                             f"auto)")
        dup = sorted({n for n in cells if cells.count(n) > 1})
        if dup:
            raise ValueError(f"{what} {str(path)!r}: the header line names several columns alike: "
                             f"{', '.join(map(repr, dup[:5]))}; every column needs its own name")
        df = raw.iloc[1:].reset_index(drop=True)
        df.columns = names
    else:
        df = raw
    if sep == ";":  # where ';' separates the columns, ',' is the decimal mark (1000,5 = 1000.5)
        df = df.apply(lambda col: col.str.replace(",", ".", regex=False))
    return df, bool(header)


def _not_number(s: str) -> bool:
    try:
        float(s)
        return False
    except ValueError:
        return True


def read_joint_log(path, columns: Union[str, Mapping], units: Union[str, Mapping, None] = None,
                   header: Union[bool, str] = "auto") -> JointLog:
    """Read one joint's commanded and reported positions (format in the module docstring).

    Args:
        path: .csv / .tsv / .txt (with or without header) or .parquet.
        columns: role -> column name (or 0-based index); ``"time=t,commanded=cmd,..."`` also works.
        units: ``{"time": "ms", "position": "deg"}`` (default s and rad).
        header: True, False or "auto" (a first row that is not all numbers is a header).
    """
    path = Path(path)
    check_file(path, "joint log")
    cols = parse_mapping(columns, "joint log --columns")
    units = parse_mapping(units, "joint log --units")
    unknown = [k for k in cols if k not in ROLES]
    if unknown:
        raise ValueError(f"joint log: unknown column roles {unknown}; the roles are {', '.join(ROLES)}")
    missing_roles = [r for r in REQUIRED if r not in cols]
    if missing_roles:
        raise ValueError(f"joint log: the column map does not say which column holds {', '.join(missing_roles)} "
                         f"(give e.g. --columns time=t,commanded=cmd,reported=pos)")
    ts, ps = log_units(units, "joint log")
    df, has_header = _read_table(path, header)
    return joint_log_from_table(df, has_header, cols, ts, ps, where=f"joint log {path.name!r}", source=str(path))


def log_units(units: Mapping, what: str) -> tuple[float, float]:
    """(seconds per time unit, radians per position unit) of a parsed ``units`` map."""
    bad_units = [k for k in units if k not in ("time", "position")]
    if bad_units:
        raise ValueError(f"{what}: unknown unit keys {bad_units}; use time=s|ms|us|ns, position=rad|deg|mrad")
    return _unit(units, "time", TIME_UNITS, "s"), _unit(units, "position", POSITION_UNITS, "rad")


def table_column(df: pd.DataFrame, has_header: bool, key, role: str, where: str) -> pd.Series:
    """Column ``key`` (a 0-based index, or a header name) of ``df``, or an
    error naming the column and its role: an index past the last column, a
    name not in the header (or a name where the file has no header)."""
    if isinstance(key, int):
        if not 0 <= key < df.shape[1]:
            raise ValueError(f"{where}: column {key} ({role}) does not exist; the file has {df.shape[1]} "
                             f"columns (0..{df.shape[1] - 1})")
        return df.iloc[:, key]
    if not has_header:
        raise ValueError(f"{where}: has no header line, so columns must be given by 0-based index, "
                         f"not name ({role}={key!r})")
    if key not in df.columns:
        raise ValueError(f"{where}: column {key!r} ({role}) not found; the columns are "
                         f"{', '.join(map(str, df.columns))}")
    if int((df.columns == key).sum()) > 1:
        raise ValueError(f"{where}: column {key!r} ({role}) is ambiguous: {int((df.columns == key).sum())} "
                         f"columns have that name")
    return df[key]


def numeric_column(df: pd.DataFrame, has_header: bool, key, role: str, where: str) -> np.ndarray:
    """Column ``key`` (a 0-based index, or a header name) of ``df`` as floats:
    an empty cell is nan (a dropped sample); anything else that is not a
    number is an error naming the column, its role and the row (``table_column``)."""
    s = table_column(df, has_header, key, role, where)
    v = pd.to_numeric(s.map(lambda x: x.strip() if isinstance(x, str) else x).replace("", np.nan),
                      errors="coerce")
    bad = v.isna() & ~s.map(lambda x: x is None or (isinstance(x, float) and math.isnan(x))
                             or (isinstance(x, str) and not x.strip()))
    if bad.any():
        i = int(np.flatnonzero(bad.to_numpy())[0])
        raise ValueError(f"{where}: column {key!r} ({role}) has a value that is not a number at row {i}: "
                         f"{s.iloc[i]!r} ({int(bad.sum())} such rows; {ROWS})")
    return v.to_numpy(dtype=float)


def joint_log_from_table(df: pd.DataFrame, has_header: bool, cols: Mapping, ts: float, ps: float,
                         where: str, source: str = "") -> JointLog:
    """The ``JointLog`` of one joint from a table already read (``read_joint_log``
    without the file): ``cols`` role -> column, ``ts``/``ps`` the unit scales."""

    def column(role):
        return numeric_column(df, has_header, cols[role], role, where)

    t = column("time")
    if np.isnan(t).any():
        i = int(np.flatnonzero(np.isnan(t))[0])
        raise ValueError(f"{where}: column {cols['time']!r} (time) is empty at row {i} "
                         f"({int(np.isnan(t).sum())} such rows; {ROWS})")
    t = t * ts
    stamp = column("reported_stamp") * ts if "reported_stamp" in cols else t
    cmd, rep = column("commanded") * ps, column("reported") * ps

    def signal(tt, x, role, trole):
        return increasing_samples(tt, x, where, role, trole, f"column {cols[role]!r} ({role})", ts)

    tc, c = signal(t, cmd, "commanded", f"column {cols['time']!r} (time)")
    tr, r = signal(stamp, rep, "reported",
                   f"column {cols.get('reported_stamp', cols['time'])!r} "
                   f"({'reported_stamp' if 'reported_stamp' in cols else 'time'})")
    return JointLog(tc, c, tr, r, source)


def increasing_samples(tt: np.ndarray, x: np.ndarray, where: str, what: str, time_label: str,
                       column_label: str, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """The samples of ``x`` with a value and a time (dropped ones are nan),
    checked: times strictly increasing (an error names the two rows, times
    in the file's unit ``ts``) and at least 3 samples."""
    ok = ~np.isnan(x) & ~np.isnan(tt)
    tt, x = tt[ok], x[ok]
    rows = np.flatnonzero(ok)
    d = np.diff(tt)
    if np.any(d <= 0):
        j = int(np.flatnonzero(d <= 0)[0]) + 1
        raise ValueError(f"{where}: {time_label} does not increase for {what}: row {rows[j]} "
                         f"({float(tt[j] / ts)!r}) follows row {rows[j - 1]} ({float(tt[j - 1] / ts)!r}) "
                         f"({ROWS})")
    if tt.size < 3:
        raise ValueError(f"{where}: {column_label} has only {tt.size} samples")
    return tt, x


def write_joint_log(path, log: JointLog, time_unit: str = "s", position_unit: str = "rad",
                    header: bool = True, names=("time", "commanded", "reported"), decimals: int = 6) -> None:
    """Write a ``JointLog`` as CSV (or parquet by suffix): one row per time at
    which either signal has a sample, empty cells where it has none."""
    ts, ps = TIME_UNITS[time_unit], POSITION_UNITS[position_unit]
    a = pd.DataFrame({names[0]: log.t_commanded / ts, names[1]: log.commanded / ps})
    b = pd.DataFrame({names[0]: log.t_reported / ts, names[2]: log.reported / ps})
    df = pd.merge(a, b, on=names[0], how="outer").sort_values(names[0]).reset_index(drop=True)
    path = Path(path)
    if path.suffix.lower() in (".parquet", ".pq"):
        df.to_parquet(path, index=False)
    else:
        df.to_csv(path, index=False, header=header, float_format=f"%.{decimals}f")


# ------------------------------------------------------------------- frames

def _read_image(path: Path) -> np.ndarray:
    try:
        if path.suffix.lower() == ".npy":
            a = np.load(path)
        else:
            from PIL import Image

            with Image.open(path) as im:
                a = np.asarray(im)
    except Exception as e:  # PIL's UnidentifiedImageError, numpy's ValueError/UnpicklingError, OSError
        detail = " ".join(str(e).split())
        detail = type(e).__name__ if not detail or str(path) in detail else f"{type(e).__name__}: {detail}"
        raise ValueError(f"frames: {str(path)!r} is not a readable image ({detail})") from None
    if a.ndim not in (2, 3) or a.size == 0:
        raise ValueError(f"frames: {str(path)!r} is not an image: its array has shape {a.shape}")
    if a.ndim == 3 and a.shape[2] == 4:
        a = a[..., :3]
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    if a.dtype != np.uint8:
        if a.dtype.kind == "f" and a.size and np.nanmax(a) <= 1.0:
            a = a * 255.0
        a = np.clip(np.round(a), 0, 255).astype(np.uint8)
    return a


def read_frames(folder, stamp_unit: str = "s") -> FrameSet:
    """Read a folder of frames and its ``frames.csv`` (format in the module docstring)."""
    folder = Path(folder)
    check_folder(folder, "frames folder")
    index = folder / INDEX_FILE
    if not index.is_file():
        raise ValueError(f"frames folder {str(folder)!r} has no {INDEX_FILE} (columns: file, stamp[, t_available])")
    if stamp_unit not in TIME_UNITS:
        raise ValueError(f"frames: unknown stamp unit {stamp_unit!r}; use one of {', '.join(TIME_UNITS)}")
    try:
        df = pd.read_csv(index)
    except pd.errors.EmptyDataError:
        raise ValueError(f"{index}: the file is empty (need a header line file,stamp[,t_available] and one row "
                         f"per frame)") from None
    except (pd.errors.ParserError, UnicodeDecodeError) as e:
        raise ValueError(f"{index}: not a readable CSV ({' '.join(str(e).split())})") from None
    df.columns = [str(c).strip() for c in df.columns]
    for c in ("file", "stamp"):
        if c not in df.columns:
            raise ValueError(f"{index}: column {c!r} not found; the columns are {', '.join(df.columns)} "
                             f"(need file, stamp[, t_available])")
    if df.empty:
        raise ValueError(f"{index}: no frames listed")
    scale = TIME_UNITS[stamp_unit]
    times = {}
    for c in ("stamp", "t_available"):
        if c in df.columns:
            v = pd.to_numeric(df[c], errors="coerce")
            if v.isna().any():
                i = int(np.flatnonzero(v.isna().to_numpy())[0])
                raise ValueError(f"{index}: column {c!r} is empty or not a number at row {i}: {df[c].iloc[i]!r}")
            times[c] = v.to_numpy(dtype=float) * scale
    d = np.diff(times["stamp"])
    if np.any(d <= 0):
        j = int(np.flatnonzero(d <= 0)[0]) + 1
        raise ValueError(f"{index}: stamps do not increase: row {j} ({float(df['stamp'].iloc[j])!r}, file "
                         f"{df['file'].iloc[j]!r}) follows row {j - 1} ({float(df['stamp'].iloc[j - 1])!r})")
    files = [str(f).strip() for f in df["file"]]
    missing = [f for f in files if not (folder / f).is_file()]
    if missing:
        raise ValueError(f"{index}: {len(missing)} listed image files do not exist, e.g. {missing[:3]}")
    images = [_read_image(folder / f) for f in files]
    shape = images[0].shape
    for f, im in zip(files, images):
        if im.shape != shape:
            raise ValueError(f"frames: {f!r} is {im.shape}, the first frame {files[0]!r} is {shape}: all frames "
                             f"must have one size")
    return FrameSet(np.stack(images), times["stamp"], times.get("t_available"), None, tuple(files))


def write_frames(folder, frames: FrameSet, layout=None, fmt: str = "png") -> Path:
    """Write ``frames`` as a folder of images + ``frames.csv`` (+ ``layout.yaml``)."""
    from PIL import Image

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    names = []
    for i, im in enumerate(np.asarray(frames.images, dtype=np.uint8)):
        name = f"frame_{i:05d}.{fmt}"
        if fmt == "npy":
            np.save(folder / name, im)
        else:
            Image.fromarray(im).save(folder / name)
        names.append(name)
    df = pd.DataFrame({"file": names, "stamp": frames.stamps})
    if frames.t_available is not None:
        df["t_available"] = frames.t_available
    df.to_csv(folder / INDEX_FILE, index=False, float_format="%.9f")
    if layout is not None:
        save_layout(folder / LAYOUT_FILE, layout)
    return folder


# ------------------------------------------------------------------ layouts

@dataclass
class LedLayoutFile:
    """``layout.yaml`` of an LED recording: the strip (``LedStripLayout``
    fields) and, for a real recording, each LED's pixel box
    ``[row0, row1, col0, col1]`` (half-open), left to right."""

    # The strip's fields with LedStripLayout's own defaults (one source of
    # truth); this copy exists because yaml_load_typed needs a plain
    # dataclass it can fill, plus the file-only fields kind and boxes.
    kind: str = "led"
    n_bits: int = _LED.n_bits
    bit_period: float = _LED.bit_period
    vernier: int = _LED.vernier
    vernier_period: float = _LED.vernier_period
    led_px: int = _LED.led_px
    gap_px: int = _LED.gap_px
    on_level: float = _LED.on_level
    off_level: float = _LED.off_level
    exposure_time: float = _LED.exposure_time
    boxes: list[list[int]] = dataclasses.field(default_factory=list)


@dataclass
class SwayTrackFile:
    row: int = 0
    channel: int = -1
    col0: int = 0
    col1: int = 0
    sign: float = 1.0


@dataclass
class SwayLayoutFile:
    """``layout.yaml`` of a sway recording: each track's line of pixels, and
    the sway (frequency Hz, servo period s, the time bar's phase rad)."""

    kind: str = "sway"
    frequency: float = 0.5
    servo_period: float = DEFAULT_SERVO_PERIOD
    time_phase: float = 0.0
    time: SwayTrackFile = dataclasses.field(default_factory=SwayTrackFile)
    command: SwayTrackFile = dataclasses.field(default_factory=SwayTrackFile)
    reported: SwayTrackFile = dataclasses.field(default_factory=SwayTrackFile)
    tip: SwayTrackFile = dataclasses.field(default_factory=SwayTrackFile)


def save_layout(path, layout) -> None:
    from pydrake.common.yaml import yaml_dump_typed

    Path(path).write_text(yaml_dump_typed(layout))


def load_layout(path):
    """Read a ``layout.yaml``: an ``LedLayoutFile`` or a ``SwayLayoutFile`` (by its ``kind``)."""
    from pydrake.common.yaml import yaml_load, yaml_load_typed

    path = Path(path)
    check_file(path, "layout file")
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise ValueError(f"layout file {str(path)!r} is not a text (YAML) file") from None
    # (pydrake's yaml_load takes data="" for "no data given" and fails with a TypeError)
    if not text.strip():
        raise ValueError(f"layout file {str(path)!r} is empty (expected 'kind: led' or 'kind: sway' and its fields)")
    try:
        data = yaml_load(data=text)
    except Exception as e:  # the YAML parser's message says where
        raise ValueError(f"layout file {str(path)!r}: not valid YAML ({' '.join(str(e).split())})") from None
    if data is None:
        raise ValueError(f"layout file {str(path)!r} is empty (expected 'kind: led' or 'kind: sway' and its fields)")
    kind = data.get("kind") if isinstance(data, dict) else None
    schema = {"led": LedLayoutFile, "sway": SwayLayoutFile}.get(kind)
    if schema is None:
        raise ValueError(f"layout file {str(path)!r}: 'kind' must be 'led' or 'sway', got {kind!r}")
    try:
        return yaml_load_typed(schema=schema, data=text)
    except Exception as e:  # the YAML loader names the field
        raise ValueError(f"layout file {str(path)!r}: {e}") from None


def led_layout_file(layout, boxes=None) -> LedLayoutFile:
    fields = {f.name: getattr(layout, f.name) for f in dataclasses.fields(layout)}
    return LedLayoutFile(boxes=[list(map(int, b)) for b in boxes] if boxes else [], **fields)


def led_layout_from_file(f: LedLayoutFile):
    """(``LedStripLayout``, boxes or None) from a layout file."""

    names = [x.name for x in dataclasses.fields(LedStripLayout)]
    layout = LedStripLayout(**{k: getattr(f, k) for k in names})
    return layout, (f.boxes or None)


def sway_layout_file(tracks: Mapping, frequency: float, servo_period: float, time_phase: float = 0.0):
    kw = {name: SwayTrackFile(int(t.row), int(t.channel), int(t.col0), int(t.col1), float(t.sign))
          for name, t in tracks.items()}
    return SwayLayoutFile(frequency=frequency, servo_period=servo_period, time_phase=time_phase, **kw)


def sway_tracks_from_file(f: SwayLayoutFile) -> dict:
    return {name: TrackLine(t.row, t.channel, t.col0, t.col1, t.sign)
            for name, t in ((n, getattr(f, n)) for n in ("time", "command", "reported", "tip"))}

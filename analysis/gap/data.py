"""Measured arm logs for the gap workflow: several joints, read from one
table with the checks of ``rtvla.analysis.calibration.readers.read_joint_log``
(``joint_log_from_table`` per joint).

Format
------
A CSV (``.csv``/``.tsv``/``.txt``, header optional, ``#`` comments) or parquet
file, one row per logged sample, sampling irregular allowed (e.g. ~5 ms with
jitter), empty cells = no sample of that signal in that row (dropped samples).
Columns (roles):

- ``time``: the host's clock when the row was logged;
- ``commanded``: the position command of each joint sent at ``time`` (n columns);
- ``reported``: each joint's reported position (n columns), stamped ``time``
  unless ``reported_stamp`` names a column holding the readings' own stamp;
- optional, camera frames: ``camera_stamp`` (1 column), the frame's own stamp
  as the camera claims it (the scenario's model: exposed at ``stamp -
  delays.t_camera``), and ``camera`` (n columns), each joint's position as
  measured in that frame (e.g. from markers on the links), in the rows where
  a frame arrived and empty elsewhere. They let the workflow check the
  camera's timing (the ``camera_offset`` effect).

Column map (``--columns``): ``ROLE=COLUMN`` pairs separated by commas, a
role with several joints lists its columns separated by ``;`` or as an
inclusive index range ``A..B``::

    time=t,commanded=cmd0;cmd1;cmd2,reported=pos0;pos1;pos2
    time=0,commanded=1..6,reported=7..12

Without a column map, the **documented column order** is used: ``time``,
then the n commanded positions, then the n reported positions (2n + 1
columns, header or not), optionally followed by ``camera_stamp`` and the n
camera positions (3n + 2 columns); n is the scenario's joint count when
known, else (columns - 1) / 2 if that is whole. Units (``--units``):
``time=s|ms|us|ns,position=rad|deg|mrad`` (default s, rad; the camera's
stamps and positions take the same units). Torques may be present in the
file (give a column map); this version does not use them.

Errors (``ValueError``, naming the problem): a file that does not exist or
is not a table, a column that is missing, different numbers of commanded and
reported columns or a joint count other than the scenario's, a cell that is
not a number (``nan`` included), time that does not increase.

Range (``check_joint_range``, run by ``rtvla gap`` against the model's
arm): a position beyond ``NOT_AN_ANGLE`` rad (two turns) is an error -- it is
not a joint angle in rad, most often a log in degrees read without
``--units position=deg``; a position outside the arm's joint limits by more
than ``LIMIT_MARGIN`` is a warning (the report lists it): the lag model does
not care, but the gravity term is evaluated where the model's arm cannot go.

Examples: ``tests/fixtures/gap_example.csv`` (header, s and rad, 6 joints),
``tests/fixtures/gap_camera_example.csv`` (the same with camera frames at 30
fps, documented order, no header)::

    1.004337,0.000000,...,-0.000300,,,,,,,
    1.034291,0.000000,...,-0.000200,1.0894123,0.0002,-0.5011,1.2003,...
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Optional, Union

import numpy as np

from rtvla.analysis.calibration.readers import (ROWS, _read_table, check_file, increasing_samples, joint_log_from_table,
                                                log_units, numeric_column, parse_mapping, table_column,
                                                text_separator)


@dataclass
class ArmLog:
    """Commands and readings of n joints (s, rad), one array per joint."""

    t_commanded: list
    commanded: list
    t_reported: list
    reported: list
    source: str = ""
    t_camera: Optional[list] = None  # per joint: the stamps of the frames that measured it
    camera: Optional[list] = None  # per joint: its position measured in those frames

    @property
    def num_joints(self) -> int:
        return len(self.commanded)


def _columns_list(v) -> list:
    if isinstance(v, (list, tuple)):
        return list(v)
    if isinstance(v, int):
        return [v]
    s = str(v).strip()
    if ".." in s:
        a, b = s.split("..", 1)
        if not (a.strip().isdigit() and b.strip().isdigit()):
            raise ValueError(f"gap log --columns: a range must be A..B with 0-based indices, got {s!r}")
        return list(range(int(a), int(b) + 1))
    return [int(p) if p.strip().isdigit() else p.strip() for p in s.split(";") if p.strip()]


def parse_columns(text) -> dict:
    """The column map (module docstring) as role -> list of columns."""
    if isinstance(text, Mapping):
        raw = dict(text)
    else:
        raw = {}
        for part in filter(None, (p.strip() for p in str(text).split(","))):
            if "=" not in part:
                raise ValueError(f"gap log --columns: expected ROLE=COLUMNS pairs separated by commas, got {part!r}")
            k, v = (s.strip() for s in part.split("=", 1))
            raw[k] = v
    return {k: _columns_list(v) for k, v in raw.items()}


def read_arm_log(path, columns: Union[str, Mapping, None] = None, units: Union[str, Mapping, None] = None,
                 header: Union[bool, str] = "auto", num_joints: Optional[int] = None) -> ArmLog:
    """Read a multi-joint log (format in the module docstring).

    Args:
        path: the file; columns: the column map, or None for the documented order;
        units: e.g. ``"time=ms,position=deg"``; header: True, False or "auto";
        num_joints: if given, the log must have this many joints.
    """
    path = Path(path)
    check_file(path, "gap log")
    cells = _text_cells(path)
    df, has_header = _read_table(path, header, what="gap log")  # read once: every joint's columns come from it
    if cells is not None:
        _reject_nan_cells(cells, has_header, path)
    if columns is None or (isinstance(columns, str) and not columns.strip()):
        cols = _documented_columns(df, has_header, num_joints, path)
    else:
        cols = parse_columns(columns)
    for role in ("time", "commanded", "reported"):
        if role not in cols or not cols[role]:
            raise ValueError(f"gap log: the column map does not say which column(s) hold {role} "
                             f"(e.g. --columns time=t,commanded=cmd0;cmd1,reported=pos0;pos1)")
    unknown = [k for k in cols if k not in ROLES]
    if unknown:
        raise ValueError(f"gap log: unknown column roles {unknown}; the roles are {', '.join(ROLES)}")
    for role, keys in cols.items():  # every column named exists, before the counts are compared
        for j, key in enumerate(keys):
            table_column(df, has_header, key, f"{role} joint {j}" if role in ("commanded", "reported", "camera")
                         else role, f"gap log {path.name!r}")
    if len(cols["time"]) != 1 or len(cols.get("reported_stamp", [0])) != 1 or len(cols.get("camera_stamp", [0])) != 1:
        raise ValueError("gap log: time, reported_stamp and camera_stamp are one column each")
    if ("camera" in cols) != ("camera_stamp" in cols):
        raise ValueError("gap log: camera frames need both camera_stamp (the frames' stamps) and camera (n columns)")
    if "camera" in cols and len(cols["camera"]) != len(cols["commanded"]):
        raise ValueError(f"gap log {path.name!r}: mismatched joint count: {len(cols['commanded'])} commanded columns "
                         f"but {len(cols['camera'])} camera")
    nc, nr = len(cols["commanded"]), len(cols["reported"])
    if nc != nr:
        raise ValueError(f"gap log {path.name!r}: mismatched joint count: {nc} commanded columns but {nr} reported")
    if num_joints is not None and nc != num_joints:
        raise ValueError(f"gap log {path.name!r}: mismatched joint count: the log has {nc} joints, the scenario's "
                         f"arm has {num_joints}")
    ts, ps = log_units(parse_mapping(units, "gap log --units"), "gap log")
    tc, c, tr, r = [], [], [], []
    for j in range(nc):
        m = {"time": cols["time"][0], "commanded": cols["commanded"][j], "reported": cols["reported"][j]}
        if "reported_stamp" in cols:
            m["reported_stamp"] = cols["reported_stamp"][0]
        try:
            log = joint_log_from_table(df, has_header, m, ts, ps, where=f"joint log {path.name!r}", source=str(path))
        except ValueError as e:
            raise ValueError(f"joint {j}: {e}") from None
        tc.append(log.t_commanded)
        c.append(log.commanded)
        tr.append(log.t_reported)
        r.append(log.reported)
    out = ArmLog(tc, c, tr, r, str(path))
    if "camera" in cols:
        out.t_camera, out.camera = _read_camera(df, has_header, cols, ts, ps, f"gap log {path.name!r}")
    return out


def _documented_columns(df, has_header: bool, num_joints: Optional[int], path: Path) -> dict:
    """The column map of a log in the documented order (no ``--columns``)."""
    ncol = df.shape[1]
    if num_joints is not None and ncol in (2 * num_joints + 1, 3 * num_joints + 2):
        n = num_joints
    elif num_joints is None and ncol >= 3 and (ncol - 1) % 2 == 0:
        n = (ncol - 1) // 2
    elif num_joints is None and ncol >= 5 and (ncol - 2) % 3 == 0:
        n = (ncol - 2) // 3
    else:
        want = (f"{2 * num_joints + 1} or {3 * num_joints + 2} for the scenario's {num_joints} joints"
                if num_joints is not None else "2n + 1 or 3n + 2")
        raise ValueError(f"gap log {path.name!r}: mismatched joint count or missing columns: without --columns "
                         f"the documented order is time, n commanded, n reported [, camera_stamp, n camera] "
                         f"(2n + 1 columns, or 3n + 2 with camera frames), i.e. {want}, but the file has "
                         f"{ncol} columns")
    cols = {"time": [0], "commanded": list(range(1, 1 + n)), "reported": list(range(1 + n, 1 + 2 * n))}
    if ncol == 3 * n + 2:
        cols["camera_stamp"] = [1 + 2 * n]
        cols["camera"] = list(range(2 + 2 * n, 2 + 3 * n))
    if has_header:
        names = [str(c) for c in df.columns]
        cols = {k: [names[i] if names[i] else i for i in v] for k, v in cols.items()}  # a blank name: its index
    return cols


ROLES = ("time", "commanded", "reported", "reported_stamp", "camera_stamp", "camera")


def _read_camera(df, has_header: bool, cols: dict, ts: float, ps: float, where: str) -> tuple:
    """The camera frames: per joint, the stamps of the rows with a frame and a
    value for that joint, and the values (same checks as read_joint_log)."""

    def column(key, role):
        return numeric_column(df, has_header, key, role, where)

    stamp = column(cols["camera_stamp"][0], "camera_stamp") * ts
    t_cam, cam = [], []
    for j, key in enumerate(cols["camera"]):
        x = column(key, f"camera joint {j}") * ps
        if np.any(~np.isnan(x) & np.isnan(stamp)):
            i = int(np.flatnonzero(~np.isnan(x) & np.isnan(stamp))[0])
            raise ValueError(f"{where}: column {key!r} (camera joint {j}) has a value at row {i} but the row has no "
                             f"camera_stamp ({ROWS})")
        t, x = increasing_samples(stamp, x, where, f"camera joint {j}", "camera_stamp",
                                  f"column {key!r} (camera joint {j})", ts)
        t_cam.append(t)
        cam.append(x)
    return t_cam, cam


_NAN_TOKENS = {"nan", "-nan", "inf", "-inf", "+inf", "na", "n/a", "null", "none"}


def _text_cells(path: Path):
    """A text log's cells as written (no NaN conversion), rows as
    ``_read_table`` reads them (the header, if any, first); None for parquet."""
    import pandas as pd

    suffix = path.suffix.lower()
    if suffix not in (".csv", ".tsv", ".txt"):
        return None
    sep = text_separator(path)
    try:
        return pd.read_csv(path, header=None, sep=sep, engine="python", dtype=str, keep_default_na=False,
                           comment="#", skip_blank_lines=True)
    except Exception as e:  # not a table at all
        raise ValueError(f"gap log {path.name!r}: not a readable table: {' '.join(str(e).split())}") from None


def _reject_nan_cells(raw, has_header: bool, path: Path) -> None:
    """An empty cell is a dropped sample; a cell saying NaN (or inf, null) is
    an error (``read_joint_log`` alone would take it for an empty cell). The
    row is counted as the reader counts it (``ROWS``)."""
    data = raw.iloc[1:] if has_header else raw
    bad = data.apply(lambda col: col.str.strip().str.lower().isin(_NAN_TOKENS)).to_numpy()
    if bad.any():
        i, c = map(int, np.argwhere(bad)[0])
        raise ValueError(f"gap log {path.name!r}: a NaN/inf cell ({data.iat[i, c]!r}) at row {i}, column {c} "
                         f"({ROWS}); leave the cell empty for a dropped sample ({int(bad.sum())} such cells)")


def write_arm_log(path, log: ArmLog, decimals: int = 7, header: bool = True) -> None:
    """Write an ``ArmLog`` as CSV in the documented order (time, commanded[i],
    reported[i] [, camera_stamp, camera[i]]); empty cells where a signal has no
    sample in a row."""
    import pandas as pd

    n = log.num_joints
    frames = []
    for j in range(n):
        frames.append(pd.DataFrame({"time": log.t_commanded[j], f"commanded[{j}]": log.commanded[j]}).set_index("time"))
        frames.append(pd.DataFrame({"time": log.t_reported[j], f"reported[{j}]": log.reported[j]}).set_index("time"))
    df = pd.concat(frames, axis=1).sort_index()
    df = df[[f"commanded[{j}]" for j in range(n)] + [f"reported[{j}]" for j in range(n)]]
    df.index.name = "time"
    df = df.reset_index()
    if log.camera is not None:
        # A frame's row: the first logged row at or after its stamp (the host logs it when it arrives).
        stamps = np.unique(np.concatenate(log.t_camera))
        rows = np.searchsorted(df["time"].to_numpy(), stamps - 1e-12)
        if np.any(rows >= len(df)) or np.any(np.diff(rows) == 0):
            raise ValueError("write_arm_log: camera frames must fall in distinct rows of the log")
        df["camera_stamp"] = np.nan
        df.loc[rows, "camera_stamp"] = stamps
        for j in range(n):
            df[f"camera[{j}]"] = np.nan
            k = np.searchsorted(stamps, log.t_camera[j])
            df.loc[rows[k], f"camera[{j}]"] = log.camera[j]
    df.to_csv(path, index=False, header=header, float_format=f"%.{decimals}f")


# Beyond this |position| (rad, two turns) a value is not a joint angle in rad.
NOT_AN_ANGLE = 4 * np.pi
# Outside the joint limits by more than this (rad) is a warning.
LIMIT_MARGIN = 0.1


def check_joint_range(log: ArmLog, lower, upper, where: str = "gap log") -> list:
    """The positions of ``log`` (commanded, reported, camera) against the
    joint limits ``lower`` / ``upper`` (rad, per joint): a ``ValueError`` for a
    value beyond ``NOT_AN_ANGLE``, naming the signal, joint, value and time;
    returns the warnings (text) for values outside the limits by more than
    ``LIMIT_MARGIN``."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    signals = [("commanded", log.t_commanded, log.commanded), ("reported", log.t_reported, log.reported)]
    if log.camera is not None:
        signals.append(("camera", log.t_camera, log.camera))
    warnings = []
    for role, times, values in signals:
        for j, (t, x) in enumerate(zip(times, values)):
            x = np.asarray(x, dtype=float)
            if x.size == 0:
                continue
            i = int(np.argmax(np.abs(x)))
            if abs(x[i]) > NOT_AN_ANGLE:
                raise ValueError(f"{where}: {role} joint {j} reaches {float(x[i]):.6g} rad at t = {float(t[i]):.6g} s; "
                                 f"beyond {NOT_AN_ANGLE:.3g} rad (two turns) it is not a joint angle in rad: are the "
                                 f"position units right? (--units position=deg|mrad; the default is rad)")
            lo, hi = float(x.min()), float(x.max())
            if lo < lower[j] - LIMIT_MARGIN or hi > upper[j] + LIMIT_MARGIN:
                warnings.append(f"{role} joint {j} spans [{lo:.3f}, {hi:.3f}] rad, outside the model arm's limits "
                                f"[{lower[j]:.3f}, {upper[j]:.3f}] rad by more than {LIMIT_MARGIN:g} rad: another "
                                f"arm, a joint offset, or wrong units? (the gravity term is evaluated there)")
    return warnings

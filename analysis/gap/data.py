"""Measured arm logs for the gap workflow: several joints, read with
``rtvla.analysis.calibration.readers.read_joint_log`` (one call per joint).

Format
------
A CSV (``.csv``/``.tsv``/``.txt``, header optional, ``#`` comments) or parquet
file, one row per logged sample, sampling irregular allowed (e.g. ~5 ms with
jitter), empty cells = no sample of that signal in that row (dropped samples).
Columns (roles):

- ``time``: the host's clock when the row was logged;
- ``commanded``: the position command of each joint sent at ``time`` (n columns);
- ``reported``: each joint's reported position (n columns), stamped ``time``
  unless ``reported_stamp`` names a column holding the readings' own stamp.

Column map (``--columns``): ``ROLE=COLUMN`` pairs separated by commas, a
role with several joints lists its columns separated by ``;`` or as an
inclusive index range ``A..B``::

    time=t,commanded=cmd0;cmd1;cmd2,reported=pos0;pos1;pos2
    time=0,commanded=1..6,reported=7..12

Without a column map, the **documented column order** is used: ``time``,
then the n commanded positions, then the n reported positions (2n + 1
columns, header or not; n = (columns - 1) / 2). Units (``--units``):
``time=s|ms|us|ns,position=rad|deg|mrad`` (default s, rad). Torques and camera
stamps may be present in the file; this version does not use them.

Errors (``ValueError``, naming the problem): a file that does not exist or
is not a table, a column that is missing, different numbers of commanded and
reported columns or a joint count other than the scenario's, a cell that is
not a number (``nan`` included), time that does not increase.

Example: ``tests/fixtures/gap_example.csv`` (header, s and rad, 6 joints).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Optional, Union

import numpy as np

from rtvla.analysis.calibration.readers import _read_table, parse_mapping, read_joint_log


@dataclass
class ArmLog:
    """Commands and readings of n joints (s, rad), one array per joint."""

    t_commanded: list
    commanded: list
    t_reported: list
    reported: list
    source: str = ""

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
    if not path.is_file():
        raise ValueError(f"gap log {str(path)!r} does not exist")
    _reject_nan_cells(path)
    if columns is None or (isinstance(columns, str) and not columns.strip()):
        df, has_header = _read_table(path, header)
        ncol = df.shape[1]
        if ncol < 3 or (ncol - 1) % 2:
            raise ValueError(f"gap log {path.name!r}: without --columns the documented order is time, n commanded, "
                             f"n reported (2n + 1 columns), but the file has {ncol} columns")
        n = (ncol - 1) // 2
        cols = {"time": [0], "commanded": list(range(1, 1 + n)), "reported": list(range(1 + n, 1 + 2 * n))}
        if has_header:
            names = [str(c) for c in df.columns]
            cols = {k: [names[i] for i in v] for k, v in cols.items()}
    else:
        cols = parse_columns(columns)
    for role in ("time", "commanded", "reported"):
        if role not in cols or not cols[role]:
            raise ValueError(f"gap log: the column map does not say which column(s) hold {role} "
                             f"(e.g. --columns time=t,commanded=cmd0;cmd1,reported=pos0;pos1)")
    unknown = [k for k in cols if k not in ("time", "commanded", "reported", "reported_stamp")]
    if unknown:
        raise ValueError(f"gap log: unknown column roles {unknown}; the roles are time, commanded, reported, "
                         f"reported_stamp")
    if len(cols["time"]) != 1 or len(cols.get("reported_stamp", [0])) != 1:
        raise ValueError("gap log: time and reported_stamp are one column each")
    nc, nr = len(cols["commanded"]), len(cols["reported"])
    if nc != nr:
        raise ValueError(f"gap log {path.name!r}: mismatched joint count: {nc} commanded columns but {nr} reported")
    if num_joints is not None and nc != num_joints:
        raise ValueError(f"gap log {path.name!r}: mismatched joint count: the log has {nc} joints, the scenario's "
                         f"arm has {num_joints}")
    tc, c, tr, r = [], [], [], []
    for j in range(nc):
        m = {"time": cols["time"][0], "commanded": cols["commanded"][j], "reported": cols["reported"][j]}
        if "reported_stamp" in cols:
            m["reported_stamp"] = cols["reported_stamp"][0]
        try:
            log = read_joint_log(path, m, parse_mapping(units, "gap log --units"), header=header)
        except ValueError as e:
            raise ValueError(f"joint {j}: {e}") from None
        tc.append(log.t_commanded)
        c.append(log.commanded)
        tr.append(log.t_reported)
        r.append(log.reported)
    return ArmLog(tc, c, tr, r, str(path))


_NAN_TOKENS = {"nan", "-nan", "inf", "-inf", "+inf", "na", "n/a", "null", "none"}


def _reject_nan_cells(path: Path) -> None:
    """An empty cell is a dropped sample; a cell saying NaN (or inf, null) is
    an error (``read_joint_log`` alone would take it for an empty cell)."""
    import pandas as pd

    suffix = path.suffix.lower()
    if suffix not in (".csv", ".tsv", ".txt"):
        return
    sep = {".tsv": "\t", ".csv": ","}.get(suffix)
    try:
        raw = pd.read_csv(path, header=None, sep=sep, engine="python", dtype=str, keep_default_na=False,
                          comment="#", skip_blank_lines=True)
    except Exception as e:  # not a table at all
        raise ValueError(f"gap log {path.name!r}: not a readable table: {e}") from None
    bad = raw.apply(lambda col: col.str.strip().str.lower().isin(_NAN_TOKENS))
    if bad.to_numpy().any():
        i, c = map(int, np.argwhere(bad.to_numpy())[0])
        raise ValueError(f"gap log {path.name!r}: a NaN/inf cell ({raw.iat[i, c]!r}) at row {i} (file rows, "
                         f"header counted), column {c}; leave the cell empty for a dropped sample "
                         f"({int(bad.to_numpy().sum())} such cells)")


def write_arm_log(path, log: ArmLog, decimals: int = 7, header: bool = True) -> None:
    """Write an ``ArmLog`` as CSV in the documented order (time, commanded[i],
    reported[i]); empty cells where a signal has no sample in a row."""
    import pandas as pd

    n = log.num_joints
    frames = []
    for j in range(n):
        frames.append(pd.DataFrame({"time": log.t_commanded[j], f"commanded[{j}]": log.commanded[j]}).set_index("time"))
        frames.append(pd.DataFrame({"time": log.t_reported[j], f"reported[{j}]": log.reported[j]}).set_index("time"))
    df = pd.concat(frames, axis=1).sort_index()
    df = df[[f"commanded[{j}]" for j in range(n)] + [f"reported[{j}]" for j in range(n)]]
    df.index.name = "time"
    df.reset_index().to_csv(path, index=False, header=header, float_format=f"%.{decimals}f")

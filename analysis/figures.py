"""The rollout figures from an episode table (``rtvla figures TABLE --out DIR``).

``write_figures(table, out)`` writes, into ``out``:

- ``failure_distribution_<task>.png`` for each task in the table
  (``rtvla.analysis.failure_figure``): where the failures happen at 1x, 2x, 3x;
- ``cycle_times.png`` (``rtvla.analysis.cycle_time_figure``): demonstration
  vs VLA at 1x vs VLA sped up vs human;
- ``cycle_times.csv``: the numbers behind the bars.

Both figures compare speeds under one condition, so the table is first cut
to one value of every other axis (``reference_slice``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from rtvla.analysis.cycle_time_figure import cycle_time_data, plot_cycle_times
from rtvla.analysis.failure_figure import plot_failure_distribution
from rtvla.analysis.rollout import RolloutError, parse_value

# The condition a figure shows when the table holds several: the paper's
# method (RTC splice) at the paper's delays.
PREFERRED = {"mode": "rtc", "delay_scale": 1.0}


def _axis_columns(table: pd.DataFrame) -> list:
    return [c for c in ("mode", "plant", "delay_scale") if c in table.columns] + \
        [c for c in table.columns if "." in c]


def parse_where(items) -> dict:
    """``["mode=rtc", "delay_scale=1"]`` -> ``{"mode": "rtc", "delay_scale": 1.0}``."""
    out = {}
    for item in items or ():
        if "=" not in item:
            raise RolloutError(f"--where {item!r} must be COLUMN=VALUE")
        k, _, v = item.partition("=")
        k, v = k.strip(), v.strip()
        if k in ("speed", "delay_scale"):
            out[k] = float(v)
        elif "." in k:
            out[k] = parse_value(k, v)
        else:
            out[k] = v
    return out


def reference_slice(table: pd.DataFrame, where: dict | None = None) -> tuple:
    """``(rows, chosen)``: the rows of ``table`` with one value of every axis
    other than task and speed, and ``{column: value}`` of that choice.

    ``where`` fixes columns explicitly; an axis still holding several values
    takes ``PREFERRED``'s value if present, else it is an error naming it."""
    rows = table
    chosen = {}
    for col, value in (where or {}).items():
        if col not in rows.columns:
            raise RolloutError(f"--where {col}: the table has no column {col!r}")
        match = np.isclose(rows[col].astype(float), value) if isinstance(value, float) else rows[col] == value
        if not match.any():
            raise RolloutError(f"--where {col}={value!r}: no episode has it (values: {sorted(rows[col].unique())})")
        rows, chosen[col] = rows[match], value
    for col in _axis_columns(rows):
        values = rows[col].unique()
        if len(values) <= 1:
            if len(values):
                chosen.setdefault(col, values[0].item() if hasattr(values[0], "item") else values[0])
            continue
        pref = PREFERRED.get(col)
        if pref is None or pref not in set(values):
            shown = ", ".join(str(v.item() if hasattr(v, "item") else v) for v in sorted(values))
            raise RolloutError(f"the table has several values of {col} ({shown}): choose one with "
                               f"--where {col}=VALUE")
        rows, chosen[col] = rows[rows[col] == pref], pref
    return rows, chosen


def write_figures(table: pd.DataFrame, out, where: dict | None = None, speeds=(1.0, 2.0, 3.0),
                  min_success: float = 0.8) -> dict:
    """Write the figures of ``table`` into the folder ``out``.

    Args:
        table: an episode table (``rtvla.analysis.rollout``).
        out: the folder (created if needed).
        where: ``{column: value}`` fixing the other axes (``reference_slice``).
        speeds: the rows of the failure-distribution figure; those absent
            from the table are left out (all the table's speeds if none is there).
        min_success: the success rate the "sped up" bar's speed needs.

    Returns:
        ``{name: path}`` of the files written.
    """

    rows, chosen = reference_slice(table, where)
    if not len(rows):
        raise RolloutError("no episodes to draw")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    condition = ", ".join(f"{k} {v}" for k, v in chosen.items())
    paths = {}
    for task in sorted(rows["task"].unique()):
        present = sorted(rows.loc[rows["task"] == task, "speed"].astype(float).unique())
        shown = [s for s in speeds if np.isclose(present, s).any()] or present
        paths[f"failure_distribution_{task}"] = plot_failure_distribution(
            rows, task, out / f"failure_distribution_{task}.png", speeds=shown,
            title=f"{task}: where the failures happen ({condition})")
    paths["cycle_times"] = plot_cycle_times(rows, out / "cycle_times.png", min_success)
    paths["cycle_times_csv"] = out / "cycle_times.csv"
    cycle_time_data(rows, min_success).to_csv(paths["cycle_times_csv"], index=False)
    return paths

"""The fault sweep's table: what each fault at each rate costs, beside the same seeds without faults.

Reads the ``episodes.parquet`` of one or more sweep folders (``rtvla sweep
... --grid faults.<name>.rate=...``, one fault per sweep, plus one sweep
without a fault grid: the baseline) and writes one row per task, fault and
rate:

- ``episodes``, ``successes``, ``success_rate``;
- ``mean_cycle_time`` of the successes (s);
- ``time_lost``: the mean, over the seeds that succeeded both with the fault
  and without, of the cycle time's increase (s);
- ``success_lost``: the baseline's success rate on the same seeds minus this one;
- ``limit_violations``: servo ticks with a command outside the arm's limits
  (the summary's ``limit_violations``), summed;
- ``faults_per_episode``: injected faults (``n_faults``), mean;
- ``failures``, ``failures_naming_fault``: how many failures, and how many of
  them name the fault in their cause (``failure_faults`` or ``failure_cause``).

A row's fault is the grid column ``faults.<name>.rate`` that is non-zero (at
most one per row; a row with none is the baseline, fault ``none``).

    python -m rtvla.analysis.fault_table runs/faults/* --out docs/results/faults_sweep.csv

prints the table, and ends with one JSON line of the totals (``totals``, and
``episodes_missing``: episodes of the grids that no table holds).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path

import pandas as pd

from rtvla.analysis.sweep import tables_status

FAULT_RATE = re.compile(r"^faults\.(\w+)\.rate$")
KEY = ["task", "speed", "mode", "plant", "delay_scale"]


class FaultTableError(ValueError):
    """A sweep folder or table the fault table cannot use."""


def read_sweeps(folders: list) -> pd.DataFrame:
    """The episode rows of every folder, with columns ``fault`` and ``rate``."""
    frames = []
    for folder in folders:
        path = Path(folder) / "episodes.parquet"
        if not path.is_file():
            raise FaultTableError(f"{folder}: no episodes.parquet (not a finished sweep folder)")
        frames.append(pd.read_parquet(path))
    if not frames:
        raise FaultTableError("no sweep folders given")
    table = pd.concat(frames, ignore_index=True, sort=False)
    for column in ("limit_violations", "n_faults", "failure_faults", "failure_cause", "cycle_time", "success"):
        if column not in table.columns:
            raise FaultTableError(f"the episode tables have no column {column!r} (made by an older rtvla?)")
    return label_faults(table)


def missing_episodes(folders: list) -> int:
    """Episodes of the folders' grids not in their tables (a sweep that crashed
    or was stopped; ``tables.json``); a folder without that status counts as complete."""
    missing = 0
    for folder in folders:
        status = tables_status(folder)
        if status is not None:
            missing += int(status["episodes_in_grid"]) - int(status["episodes_in_tables"])
    return missing


def label_faults(table: pd.DataFrame) -> pd.DataFrame:
    """Add ``fault`` (the fault whose rate is non-zero, or ``none``) and ``rate``."""
    rate_columns = {c: FAULT_RATE.match(c).group(1) for c in table.columns if FAULT_RATE.match(c)}
    faults, rates = [], []
    for i, row in table.iterrows():
        on = [(name, float(row[c])) for c, name in rate_columns.items()
              if pd.notna(row[c]) and float(row[c]) != 0.0]
        if len(on) > 1:
            raise FaultTableError(f"row {i} ({row['task']}, seed {row['seed']}) has {len(on)} faults on: "
                                  f"{on}; the table compares one fault at a time")
        faults.append(on[0][0] if on else "none")
        rates.append(on[0][1] if on else 0.0)
    return table.assign(fault=faults, rate=rates)


def _names_fault(row, fault: str) -> bool:
    text = f"{row['failure_faults'] or ''} {row['failure_cause'] or ''}"
    return fault in text


def fault_table(table: pd.DataFrame) -> pd.DataFrame:
    """One row per task, fault and rate (module docstring); the baseline rows first."""
    base = table[table["fault"] == "none"].set_index(KEY + ["seed"])
    rows = []
    for (task, fault, rate), group in table.groupby(["task", "fault", "rate"], sort=True):
        ok = group[group["success"].astype(bool)]
        failed = group[group["outcome"] == "failure"] if "outcome" in group else group[~group["success"].astype(bool)]
        lost, success_lost = float("nan"), float("nan")
        if fault != "none" and len(base):
            keys = group.set_index(KEY + ["seed"])
            common = keys.index.intersection(base.index)
            if len(common):
                b, f = base.loc[common], keys.loc[common]
                success_lost = float(b["success"].astype(bool).mean() - f["success"].astype(bool).mean())
                both = b["success"].astype(bool) & f["success"].astype(bool)
                if both.any():
                    lost = float((f["cycle_time"][both] - b["cycle_time"][both]).mean())
        rows.append({
            "task": task, "fault": fault, "rate": rate, "episodes": len(group), "successes": len(ok),
            "success_rate": len(ok) / len(group),
            "mean_cycle_time": float(ok["cycle_time"].mean()) if len(ok) else float("nan"),
            "time_lost": lost, "success_lost": success_lost,
            "limit_violations": int(group["limit_violations"].sum()),
            "faults_per_episode": float(group["n_faults"].mean()),
            "failures": len(failed),
            "failures_naming_fault": int(sum(_names_fault(r, fault) for _, r in failed.iterrows()))
            if fault != "none" else 0,
        })
    out = pd.DataFrame(rows)
    order = out["fault"].ne("none")
    return out.assign(_o=order).sort_values(["_o", "task", "fault", "rate"]).drop(columns="_o").reset_index(drop=True)


def totals(table: pd.DataFrame, rows: pd.DataFrame) -> dict:
    """The Must-show figures over every faulted episode."""
    faulted = table[table["fault"] != "none"]
    failed = faulted[faulted["outcome"] == "failure"]
    unnamed = [r for _, r in failed.iterrows() if not _names_fault(r, r["fault"])]
    return {"faulted_episodes": int(len(faulted)), "baseline_episodes": int((table["fault"] == "none").sum()),
            "limit_violations": int(faulted["limit_violations"].sum()),
            "failures": int(len(failed)), "failures_not_naming_fault": len(unnamed),
            "faults": sorted(set(faulted["fault"])), "rows": int(len(rows))}


def markdown(rows: pd.DataFrame) -> str:
    """The table as markdown: success as k/n, times in s to 0.01, the rest as they are."""
    head = ["task", "fault", "rate", "success", "mean cycle (s)", "time lost (s)", "success lost",
            "limit violations", "faults / episode", "failures naming the fault"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, r in rows.iterrows():
        cells = [r["task"], r["fault"], f"{r['rate']:g}", f"{r['successes']}/{r['episodes']}",
                 _fmt2(r["mean_cycle_time"]), _fmt2(r["time_lost"]), _fmt2(r["success_lost"]),
                 str(r["limit_violations"]), f"{r['faults_per_episode']:.1f}",
                 f"{r['failures_naming_fault']}/{r['failures']}" if r["fault"] != "none" else "-"]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines) + "\n"


def _fmt2(v) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return "0.00" if abs(v) < 0.005 else f"{v:.2f}"  # no "-0.00"


def _fmt(v) -> str:
    if isinstance(v, float):
        return "-" if math.isnan(v) else f"{v:.3g}"
    return str(v)


def main(argv=None) -> int:
    """Print (and with --out write) the fault sweep's table."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folders", nargs="+", help="sweep folders (each with episodes.parquet)")
    ap.add_argument("--out", help="write the table here (.csv)")
    ap.add_argument("--markdown", help="also write it here as a markdown table")
    args = ap.parse_args(argv)
    try:
        table = read_sweeps(args.folders)
    except FaultTableError as e:
        print(f"fault_table: {e}", file=sys.stderr)
        return 2
    rows = fault_table(table)
    print(rows.to_string(index=False, formatters={c: _fmt for c in rows.columns}))
    if args.out:
        rows.to_csv(args.out, index=False)
        print(f"wrote {args.out}")
    if args.markdown:
        Path(args.markdown).write_text(markdown(rows))
        print(f"wrote {args.markdown}")
    print(json.dumps(totals(table, rows) | {"episodes_missing": missing_episodes(args.folders)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

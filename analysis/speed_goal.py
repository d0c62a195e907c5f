"""The learned-speed goal, per task, from ``rtvla evaluate`` tables.

``python3 -m rtvla.analysis.speed_goal TABLE.csv [TABLE.csv ...] [--model TASK=CONDITION ...] [--out CSV]``
reads the tables (``rtvla.analysis.speed_eval.TABLE_COLUMNS``; several are
concatenated) and, per task, compares a throttle-trained row with the goal:
the one named by ``--model`` (a model chosen before these seeds were run, e.g.
the shipped one), else the best on the table (the conditions named
``learned:...day<d>...``: a collection's day model, highest throughput; a
choice made on the evaluation seeds themselves, so optimistic):

- ``cycle``: its mean cycle time <= ``CYCLE_GOAL`` x ``Task.human_time``;
- ``throughput``: >= ``THROUGHPUT_GOAL`` x the best hand-made schedule's
  (``schedule:*``, highest throughput) and above the failure-rate model's
  (the other ``learned`` rows);
- ``success``: its success rate at most ``SUCCESS_SLACK`` below uniform 1x's.

It prints one row per task and goal (the values, the bound, met or not, the
margin) and ends with one JSON line: ``{"<task>": {"model": condition,
"cycle": bool, "throughput": bool, "success": bool}}``. A task without a
throttle-trained, schedule or uniform:1 row is reported as missing.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import pandas as pd

from rtvla.models.tasks import get_task

CYCLE_GOAL = 0.9
THROUGHPUT_GOAL = 1.1
SUCCESS_SLACK = 0.02
THROTTLE_PATTERN = r"^learned:.*day\d+"


def parse_models(items) -> dict[str, str]:
    """``["TASK=CONDITION", ...]`` (the ``--model`` arguments) -> ``{task: condition}``; a malformed item is a
    ``ValueError`` naming it."""
    models = {}
    for item in items:
        task, sep, cond = item.partition("=")
        if not sep or not task or not cond:
            raise ValueError(f"--model {item!r}: expected TASK=CONDITION, e.g. pick_and_latch=learned:latch3_day7")
        if task in models:
            raise ValueError(f"--model {item!r}: {task} already has --model {task}={models[task]}")
        models[task] = cond
    return models


def check_model_tasks(table: pd.DataFrame, models: dict[str, str]) -> None:
    """A ``ValueError`` if ``models`` names a task the table does not have."""
    unknown = set(models) - set(table["task"])
    if unknown:
        raise ValueError(f"--model names tasks not in the tables: {sorted(unknown)}")


def chosen_row(rows: pd.DataFrame, task: str, models: dict[str, str]):
    """The row of ``models[task]`` among one task's ``rows`` (a ``ValueError`` if absent), else ``None``."""
    if task not in models:
        return None
    chosen = rows[rows["condition"] == models[task]]
    if chosen.empty:
        raise ValueError(f"--model {task}={models[task]}: no such condition in the tables "
                         f"(they have {sorted(rows['condition'])})")
    return chosen.iloc[0]


def _best(rows: pd.DataFrame):
    return None if rows.empty else rows.sort_values("throughput", ascending=False, kind="stable").iloc[0]


def goal_rows(table: pd.DataFrame, models: dict[str, str] | None = None) -> pd.DataFrame:
    """One row per task and goal: ``task, goal, model, value, bound, met, margin``.

    ``models``: task -> the condition to judge (else the best throttle-trained
    row); a named condition missing from the table is a ``ValueError``.
    """
    models = models or {}
    check_model_tasks(table, models)
    out = []
    for task, rows in table.groupby("task", sort=False):
        throttle = rows["condition"].str.match(THROTTLE_PATTERN)
        model = chosen_row(rows, task, models)
        if model is not None:
            throttle = throttle | (rows["condition"] == models[task])
        else:
            model = _best(rows[throttle])
        sched = _best(rows[rows["condition"].str.startswith("schedule:")])
        failure_rate = _best(rows[rows["condition"].str.startswith("learned") & ~throttle])
        uniform1 = rows[rows["condition"] == "uniform:1"]
        if model is None or sched is None or uniform1.empty:
            out.append({"task": task, "goal": "missing rows", "model": None, "value": math.nan,
                        "bound": math.nan, "met": False, "margin": math.nan})
            continue
        human = get_task(task).human_time
        fr = failure_rate["throughput"] if failure_rate is not None else -math.inf
        bound_tp = max(THROUGHPUT_GOAL * sched["throughput"], fr)
        bound_ok = float(uniform1["success_rate"].iloc[0]) - SUCCESS_SLACK
        cycle = model["mean_cycle_time"]
        for goal, value, bound, met in (
                ("cycle (s) <= 0.9 human", cycle, CYCLE_GOAL * human, bool(cycle <= CYCLE_GOAL * human)),
                ("throughput (/h) >= 1.1 schedule, > failure-rate", model["throughput"], bound_tp,
                 bool(model["throughput"] >= THROUGHPUT_GOAL * sched["throughput"] and model["throughput"] > fr)),
                ("success >= uniform 1x - 2 points", model["success_rate"], bound_ok,
                 bool(model["success_rate"] >= bound_ok - 1e-12))):
            margin = (bound - value) if goal.startswith("cycle") else (value - bound)
            out.append({"task": task, "goal": goal, "model": model["condition"], "value": float(value),
                        "bound": float(bound), "met": met, "margin": float(margin)})
    return pd.DataFrame(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("tables", nargs="+", help="rtvla evaluate tables (CSV)")
    ap.add_argument("--model", action="append", default=[], metavar="TASK=CONDITION",
                    help="judge this condition for the task (repeat per task); default: the best day model")
    ap.add_argument("--out", default=None, help="write the goal rows here (CSV)")
    args = ap.parse_args(argv)
    table = pd.concat([pd.read_csv(t) for t in args.tables], ignore_index=True)
    try:
        rows = goal_rows(table, parse_models(args.model))
    except ValueError as e:
        ap.error(str(e))
    print(rows.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    if args.out:
        rows.to_csv(args.out, index=False)
        print(f"  wrote {args.out}")
    head = {}
    for task, r in rows.groupby("task", sort=False):
        head[task] = {"model": r["model"].iloc[0], **{g.split(" ")[0]: bool(m) for g, m in zip(r["goal"], r["met"])}}
    print(json.dumps(head))
    return 0


if __name__ == "__main__":
    sys.exit(main())

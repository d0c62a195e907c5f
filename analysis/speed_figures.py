"""Figures of the learned speed models.

- ``learned_factor_figure(episodes, out)``: the factor the learned adapter
  gave each chunk along each task (demonstration time on x), the task's
  phases shaded (bottleneck kinds -- precise, contact, grasp -- darker),
  with the uniform factors for scale. ``episodes``: ``{task: folder}`` of
  ``rtvla simulate`` outputs (their ``chunks.parquet``).
- ``speed_cycle_figure(table, out)``: per task, the demonstration's time,
  the mean cycle time of uniform 1x, the best hand-made schedule, the
  failure-rate model and the throttle-trained model (each the row of
  highest throughput of its kind in an ``rtvla evaluate`` table; throttle-
  trained rows are named ``learned:...day<d>...``, ``speed_goal.THROTTLE_PATTERN``;
  or the row named by ``--model TASK=CONDITION``, as in ``speed_goal``),
  and ``human_time``.

Run: ``python -m rtvla.analysis.speed_figures --episodes latch=DIR,... --table T.csv --out docs/figures``
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from rtvla.analysis.plotting import save_figure
from rtvla.analysis.rollout import resolve_task
from rtvla.analysis.speed_goal import THROTTLE_PATTERN, check_model_tasks, chosen_row, parse_models
from rtvla.models.tasks import get_task


def chunk_factors(folder) -> pd.DataFrame:
    """``(s_start, factor)`` per chunk of a ``rtvla simulate`` output."""
    c = pd.read_parquet(Path(folder) / "chunks.parquet")
    first = c[c["step"] == 0]
    return pd.DataFrame({"s_start": first["s"].to_numpy(), "factor": first["speed_factor"].to_numpy()})


def learned_factor_figure(episodes: dict, out) -> Path:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(episodes), 1, figsize=(11, 2.6 * len(episodes)), squeeze=False)
    for ax, (task_name, folder) in zip(axes[:, 0], episodes.items()):
        task = get_task(resolve_task(task_name)[0])
        ends = task.phase_ends()
        starts = np.concatenate([[0.0], ends[:-1]])
        for p, a, b in zip(task.phases, starts, ends):
            ax.axvspan(a, b, color="tab:red" if p.precise else "tab:blue", alpha=0.18 if p.precise else 0.06, lw=0)
        f = chunk_factors(folder)
        ax.step(f["s_start"], f["factor"], where="post", color="k", lw=1.2, label="learned factor")
        for u in (1, 2, 3):
            ax.axhline(u, color="0.6", lw=0.6, ls=":")
        ax.set_xlim(0, task.demo_time)
        ax.set_ylim(0, 4.3)
        ax.set_ylabel("speed factor")
        ax.set_title(f"{task.name}: factor per chunk (red: precise/contact/grasp phases, blue: the rest)",
                     fontsize=9)
    axes[-1, 0].set_xlabel("demonstration time s (s)")
    return save_figure(fig, Path(out))


def speed_cycle_figure(table: pd.DataFrame, out, models: dict[str, str] | None = None) -> Path:
    import matplotlib.pyplot as plt

    tasks = list(dict.fromkeys(table["task"]))
    check_model_tasks(table, models or {})
    fig, ax = plt.subplots(figsize=(9, 3.8))
    width = 0.13
    labels = ["demonstration", "uniform 1x", "best schedule", "failure-rate model", "throttle-trained model",
              "human"]
    top = 0.0

    def best(rows):
        rows = rows.sort_values("throughput", ascending=False, kind="stable")
        return rows["mean_cycle_time"].iloc[0] if len(rows) else np.nan
    for i, name in enumerate(tasks):
        t = get_task(name)
        rows = table[table["task"] == name].set_index("condition")
        throttle = rows.index.str.match(THROTTLE_PATTERN)
        chosen = chosen_row(rows.reset_index(), name, models or {})
        if chosen is not None:
            throttle = throttle | (rows.index == chosen["condition"])
        vals = [t.demo_time,
                rows["mean_cycle_time"].get("uniform:1", np.nan),
                best(rows[rows.index.str.startswith("schedule")]),
                best(rows[rows.index.str.startswith("learned") & ~throttle]),
                chosen["mean_cycle_time"] if chosen is not None else best(rows[throttle]),
                t.human_time]
        for j, v in enumerate(vals):
            x = i + (j - 2.5) * width
            ax.bar(x, v, width, color=f"C{j}", label=labels[j] if i == 0 else None)
            if not np.isfinite(v):  # a condition with no success has no cycle time
                ax.text(x, 1.0, "no success", rotation=90, ha="center", va="bottom", fontsize=7)
        top = max(top, np.nanmax(vals))
    ax.set_ylim(0, 1.3 * top)
    ax.set_xticks(range(len(tasks)), tasks)
    ax.set_ylabel("time (s; cycle times: mean of successes)")
    ax.legend(fontsize=7, ncol=3, loc="upper left")
    return save_figure(fig, Path(out))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", default=None, help="TASK=SIMULATE_DIR,... for the learned-factor figure")
    ap.add_argument("--table", default=None, help="an rtvla evaluate table (CSV) for the cycle-time figure")
    ap.add_argument("--model", action="append", default=[], metavar="TASK=CONDITION",
                    help="the throttle-trained row to draw for the task (repeat per task); default: the best")
    ap.add_argument("--out", required=True, help="output folder")
    args = ap.parse_args(argv)
    try:
        models = parse_models(args.model)
    except ValueError as e:
        ap.error(str(e))
    if args.episodes:
        eps = dict(item.split("=", 1) for item in args.episodes.split(","))
        print("wrote", learned_factor_figure(eps, Path(args.out) / "learned_factor.png"))
    if args.table:
        print("wrote", speed_cycle_figure(pd.read_csv(args.table), Path(args.out) / "speed_cycle_times.png",
                                             models))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""How long each task takes: demonstration vs the VLA at 1x vs the VLA sped
up vs a human (the paper's speed comparison, section 6), from an episode table.

Per task, four bars:

- ``demo``: the demonstration's duration (``Task.demo_time``);
- ``vla_1x``: the median cycle time of the successful episodes at speed 1;
- ``vla_best``: the median cycle time of the successful episodes at the
  *best* speed: the one with the shortest median cycle time among the speeds
  whose success rate is at least ``min_success`` (a fast speed that mostly
  fails is no speed-up: the paper's "without compromising success rates");
- ``human``: our estimate of a casual human's time (``Task.human_time``).

``cycle_time_data`` computes them (tested); ``plot_cycle_times`` draws them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from rtvla.analysis.plotting import save_figure
from rtvla.analysis.rollout import RolloutError, resolve_task
from rtvla.models.tasks import get_task


def speed_table(table: pd.DataFrame, task: str) -> pd.DataFrame:
    """One row per speed of ``task`` in ``table``: ``speed``, ``episodes``,
    ``success_rate``, ``median_cycle_time`` (of the successes; nan without any)."""
    name = resolve_task(task)[0]
    rows = []
    for speed, g in table[table["task"] == name].groupby("speed", sort=True):
        ok = g["success"].astype(bool)
        rows.append({"speed": float(speed), "episodes": len(g), "success_rate": float(ok.mean()),
                     "median_cycle_time": float(g.loc[ok, "cycle_time"].median()) if ok.any() else float("nan")})
    return pd.DataFrame(rows, columns=["speed", "episodes", "success_rate", "median_cycle_time"])


def cycle_time_data(table: pd.DataFrame, min_success: float = 0.8) -> pd.DataFrame:
    """One row per task in ``table``: ``task``, ``demo``, ``vla_1x``,
    ``success_rate_1x``, ``best_speed``, ``vla_best``, ``success_rate_best``,
    ``human`` (s; nan where the table has no such episodes).

    Args:
        table: an episode table, one condition per speed.
        min_success: the success rate a speed needs to count as ``best``, in [0, 1].
    """

    if not 0.0 <= min_success <= 1.0:
        raise RolloutError(f"min_success must be in [0, 1], got {min_success!r}")
    rows = []
    for name in sorted(table["task"].unique()):
        task = get_task(resolve_task(name)[0])
        speeds = speed_table(table, task.name)
        one = speeds[np.isclose(speeds["speed"], 1.0)]
        good = speeds[(speeds["success_rate"] >= min_success) & speeds["median_cycle_time"].notna()]
        best = good.loc[good["median_cycle_time"].idxmin()] if len(good) else None
        rows.append({
            "task": task.name,
            "demo": task.demo_time,
            "vla_1x": float(one["median_cycle_time"].iloc[0]) if len(one) else float("nan"),
            "success_rate_1x": float(one["success_rate"].iloc[0]) if len(one) else float("nan"),
            "best_speed": float(best["speed"]) if best is not None else float("nan"),
            "vla_best": float(best["median_cycle_time"]) if best is not None else float("nan"),
            "success_rate_best": float(best["success_rate"]) if best is not None else float("nan"),
            "human": task.human_time,
        })
    return pd.DataFrame(rows)


def plot_cycle_times(table: pd.DataFrame, path, min_success: float = 0.8, title: str = "") -> Path:
    """Draw the bars into the PNG ``path``; return the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = cycle_time_data(table, min_success)
    bars = [("demo", "demonstration", "#9e9e9e"), ("vla_1x", "VLA at 1x", "#7f9fbf"),
            ("vla_best", "VLA sped up", "#1f4e9c"), ("human", "human (estimate)", "#2ca02c")]
    fig, ax = plt.subplots(figsize=(max(6.0, 2.2 + 2.4 * len(data)), 4.4))
    x = np.arange(len(data))
    w = 0.2
    for i, (col, label, colour) in enumerate(bars):
        values = data[col].to_numpy(float)
        pos = x + (i - 1.5) * w
        ax.bar(pos, np.nan_to_num(values), w, label=label, color=colour)
        for p, v, row in zip(pos, values, data.itertuples()):
            if np.isnan(v):
                note = "n/a"
            elif col == "vla_best":
                note = f"{v:.0f} s\n{row.best_speed:g}x, {row.success_rate_best:.0%}"
            elif col == "vla_1x":
                note = f"{v:.0f} s\n{row.success_rate_1x:.0%}"
            else:
                note = f"{v:.0f} s"
            ax.text(p, 0 if np.isnan(v) else v, note, ha="center", va="bottom", fontsize=7)
    ax.set_xticks(x, data["task"])
    ax.set_ylabel("time to complete the task (s)")
    ax.legend(fontsize=8, frameon=False)
    # Three lines, not two: on a one-task figure (6 in wide) the long line was cut at the edges.
    ax.set_title(title or f"time to complete each task\nVLA: median of the successful episodes;\nsped up: the "
                          f"fastest speed with >= {min_success:.0%} success", fontsize=9)
    ax.margins(y=0.15)
    return save_figure(fig, path)

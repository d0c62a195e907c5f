"""Where in the task the failures happen, at 1x, 2x and 3x (the paper's
failure-distribution figure, section 5), from an episode table.

The x axis is the task itself: demonstration time over the task's total
demonstration time, so 0..1 spans the task at every speed and a phase sits in
the same place in every row (the episode's wall-clock failure time would
stretch the task by 1/speed and smear the phases). One row of axes per speed;
each phase is a band as wide as its share of the demonstration, tinted by its
kind; a bar over the band is the fraction of the episodes that failed in that
phase, coloured by the kind; ticks under it mark each failure's exact place
(the table's ``failure_progress``).

``failure_distribution_data`` computes what is drawn (tested);
``plot_failure_distribution`` draws one task; the CLI entry is
``rtvla figures`` (``rtvla.analysis.figures``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from rtvla.analysis.plotting import save_figure
from rtvla.analysis.rollout import RolloutError, resolve_task
from rtvla.models.tasks import get_task

# One colour per phase kind (rtvla.models.tasks.KINDS); the bottleneck kinds warm.
KIND_COLOURS = {"transit": "#7f9fbf", "approach": "#9fbfa0", "release": "#b0a0c8",
                "precise": "#d62728", "contact": "#ff7f0e", "grasp": "#bcbd22"}


def phase_bands(task_name: str) -> pd.DataFrame:
    """One row per phase of the task: ``index``, ``phase``, ``kind``,
    ``precise``, ``start`` and ``end`` (fractions of the demonstration time)."""

    task = get_task(resolve_task(task_name)[0])
    ends = task.phase_ends() / task.demo_time
    starts = np.concatenate([[0.0], ends[:-1]])
    return pd.DataFrame({"index": range(len(task.phases)), "phase": [p.name for p in task.phases],
                         "kind": [p.kind for p in task.phases], "precise": [p.precise for p in task.phases],
                         "start": starts, "end": ends})


def _at_speed(table: pd.DataFrame, speed: float) -> pd.DataFrame:
    return table[np.isclose(table["speed"].astype(float), float(speed))]


def failure_distribution_data(table: pd.DataFrame, task: str, speeds=(1.0, 2.0, 3.0)) -> tuple:
    """What the figure shows for one task.

    Args:
        table: an episode table (``rtvla.analysis.rollout``), one condition
            per speed (see ``rtvla.analysis.figures.reference_slice``).
        task: the task (name or named scenario).
        speeds: the rows of the figure.

    Returns:
        ``(per_phase, failures)``: ``per_phase`` has one row per speed and
        phase (``speed``, the ``phase_bands`` columns, ``episodes`` at that
        speed, ``failures`` in that phase, ``rate`` = failures / episodes);
        ``failures`` one row per failed episode (``speed``, ``seed``,
        ``failure_phase``, ``failure_kind``, ``failure_progress``).
    """
    name = resolve_task(task)[0]
    bands = phase_bands(name)
    rows, fails = [], []
    of_task = table[table["task"] == name]
    for speed in speeds:
        at = _at_speed(of_task, speed)
        failed = at[at["outcome"] == "failure"]
        counts = failed["failure_phase"].value_counts()
        unknown = set(counts.index) - set(bands["phase"])
        if unknown:
            raise RolloutError(f"the table's failure_phase {sorted(unknown)} is not a phase of task {name!r}")
        for b in bands.itertuples(index=False):
            n = int(counts.get(b.phase, 0))
            rows.append({"speed": float(speed), **b._asdict(), "episodes": len(at), "failures": n,
                         "rate": n / len(at) if len(at) else float("nan")})
        fails.append(failed.assign(speed=float(speed))[["speed", "seed", "failure_phase", "failure_kind",
                                                       "failure_progress"]])
    failures = pd.concat(fails, ignore_index=True) if fails else pd.DataFrame()
    return pd.DataFrame(rows), failures


def plot_failure_distribution(table: pd.DataFrame, task: str, path, speeds=(1.0, 2.0, 3.0), title: str = "") -> Path:
    """Draw the figure for ``task`` into the PNG ``path``; return the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    per_phase, failures = failure_distribution_data(table, task, speeds)
    name = resolve_task(task)[0]
    bands = phase_bands(name)
    fig, axes = plt.subplots(len(speeds), 1, figsize=(10, 1.0 + 1.7 * len(speeds)), sharex=True, squeeze=False)
    top = max(0.05, float(per_phase["rate"].max(skipna=True) if per_phase["rate"].notna().any() else 0.0))
    for ax, speed in zip(axes[:, 0], speeds):
        rows = per_phase[np.isclose(per_phase["speed"], speed)]
        for b in rows.itertuples():
            ax.axvspan(b.start, b.end, color=KIND_COLOURS.get(b.kind, "grey"), alpha=0.12, lw=0)
            if b.failures:
                ax.bar((b.start + b.end) / 2, b.rate, width=b.end - b.start, color=KIND_COLOURS.get(b.kind, "grey"),
                       edgecolor="black", lw=0.5)
        for x in bands["start"].iloc[1:]:
            ax.axvline(x, color="white", lw=0.6)
        f = failures[np.isclose(failures["speed"], speed)] if len(failures) else failures
        if len(f):
            ax.scatter(f["failure_progress"], np.full(len(f), -0.06 * top * 1.15),
                       c=[KIND_COLOURS.get(k, "grey") for k in f["failure_kind"]], marker="|", s=120, lw=1.5)
        n = int(rows["episodes"].iloc[0]) if len(rows) else 0
        nf = int(rows["failures"].sum()) if len(rows) else 0
        ax.set_ylim(-0.12 * top * 1.15, top * 1.15)
        ax.set_ylabel(f"{speed:g}x\nfailed")
        ax.text(0.995, 0.92, f"{nf}/{n} episodes failed" if n else "no episodes", transform=ax.transAxes,
                ha="right", va="top", fontsize=8)
        # The worst phase, named, so the bottleneck can be read off the figure.
        worst = rows.loc[rows["failures"].idxmax()] if nf else None
        if worst is not None:
            ax.annotate(worst["phase"], ((worst["start"] + worst["end"]) / 2, worst["rate"]), fontsize=7,
                        ha="center", va="bottom", xytext=(0, 2), textcoords="offset points")
    axes[-1, 0].set_xlim(0, 1)
    axes[-1, 0].set_xlabel("where in the task (demonstration time / total demonstration time)")
    kinds = list(dict.fromkeys(bands["kind"]))
    axes[0, 0].legend(handles=[Patch(color=KIND_COLOURS.get(k, "grey"), label=k) for k in kinds], ncol=len(kinds),
                      fontsize=7, loc="lower left", bbox_to_anchor=(0, 1.0), frameon=False)
    fig.suptitle(title or f"{name}: where the failures happen, by speed", y=0.995, fontsize=10)
    return save_figure(fig, path)

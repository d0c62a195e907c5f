"""The sweep figures of the upper-bound analysis.

    python3 -m rtvla.analysis.bound.sweep_figures delay-speed SWEEP_DIR --out PNG --table CSV [--min-success 0.9]
    python3 -m rtvla.analysis.bound.sweep_figures modes SWEEP_DIR... --out PNG --table CSV

``delay-speed`` (the paper's "delay time vs max speed"): a sweep over
``--speeds`` and ``--delay-scale`` (``rtvla sweep``); per task and delay scale
the largest speed whose success rate is at least ``--min-success`` (measured
points, at the closed-form buried prefix D of that scale), beside the closed
form: the smallest ``s_control`` over the task's phases
(``rtvla.analysis.bound.usable_chunk``) as a curve over D, and the
retimer's cap ``dt_demo / dt_min``; with ``--runs`` (runs without a transit
schedule), each task's tool-limit bound (``segment.tool_speed_limit``).

``modes``: sweeps over ``--modes`` at several inference latencies (one
folder each, or a ``--grid policy.latency.mean=...`` axis); success rate,
the median cycle time of the successes and the median time the task takes
(a timeout counted at its pace: time over the share of the task done)
against the latency, per task and mode.

A sweep folder is read from its ``episodes/*.json`` files (running or not). Each
prints its table and one JSON line with it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from rtvla.analysis.bound.report import load_run
from rtvla.analysis.bound.segment import tool_speed_limit
from rtvla.analysis.bound.usable_chunk import buried_prefix, phase_speed_limits
from rtvla.analysis.plotting import save_figure
from rtvla.analysis.rollout import EpisodeSpec, build_scenario, read_table
from rtvla.analysis.sweep import rows_table


def episodes(folder) -> pd.DataFrame:
    """Every episode stored in a sweep folder (``episodes/*.json``: also those
    of earlier runs into it with other ``--seeds``, and of one still running);
    an episode table file or a rollout folder as it is."""
    p = Path(folder)
    if not (p / "episodes").is_dir():
        return read_table(p)
    rows = [json.loads(f.read_text())["row"] for f in sorted((p / "episodes").glob("*.json"))]
    return rows_table(rows)


def point_scenario(task: str, delay_scale: float, overrides: str, mode: str = "rtc", plant: str = "lag"):
    """The scenario of a sweep point (speed 1, seed 0), exactly as ``rtvla sweep`` builds it."""
    return build_scenario(EpisodeSpec(task, 1.0, mode, 0, plant, float(delay_scale), (), overrides))


def delay_speed(folder, min_success: float = 0.9) -> tuple:
    """``(measured, curves)``: per task and delay scale the largest passing
    speed (nan: none of the swept speeds); the closed form over delay scales."""
    table = episodes(folder)
    manifest = Path(folder) / "sweep.json"
    overrides = json.loads(manifest.read_text()).get("overrides", "") if manifest.is_file() else ""
    plant = str(table["plant"].iloc[0]) if "plant" in table else "lag"
    rows, curves = [], []
    for task, g in table.groupby("task"):
        for scale, h in g.groupby("delay_scale"):
            rate = h.groupby("speed")["success"].agg(["mean", "size"])
            passing = rate.index[rate["mean"] >= min_success]
            sc = point_scenario(task, scale, overrides, plant=plant)
            rows.append({"task": task, "delay_scale": float(scale), "buried_prefix": buried_prefix(sc),
                         "max_speed": float(passing.max()) if len(passing) else float("nan"),
                         "speeds_swept": ",".join(f"{v:g}" for v in rate.index),
                         "success_rates": ",".join(f"{v:.2f}" for v in rate["mean"]),
                         "episodes_per_point": int(rate["size"].min()),
                         "closed_form": float(phase_speed_limits(sc)["s_control"].min()),
                         "retimer_cap": sc.policy.dt_demo / sc.retimer.dt_min
                         if sc.retimer.method != "uniform" else float("nan")})
        for scale in np.linspace(0.25, 3.0, 23):
            sc = point_scenario(task, scale, overrides, plant=plant)
            curves.append({"task": task, "delay_scale": float(scale), "buried_prefix": buried_prefix(sc),
                           "closed_form": float(phase_speed_limits(sc)["s_control"].min()),
                           "retimer_cap": sc.policy.dt_demo / sc.retimer.dt_min
                           if sc.retimer.method != "uniform" else float("nan")})
    return pd.DataFrame(rows), pd.DataFrame(curves)


def tool_limits(run_dirs) -> dict:
    """``{task: largest speed-up the task's tool limits allow}`` from runs
    without a transit schedule (``rtvla.analysis.bound.segment.tool_speed_limit``)."""
    out = {}
    for d in run_dirs:
        scenario, log, _, _ = load_run(d)
        if scenario.task.name:
            out[scenario.task.name] = min(out.get(scenario.task.name, np.inf), tool_speed_limit(log, scenario))
    return out


def delay_speed_figure(measured, curves, path, tool: dict | None = None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5))
    for i, (task, c) in enumerate(curves.groupby("task")):
        color = f"C{i}"
        ax.plot(c["buried_prefix"], c["closed_form"], color=color, label=f"{task}: closed form (usable chunk > 0)")
        m = measured[measured["task"] == task].copy()
        m["buried_prefix"] += 0.004 * (i - 1)  # side by side where tasks share a point
        ax.plot(m["buried_prefix"], m["max_speed"], "o", color=color, ms=8, label=f"{task}: measured (>= 90 %)")
        below = m[m["max_speed"].isna()]  # no swept speed passed: below the slowest
        if len(below):
            lowest = [min(float(v) for v in sp.split(",")) for sp in below["speeds_swept"]]
            ax.plot(below["buried_prefix"], lowest, "v", color=color, ms=9, mfc="none",
                    label=f"{task}: below the slowest swept speed")
        if tool and task in tool:
            ax.axhline(tool[task], color=color, ls="--", lw=1, label=f"{task}: tool speed limits (task)")
            # The roofline: the smallest of the bounds.
            roof = np.minimum(c["closed_form"], tool[task])
            if c["retimer_cap"].notna().any():
                roof = np.minimum(roof, c["retimer_cap"])
            ax.plot(c["buried_prefix"], roof, color=color, lw=4, alpha=0.3, label=f"{task}: smallest bound")
    cap = curves["retimer_cap"].dropna()
    if len(cap):
        ax.axhline(float(cap.iloc[0]), color="k", ls=":", lw=1, label="retimer cap dt_demo / dt_min")
    ax.set_xlabel("total delay D: exposure to the chunk acting (s)")
    ax.set_ylabel("largest speed-up")
    ax.set_ylim(0, min(10.0, float(np.nanmax(curves["closed_form"])) * 1.05))
    ax.legend(fontsize=7)
    ax.set_title("delay time vs max speed")
    return save_figure(fig, path)


def modes(folders) -> pd.DataFrame:
    table = pd.concat([episodes(f) for f in folders], ignore_index=True)
    lat = "policy.latency.mean"
    if lat not in table.columns:
        # One folder per latency (a --set of its own): the latency of the folder's scenario.
        vals = []
        for f in folders:
            ep = episodes(f)
            raw = json.loads((Path(f) / "sweep.json").read_text())["overrides"]
            vals += [point_scenario(ep["task"].iloc[0], 1.0, raw).policy.latency.mean] * len(ep)
        table[lat] = vals
    # The pace of an episode: its cycle time, or for one stopped by the task's
    # time limit the time it would have needed at the pace it had (time over
    # the share of the task done): sync loses time, and a time limit turns
    # that into a failure.
    timeout = table["failure_cause"] == "timeout"
    table["pace"] = np.where(table["success"].astype(bool), table["cycle_time"],
                             np.where(timeout, table["failure_time"] / table["failure_progress"], np.nan))
    g = table.groupby(["task", "mode", lat])
    out = g.agg(episodes=("success", "size"), success_rate=("success", "mean"),
                median_cycle_time=("cycle_time", "median"), timeouts=("failure_cause", lambda c: int((c == "timeout").sum())),
                median_pace=("pace", "median")).reset_index()
    return out.rename(columns={lat: "latency"})


def modes_figure(table, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = sorted(table["task"].unique())
    fig, axes = plt.subplots(2, len(tasks), figsize=(5 * len(tasks), 6), squeeze=False, sharex=True)
    for j, task in enumerate(tasks):
        for k, (mode, g) in enumerate(table[table["task"] == task].groupby("mode")):
            g = g.sort_values("latency")
            style = dict(marker="osv^"[k % 4], ls=("-", "--", ":", "-.")[k % 4], ms=7 - k, label=mode)
            axes[0, j].plot(g["latency"], g["success_rate"] + 0.015 * (k - 1), **style)  # apart where equal
            axes[1, j].plot(g["latency"], g["median_pace"], **style)
        axes[0, j].set_title(task)
        axes[0, j].set_ylim(-0.05, 1.05)
        axes[1, j].set_xlabel("inference latency (s)")
    axes[0, 0].set_ylabel("success rate")
    axes[1, 0].set_ylabel("median time for the task (s)\n(timeouts: at their pace)")
    axes[0, 0].legend()
    return save_figure(fig, path)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="what", required=True)
    a = sub.add_parser("delay-speed")
    a.add_argument("folder")
    a.add_argument("--out", required=True)
    a.add_argument("--table", required=True)
    a.add_argument("--min-success", type=float, default=0.9)
    a.add_argument("--runs", nargs="*", default=(), metavar="RUN_DIR",
                   help="runs without a transit schedule, one per task: draw the task's tool-limit bound")
    b = sub.add_parser("modes")
    b.add_argument("folders", nargs="+")
    b.add_argument("--out", required=True)
    b.add_argument("--table", required=True)
    args = p.parse_args(argv)
    pd.set_option("display.width", 200)
    if args.what == "delay-speed":
        measured, curves = delay_speed(args.folder, args.min_success)
        tool = tool_limits(args.runs)
        measured["tool_limit"] = [tool.get(t, np.nan) for t in measured["task"]]
        measured["smallest_bound"] = measured[["closed_form", "tool_limit", "retimer_cap"]].min(axis=1)
        measured.to_csv(args.table, index=False)
        delay_speed_figure(measured, curves, args.out, tool)
        print(measured.round(3).to_string(index=False))
        print(json.dumps(measured.round(4).to_dict(orient="records")))
    else:
        table = modes(args.folders)
        table.to_csv(args.table, index=False)
        modes_figure(table, args.out)
        print(table.round(3).to_string(index=False))
        print(json.dumps(table.round(4).to_dict(orient="records")))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

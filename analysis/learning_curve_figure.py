"""The learning curve of a throttle collection (``rtvla collect``), over its days.

``python3 -m rtvla.analysis.learning_curve_figure FOLDER [FOLDER ...] --out PNG``
draws, per day (one line per collection, e.g. per task): the mean episode
time of the completed episodes on the operator's clock (interventions' cost
included) against the day's target; the interventions per episode; and the
mean speed factor the chunks ran at (the labels) beside the day's base
model's mean prediction; with ``--eval SWEEP`` (repeatable; a ``rtvla sweep --grid
speed.model=...`` over the day models on held-out seeds), a fourth panel:
each day's model alone (no throttle) -- its success rate and the median
cycle time of its successes (the mean, from an ``rtvla evaluate`` table). The numbers are the folders' ``days.csv``
(``rtvla.analysis.collect.Collection.learning_curve``); the script prints
them and ends with one JSON line: ``{"<task>": {"days": N, "first_time": s,
"last_time": s, "first_interventions": n, "last_interventions": n,
"last_factor": x}}``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pandas as pd

from rtvla.analysis.plotting import save_figure


def read_curve(folder) -> tuple:
    """``(task, days table)`` of a collection folder."""
    folder = Path(folder)
    manifest, curve = folder / "collect.json", folder / "days.csv"
    if not manifest.is_file() or not curve.is_file():
        raise SystemExit(f"learning_curve_figure: {str(folder)!r} is not a finished collection "
                         f"(no collect.json or days.csv): run rtvla collect --out {folder}")
    return json.loads(manifest.read_text())["task"], pd.read_csv(curve)


def base_means(folder, days: int) -> list:
    """The mean base prediction of each day's labels (nan where missing)."""
    out = []
    for d in range(days):
        p = Path(folder) / f"day{d}" / "labels.parquet"
        out.append(float(pd.read_parquet(p, columns=["base"])["base"].mean()) if p.is_file() else float("nan"))
    return out


def eval_curve(sweep) -> pd.DataFrame:
    """Per task and day model: ``task, day, episodes, success_rate, median_cycle_time`` of a sweep over
    ``speed.model`` (the models' names end in ``day<d>.pt``), or of an ``rtvla evaluate`` table (a CSV
    whose conditions ``learned:...day<d>`` are the day models; its mean cycle time is drawn)."""
    if str(sweep).endswith(".csv"):
        table = pd.read_csv(sweep)
        table = table[table["condition"].str.match(r"^learned:.*day\d+$")].copy()
        table["day"] = table["condition"].str.extract(r"day(\d+)$")[0].astype(int)
        table["median_cycle_time"] = table["mean_cycle_time"]
        return table[["task", "day", "episodes", "success_rate", "median_cycle_time"]].sort_values(["task", "day"])
    table = pd.read_csv(Path(sweep) / "summary.csv")
    if "speed.model" not in table.columns:
        raise SystemExit(f"learning_curve_figure: {str(sweep)!r} is not a sweep over speed.model")
    table["day"] = table["speed.model"].str.extract(r"day(\d+)\.pt$")[0].astype(int)
    return table[["task", "day", "episodes", "success_rate", "median_cycle_time"]].sort_values(["task", "day"])


def plot(curves: dict, path, evals: pd.DataFrame | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4 if evals is not None else 3, figsize=(17 if evals is not None else 13, 3.8))
    for task, (table, base) in curves.items():
        line, = axes[0].plot(table["day"], table["mean_episode_time"], marker="o", label=f"{task}")
        axes[0].plot(table["day"], table["target"], ls="--", color=line.get_color(), lw=1, label=f"{task} target")
        axes[1].plot(table["day"], table["interventions_per_episode"], marker="o", color=line.get_color(), label=task)
        axes[2].plot(table["day"], table["mean_factor"], marker="o", color=line.get_color(), label=f"{task} ran at")
        axes[2].plot(table["day"], base, marker="x", ls=":", color=line.get_color(), label=f"{task} base model")
    if evals is not None:
        ax = axes[3]
        for task, rows in evals.groupby("task"):
            line, = ax.plot(rows["day"], rows["median_cycle_time"], marker="o", label=f"{task} cycle time")
            for r in rows.itertuples():
                ax.annotate(f"{r.success_rate:.0%}", (r.day, r.median_cycle_time), fontsize=7,
                            xytext=(0, 4), textcoords="offset points", ha="center")
        ax.set_ylabel("cycle time of successes (s)\n(success rate marked)")
        seeds = "/".join(str(int(n)) for n in evals.groupby("task")["episodes"].max())
        ax.set_title(f"each day's model alone, {seeds} held-out seeds", fontsize=8)
    axes[0].set_ylabel("mean episode time (s)\n(with interventions' cost)")
    axes[1].set_ylabel("interventions per episode")
    axes[2].set_ylabel("mean speed factor (x demonstration)")
    for ax in axes:
        ax.set_xlabel("day")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("throttle collection: the operator's episodes, day by day", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def main(argv=None) -> int:
    a = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    a.add_argument("folders", nargs="+", help="rtvla collect --out folders")
    a.add_argument("--out", required=True, help="the PNG")
    a.add_argument("--eval", action="append", default=None, metavar="SWEEP",
                   help="a sweep over the day models on held-out seeds (rtvla sweep --grid speed.model=...) "
                        "or an rtvla evaluate table (CSV) of them; repeatable, one per task")
    args = a.parse_args(argv)
    evals = pd.concat([eval_curve(e) for e in args.eval], ignore_index=True) if args.eval else None
    if evals is not None:
        print("each day's model alone, held-out seeds:")
        print(evals.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    curves, head = {}, {}
    for folder in args.folders:
        task, table = read_curve(folder)
        curves[task] = (table, base_means(folder, len(table)))
        print(f"{task} ({folder}):")
        print(table.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
        head[task] = {"days": int(len(table)), "first_time": float(table["mean_episode_time"].iloc[0]),
                      "last_time": float(table["mean_episode_time"].iloc[-1]),
                      "first_interventions": float(table["interventions_per_episode"].iloc[0]),
                      "last_interventions": float(table["interventions_per_episode"].iloc[-1]),
                      "last_factor": float(table["mean_factor"].iloc[-1])}
    print(f"wrote {plot(curves, args.out, evals)}")
    print(json.dumps(head))
    return 0


if __name__ == "__main__":
    sys.exit(main())

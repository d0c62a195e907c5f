"""Training and judging the speed models on rollouts: the conditions, the
table, the failure-rate model's threshold, and ``rtvla train-speed``'s fit.

Every condition runs with the whole post-processing chain on (``CHAIN``:
retimer ``accel_sqp``, the lag-compensating MPC, delay compensation), as a
resumable sweep (``rtvla.analysis.sweep``) in ``out/<task>/<condition>/``:

- ``uniform:F`` -- every step at ``F`` times the demonstration;
- ``schedule:T/F`` -- the hand-made two-factor schedule: transit phases at
  ``T``, every other phase at ``F`` (``speed.transit_factor``);
- ``learned`` / ``learned:PATH`` -- the SpeedAdapter with the task's shipped
  model / the model file ``PATH`` (``speed.factor`` 1: as learned).

The table (``TABLE_COLUMNS``), one row per condition:

- ``episodes``, ``successes``, ``success_rate``;
- ``mean_cycle_time`` (s, of the successes);
- ``speedup`` = demonstration time / mean cycle time;
- ``human_ratio`` = mean cycle time / ``Task.human_time``;
- ``throughput``: successes per hour of robot time, where every episode
  costs its own time (its cycle time if it succeeded, the time of the
  failure otherwise, the scenario's duration if it was never judged) plus
  ``reset_time`` (default ``RESET_TIME``) to put the scene back.

Seeds (kept disjoint; see docs/results/README.md): collection (training)
10000+, threshold choice 20000+, the hand-made schedule's grid search on
training seeds, evaluation 0..99.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from rtvla.analysis.rollout import EpisodeSpec, RolloutError, build_scenario, resolve_task
from rtvla.analysis.speed_dataset import FEATURE_COLUMNS, load_chunks
from rtvla.analysis.sweep import SweepGrid, sweep
from rtvla.models.speed import failure_rate
from rtvla.models.speed.load import load_speed_model
from rtvla.models.tasks import get_task

CHAIN = {"retimer": {"method": "accel_sqp"}, "command": {"kind": "mpc"}, "policy": {"compensate_delays": True}}
# Our estimate of the time a person needs to put a task's scene back and
# restart the robot after an episode (s); it makes failures cost throughput.
RESET_TIME = 10.0
TABLE_COLUMNS = ("task", "condition", "episodes", "successes", "success_rate", "mean_cycle_time", "speedup",
                 "human_ratio", "throughput")


def _yaml(d: dict) -> str:
    return json.dumps(d)  # JSON is YAML


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


@dataclass(frozen=True)
class Condition:
    """One row of the table: its label, the episodes' ``speed.factor`` and
    the scenario overrides beyond ``CHAIN``."""

    name: str
    speed: float
    overrides: dict

    @property
    def folder(self) -> str:
        return "".join(c if c.isalnum() or c in "._-" else "_" for c in self.name.replace(":", "_").replace("/", "_"))


def parse_condition(text: str) -> Condition:
    """``uniform:F``, ``schedule:T/F``, ``learned`` or ``learned:PATH`` (module docstring)."""
    kind, _, arg = text.strip().partition(":")
    try:
        if kind == "uniform":
            return Condition(f"uniform:{float(arg):g}", float(arg), {})
        if kind == "schedule":
            t, _, f = arg.partition("/")
            return Condition(f"schedule:{float(t):g}/{float(f):g}", float(f),
                             {"speed": {"transit_factor": float(t)}})
    except ValueError:
        raise RolloutError(f"condition {text!r}: {kind} needs numbers ({kind}:F or schedule:T/F)") from None
    if kind == "learned":
        speed = {"kind": "learned"}
        if arg:
            path = Path(arg).resolve()
            if not path.is_file():
                raise RolloutError(f"condition {text!r}: model file {str(path)!r} does not exist")
            speed["model"] = str(path)
        return Condition(f"learned:{Path(arg).stem}" if arg else "learned", 1.0, {"speed": speed})
    raise RolloutError(f"condition {text!r} must be uniform:F, schedule:T/F, learned or learned:PATH")


def metrics(episodes: pd.DataFrame, task: str, reset_time: float = RESET_TIME,
            durations: float | None = None) -> dict:
    """The table's numbers (module docstring) for one condition's episodes."""
    t = get_task(task)
    ok = episodes["success"].astype(bool).to_numpy()
    cycle = episodes["cycle_time"].to_numpy(float)
    fail = episodes["failure_time"].to_numpy(float)
    cost = np.where(ok, cycle, np.where(np.isfinite(fail), fail, durations if durations else np.nan))
    n, k = len(episodes), int(ok.sum())
    mean_cycle = float(cycle[ok].mean()) if k else math.nan
    return {"episodes": n, "successes": k, "success_rate": k / n if n else math.nan,
            "mean_cycle_time": mean_cycle, "speedup": t.demo_time / mean_cycle if k else math.nan,
            "human_ratio": mean_cycle / t.human_time if k else math.nan,
            "throughput": 3600.0 * k / float(np.sum(cost + reset_time)) if n else math.nan}


def run_condition(task: str, cond: Condition, seeds, out, plant: str = "lag", jobs: int = 1,
                  progress: bool = True) -> pd.DataFrame:
    """The episodes of ``cond`` on ``seeds`` (a sweep in ``out/<task>/<cond.folder>``)."""
    task = resolve_task(task)[0]
    grid = SweepGrid(tasks=(task,), speeds=(cond.speed,), seeds=tuple(seeds), plant=plant,
                     overrides=_yaml(_merge(CHAIN, cond.overrides)))
    result = sweep(grid, Path(out) / task / cond.folder, jobs=jobs, progress=progress)
    return result.table


def evaluate(task: str, conditions, seeds, out, plant: str = "lag", jobs: int = 1,
             reset_time: float = RESET_TIME, progress: bool = True) -> pd.DataFrame:
    """The table (``TABLE_COLUMNS``) of ``conditions`` (``Condition`` or text) on ``seeds``."""
    rows = []
    for c in conditions:
        cond = parse_condition(c) if isinstance(c, str) else c
        table = run_condition(task, cond, seeds, out, plant, jobs, progress)
        spec = EpisodeSpec(task, cond.speed, seed=int(seeds[0]), plant=plant,
                           overrides=_yaml(_merge(CHAIN, cond.overrides)))
        rows.append({"task": resolve_task(task)[0], "condition": cond.name,
                     **metrics(table, spec.task, reset_time, build_scenario(spec).duration)})
    return pd.DataFrame(rows, columns=list(TABLE_COLUMNS))


def choose_threshold(task: str, model_path, thresholds, seeds, out, plant: str = "lag", jobs: int = 1,
                     reset_time: float = RESET_TIME, progress: bool = True) -> tuple[float, pd.DataFrame]:
    """Run the failure-rate model at each threshold on ``seeds`` (held out
    from its training) and return ``(the threshold of highest throughput,
    the table)``; ties go to the lower threshold (the safer)."""
    model = load_speed_model(model_path)
    if model.kind != "failure_rate":
        raise RolloutError(f"{str(model_path)!r} is a {model.kind} model: only a failure-rate model has a threshold")
    rows = []
    for thr in thresholds:
        path = Path(out) / "threshold_models" / f"{Path(model_path).stem}_t{thr:g}.pt"
        model.with_threshold(float(thr)).save(path, {"threshold_candidate": float(thr)})
        row = evaluate(task, [Condition(f"threshold:{thr:g}", 1.0, {"speed": {"kind": "learned",
                                                                             "model": str(path.resolve())}})],
                       seeds, out, plant, jobs, reset_time, progress).iloc[0].to_dict()
        rows.append({**row, "threshold": float(thr)})
    table = pd.DataFrame(rows)
    best = table.sort_values(["throughput", "threshold"], ascending=[False, True], kind="stable").iloc[0]
    return float(best["threshold"]), table


# ------------------------------------------------------------------ training

def task_chunks(folders, task: str) -> pd.DataFrame:
    """The chunk rows of ``task`` in the collection sweeps ``folders``."""
    task = resolve_task(task)[0]
    table = pd.concat([load_chunks(f) for f in folders], ignore_index=True)
    table = table[table["task"] == task].reset_index(drop=True)
    if not len(table):
        raise RolloutError(f"no chunks of task {task!r} in {list(map(str, folders))}")
    return table


def failure_rate_report(table: pd.DataFrame, model, labels: np.ndarray) -> pd.DataFrame:
    """Per uniform speed: chunks, observed label rate, mean predicted probability,
    and the binary cross-entropy -- to compare training and held-out seeds."""
    p = model.failure_probability(table[list(FEATURE_COLUMNS)].to_numpy(), table["factor"].to_numpy())
    eps = 1e-6
    bce = -(labels * np.log(p + eps) + (1 - labels) * np.log(1 - p + eps))
    df = pd.DataFrame({"speed": table["speed"].to_numpy(), "label": labels.astype(float), "p": p, "bce": bce})
    return df.groupby("speed").agg(chunks=("label", "size"), label_rate=("label", "mean"),
                                   predicted=("p", "mean"), bce=("bce", "mean")).reset_index()


def train_failure_rate(table: pd.DataFrame, config, holdout_fraction: float = 0.25, progress: bool = True):
    """Fit the failure-rate model on ``table``'s chunks; first, the same fit
    on the training seeds only, judged on the held-out rest (the overfitting
    check). Returns ``(model on all seeds, report table, check info)``."""
    labels = failure_rate.failure_labels(table["s_start"], table["failure_s"], config.window)
    seeds = np.array(sorted(table["seed"].unique()))
    n_hold = int(round(holdout_fraction * len(seeds)))
    report = []
    if 0 < n_hold < len(seeds):
        held = set(seeds[-n_hold:].tolist())
        is_held = table["seed"].isin(held).to_numpy()
        tr = table[~is_held]
        m = failure_rate.train(tr[list(FEATURE_COLUMNS)].to_numpy(), tr["factor"].to_numpy(), labels[~is_held],
                               config, progress)
        for name, mask in (("train seeds", ~is_held), ("held-out seeds", is_held)):
            r = failure_rate_report(table[mask], m, labels[mask])
            r.insert(0, "split", name)
            report.append(r)
    model = failure_rate.train(table[list(FEATURE_COLUMNS)].to_numpy(), table["factor"].to_numpy(), labels,
                               config, progress)
    report = pd.concat(report, ignore_index=True) if report else pd.DataFrame()
    info = {"seeds": [int(s) for s in seeds], "held_out_seeds_of_check": [int(s) for s in seeds[-n_hold:]]
            if n_hold else [], "chunks": int(len(table)), "failed_chunks": int(labels.sum())}
    return model, report, info


def coverage_table(chunks: pd.DataFrame) -> pd.DataFrame:
    """Per task and uniform speed of a collection: episodes, success rate,
    chunks, and ``visited`` = the median over episodes of the share of the task's
    demonstration its chunks reached (the last chunk's ``s_start`` over
    ``demo_time``): how much of the task the data at that speed shows --
    the states a failure masks are never visited at that speed."""
    ep = chunks.groupby(["task", "speed", "seed"]).agg(
        reach=("s_start", "max"), demo_time=("demo_time", "first"), success=("success", "first"),
        n=("chunk_id", "size")).reset_index()
    ep["visited"] = np.clip(ep["reach"] / ep["demo_time"], 0, 1)
    return ep.groupby(["task", "speed"]).agg(episodes=("seed", "size"), success_rate=("success", "mean"),
                                             chunks=("n", "sum"), visited=("visited", "median")).reset_index()


def check_table(model_path) -> pd.DataFrame:
    """The overfitting check stored in a failure-rate model file by ``rtvla
    train-speed``: per split (train / held-out collection seeds) and uniform
    speed, chunks, observed failure-label rate, mean predicted probability,
    binary cross-entropy."""
    check = load_speed_model(model_path).training.get("check")
    if not check:
        raise RolloutError(f"{str(model_path)!r} holds no overfitting check")
    return pd.DataFrame(check)


def main(argv=None) -> int:
    """``python -m rtvla.analysis.speed_eval coverage COLLECTION_DIR [--out CSV]`` or
    ``... check MODEL.pt [--out CSV]``: print (and write) the table."""
    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("what", choices=("coverage", "check"))
    ap.add_argument("source", help="a collection sweep folder (coverage) or a model file (check)")
    ap.add_argument("--out", default=None, help="also write the table here (CSV)")
    args = ap.parse_args(argv)
    table = coverage_table(load_chunks(args.source)) if args.what == "coverage" else check_table(args.source)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        table.to_csv(args.out, index=False, float_format="%.4g")
        print(f"  wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

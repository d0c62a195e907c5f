"""``rtvla bound RUN_DIR``: the upper-bound analysis of one run, written to files.

A run folder of ``rtvla simulate`` (``log.parquet``, ``chunks.parquet``,
``frames.parquet``, ``scenario.yaml``) is analysed as it is; a folder that
has only a ``scenario.yaml`` (``rtvla rollout --out DIR`` writes the first
seed's) is first re-simulated from it (every run is a pure function of its
scenario and seed). Written into the output folder:

- ``bound_timeline.png``: the run's speed over time against the control
  bound, each instant tinted by its class, phases marked;
- ``bound_profile.png``: each joint's velocity, acceleration and jerk as a
  share of its limit;
- ``bound_phases.csv``: ``phase_table``;
- ``bound_summary.json``: the time in each class and its share, the sums of
  the per-phase bounds, the largest speed-up per phase kind and the usable
  chunk (closed form at the run's speed, and measured: mean over chunks).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from rtvla.analysis.bound.figures import profile_figure, timeline_figure
from rtvla.analysis.bound.segment import CLASSES, class_times, phase_table, segment_run
from rtvla.analysis.bound.usable_chunk import (kind_limits, measured_usable_chunk, phase_speed_limits,
                                               usable_chunk)
from rtvla.diagrams.closed_loop import run
from rtvla.diagrams.logs import json_safe
from rtvla.diagrams.scenario import load_scenario


class RunDirError(ValueError):
    """A folder that holds no run."""


def load_run(run_dir) -> tuple:
    """``(scenario, log, chunks, frames)`` of a run folder (re-simulated if it has only a scenario)."""
    d = Path(run_dir)
    if not d.is_dir():
        raise RunDirError(f"RUN_DIR {str(d)!r} is not a folder")
    scen = d / "scenario.yaml"
    if not scen.is_file():
        raise RunDirError(f"RUN_DIR {str(d)!r} has no scenario.yaml: not a folder `rtvla simulate` or "
                          f"`rtvla rollout` wrote")
    scenario = load_scenario(str(scen))
    names = ("log", "chunks", "frames")
    if all((d / f"{n}.parquet").is_file() for n in names):
        log, chunks, frames = (pd.read_parquet(d / f"{n}.parquet") for n in names)
        return scenario, log, chunks, frames
    r = run(scenario)
    return scenario, r.log, r.chunks, r.frames


def analyse(scenario, log, chunks, frames) -> dict:
    """``{"segments", "phases", "summary"}`` of one run."""
    seg = segment_run(log, chunks, scenario)
    phases = phase_table(seg, scenario)
    h = scenario.servo_period
    ct = class_times(seg["cls"], h)
    total = sum(ct.values())
    measured = measured_usable_chunk(chunks, frames, scenario)
    speed = scenario.speed.factor
    kinds = kind_limits(phase_speed_limits(scenario))
    summary = {
        "scenario": scenario.name, "task": scenario.task.name, "seed": scenario.seed,
        "speed_factor": speed, "transit_factor": scenario.speed.transit_factor,
        "retimer": scenario.retimer.method, "command": scenario.command.kind, "mode": scenario.executor.mode,
        "analysed_time": total,
        "time": ct, "share": {c: ct[c] / total if total > 0 else float("nan") for c in CLASSES},
        "bound_share": (ct["motion"] + ct["control"]) / total if total > 0 else float("nan"),
        "achieved": float(phases["achieved"].sum()), "motion_bound": float(phases["motion_bound"].sum()),
        "control_bound": float(phases["control_bound"].sum()), "bound": float(phases["bound"].sum()),
        "phases_over_limits": int(phases["over_limits"].sum()),
        "s_control_per_kind": dict(zip(kinds["kind"], kinds["s_control"])),
        "usable_chunk_closed_form": usable_chunk(scenario, speed).as_dict(),
        # The closed form at each measured chunk's own speed and tolerance, like for like.
        "usable_chunk_predicted_mean": float(np.mean([usable_chunk(scenario, sp, tol).usable for sp, tol in
                                                      zip(measured["speed"], measured["tolerance"])]))
        if len(measured) else float("nan"),
        "usable_chunk_measured_mean": float(measured["usable"].mean()) if len(measured) else float("nan"),
        "buried_prefix_measured_mean": float(measured["buried_prefix"].mean()) if len(measured) else float("nan"),
    }
    return {"segments": seg, "phases": phases, "summary": summary}


def bound_run(run_dir, out=None) -> dict:
    """Analyse the run in ``run_dir`` and write the four files into ``out``
    (default: ``run_dir``); returns ``{name: path}`` and the summary."""
    scenario, log, chunks, frames = load_run(run_dir)
    res = analyse(scenario, log, chunks, frames)
    out = Path(out) if out is not None else Path(run_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"timeline": out / "bound_timeline.png", "profile": out / "bound_profile.png",
             "phases": out / "bound_phases.csv", "summary": out / "bound_summary.json"}
    title = f"{scenario.task.name or scenario.name}, seed {scenario.seed}"
    timeline_figure(res["segments"], res["phases"], paths["timeline"], title=title)
    profile_figure(res["segments"], scenario, paths["profile"], title=title)
    res["phases"].to_csv(paths["phases"], index=False)
    paths["summary"].write_text(json.dumps(json_safe(res["summary"]), indent=2, sort_keys=True, allow_nan=False)
                                + "\n")
    return {"paths": paths, "summary": res["summary"], "phases": res["phases"]}


def print_report(result: dict) -> None:
    s = result["summary"]
    print(f"{s['task'] or s['scenario']} (seed {s['seed']}): {s['analysed_time']:.2f} s analysed: "
          + ", ".join(f"{c} {s['time'][c]:.2f} s ({100 * s['share'][c]:.0f} %)" for c in CLASSES))
    print(f"  per phase, summed: achieved {s['achieved']:.2f} s, motion bound {s['motion_bound']:.2f} s, "
          f"control bound {s['control_bound']:.2f} s, bound {s['bound']:.2f} s")
    print("  largest speed-up the control allows per kind: "
          + ", ".join(f"{k} {v:.2f}x" for k, v in s["s_control_per_kind"].items()))
    u = s["usable_chunk_closed_form"]
    print(f"  usable chunk at {s['speed_factor']:g}x in transit: closed form {u['usable']:.3f} s; mean over the "
          f"run's chunks: closed form {s['usable_chunk_predicted_mean']:.3f} s, measured "
          f"{s['usable_chunk_measured_mean']:.3f} s")
    for name, p in result["paths"].items():
        print(f"  wrote {name:<8} {p}")
    print(json.dumps(json_safe({k: s[k] for k in ("bound_share", "share", "achieved", "bound")}), sort_keys=True))


def share_table(rows: list) -> pd.DataFrame:
    """A table of ``analyse`` summaries, one row each (for studies over runs)."""
    return pd.DataFrame([{"task": r["task"], "seed": r["seed"], "speed": r["speed_factor"],
                          "transit": r["transit_factor"], **{f"share_{c}": r["share"][c] for c in CLASSES},
                          "bound_share": r["bound_share"], "achieved": r["achieved"], "bound": r["bound"]}
                         for r in rows])


"""Studies over several runs with the upper-bound analysis (tables for docs/results/).

    python3 -m rtvla.analysis.bound.study shares RUN_DIR... --out CSV
    python3 -m rtvla.analysis.bound.study whatif BASE_DIR=RERUN_DIR... --out CSV
    python3 -m rtvla.analysis.bound.study kinds [--set YAML] --out CSV

``shares``: per run folder, the share of the run's time that is motion-bound,
control-bound and slack (``rtvla bound``'s summary), plus the per-task mean
over runs of the same condition (task, speed factor, transit factor).
``whatif``: per pair, the cycle time the base run predicts under the rerun's
scenario (``rtvla.analysis.bound.whatif.predict_cycle``) beside the rerun's
own cycle time, and the error. ``kinds``: per task (its named scenario,
then ``--set``) and phase kind, the closed form's largest speed-up
(``usable_chunk.kind_limits``) and the usable chunk at 1x and 2x of its
tightest phase. Each prints its table, then one JSON line (``shares``: the
per-condition means; the others: the rows).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

from rtvla.analysis.bound.report import analyse, load_run
from rtvla.analysis.bound.usable_chunk import kind_limits, phase_speed_limits, usable_chunk
from rtvla.analysis.bound.whatif import predict_cycle
from rtvla.analysis.rollout import task_scenarios
from rtvla.diagrams.scenario import load_scenario


def shares(dirs) -> tuple:
    rows = []
    for d in dirs:
        scenario, log, chunks, frames = load_run(d)
        s = analyse(scenario, log, chunks, frames)["summary"]
        ok = bool(log["monitor.outcome"].iloc[-1] > 0.5) if "monitor.outcome" in log else True
        rows.append({"run": Path(d).name, "task": s["task"], "seed": s["seed"], "speed": s["speed_factor"],
                     "transit": s["transit_factor"], "success": ok, "analysed_time": s["analysed_time"],
                     "motion": s["share"]["motion"], "control": s["share"]["control"],
                     "slack": s["share"]["slack"], "bound_share": s["bound_share"],
                     "achieved": s["achieved"], "toppra_bound": s["motion_bound"],
                     "control_bound": s["control_bound"]})
    table = pd.DataFrame(rows)
    means = (table.groupby(["task", "speed", "transit"], sort=True)
             .agg(runs=("run", "size"), successes=("success", "sum"), analysed_time=("analysed_time", "mean"),
                  motion=("motion", "mean"), control=("control", "mean"), slack=("slack", "mean"),
                  bound_share=("bound_share", "mean"))
             .reset_index())
    return table, means


def whatif(pairs) -> pd.DataFrame:
    rows = []
    for base, rerun in pairs:
        sb, log, chunks, frames = load_run(base)
        res = analyse(sb, log, chunks, frames)
        sa, log_a, ch_a, fr_a = load_run(rerun)
        after = analyse(sa, log_a, ch_a, fr_a)["summary"]["analysed_time"]
        predicted = predict_cycle(res["segments"], sb, sa)
        rows.append({"base": Path(base).name, "rerun": Path(rerun).name, "task": sb.task.name,
                     "base_cycle": res["summary"]["analysed_time"], "predicted": predicted, "rerun_cycle": after,
                     "error": predicted / after - 1.0})
    return pd.DataFrame(rows)


def kinds(overrides: str = "") -> pd.DataFrame:
    rows = []
    for task, name in sorted(task_scenarios().items()):
        s = load_scenario(name, overrides or None)
        phases = phase_speed_limits(s)
        for _, k in kind_limits(phases).iterrows():
            tight = phases[phases["kind"] == k["kind"]].sort_values("s_control").iloc[0]
            dwell = tight["dwell"] if tight["precise"] and tight["dwell"] > 0 else float("nan")
            rows.append({"task": task, "kind": k["kind"], "phases": int(k["phases"]),
                         "tolerance": k["tolerance"], "tightest_phase": tight["phase"],
                         "reliable_horizon": tight["reliable_horizon"], "buried_prefix": tight["buried_prefix"],
                         "usable_1x": usable_chunk(s, 1.0, tight["tolerance"], dwell).usable,
                         "usable_2x": usable_chunk(s, 2.0, tight["tolerance"], dwell).usable,
                         "s_control": k["s_control"]})
    return pd.DataFrame(rows)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="what", required=True)
    a = sub.add_parser("shares")
    a.add_argument("dirs", nargs="+")
    a.add_argument("--out", required=True)
    b = sub.add_parser("whatif")
    b.add_argument("pairs", nargs="+", metavar="BASE=RERUN")
    b.add_argument("--out", required=True)
    c = sub.add_parser("kinds")
    c.add_argument("--set", default="")
    c.add_argument("--out", required=True)
    args = p.parse_args(argv)
    pd.set_option("display.width", 200)
    if args.what == "kinds":
        table = kinds(args.set)
        table.to_csv(args.out, index=False)
        print(table.round(4).to_string(index=False))
        print(json.dumps(table.round(4).to_dict(orient="records")))
        return 0
    if args.what == "shares":
        table, means = shares(args.dirs)
        table.to_csv(args.out, index=False)
        means.to_csv(Path(args.out).with_name(Path(args.out).stem + "_means.csv"), index=False)
        print(table.round(3).to_string(index=False))
        print(means.round(3).to_string(index=False))
        print(json.dumps(means.round(4).to_dict(orient="records")))
    else:
        pairs = []
        for item in args.pairs:
            if "=" not in item:
                p.error(f"whatif: {item!r} is not BASE_DIR=RERUN_DIR")
            pairs.append(tuple(item.split("=", 1)))
        table = whatif(pairs)
        table.to_csv(args.out, index=False)
        print(table.round(3).to_string(index=False))
        print(json.dumps(table.round(4).to_dict(orient="records")))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The ablation table of one speed condition: the full chain beside sweeps with one ingredient off.

``python3 -m rtvla.analysis.speed_ablation --task TASK --full DIR --seeds 0-4
NAME=DIR [NAME=DIR ...] [--out CSV]``: ``--full`` is the condition's store
(an ``rtvla evaluate`` condition folder or any sweep) cut to ``--seeds``;
each ``NAME=DIR`` a sweep on the same seeds with one ingredient off. One row
each: ``speed_eval.metrics`` (success, mean cycle time, throughput, ...),
the median cycle time, and the most common first failure (phase and cause).
Ends with one JSON line ``{NAME: {"successes": k, "episodes": n,
"throughput": x}}``.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np
import pandas as pd

from rtvla.analysis.rollout import read_table
from rtvla.analysis.speed_eval import metrics
from rtvla.models.arguments import seed_list  # --seeds as every command reads it


def ablation_rows(task: str, full, seeds, others: dict) -> pd.DataFrame:
    """One row per condition (``full`` first, then ``others`` {name: folder})."""
    rows = []
    for name, folder in [("full chain", full)] + list(others.items()):
        t = read_table(folder)
        t = t[t["seed"].isin(seeds)]
        if len(t) != len(seeds):
            raise SystemExit(f"speed_ablation: {folder} holds {len(t)} of the {len(seeds)} seeds")
        f = t[~t["success"].astype(bool)]
        top = (f["failure_phase"] + " (" + f["failure_cause"] + ")").value_counts()
        ok = t["success"].astype(bool)
        rows.append({"condition": name, **metrics(t, task),
                     "median_cycle_time": float(np.median(t.loc[ok, "cycle_time"])) if ok.any() else np.nan,
                     "top_failure": top.index[0] if len(top) else ""})
    return pd.DataFrame(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", required=True)
    ap.add_argument("--full", required=True, help="the full-chain store")
    ap.add_argument("--seeds", required=True, help="e.g. 0-4")
    ap.add_argument("others", nargs="+", metavar="NAME=DIR")
    ap.add_argument("--out", default=None, help="CSV")
    args = ap.parse_args(argv)
    others = dict(o.split("=", 1) for o in args.others)
    try:
        seeds = seed_list(args.seeds)
    except ValueError as e:
        ap.error(str(e))
    table = ablation_rows(args.task, args.full, seeds, others)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    if args.out:
        table.to_csv(args.out, index=False, float_format="%.4g")
        print(f"  wrote {args.out}")
    print(json.dumps({r.condition: {"successes": int(r.successes), "episodes": int(r.episodes),
                                    "throughput": float(r.throughput)} for r in table.itertuples()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())

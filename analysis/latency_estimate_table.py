"""The fixed vs online latency estimate, side by side, from a sweep's episode table.

    python3 analysis/latency_estimate_table.py SWEEP_DIR

SWEEP_DIR: an ``rtvla sweep`` folder with an ``executor.latency_estimate``
axis (docs/results/latency_estimate.md gives the command). Prints one
markdown row per estimate -- episodes, successes, median cycle time of the
successes, the largest ``max_splice_late``, the median and largest
``splice_jump_ratio``, pauses -- then ONE JSON line with the same numbers.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

AXIS = "executor.latency_estimate"


def table(episodes: pd.DataFrame) -> list[dict]:
    rows = []
    for estimate, g in episodes.groupby(AXIS, sort=True):
        ok = g[g["success"].astype(bool)]
        rows.append({"latency_estimate": estimate, "episodes": int(len(g)), "successes": int(len(ok)),
                     "median_cycle_time": float(ok["cycle_time"].median()) if len(ok) else float("nan"),
                     "max_splice_late": float(g["max_splice_late"].max()),
                     "median_splice_late": float(g["max_splice_late"].median()),
                     "median_jump_ratio": float(g["splice_jump_ratio"].median()),
                     "max_jump_ratio": float(g["splice_jump_ratio"].max()),
                     "episodes_jump_ratio_over_1": int((g["splice_jump_ratio"] > 1.0 + 1e-9).sum()),
                     "pauses": int(g["n_pauses"].sum()), "faults": int(g["n_faults"].sum()),
                     "failures": "; ".join(f"seed {int(r.seed)}: {r.failure_cause} ({r.failure_faults or 'no fault'})"
                                           for r in g.itertuples() if not r.success)})
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sweep_dir", type=Path)
    args = p.parse_args(argv)
    episodes = pd.read_parquet(args.sweep_dir / "episodes.parquet")
    rows = table(episodes)
    print("| estimate | episodes | successes | median cycle time (s) | max splice late (s), largest / median "
          "| splice jump ratio, median / largest | episodes with ratio > 1 | pauses | faults |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['latency_estimate']} | {r['episodes']} | {r['successes']} | {r['median_cycle_time']:.2f} "
              f"| {r['max_splice_late']:.3f} / {r['median_splice_late']:.3f} "
              f"| {r['median_jump_ratio']:.3f} / {r['max_jump_ratio']:.3f} | {r['episodes_jump_ratio_over_1']} "
              f"| {r['pauses']} | {r['faults']} |")
    for r in rows:
        print(f"failures ({r['latency_estimate']}): {r['failures'] or 'none'}")
    print(json.dumps(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

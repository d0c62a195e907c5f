"""Wall time of one sweep grid through Ray beside the local process pool.

    python3 -m rtvla.analysis.bench_ray_sweep [--task latch] [--speeds 1,2,3] [--episodes 100]
        [--plant lag] [--set YAML] [--jobs 2]

Runs the grid twice into fresh folders, once with the local pool and once on
a local Ray of ``--jobs`` CPUs (``rtvla.analysis.ray_backend``), and checks
that the two episode tables agree row for row (but for the wall-clock
columns). Table: episodes, wall time, episodes per minute per back-end.
Last line, JSON: ``{"episodes", "grid", "local_s", "ray_s", "ray_over_local",
"rows_identical", "jobs", "load_1min_before", "load_1min_after"}``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

from rtvla.analysis.ray_backend import WALL_CLOCK_COLUMNS
from rtvla.analysis.sweep import SweepGrid, sweep


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--task", default="latch")
    p.add_argument("--speeds", default="1,2,3")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--plant", default="lag")
    p.add_argument("--set", default="{duration: 4.0}", help="overrides (default: 4 s episodes)")
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args(argv)
    grid = SweepGrid(tasks=(args.task,), speeds=tuple(float(x) for x in args.speeds.split(",")),
                     episodes=args.episodes, plant=args.plant, overrides=args.set)
    n = len(grid.specs())
    load0 = os.getloadavg()[0]
    times, tables = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for backend in ("local", "ray"):
            t = time.perf_counter()
            r = sweep(grid, Path(tmp) / backend, jobs=args.jobs, progress=True, backend=backend)
            times[backend] = time.perf_counter() - t
            tables[backend] = r.table.drop(columns=[c for c in WALL_CLOCK_COLUMNS if c in r.table.columns])
            if r.n_run != n:
                raise RuntimeError(f"{backend}: ran {r.n_run} of {n} episodes")
    try:
        pd.testing.assert_frame_equal(tables["local"], tables["ray"])
        identical = True
    except AssertionError:
        identical = False
    print(f"sweep of {n} episodes ({args.task}, speeds {args.speeds}, plant {args.plant}, --set {args.set!r}), "
          f"{args.jobs} workers")
    print(f"{'back-end':<10}{'wall s':>10}{'episodes/min':>15}")
    for b in ("local", "ray"):
        print(f"{b:<10}{times[b]:>10.1f}{60 * n / times[b]:>15.1f}")
    print(f"rows identical (but for {', '.join(WALL_CLOCK_COLUMNS)}): {identical}")
    print(json.dumps({"episodes": n, "grid": {"task": args.task, "speeds": args.speeds, "plant": args.plant,
                                              "set": args.set}, "local_s": times["local"], "ray_s": times["ray"],
                      "ray_over_local": times["ray"] / times["local"], "rows_identical": identical,
                      "jobs": args.jobs, "load_1min_before": load0, "load_1min_after": os.getloadavg()[0]}))
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())

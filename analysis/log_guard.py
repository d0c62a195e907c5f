"""Guard a change by its logs: run a fixed set of episodes, then compare two such sets.

``python3 analysis/log_guard.py run DIR`` runs every named scenario and four
variants that switch on the other code paths (MPC with both back-ends,
``accel_sqp``, ``paper_qp``, ``toppra``, the transit schedule, naive and
synchronous execution, delay compensation) and writes each episode's files
(``rtvla simulate``'s) under ``DIR/<name>/``. It uses only what every rtvla
version has (``load_scenario``, ``run``, ``save_episode``), so the file can be
run with an older install to make the "before" set.

``python3 analysis/log_guard.py compare BASE NEW [--added-columns]`` checks
every parquet table with ``pandas.testing.assert_frame_equal`` (exact) and
every summary key but the wall-clock ones. ``--added-columns``: NEW may add
columns and keys (a feature that logs more); everything BASE has must still
be identical. Prints one line per difference, then a count; exit 1 on any.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pandas as pd

from rtvla.diagrams.closed_loop import run
from rtvla.diagrams.logs import save_episode
from rtvla.diagrams.scenario import load_scenario

NAMED = ("default", "fast3x", "fixture", "lag", "latch", "mpc3x", "shirt")
VARIANTS = {
    "fixture_lag_chain": ("fixture", "{plant: {kind: lag}, speed: {factor: 2.0}, retimer: {method: accel_sqp}, "
                                     "command: {kind: mpc}}"),
    "latch_lag_paperqp": ("latch", "{plant: {kind: lag}, speed: {factor: 2.0, transit_factor: 3.0}, "
                                   "retimer: {method: paper_qp}, command: {kind: mpc, backend: osqp}}"),
    "shirt_lag_naive": ("shirt", "{plant: {kind: lag}, speed: {factor: 1.5}, executor: {mode: naive}, "
                                 "retimer: {method: toppra}}"),
    "default_sync": ("default", "{executor: {mode: sync}, command: {kind: mpc}, policy: {compensate_delays: true}}"),
}
WALL_CLOCK = ("wall_time", "realtime_factor")


def run_set(out: Path) -> None:
    for name, (scenario, overrides) in [(n, (n, "{}")) for n in NAMED] + list(VARIANTS.items()):
        save_episode(run(load_scenario(scenario, overrides)), out / name)
        print(name, flush=True)


def compare(base: Path, new: Path, added_columns: bool = False) -> int:
    """The number of tables and summaries that differ (printed)."""
    bad = n = 0
    for f in sorted(base.glob("*/*.parquet")):
        a, b = pd.read_parquet(f), pd.read_parquet(new / f.relative_to(base))
        n += 1
        try:
            pd.testing.assert_frame_equal(a, b[a.columns] if added_columns else b, check_exact=True)
        except (AssertionError, KeyError) as e:
            bad += 1
            print(f"differs: {f.relative_to(base)}: {' '.join(str(e).split())[:300]}")
    for f in sorted(base.glob("*/summary.json")):
        a, b = (json.loads(p.read_text()) for p in (f, new / f.relative_to(base)))
        keys = set(a) | (set() if added_columns else set(b))
        diff = sorted(k for k in keys - set(WALL_CLOCK) if a.get(k) != b.get(k))
        if diff:
            bad += 1
            print(f"differs: {f.relative_to(base)}: {', '.join(diff)}")
    print(f"{n} tables compared, {bad} tables or summaries differ")
    return bad


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="what", required=True)
    r = sub.add_parser("run", help="run the episodes into DIR")
    r.add_argument("dir", type=Path)
    c = sub.add_parser("compare", help="compare two sets")
    c.add_argument("base", type=Path)
    c.add_argument("new", type=Path)
    c.add_argument("--added-columns", action="store_true", help="NEW may add columns and summary keys")
    a = p.parse_args(argv)
    if a.what == "run":
        run_set(a.dir)
        return 0
    return 1 if compare(a.base, a.new, a.added_columns) else 0


if __name__ == "__main__":
    sys.exit(main())

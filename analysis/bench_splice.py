"""Command jumps at chunk boundaries: real-time chunking vs naive asynchronous execution.

For each executor mode, on the same seeded task episodes, the largest
step-to-step change of the reference at a chunk splice (``splice_step_max``)
against the largest change inside chunks (``chunk_step_max``), both measured on
the logged reference (``rtvla.diagrams.summary.splice_steps``). An episode
"has a jump" when its splice step exceeds its in-chunk step (ratio > 1).

Runs the episodes (``rtvla.analysis.rollout.run_specs``, worker processes), or
with ``--tables`` reads episode tables written by ``rtvla rollout`` /
``rtvla sweep`` (``episodes.parquet``) and compares the modes found there.

Prints one row per (task, speed, mode) and ends with one line of JSON:
``{"<task> <speed>x <mode>": {"episodes": n, "with_jump": fraction of episodes
with a jump, "median_ratio": median of splice/in-chunk, "max_ratio": ...,
"median_splice_step": rad, "median_chunk_step": rad}, ...}``.

Usage: ``python -m rtvla.analysis.bench_splice [--task latch] [--speed 1]
[--modes rtc naive] [--episodes 100] [--plant lag] [--jobs 2]`` or
``python -m rtvla.analysis.bench_splice --tables DIR_OR_PARQUET ...``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from rtvla.analysis.rollout import EpisodeSpec, run_specs


def compare(table: pd.DataFrame) -> dict:
    """The per-(task, speed, mode) figures of the module docstring, from an episode table."""
    out = {}
    for (task, speed, mode), g in table.groupby(["task", "speed", "mode"], sort=True):
        ratio = (g["splice_step_max"] / g["chunk_step_max"]).to_numpy(dtype=float)
        ok = np.isfinite(ratio)
        out[f"{task} {speed:g}x {mode}"] = {
            "episodes": int(len(g)),
            "measured": int(ok.sum()),
            "with_jump": float(np.mean(ratio[ok] > 1.0)) if ok.any() else float("nan"),
            "median_ratio": float(np.median(ratio[ok])) if ok.any() else float("nan"),
            "max_ratio": float(np.max(ratio[ok])) if ok.any() else float("nan"),
            "median_splice_step": float(g["splice_step_max"].median()),
            "median_chunk_step": float(g["chunk_step_max"].median()),
        }
    return out


def _read(path: str) -> pd.DataFrame:
    p = Path(path)
    if p.is_dir():
        p = p / "episodes.parquet"
    if not p.exists():
        raise SystemExit(f"bench_splice: no episode table at {p}")
    t = pd.read_parquet(p)
    missing = [c for c in ("task", "speed", "mode", "splice_step_max", "chunk_step_max") if c not in t.columns]
    if missing:
        raise SystemExit(f"bench_splice: {p} has no column(s) {missing}")
    return t


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--tables", nargs="+", metavar="PATH", help="episode tables (or sweep folders) to read instead")
    p.add_argument("--task", default="latch")
    p.add_argument("--speed", type=float, default=1.0)
    p.add_argument("--modes", nargs="+", default=["rtc", "naive"])
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--plant", default="lag", choices=("lag", "arm"))
    p.add_argument("--jobs", type=int, default=2)
    a = p.parse_args(argv)
    if a.tables:
        table = pd.concat([_read(x) for x in a.tables], ignore_index=True)
    else:
        specs = [EpisodeSpec(a.task, a.speed, m, seed, a.plant) for m in a.modes for seed in range(a.episodes)]
        table = pd.DataFrame([row for _, row in run_specs(specs, a.jobs, desc="splice")])
    out = compare(table)
    print(f"{'condition':<34} {'episodes':>8} {'with jump':>9} {'median ratio':>12} {'max ratio':>9} "
          f"{'splice step':>11} {'in-chunk':>9}  (rad, medians)")
    for k, v in out.items():
        print(f"{k:<34} {v['episodes']:>8} {v['with_jump']:>9.0%} {v['median_ratio']:>12.2f} {v['max_ratio']:>9.2f} "
              f"{v['median_splice_step']:>11.4f} {v['median_chunk_step']:>9.4f}")
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()

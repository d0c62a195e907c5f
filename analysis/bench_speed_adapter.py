"""Benchmark: the learned SpeedAdapter's work per chunk, on one CPU core.

Per chunk the adapter computes the chunk's features
(``rtvla.models.speed.features.chunk_features``: forward kinematics of 11
waypoints and the reading, a few numpy reductions) and asks its model for a
factor (``model.factor``: one network call; the failure-rate model scores
all its candidate factors in that one call). This times
``SpeedAdapter.speed_model(chunk)`` -- features, model and clipping, what the
adapter's output port computes -- on chunks a surrogate VLA made for each
task, for each model file given (default: the shipped ones), pinned to one
core with one torch thread. Median and p99 over ``--repeat`` calls per chunk
(one untimed call first). The machine is shared: p99 moves with other load.

Prints a table, then ONE JSON line:
``{"bench": "speed_adapter", "models": [{"model", "kind", "median_ms", "p99_ms"}...],
"worst_median_ms", "budget_ms": 0.5}``.

Run: ``python -m rtvla.analysis.bench_speed_adapter [--models A.pt,B.pt] [--repeat 50]``
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
import torch

from rtvla.models import arm
from rtvla.models.arm_kinematics import ToolKinematics
from rtvla.models.speed.load import load_speed_model, shipped_model_path
from rtvla.models.surrogate_vla import SurrogateVla
from rtvla.models.tasks import get_task
from rtvla.systems.messages import ActionChunk
from rtvla.systems.server.speed_adapter import SpeedAdapter

TASKS = ("pick_and_latch", "place_into_fixture", "shirt_folding")
BUDGET_MS = 0.5


def task_chunks(task_name: str, kin, n: int = 20, seed: int = 0) -> list:
    """``n`` chunks along the task, from a surrogate VLA looking at the true objects."""
    task = get_task(task_name)
    vla = SurrogateVla(task, arm.HOME_Q, 50, 0.025, seed=seed, kinematics=kin)
    objects = task.sample_objects(seed)
    truth = np.concatenate([objects[o] for o in task.object_names])
    out, q = [], np.array(arm.HOME_Q)
    for k, s in enumerate(np.linspace(0.0, task.demo_time - 1.3, n)):
        reading = np.concatenate([[0.1 * k], q])
        w = vla.make_chunk(s, q, np.concatenate([q, truth]), reading)
        out.append(ActionChunk(chunk_id=k + 1, request_id=k + 1, waypoints=w, dt_demo=0.025, s_start=s,
                               t_start=0.1 * k + 0.07, t_request=0.1 * k, t_answer=0.1 * k + 0.05, frame_index=k,
                               frame_stamp=0.1 * k - 0.03, reading_stamp=reading[0], reading=reading,
                               perceived=vla.perceived()))
        q = w[10]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", default=None, help="comma-separated model files (default: the shipped ones)")
    ap.add_argument("--repeat", type=int, default=50)
    args = ap.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    torch.set_num_threads(1)
    kin = ToolKinematics()
    if args.models:
        paths = [(None, p) for p in args.models.split(",")]
    else:
        paths = [(t, shipped_model_path(t)) for t in TASKS]
    results = []
    print(f"{'model':<40} {'kind':<13} {'median ms':>10} {'p99 ms':>8}")
    for task, path in paths:
        model = load_speed_model(path)
        adapter = SpeedAdapter(1.0, model=model, cap=4.0, kinematics=kin)
        chunks = task_chunks(task or "pick_and_latch", kin)
        times = []
        for c in chunks:
            adapter.speed_model(c)  # untimed first call
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                adapter.speed_model(c)
                times.append(time.perf_counter() - t0)
        ms = 1e3 * np.array(times)
        r = {"model": str(path), "kind": model.kind, "median_ms": round(float(np.median(ms)), 4),
             "p99_ms": round(float(np.percentile(ms, 99)), 4)}
        results.append(r)
        print(f"{os.path.basename(str(path)):<40} {r['kind']:<13} {r['median_ms']:>10.3f} {r['p99_ms']:>8.3f}")
    worst = max(r["median_ms"] for r in results)
    print(f"worst median {worst:.3f} ms per chunk; budget {BUDGET_MS} ms: {'met' if worst <= BUDGET_MS else 'NOT met'}")
    print(json.dumps({"bench": "speed_adapter", "models": results, "worst_median_ms": worst, "budget_ms": BUDGET_MS}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

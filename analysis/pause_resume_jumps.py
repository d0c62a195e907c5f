"""Do resumes after a pause jump? The splices that ended a pause, and their jumps.

    python3 analysis/pause_resume_jumps.py [--seeds 0-9 as N]

Runs pick_and_latch at 2x with the chain on (as docs/results/latency_estimate.md),
lognormal latency with 3 % stalls, ``executor.deadline: 3``, both latency
estimates, seeds 0..N-1; for each episode prints the splices that ended a
pause (the executor was paused the tick before) and the largest of their
jumps over the episode's ``chunk_step_max``; ends with ONE JSON line.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from rtvla.diagrams.closed_loop import run
from rtvla.diagrams.scenario import load_scenario

OVERRIDES = ("{plant: {kind: lag}, speed: {factor: 2.0}, seed: %d, retimer: {method: accel_sqp}, "
             "command: {kind: mpc}, policy: {compensate_delays: true, latency: {kind: lognormal, mean: 0.06, "
             "spread: 0.04}}, executor: {deadline: 3.0, latency_estimate: %s}, faults: {inference_stall: {rate: 0.03}}}")


def resume_jumps(seed: int, estimate: str) -> tuple[int, float]:
    """(splices that ended a pause, their largest jump / chunk_step_max) of one episode."""
    r = run(load_scenario("latch", OVERRIDES % (seed, estimate)))
    t = r.log.index.to_numpy() if "time" not in r.log.columns else r.log["time"].to_numpy()
    paused = r.log["executor.paused"].to_numpy()
    spliced = r.chunks[(r.chunks["step"] == 0) & (r.chunks["rejected"] == "")]
    jumps = [float(x.jump) for x in spliced.itertuples()
             if paused[max(0, int(np.searchsorted(t, x.t_splice - 1e-9)) - 2)] > 0.5]
    return len(jumps), (max(jumps) / r.summary["chunk_step_max"]) if jumps else 0.0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=10)
    args = p.parse_args(argv)
    rows = []
    print(f"{'seed':>4} {'estimate':>8} {'resumes':>7} {'largest jump / chunk step':>26}")
    for seed in range(args.seeds):
        for estimate in ("fixed", "online"):
            n, ratio = resume_jumps(seed, estimate)
            rows.append({"seed": seed, "estimate": estimate, "resumes": n, "jump_ratio": ratio})
            print(f"{seed:>4} {estimate:>8} {n:>7} {ratio:>26.3g}")
    print(json.dumps({"resumes": sum(r["resumes"] for r in rows),
                      "largest_jump_ratio": max(r["jump_ratio"] for r in rows), "episodes": rows}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

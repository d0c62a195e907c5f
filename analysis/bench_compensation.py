"""The effect of delay compensation on a task, with vs without, on the same seeds.

Runs ``--episodes`` seeded episodes of a task scenario at each ``--speeds``
factor, once with the policy pairing each frame with the joint reading of its
true exposure (``policy.compensate_delays: true``, the paper's section 3.2)
and once with the newest reading (the baseline), and prints the success rate
and where the failures happen. Episodes run in ``--jobs`` worker processes
(``rtvla.analysis.rollout.run_specs``, as ``rtvla sweep`` does).

Ends with one line of JSON: ``{"<speed>x": {"with": rate, "without": rate}, ...,
"task": name, "episodes": n, "plant": kind, "mode": mode}`` (rates in [0, 1]).

Usage: ``python -m rtvla.analysis.bench_compensation [--scenario fixture]
[--episodes 20] [--speeds 1 3] [--plant lag] [--mode rtc] [--jobs 2]``
"""

from __future__ import annotations

import argparse
import collections
import json

from rtvla.analysis.rollout import MODES, EpisodeSpec, run_specs


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scenario", default="fixture", help="a task scenario (default fixture)")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--speeds", type=float, nargs="+", default=[1.0, 3.0])
    p.add_argument("--plant", default="lag", choices=("lag", "arm"))
    p.add_argument("--mode", default="rtc", choices=MODES)
    p.add_argument("--jobs", type=int, default=2)
    a = p.parse_args(argv)
    specs = [EpisodeSpec(a.scenario, sp, a.mode, seed, a.plant, grid=(("policy.compensate_delays", c),))
             for sp in a.speeds for c in (True, False) for seed in range(a.episodes)]
    by = collections.defaultdict(list)
    for spec, row in run_specs(specs, a.jobs, desc="compensation"):
        by[(spec.speed, dict(spec.grid)["policy.compensate_delays"])].append(row)
    out = {"task": specs[0].task, "episodes": a.episodes, "plant": a.plant, "mode": a.mode}
    print(f"{'speed':>6} {'compensation':>13} {'success':>8}  failures (phase, cause: count)")
    for sp in a.speeds:
        out[f"{sp:g}x"] = {}
        for c in (True, False):
            v = by[(float(sp), c)]
            ok = sum(r["success"] for r in v)
            fails = collections.Counter(f"{r['failure_phase']}, {r['failure_cause']}" for r in v if not r["success"])
            print(f"{sp:>5g}x {'with' if c else 'without':>13} {ok:>4}/{len(v):<3}  "
                  + "; ".join(f"{k}: {n}" for k, n in fails.most_common(3)))
            out[f"{sp:g}x"]["with" if c else "without"] = ok / len(v)
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()

"""The effect of delay compensation on a task, with vs without, on the same seeds.

Runs ``--episodes`` seeded episodes of a task scenario at each ``--speeds``
factor, once with the policy pairing each frame with the joint reading of its
true exposure (``policy.compensate_delays: true``, the paper's section 3.2)
and once with the newest reading (the baseline), and prints the success rate
and where the failures happen. Episodes run in ``--jobs`` worker processes.

Ends with one line of JSON: ``{"<speed>x": {"with": rate, "without": rate}, ...,
"task": name, "episodes": n, "plant": kind}`` (rates in [0, 1]).

Usage: ``python -m rtvla.analysis.bench_compensation [--scenario fixture]
[--episodes 20] [--speeds 1 3] [--plant lag] [--jobs 2]``
"""

from __future__ import annotations

import argparse
import collections
import json
from concurrent.futures import ProcessPoolExecutor


def _episode(args):
    from rtvla.diagrams.closed_loop import run
    from rtvla.diagrams.scenario import load_scenario

    name, plant, speed, compensate, seed = args
    s = load_scenario(name, f"{{plant: {{kind: {plant}}}, speed: {{factor: {speed}}}, seed: {seed}, "
                            f"policy: {{compensate_delays: {str(compensate).lower()}}}}}")
    r = run(s).summary
    return speed, compensate, seed, r["outcome"], r["failure_phase"], r["failure_cause"]


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scenario", default="fixture", help="a task scenario (default fixture)")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--speeds", type=float, nargs="+", default=[1.0, 3.0])
    p.add_argument("--plant", default="lag", choices=("lag", "arm"))
    p.add_argument("--jobs", type=int, default=2)
    a = p.parse_args(argv)
    jobs = [(a.scenario, a.plant, sp, c, seed) for sp in a.speeds for c in (True, False) for seed in range(a.episodes)]
    with ProcessPoolExecutor(a.jobs) as ex:
        results = list(ex.map(_episode, jobs))
    by = collections.defaultdict(list)
    for r in results:
        by[(r[0], r[1])].append(r)
    out = {"task": a.scenario, "episodes": a.episodes, "plant": a.plant}
    print(f"{'speed':>6} {'compensation':>13} {'success':>8}  failures (phase, cause: count)")
    for sp in a.speeds:
        out[f"{sp:g}x"] = {}
        for c in (True, False):
            v = by[(sp, c)]
            ok = sum(x[3] == "success" for x in v)
            fails = collections.Counter(f"{x[4]}, {x[5]}" for x in v if x[3] != "success")
            print(f"{sp:>5g}x {'with' if c else 'without':>13} {ok:>4}/{len(v):<3}  "
                  + "; ".join(f"{k}: {n}" for k, n in fails.most_common(3)))
            out[f"{sp:g}x"]["with" if c else "without"] = ok / len(v)
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()

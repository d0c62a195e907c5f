"""The paper's "velocity, acceleration and jerk before and after post-processing", on a run.

    python3 -m rtvla.analysis.bound.trajcompare RUN_DIR --out PNG

RUN_DIR: a folder ``rtvla simulate`` wrote (a shirt-folding run with the
retimer and the MPC, in the paper). Before: the policy's output -- the
executed path as a function of demonstration time -- squeezed uniformly
into the same total time as the run; after: the run itself, as the arm
moved (``rtvla.analysis.bound.figures.postprocessing_figure``). Prints the
peak and RMS of each quantity over all joints before and after, then one
JSON line: ``{"run", "duration", "peak": {"before", "after"}, "rms": {...}}``
(rad/s, rad/s^2, rad/s^3).
"""

from __future__ import annotations

import argparse
import json

from rtvla.analysis.bound.figures import postprocessing_figure
from rtvla.analysis.bound.report import load_run
from rtvla.analysis.bound.segment import run_end


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--out", required=True, metavar="PNG")
    args = p.parse_args(argv)
    scenario, log, _, _ = load_run(args.run_dir)
    end = run_end(log)
    path, stats = postprocessing_figure(log, scenario, args.out, t_end=end,
                                        title=f"{scenario.task.name or scenario.name}: {end:.1f} s, "
                                              f"{scenario.retimer.method} + {scenario.command.kind}")
    print(f"{'':14}{'before':>12}{'after':>12}   (peak over joints; RMS below)")
    for k, name in (("v", "velocity"), ("a", "acceleration"), ("j", "jerk")):
        print(f"{name:<14}{stats['peak']['before'][k]:>12.3f}{stats['peak']['after'][k]:>12.3f}")
        print(f"{'  rms':<14}{stats['rms']['before'][k]:>12.3f}{stats['rms']['after'][k]:>12.3f}")
    print(f"wrote {path}")
    print(json.dumps({"run": str(args.run_dir), "duration": end, **stats}, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Benchmark: real-time factor of the closed loop, ArmPlant and LagPlant.

Runs one episode of each plant (default 60 s of simulated time, the default
scenario otherwise) ``--repeat`` times in this process, one core, and reports
the best and median wall time. Building the diagram is not timed (a sweep
builds once and resets); the simulation loop is, logging included.

Goal (issue 2): >= 20x real time with ArmPlant at a 1 ms plant step and
>= 100x with LagPlant.

Prints a table, then one line of JSON with the headline figures:

- ``arm_rtf`` / ``lag_rtf``: real-time factor (simulated s per wall s) of
  the best run, ArmPlant / LagPlant;
- ``arm_rtf_median`` / ``lag_rtf_median``: the same for the median run;
- ``arm_us_per_tick`` / ``lag_us_per_tick``: wall microseconds per servo tick
  (best run);
- ``duration``: simulated seconds per episode; ``plant_step``: ArmPlant's step (s).

Usage: ``python -m rtvla.analysis.bench_sim [--duration 60] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import json
import statistics

from rtvla.diagrams.closed_loop import build, simulate
from rtvla.diagrams.scenario import load_scenario


def measure(plant: str, duration: float, repeat: int) -> dict:
    scenario = load_scenario("default", f"{{plant: {{kind: {plant}}}, duration: {duration}}}")
    walls = []
    for _ in range(repeat):
        loop = build(scenario)
        _, wall = simulate(loop, progress_step=duration)
        walls.append(wall)
    best = min(walls)
    ticks = duration / scenario.servo_period
    return {"best": best, "median": statistics.median(walls), "rtf": duration / best,
            "rtf_median": duration / statistics.median(walls), "us_per_tick": best / ticks * 1e6,
            "plant_step": scenario.plant.plant_step}


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=60.0, help="simulated seconds per episode (default 60)")
    p.add_argument("--repeat", type=int, default=3, help="runs per plant (default 3)")
    a = p.parse_args(argv)
    arm = measure("arm", a.duration, a.repeat)
    lag = measure("lag", a.duration, a.repeat)
    print(f"{'plant':<10} {'best wall (s)':>14} {'median (s)':>11} {'x real time':>12} {'us/tick':>9}  goal")
    print(f"{'ArmPlant':<10} {arm['best']:>14.3f} {arm['median']:>11.3f} {arm['rtf']:>12.1f} "
          f"{arm['us_per_tick']:>9.1f}  >= 20x (plant step {arm['plant_step'] * 1e3:g} ms)")
    print(f"{'LagPlant':<10} {lag['best']:>14.3f} {lag['median']:>11.3f} {lag['rtf']:>12.1f} "
          f"{lag['us_per_tick']:>9.1f}  >= 100x")
    result = {"arm_rtf": round(arm["rtf"], 2), "arm_rtf_median": round(arm["rtf_median"], 2),
              "arm_us_per_tick": round(arm["us_per_tick"], 1), "lag_rtf": round(lag["rtf"], 2),
              "lag_rtf_median": round(lag["rtf_median"], 2), "lag_us_per_tick": round(lag["us_per_tick"], 1),
              "duration": a.duration, "plant_step": arm["plant_step"]}
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()

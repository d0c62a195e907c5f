"""Benchmark: real-time factor of the closed loop, ArmPlant and LagPlant.

Runs one episode of each plant (default 60 s of simulated time, the default
scenario otherwise) ``--repeat`` times in this process, one core, and reports
the best and median wall time. Building the diagram is not timed (a sweep
builds once and resets); the simulation loop is, logging included.

Goal: >= 20x real time with ArmPlant at a 1 ms plant step and
>= 100x with LagPlant.

Prints a table, then one line of JSON with the headline figures:

- ``arm_rtf`` / ``lag_rtf``: real-time factor (simulated s per wall s) of
  the best run, ArmPlant / LagPlant;
- ``arm_rtf_median`` / ``lag_rtf_median``: the same for the median run;
- ``arm_us_per_tick`` / ``lag_us_per_tick``: wall microseconds per servo tick
  (best run);
- ``duration``: simulated seconds per episode; ``plant_step``: ArmPlant's step (s);
- ``arm_cpu_us_per_tick`` / ``lag_cpu_us_per_tick``: process CPU microseconds
  per servo tick (median run). Our machines are shared: when other jobs hold
  the cores, wall time grows with the time the process spends waiting while
  CPU time grows far less, so comparing CPU time of runs made back to back
  separates a change from the load (the goal itself is on wall time);
- ``load_avg``: the 1-minute load average when the benchmark started and
  ended (more than ~1 per core means the wall figures are inflated);
- ``set``: the ``--set`` overrides the runs used ("" for the default scenario).

``--set`` times a variant of the default scenario (YAML overrides, as
``rtvla simulate --set``), e.g. ``--set "{speed: {factor: 3}}"``: a faster
episode asks for more chunks per second, and each chunk costs Python time
(``bench_sim_parts`` prints how much). The plant kind and the duration are
the benchmark's own.

Usage: ``python -m rtvla.analysis.bench_sim [--duration 60] [--repeat 3] [--set YAML]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

from rtvla.diagrams.closed_loop import build, simulate
from rtvla.diagrams.scenario import ScenarioError, apply_overrides, load_scenario, validate


def measure(plant: str, duration: float, repeat: int, overrides: str = "") -> dict:
    scenario = load_scenario("default", overrides)
    scenario = apply_overrides(scenario, f"{{plant: {{kind: {plant}}}, duration: {duration}}}", source="bench_sim")
    validate(scenario)
    walls, cpus = [], []
    for _ in range(repeat):
        loop = build(scenario)
        cpu0 = time.process_time()  # also counts the Simulator's construction: ~ms of ~s
        _, wall = simulate(loop, progress_step=duration)
        cpus.append(time.process_time() - cpu0)
        walls.append(wall)
    best = min(walls)
    ticks = duration / scenario.servo_period
    return {"best": best, "median": statistics.median(walls), "rtf": duration / best,
            "rtf_median": duration / statistics.median(walls), "us_per_tick": best / ticks * 1e6,
            "cpu_us_per_tick": statistics.median(cpus) / ticks * 1e6,
            "plant_step": scenario.plant.plant_step}


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=60.0, help="simulated seconds per episode (default 60)")
    p.add_argument("--repeat", type=int, default=3, help="runs per plant (default 3)")
    p.add_argument("--set", dest="overrides", default="",
                   help='YAML overrides of the default scenario, e.g. "{speed: {factor: 3}}" (default: none)')
    a = p.parse_args(argv)
    try:
        load_scenario("default", a.overrides)
    except ScenarioError as e:
        p.error(f"--set: {e}")
    load_start = os.getloadavg()[0]
    arm = measure("arm", a.duration, a.repeat, a.overrides)
    lag = measure("lag", a.duration, a.repeat, a.overrides)
    if a.overrides:
        print(f"default scenario with --set {a.overrides}")
    load_end = os.getloadavg()[0]
    print(f"{'plant':<10} {'best wall (s)':>14} {'median (s)':>11} {'x real time':>12} {'us/tick':>9} "
          f"{'cpu us/tick':>12}  goal")
    print(f"{'ArmPlant':<10} {arm['best']:>14.3f} {arm['median']:>11.3f} {arm['rtf']:>12.1f} "
          f"{arm['us_per_tick']:>9.1f} {arm['cpu_us_per_tick']:>12.1f}  >= 20x (plant step "
          f"{arm['plant_step'] * 1e3:g} ms)")
    print(f"{'LagPlant':<10} {lag['best']:>14.3f} {lag['median']:>11.3f} {lag['rtf']:>12.1f} "
          f"{lag['us_per_tick']:>9.1f} {lag['cpu_us_per_tick']:>12.1f}  >= 100x")
    print(f"load average (1 min) {load_start:.2f} at start, {load_end:.2f} at end, on {os.cpu_count()} cores")
    result = {"arm_rtf": round(arm["rtf"], 2), "arm_rtf_median": round(arm["rtf_median"], 2),
              "arm_us_per_tick": round(arm["us_per_tick"], 1), "lag_rtf": round(lag["rtf"], 2),
              "lag_rtf_median": round(lag["rtf_median"], 2), "lag_us_per_tick": round(lag["us_per_tick"], 1),
              "arm_cpu_us_per_tick": round(arm["cpu_us_per_tick"], 1),
              "lag_cpu_us_per_tick": round(lag["cpu_us_per_tick"], 1),
              "load_avg": [round(load_start, 2), round(load_end, 2)],
              "duration": a.duration, "plant_step": arm["plant_step"], "set": a.overrides}
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()

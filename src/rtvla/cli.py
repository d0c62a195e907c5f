"""The ``rtvla`` command line.

Commands:

- ``rtvla simulate --scenario NAME [--set YAML] --out DIR``: run one closed-loop
  episode and write its logs (see README, "Output files").
- ``rtvla scenarios [NAME]``: list the named scenarios, or print one resolved.

Every command is a thin layer over the library (``rtvla.diagrams``), so what
it does can be done from Python too.
"""

from __future__ import annotations

import argparse
import sys

from rtvla.diagrams.scenario import ScenarioError, dump_scenario, load_scenario, scenario_names


def _simulate(args) -> int:
    from tqdm import tqdm

    from rtvla.diagrams.closed_loop import run
    from rtvla.diagrams.logs import save_episode

    scenario = load_scenario(args.scenario, args.set)
    progress = None
    bar = None
    if not args.quiet:
        bar = tqdm(total=scenario.duration, unit="sim s", desc=f"simulate {scenario.name}",
                   bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]", file=sys.stderr)

        def progress(t):
            bar.update(t - bar.n)

    try:
        result = run(scenario, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    paths = save_episode(result, args.out)
    s = result.summary
    print(f"scenario {s['scenario']} (seed {s['seed']}): {s['duration']:.2f} s simulated "
          f"in {s['wall_time']:.2f} s ({s['realtime_factor']:.1f}x real time)")
    print(f"  tracking error (reference vs realised): RMS {s['tracking_rms'] * 1e3:.2f} mrad, "
          f"max {s['tracking_max'] * 1e3:.2f} mrad; lag {s['lag'] * 1e3:.0f} ms")
    print(f"  peaks: velocity {s['peak_velocity']:.3f} rad/s, acceleration {s['peak_acceleration']:.2f} rad/s^2, "
          f"jerk {s['peak_jerk']:.1f} rad/s^3")
    print(f"  chunks spliced {s['n_chunks']}, rejected {s['n_rejected_chunks']}, inferences {s['n_inferences']}")
    for name, path in paths.items():
        print(f"  wrote {name:<8} {path}")
    return 0


def _scenarios(args) -> int:
    if args.name:
        print(dump_scenario(load_scenario(args.name, args.set)), end="")
    else:
        for name in scenario_names():
            print(name)
    return 0


def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rtvla",
        description="rtvla: run VLA-driven robot arms fast, smooth and accurate. A Drake model of the "
                    "whole deployment stack: delayed camera and joint readings, an asynchronous policy "
                    "emitting action chunks, speed adapter, temporal retimer, executor, command stage and "
                    "an arm behind a lagging position servo.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sim = sub.add_parser(
        "simulate", help="run one closed-loop episode and write its logs",
        description="Run one closed-loop episode of a scenario and write log.parquet (one row per servo "
                    "tick), chunks.parquet, frames.parquet, scenario.yaml (the resolved scenario) and "
                    "summary.json into --out.")
    sim.add_argument("--scenario", default="default",
                     help="a named scenario (see `rtvla scenarios`) or a path to a scenario YAML file "
                          "(default: default)")
    sim.add_argument("--set", metavar="YAML", default=None,
                     help="overrides as YAML text, e.g. \"{plant: {kind: lag}, speed: {factor: 3.0}}\"")
    sim.add_argument("--out", required=True, metavar="DIR", help="output folder (created if needed)")
    sim.add_argument("--quiet", action="store_true", help="no progress bar")
    sim.set_defaults(func=_simulate)
    sc = sub.add_parser("scenarios", help="list the named scenarios, or print one resolved",
                        description="Without NAME: list the named scenarios. With NAME: print it as "
                                    "resolved YAML (every field, defaults included), after --set.")
    sc.add_argument("name", nargs="?", help="a named scenario or a scenario YAML file")
    sc.add_argument("--set", metavar="YAML", default=None, help="overrides as YAML text")
    sc.set_defaults(func=_scenarios)
    return p


def main(argv=None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return args.func(args)
    except ScenarioError as e:
        print(f"rtvla: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

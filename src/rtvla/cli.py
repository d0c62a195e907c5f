"""The ``rtvla`` command line.

Commands:

- ``rtvla simulate --scenario NAME [--set YAML] --out DIR``: run one closed-loop
  episode and write its logs (see README, "Output files").
- ``rtvla scenarios [NAME]``: list the named scenarios, or print one resolved.
- ``rtvla calibrate led|sway ...``: estimate the delays from a calibration
  recording and write a YAML of delays that a scenario accepts.
- ``rtvla gap MEASURED --scenario S --out DIR``: replay a measured log, name
  the effect the model lacks, write a report and the scenario with the effects.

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


def _calibrate(args) -> int:
    if not getattr(args, "what", None):
        args.calibrate_parser.print_help()
        return 2
    from rtvla.analysis.calibration.command import run

    return run(args)


def _candidates(text):
    """``--effects a,b``: the candidates to try (default all); an unknown name is an error."""
    if not text:
        return None
    from rtvla.analysis.gap.model import EFFECTS

    names = [x.strip() for x in text.split(",") if x.strip()]
    bad = [x for x in names if x not in EFFECTS]
    if bad:
        raise ValueError(f"--effects: unknown effects {bad}; the effects are {', '.join(EFFECTS)}")
    return names


def _gap(args) -> int:
    from rtvla.analysis.gap import run_gap
    from rtvla.analysis.gap.report import write_report

    scenario = load_scenario(args.scenario, args.set)
    try:
        result = run_gap(args.measured, scenario, columns=args.columns, units=args.units,
                         header={"auto": "auto", "yes": True, "no": False}[args.header],
                         min_improvement=args.min_improvement, max_effects=args.max_effects,
                         candidates=_candidates(args.effects))
    except ValueError as e:
        print(f"rtvla gap: error: {e}", file=sys.stderr)
        return 2
    paths = write_report(result, args.out, source=args.measured, scenario=scenario)
    nom, fin = result.table(result.nominal), result.table(result.final)
    before, after = result.drake
    print(f"found: {', '.join(result.found) or 'no effect needed'}; held-out residual RMS "
          f"{nom['pooled_rms'] * 1e3:.3f} -> {fin['pooled_rms'] * 1e3:.3f} mrad (replay), "
          f"{before['pooled_rms'] * 1e3:.3f} -> {after['pooled_rms'] * 1e3:.3f} mrad (re-simulated in Drake)")
    for j in range(len(before["rms"])):
        print(f"  joint {j}: RMS {before['rms'][j] * 1e3:.3f} -> {after['rms'][j] * 1e3:.3f} mrad, "
              f"max {before['max'][j] * 1e3:.3f} -> {after['max'][j] * 1e3:.3f} mrad"
              + (f"; camera RMS {before['camera_rms'][j] * 1e3:.3f} -> {after['camera_rms'][j] * 1e3:.3f} mrad"
                 if "camera_rms" in before else ""))
    for name, path in paths.items():
        print(f"  wrote {name:<8} {path}")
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
    cal = sub.add_parser(
        "calibrate", help="estimate the delays from calibration recordings; write a delays YAML",
        description="Estimate the system's delays (paper, section 3.2) from recordings of the calibration rigs "
                    "and write them as a YAML override that `rtvla simulate --set \"$(cat delays.yaml)\"` "
                    "accepts (uncertainties, standard errors, as comments). Formats: rtvla/analysis/calibration/"
                    "readers.py.")
    cal.set_defaults(func=_calibrate, calibrate_parser=cal)
    cal_sub = cal.add_subparsers(dest="what", metavar="RIG")
    led = cal_sub.add_parser(
        "led", help="t_camera (and t_readout) from a folder of LED-strip frames",
        description="t_camera from a folder of frames of the LED strip (images + frames.csv with file, stamp "
                    "and optionally t_available, which also gives t_readout).")
    led.add_argument("frames", metavar="FRAMES_DIR", help="folder of frames with frames.csv")
    sway = cal_sub.add_parser(
        "sway", help="t_proprio and tau from a film of the sway (folder) or a joint log (CSV/parquet)",
        description="SOURCE is a folder of frames of the sway rig (needs --t-camera or --led-frames: the "
                    "t_camera of the camera that filmed it) or a joint log with the commanded and reported "
                    "positions (needs --columns and --frequency).")
    sway.add_argument("source", metavar="SOURCE", help="folder of frames, or a .csv/.tsv/.txt/.parquet joint log")
    sway.add_argument("--columns", metavar="MAP", help="joint log: ROLE=COLUMN pairs, roles time, commanded, "
                      "reported [, reported_stamp]; COLUMN a header name or a 0-based index")
    sway.add_argument("--units", metavar="MAP", help="joint log: time=s|ms|us|ns, position=rad|deg|mrad "
                      "(default s, rad)")
    sway.add_argument("--header", choices=("auto", "yes", "no"), default="auto",
                      help="joint log: does the CSV have a header line (default: auto)")
    sway.add_argument("--frequency", type=float, metavar="HZ",
                      help="the sway's frequency (film: default from layout.yaml)")
    sway.add_argument("--servo-period", type=float, metavar="S", help="servo period h (default 0.004)")
    sway.add_argument("--t-camera", type=float, metavar="S", help="film: this camera's t_camera (s)")
    sway.add_argument("--t-camera-se", type=float, metavar="S", help="film: its standard error (s)")
    sway.add_argument("--led-frames", metavar="DIR", help="film: LED-strip frames from the same camera, for t_camera")
    sway.add_argument("--time-phase", type=float, metavar="RAD", help="film: the time bar's phase at t = 0")
    sway.add_argument("--fit-frequency", action="store_true", help="film: refine the frequency on the time bar")
    sway.add_argument("--t-proprio", type=float, metavar="S", help="joint log: known t_proprio (s); tau from phase")
    sway.add_argument("--t-proprio-se", type=float, metavar="S", help="joint log: its standard error (s)")
    for a in (led, sway):
        a.add_argument("--layout", metavar="FILE", help="layout.yaml of the recording (default: FRAMES_DIR/layout.yaml, "
                       "else the simulated rig's)")
        a.add_argument("--stamp-unit", default="s", choices=("s", "ms", "us", "ns"),
                       help="unit of the stamps in frames.csv (default s)")
        a.add_argument("--out", metavar="YAML", help="write the delays here")
        a.add_argument("--merge", action="store_true", help="update --out, keeping the entries not re-estimated")
    gap = sub.add_parser(
        "gap", help="find where a measured log and the model disagree, and the missing effect",
        description="Replay the commands of a measured joint log through the scenario's servo model (its "
                    "LagPlant-equivalent), rank candidate effects by held-out residual reduction, add them in "
                    "turn, re-simulate in Drake with them, and write gap.md, gap.png, scenario.yaml (the "
                    "scenario with the effects: `rtvla simulate --scenario DIR/scenario.yaml` uses them) and "
                    "measured_against.yaml into --out. Format: rtvla/analysis/gap/data.py and the README.")
    gap.add_argument("measured", metavar="MEASURED", help="the log: .csv/.tsv/.txt (header optional) or .parquet")
    gap.add_argument("--scenario", default="default", help="a named scenario or a scenario YAML file")
    gap.add_argument("--set", metavar="YAML", default=None, help="scenario overrides as YAML text")
    gap.add_argument("--out", required=True, metavar="DIR", help="output folder (created if needed)")
    gap.add_argument("--columns", metavar="MAP", default=None,
                     help="ROLE=COLUMNS pairs, e.g. time=0,commanded=1..6,reported=7..12 or "
                          "time=t,commanded=c0;c1,reported=p0;p1 (default: time, n commanded, n reported)")
    gap.add_argument("--units", metavar="MAP", default=None, help="time=s|ms|us|ns,position=rad|deg|mrad")
    gap.add_argument("--header", choices=("auto", "yes", "no"), default="auto", help="does the CSV have a header")
    gap.add_argument("--min-improvement", type=float, default=0.10,
                     help="accept an effect only if it cuts the held-out RMS by this fraction (default 0.10)")
    gap.add_argument("--max-effects", type=int, default=3, help="at most this many effects (default 3)")
    gap.add_argument("--effects", metavar="A,B", default=None,
                     help="only try these candidate effects (default: the whole library)")
    gap.set_defaults(func=_gap)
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

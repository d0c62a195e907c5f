"""The ``rtvla`` command line.

Commands:

- ``rtvla simulate --scenario NAME [--set YAML] --out DIR``: run one closed-loop
  episode and write its logs (see README, "Output files").
- ``rtvla serve --scenario NAME [--host H --port P]``: serve the scenario's chunk
  model over openpi's websocket policy protocol.
- ``rtvla trace RUN_DIR --rrd FILE``: a rerun recording of a simulated episode.
- ``rtvla scenarios [NAME]``: list the named scenarios, or print one resolved.
- ``rtvla calibrate led|sway ...``: estimate the delays from a calibration
  recording and write a YAML of delays that a scenario accepts.
- ``rtvla gap MEASURED --scenario S --out DIR``: replay a measured log, name
  the effect the model lacks, write a report and the scenario with the effects.
- ``rtvla rollout --task T --speed S --episodes N --mode M --out PATH``: N
  seeded task episodes in worker processes; the episode table and a summary.
- ``rtvla sweep --task T,... --speeds ... --delay-scale ... --modes ... --out DIR``:
  a resumable grid of episodes; the episode and summary tables.
- ``rtvla figures TABLE --out DIR``: the failure-distribution and cycle-time
  figures of an episode table.
- ``rtvla bound RUN_DIR [--out DIR]``: the upper-bound analysis of a run
  (motion-bound, control-bound, slack; per-phase bounds; figures).
- ``rtvla collect --task T --days D --episodes E --out DIR``: throttle data
  collection in days (the simulated operator, a regression trained each day
  and deployed the next; ``rtvla.analysis.collect``).

Every command is a thin layer over the library (``rtvla.diagrams``), so what
it does can be done from Python too.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from rtvla.cli_lists import csv_list as _csv_list, seed_list as _seed_list
from rtvla.cli_paths import OutputPathError, output_file as _output_file, output_folder as _output_folder
from rtvla.diagrams.scenario import ScenarioError, dump_scenario, load_scenario, scenario_names
from rtvla.models.servo.lag import DEFAULT_SERVO_PERIOD


def _simulate(args) -> int:
    from tqdm import tqdm

    from rtvla.diagrams.closed_loop import run
    from rtvla.diagrams.logs import save_episode

    scenario = load_scenario(args.scenario, args.set)
    _output_folder(args.out)
    if args.rrd:
        _output_file(args.rrd, "--rrd")
        _check_rerun()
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
    if "outcome" in s:  # a task: its verdict first
        if s["outcome"] == "success":
            print(f"  {s['task']}: success, cycle time {s['cycle_time']:.2f} s")
        elif s["outcome"] == "failure":
            print(f"  {s['task']}: failure at t = {s['failure_time']:.3f} s in phase {s['failure_phase']} "
                  f"({s['failure_cause']}), progress {s['progress']:.0%}")
        else:
            print(f"  {s['task']}: not finished when the episode ended, progress {s['progress']:.0%}")
        if s.get("n_interventions"):
            print(f"  {s['n_interventions']} interventions (" + ", ".join(
                f"{r['phase']} at {r['time']:.2f} s, {r['cause']}" for r in s["interventions"])
                + f"); episode time {s['episode_time']:.2f} s with their cost")
    if s["policy_timeout"]:
        print(f"  policy timeout at t = {s['policy_timeout_time']:.3f} s: a request went unanswered past the "
              f"executor's deadline; the arm finished its plan and held")
    lag = f"{s['lag'] * 1e3:.0f} ms" if s["lag"] == s["lag"] else "not defined (the arm did not move)"
    print(f"  tracking error (reference vs realised): RMS {s['tracking_rms'] * 1e3:.2f} mrad, "
          f"max {s['tracking_max'] * 1e3:.2f} mrad; lag {lag}")
    print(f"  peaks: velocity {s['peak_velocity']:.3f} rad/s, acceleration {s['peak_acceleration']:.2f} rad/s^2, "
          f"jerk {s['peak_jerk']:.1f} rad/s^3")
    print(f"  chunks spliced {s['n_chunks']}, rejected {s['n_rejected_chunks']}, inferences {s['n_inferences']}")
    for name, path in paths.items():
        print(f"  wrote {name:<8} {path}")
    if args.rrd:
        from rtvla.analysis.rerun_recording import write_rrd

        write_rrd(result.log, result.chunks, result.frames, args.rrd, summary=s, name=scenario.name)
        print(f"  wrote rrd      {args.rrd} (open it with: rerun {args.rrd})")
    return 0


def _check_rerun() -> None:
    """Before a run: a recording is asked for, so rerun-sdk must be there."""
    from rtvla.analysis.rerun_recording import RerunMissing, _rerun

    try:
        _rerun()
    except RerunMissing as e:
        raise OutputPathError(f"--rrd: {e}") from None


def _trace(args) -> int:
    from rtvla.analysis.rerun_recording import trace_run_dir

    _output_file(args.rrd, "--rrd")
    _check_rerun()
    try:
        counts = trace_run_dir(args.run_dir, args.rrd)
    except FileNotFoundError as e:
        raise OutputPathError(f"rtvla trace: {e}") from None
    print(f"  wrote rrd {args.rrd}: {len(counts)} entities, {sum(counts.values())} samples "
          f"(open it with: rerun {args.rrd})")
    return 0


def _serve(args) -> int:
    from rtvla.diagrams.policy_server import PolicyServer

    scenario = load_scenario(args.scenario, args.set)
    try:
        server = PolicyServer(scenario, args.host, args.port, max_connections=args.max_connections,
                              lifetime=args.lifetime)
    except OSError as e:
        print(f"rtvla serve: error: cannot listen on {args.host}:{args.port}: {e}", file=sys.stderr)
        return 2
    m = server.metadata
    print(f"rtvla serve: {m['policy']} policy of scenario {scenario.name} (seed {scenario.seed}, H = {m['horizon']}, "
          f"action_dim = {m['action_dim']}) on {server.url}", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    print(f"rtvla serve: stopped after {server.connections} connection(s), {server.inferences} inference(s)",
          flush=True)
    return 0


def _scenarios(args) -> int:
    if args.name:
        print(dump_scenario(load_scenario(args.name, args.set)), end="")
    elif args.set:
        raise ScenarioError("--set applies to a scenario: give its NAME (rtvla scenarios NAME --set ...)")
    else:
        for name in scenario_names():
            print(name)
    return 0


def _calibrate(args) -> int:
    if not getattr(args, "what", None):
        args.calibrate_parser.print_help()
        return 2
    from rtvla.analysis.calibration.command import run

    if args.out:
        _output_file(args.out)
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


def _gap_excitation(result, path):
    """``--suggest-excitation FILE``: the trajectory that separates the chosen set from its look-alikes (or,
    without any, from the runner-up set; without one either, from the nominal model)."""
    from rtvla.analysis.gap.excitation import suggest_excitation, write_excitation

    chosen = result.chosen.model if result.chosen is not None else result.nominal
    others = [c.model for c in result.lookalikes]
    if not others:
        rest = [c for c in result.ranking if result.chosen is None or c.key != result.chosen.key]
        others = [rest[0].model] if rest else [result.nominal] if result.chosen is not None else []
    if not others:
        raise ValueError("--suggest-excitation: nothing to separate (no effect needed and no candidate set fitted)")
    exc = suggest_excitation([chosen] + others, result.data)
    write_excitation(path, exc)
    print(f"excitation: the candidates' readings differ by {exc.separation * 1e3:.3f} mrad RMS on it "
          f"({exc.separation_log * 1e3:.3f} mrad on this log); play it, log it, run rtvla gap on the new log")
    return path


def _gap(args) -> int:
    from rtvla.analysis.gap import run_gap
    from rtvla.analysis.gap.fit import LOOKALIKE_MARGIN
    from rtvla.analysis.gap.report import write_report
    from rtvla.analysis.gap.words import bound_flags, flag_text

    scenario = load_scenario(args.scenario, args.set)
    _output_folder(args.out)
    if args.suggest_excitation:
        _output_file(args.suggest_excitation, "--suggest-excitation")
    try:
        result = run_gap(args.measured, scenario, columns=args.columns, units=args.units,
                         header={"auto": "auto", "yes": True, "no": False}[args.header],
                         min_improvement=args.min_improvement, max_effects=args.max_effects,
                         candidates=_candidates(args.effects))
    except ValueError as e:
        print(f"rtvla gap: error: {e}", file=sys.stderr)
        return 2
    for w in result.warnings:
        print(f"rtvla gap: warning: {w}", file=sys.stderr)
    paths = write_report(result, args.out, source=args.measured, scenario=scenario)
    if args.suggest_excitation:
        try:
            paths["excitation"] = _gap_excitation(result, args.suggest_excitation)
        except ValueError as e:
            print(f"rtvla gap: error: {e}", file=sys.stderr)
            return 2
    nom, fin = result.table(result.nominal), result.table(result.final)
    before, after = result.drake
    for alt in result.lookalikes:
        print(f"look-alike: {alt.name} scores within {100 * LOOKALIKE_MARGIN:.0f} % of {result.chosen.name} "
              f"({alt.score:.4f} vs {result.chosen.score:.4f}); gap.md gives both")
    if result.chosen is not None:
        for e in result.chosen.names:
            fl = bound_flags(e, result.chosen.params[e], result.chosen.bounds)
            if fl:
                print(f"at a bound: {e}: {flag_text(e, fl)}")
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


def _seeds_or_episodes(args):
    """``(episodes, seeds)`` from ``--episodes`` / ``--seeds``: one of them."""
    from rtvla.analysis.rollout import RolloutError

    if args.seeds is None:
        return (10 if args.episodes is None else args.episodes), None
    if args.episodes is not None:
        raise RolloutError("give --episodes or --seeds, not both")
    return None, _seed_list(args.seeds)


def _write_scenario(spec, path) -> None:
    from rtvla.analysis.rollout import build_scenario

    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"# resolved scenario of {json.dumps(spec.key())}\n" + dump_scenario(build_scenario(spec)))


def _rollout(args) -> int:
    from pathlib import Path

    from rtvla.analysis.rollout import EpisodeSpec, describe, rollout, write_table

    episodes, seeds = _seeds_or_episodes(args)
    out = Path(args.out)
    if out.suffix not in ("", ".parquet", ".csv"):
        from rtvla.analysis.rollout import RolloutError

        raise RolloutError(f"--out {args.out!r}: give a .parquet or .csv file, or a folder")
    if out.suffix:
        _output_file(out)
    else:
        _output_folder(out)
    table = rollout(args.task, args.speed, args.mode, episodes=episodes, seeds=seeds, plant=args.plant,
                    overrides=args.set or "", delay_scale=args.delay_scale,
                    jobs=args.jobs if args.jobs is not None else (os.cpu_count() or 1),
                    max_tasks_per_child=args.max_tasks_per_child,
                    progress=not args.quiet)
    paths = write_table(table, out)
    spec = EpisodeSpec(args.task, args.speed, args.mode, int(table["seed"].iloc[0]), args.plant, args.delay_scale,
                       overrides=args.set or "")
    scenario_path = (out / "scenario.yaml") if not out.suffix else out.with_suffix(".scenario.yaml")
    _write_scenario(spec, scenario_path)
    print(f"{spec.task} at {spec.speed:g}x, mode {spec.mode}, plant {spec.plant}: "
          f"{len(table)} episode{'s' if len(table) != 1 else ''}")
    print("  " + describe(table).replace("\n", "\n  "))
    for p in paths + [scenario_path]:
        print(f"  wrote {p}")
    return 0


def _sweep(args) -> int:
    from rtvla.analysis.rollout import parse_grid
    from rtvla.analysis.sweep import SweepGrid, parse_shard, sweep

    tasks = _csv_list(args.task, "--task")
    if tasks == ["all"]:
        from rtvla.analysis.rollout import task_scenarios

        tasks = sorted(task_scenarios())
    episodes, seeds = _seeds_or_episodes(args)
    grid = SweepGrid(
        tasks=tuple(tasks), speeds=tuple(_csv_list(args.speeds, "--speeds")),
        delay_scales=tuple(_csv_list(args.delay_scale, "--delay-scale")),
        modes=tuple(_csv_list(args.modes, "--modes")),
        fields=tuple(parse_grid(g) for g in args.grid or ()),
        episodes=episodes, seeds=None if seeds is None else tuple(seeds),
        plant=args.plant, overrides=args.set or "")
    shard = parse_shard(args.shard) if args.shard else None
    _output_folder(args.out)
    try:
        worker = None
        if args.chunks:
            import functools

            from rtvla.analysis.speed_dataset import record_episode

            worker = functools.partial(record_episode, chunk_dir=os.path.join(args.out, "chunks"))
        result = sweep(grid, args.out, jobs=args.jobs, max_tasks_per_child=args.max_tasks_per_child, shard=shard,
                       progress=not args.quiet, figures=args.figures, backend=args.backend, address=args.address,
                       worker=worker)
    except KeyboardInterrupt:
        print(f"rtvla sweep: interrupted; the finished episodes are in {args.out}/episodes: rerun the same "
              f"command to resume", file=sys.stderr)
        return 130
    from pathlib import Path

    for point in grid.points():
        name = "_".join(str(v) for k, v in point.key().items() if k != "seed").replace("/", "-")
        _write_scenario(point, Path(args.out) / "scenarios" / f"{name}.yaml")
    print(f"sweep: {result.n_total} episodes in the grid{' (shard %d/%d)' % shard if shard else ''}: "
          f"{result.n_run} run now, {result.n_skipped} already in the store"
          + (f", {result.n_broken} unreadable store file(s) redone" if result.n_broken else "")
          + (f"; {result.missing} still missing" if result.missing else ""))
    if len(result.summary):
        cols = grid.axis_columns + ["episodes", "success_rate", "median_cycle_time", "top_failure_phase"]
        varying = [c for c in grid.axis_columns if result.summary[c].nunique() > 1]
        shown = result.summary[[c for c in cols if c in varying or c not in grid.axis_columns]]
        print(shown.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    for name, path in result.paths.items():
        print(f"  wrote {name:<12} {path}")
    if result.figure_error:  # the sweep's episodes and tables stand: a warning, not a failure
        print(f"rtvla sweep: warning: no figures: {result.figure_error} (draw them with: rtvla figures {args.out} "
              f"--out DIR --where COLUMN=VALUE)", file=sys.stderr)
    return 0


def _figures(args) -> int:
    from rtvla.analysis.figures import parse_where, write_figures
    from rtvla.analysis.rollout import read_table
    from rtvla.analysis.sweep import tables_status

    table = read_table(args.table)
    _output_folder(args.out)
    status = tables_status(args.table if os.path.isdir(args.table) else os.path.dirname(args.table) or ".")
    if status is not None and not status.get("complete", True):
        print(f"rtvla figures: warning: {args.table} holds {status['episodes_in_tables']} of its sweep's "
              f"{status['episodes_in_grid']} episodes (the sweep stopped early): the figures show an "
              f"unfinished sweep", file=sys.stderr)
    speeds = (1.0, 2.0, 3.0)
    if args.speeds is not None:
        import numpy as np

        from rtvla.analysis.rollout import RolloutError

        present = sorted(table["speed"].astype(float).unique())
        speeds = []
        for item in _csv_list(args.speeds, "--speeds"):
            try:
                speeds.append(float(item))
            except ValueError:
                raise RolloutError(f"--speeds: {item!r} is not a number") from None
            if not np.isclose(present, speeds[-1]).any():
                raise RolloutError(f"--speeds: the table has no episode at speed {item} (its speeds: "
                                   f"{', '.join(f'{v:g}' for v in present)})")
        speeds = tuple(speeds)
    paths = write_figures(table, args.out, where=parse_where(args.where), speeds=speeds,
                          min_success=args.min_success)
    for name, path in paths.items():
        print(f"  wrote {name:<12} {path}")
    return 0


def _bound(args) -> int:
    from rtvla.analysis.bound.report import RunDirError, bound_run, print_report

    if args.out is not None:
        _output_folder(args.out)
    try:
        result = bound_run(args.run_dir, args.out)
    except RunDirError as e:
        print(f"rtvla bound: error: {e}", file=sys.stderr)
        return 2
    print_report(result)
    return 0


def _add_episode_args(a) -> None:
    from rtvla.analysis.rollout import PLANTS

    a.add_argument("--episodes", type=int, default=None, help="run seeds 0..N-1 (default 10)")
    a.add_argument("--seeds", metavar="LIST", default=None,
                   help="seeds instead of --episodes: comma-separated, ranges A-B included (0-9,20)")
    a.add_argument("--plant", default="arm", choices=PLANTS,
                   help="arm: the MultibodyPlant arm (the task scenarios' own); lag: the ideal first-order lag, "
                        "~3x faster to simulate (default arm)")
    a.add_argument("--set", metavar="YAML", default=None,
                   help="overrides on top of the task's scenario, e.g. \"{policy: {compensate_delays: false}}\"; "
                        "the other options win over it")
    a.add_argument("--jobs", type=int, default=None, help="worker processes (default: os.cpu_count())")
    a.add_argument("--max-tasks-per-child", type=int, default=4, metavar="K",
                   help="a worker is replaced after K episodes, which bounds memory (default 4)")
    a.add_argument("--quiet", action="store_true", help="no progress bar")


def _add_run_parsers(sub) -> None:
    """The parsers of simulate, trace, serve, scenarios."""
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
    sim.add_argument("--rrd", metavar="FILE", default=None,
                     help="also write a rerun recording of the episode (needs pip install \"rtvla[viz]\")")
    sim.set_defaults(func=_simulate)
    tr = sub.add_parser(
        "trace", help="a rerun recording (.rrd) of a run folder written by rtvla simulate",
        description="Write the episode in RUN_DIR (log.parquet, chunks.parquet, frames.parquet) as one rerun "
                    "recording on the simulation's time line: true, reported and commanded joints, the "
                    "reference, every chunk as it arrives, splices, speed factors, inference spans, camera "
                    "frames. Needs pip install \"rtvla[viz]\". Entities: analysis/rerun_recording.py.")
    tr.add_argument("run_dir", metavar="RUN_DIR", help="a folder written by rtvla simulate --out")
    tr.add_argument("--rrd", required=True, metavar="FILE", help="the recording to write")
    tr.set_defaults(func=_trace)
    srv = sub.add_parser(
        "serve", help="serve a scenario's chunk model over openpi's websocket policy protocol",
        description="Serve the scenario's chunk model (the surrogate VLA on its task, or the scripted "
                    "follower without one) as an openpi policy server: msgpack over a websocket, the metadata "
                    "first, then one {actions: (H, n)} answer per observation. Observation keys and the "
                    "action layout: README, 'Real policies'. openpi-client's WebsocketClientPolicy and "
                    "scenarios with policy: {kind: remote, url: ws://HOST:PORT} are its clients.")
    srv.add_argument("--scenario", default="default", help="a named scenario or a scenario YAML file")
    srv.add_argument("--set", metavar="YAML", default=None, help="overrides as YAML text")
    srv.add_argument("--host", default="127.0.0.1",
                     help="address to listen on (default 127.0.0.1, this machine only; 0.0.0.0: every interface)")
    srv.add_argument("--port", type=int, default=8000, help="port (default 8000, openpi's; 0: any free port)")
    srv.add_argument("--max-connections", type=int, default=0, metavar="N",
                     help="stop after N connections have closed (default 0: never)")
    srv.add_argument("--lifetime", type=float, default=0.0, metavar="S",
                     help="stop after S seconds of wall-clock time (default 0: never)")
    srv.set_defaults(func=_serve)
    sc = sub.add_parser("scenarios", help="list the named scenarios, or print one resolved",
                        description="Without NAME: list the named scenarios. With NAME: print it as "
                                    "resolved YAML (every field, defaults included), after --set.")
    sc.add_argument("name", nargs="?", help="a named scenario or a scenario YAML file")
    sc.add_argument("--set", metavar="YAML", default=None, help="overrides as YAML text")
    sc.set_defaults(func=_scenarios)


def _add_calibrate_parser(sub) -> None:
    """The parsers of calibrate and its rigs."""
    cal = sub.add_parser(
        "calibrate", help="estimate the delays from calibration recordings; write a delays YAML",
        description="Estimate the system's delays (paper, section 3.2) from recordings of the calibration rigs "
                    "and write them as a YAML override that `rtvla simulate --set \"$(cat delays.yaml)\"` "
                    "accepts (uncertainties, standard errors, as comments). Formats: analysis/calibration/"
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
    sway.add_argument("--servo-period", type=float, metavar="S", help=f"servo period h (default {DEFAULT_SERVO_PERIOD:g})")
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


def _add_gap_parser(sub) -> None:
    """The parsers of gap."""
    gap = sub.add_parser(
        "gap", help="find where a measured log and the model disagree, and the missing effect",
        description="Replay the commands of a measured joint log through the scenario's servo model (its "
                    "LagPlant-equivalent), rank candidate effects by held-out residual reduction, add them in "
                    "turn, re-simulate in Drake with them, and write gap.md, gap.png, scenario.yaml (the "
                    "scenario with the effects: `rtvla simulate --scenario DIR/scenario.yaml` uses them) and "
                    "measured_against.yaml into --out. Format: analysis/gap/data.py (rtvla.analysis.gap.data) "
                    "and the README.")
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
                     help="accept an effect only if it cuts the held-out RMS by this fraction, in [0, 1) "
                          "(default 0.10)")
    gap.add_argument("--max-effects", type=int, default=3, help="at most this many effects, >= 1 (default 3)")
    gap.add_argument("--effects", metavar="A,B", default=None,
                     help="only try these candidate effects (default: the whole library)")
    gap.add_argument("--suggest-excitation", metavar="FILE", default=None,
                     help="also write a command trajectory (CSV: time, commanded[j]) chosen so that the best "
                          "explanations differ most; play it on the arm and analyse the new log")
    gap.set_defaults(func=_gap)


def _add_study_parsers(sub) -> None:
    """The parsers of rollout, sweep."""
    from rtvla.analysis.rollout import MODES

    ro = sub.add_parser(
        "rollout", help="run N seeded task episodes of one condition; write the episode table",
        description="Run seeded episodes of one task at one speed and executor mode in worker processes and "
                    "write the episode table (one row per episode: seed, outcome, failure time/phase/kind/"
                    "cause, cycle time, progress, chunks, ...; README, 'Rollouts and sweeps'). --out FILE.parquet "
                    "or FILE.csv writes that file; --out DIR writes DIR/episodes.parquet and DIR/episodes.csv. "
                    "The resolved scenario (first seed) goes beside it. Prints the success rate, failures by "
                    "phase kind and cause, and the median cycle time.")
    ro.add_argument("--task", required=True, help="a task or its scenario: shirt_folding (shirt), "
                    "place_into_fixture (fixture), pick_and_latch (latch)")
    ro.add_argument("--speed", type=float, required=True, help="speed factor over the demonstration (> 0)")
    ro.add_argument("--mode", default="rtc", help=f"executor mode: {', '.join(MODES)} (default rtc)")
    ro.add_argument("--delay-scale", type=float, default=1.0,
                    help="multiply the sensing delays and the inference latency by this (default 1)")
    _add_episode_args(ro)
    ro.add_argument("--out", required=True, metavar="FILE_OR_DIR", help="a .parquet or .csv file, or a folder")
    ro.set_defaults(func=_rollout)

    sw = sub.add_parser(
        "sweep", help="a resumable grid of task episodes: speed x delay x mode x task x any field",
        description="Run every combination of the axes times the seeds in worker processes, one progress bar "
                    "over all episodes. Each finished episode is stored at once as DIR/episodes/<key hash>.json "
                    "(key: the grid values and the seed), so a sweep stopped halfway resumes with the same "
                    "command, skipping the finished episodes (an unreadable file is redone). At the end: "
                    "DIR/episodes.parquet (every episode), DIR/summary.parquet and DIR/summary.csv (success rate "
                    "per grid point), DIR/scenarios/*.yaml (each grid point's resolved scenario, seed 0), and "
                    "with --figures DIR/figures/.")
    sw.add_argument("--task", required=True, help="comma-separated tasks or their scenarios, or all")
    sw.add_argument("--speeds", default="1", help="comma-separated speed factors (default 1)")
    sw.add_argument("--delay-scale", default="1", metavar="LIST",
                    help="comma-separated multipliers of every delay: delays.t_camera, t_readout, t_proprio and "
                         "the inference latency (policy.latency mean, spread, minimum) (default 1)")
    sw.add_argument("--modes", default="rtc", help=f"comma-separated executor modes of {', '.join(MODES)} "
                                                    "(default rtc)")
    sw.add_argument("--grid", action="append", metavar="FIELD=v1,v2",
                    help="another axis on any scalar scenario field, e.g. policy.latency.mean=0.03,0.1 (repeatable)")
    sw.add_argument("--shard", metavar="I/M", default=None,
                    help="run only the I-th of M disjoint parts of the grid (by key hash), e.g. one per machine")
    sw.add_argument("--figures", action="store_true",
                    help="also write the figures into DIR/figures/; where this grid cannot be drawn as it is "
                         "(e.g. several values of an axis the figures do not plot) the sweep still succeeds and "
                         "a warning says why")
    sw.add_argument("--backend", choices=("local", "ray"), default="local",
                    help="local: worker processes on this machine (default); ray: Ray tasks, on a local Ray of "
                         "--jobs CPUs or the cluster at --address (needs pip install \"rtvla[ray]\"); the same "
                         "store, so either back-end resumes the other's sweep")
    sw.add_argument("--address", default=None, metavar="ADDR",
                    help="--backend ray: an existing Ray cluster (auto, HOST:6379 or ray://HOST:10001); its nodes "
                         "need rtvla installed; --jobs then defaults to the cluster's CPUs")
    _add_episode_args(sw)
    sw.add_argument("--chunks", action="store_true",
                    help="also write every chunk's speed-model features and outcome to OUT/chunks/ "
                         "(the speed models' data, rtvla.analysis.speed_dataset)")
    sw.add_argument("--out", required=True, metavar="DIR", help="the sweep's folder; rerun with it to resume")
    sw.set_defaults(func=_sweep)



def _add_result_parsers(sub) -> None:
    """The parsers of figures, bound."""
    fg = sub.add_parser(
        "figures", help="failure-distribution and cycle-time figures from an episode table",
        description="Write failure_distribution_<task>.png (where the failures happen at 1x, 2x, 3x, coloured "
                    "by phase kind), cycle_times.png (demonstration vs VLA at 1x vs VLA sped up vs human) and "
                    "cycle_times.csv into --out, from an episode table (rollout/sweep output). Axes other than "
                    "task and speed are cut to one value: mode rtc and delay scale 1 if present, or --where.")
    fg.add_argument("table", metavar="TABLE", help="episodes.parquet/.csv, or a rollout/sweep folder")
    fg.add_argument("--out", required=True, metavar="DIR", help="output folder")
    fg.add_argument("--where", action="append", metavar="COLUMN=VALUE",
                    help="keep only these episodes, e.g. mode=naive (repeatable)")
    fg.add_argument("--speeds", default=None,
                    help="speeds of the failure figure's rows, each in the table (default: those of 1,2,3 in "
                         "the table, or all of its speeds if none is)")
    fg.add_argument("--min-success", type=float, default=0.8,
                    help="success rate a speed needs to be the 'sped up' bar (default 0.8)")
    fg.set_defaults(func=_figures)

    bd = sub.add_parser(
        "bound", help="upper-bound analysis of a run: motion-bound / control-bound / slack",
        description="Segment a run (a folder `rtvla simulate` wrote; a folder with only a scenario.yaml, "
                    "as `rtvla rollout` writes, is re-simulated from it) into motion-bound, control-bound "
                    "and slack time; per phase the achieved time, the motion bound (Toppra) and the control "
                    "bound. Writes bound_timeline.png, bound_profile.png, bound_phases.csv, bound_summary.json.")
    bd.add_argument("run_dir", metavar="RUN_DIR", help="the run's folder")
    bd.add_argument("--out", metavar="DIR", default=None, help="output folder (default: RUN_DIR)")
    bd.set_defaults(func=_bound)


def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rtvla",
        description="rtvla: run VLA-driven robot arms fast, smooth and accurate. A Drake model of the "
                    "whole deployment stack: delayed camera and joint readings, an asynchronous policy "
                    "emitting action chunks, speed adapter, temporal retimer, executor, command stage and "
                    "an arm behind a lagging position servo.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    _add_run_parsers(sub)
    _add_calibrate_parser(sub)
    _add_gap_parser(sub)
    _add_study_parsers(sub)
    _add_result_parsers(sub)
    from rtvla import cli_collect, cli_speed

    cli_collect.add_parsers(sub)
    cli_speed.add_parsers(sub)
    return p


def main(argv=None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return args.func(args)
    except (ScenarioError, OutputPathError) as e:
        print(f"rtvla: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # The reader of our output went away (``rtvla ... | head``): no traceback. Python's own
        # advice: point stdout at devnull so the flush at exit does not raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + 13  # as a process ended by SIGPIPE


if __name__ == "__main__":
    sys.exit(main())

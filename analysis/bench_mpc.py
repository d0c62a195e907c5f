r"""Benchmark of the lag-compensating MPC: solve time, tracking, and the figure.

Three parts, in one run:

1. **Time per tick** of ``LagMpc`` for 6 joints at N = 15 and N = 20, for
   every back-end (``dense`` with its C kernel, ``dense-numpy``, ``osqp``, and
   ``acados`` when the optional
   ``comma-deps-acados`` package is installed; otherwise it is skipped with a
   message). Each back-end replays the *same* recorded sequence of inputs (the
   executor's reference and the joint reading of a closed-loop 3x ArmPlant
   episode driven by the MPC) through its own ``LagMpc`` in its own context,
   one discrete update per tick, timed around
   ``EvalUniquePeriodicDiscreteUpdate`` -- so the figure includes Drake's
   dispatch, the Python callback, the estimator, the parameter assembly, the
   solve and the fallback logic (everything but setting the inputs); Python's
   garbage collector is paused during a replay, as a real-time loop would do.
   The first command is compared with the dense back-end's on the *same*
   problems (``max |dy0|``: the dense replay's parameter matrices solved in
   order by each back-end), and between the free replays (``replay drift``:
   there each back-end's own commands feed its later problems).
2. **Closed-loop tracking** on ArmPlant at 1x, 2x and 3x, with the baseline
   (command = reference) and with the MPC: the RMS and max of the realised
   ``plant.q`` against the executor's reference, exactly as
   ``rtvla.diagrams.summary.summarize`` computes them. Both loops come from
   ``rtvla.diagrams.closed_loop.build``, the command stage chosen by
   ``scenario.command.kind``.
3. **The pre-amplification figure** (paper §4.2): reference, MPC command and
   realised path of one joint through a move at 3x, with the baseline's
   realised path for comparison, as a PNG.

Prints a table, then one line of JSON with the headline figures:

- ``median_us_<b>_N<N>``, ``p99_us_<b>_N<N>``, ``max_us_<b>_N<N>``:
  microseconds per tick, for every back-end ``<b>`` measured (``dense`` -- the
  C kernel when it could be compiled, see ``rtvla.models.mpc.c_kernel``;
  ``dense_numpy`` -- the same algorithm in numpy; ``osqp``; ``acados``) and
  N = 15, 20;
- ``dy0_max_<b>_N<N>``: largest ``|y_0 - y_0(dense)|`` (rad) on the same tick
  problems (the parameter matrices of the dense replay, solved in order);
  ``drift_max_<b>_N<N>``: the same between the free replays;
- ``acados``: true if the acados back-end ran; ``goal_same_command_1e-5``:
  every ``dy0_max`` <= 1e-5;
- ``goal_p99_300us``: ``p99_us_dense_N20 <= 300``; ``faster_than_acados``:
  dense p99 below acados' p99 at N = 20 (null if acados did not run);
- ``rms_baseline_<f>x`` / ``rms_mpc_<f>x`` (rad), ``ratio_<f>x`` = mpc / baseline,
  for f = 1, 2, 3, with the MPC at the default horizon N = 15 (``ratio_N20_<f>x``:
  the same at N = 20); ``goal_ratio_3x``: ``ratio_3x <= 0.3``;
- ``max_baseline_<f>x`` / ``max_mpc_<f>x`` (rad): largest tracking error;
- ``n_fallback_<f>x``: joint-ticks the MPC sent a fallback command at f x;
- ``figure``: the PNG's path; ``duration``: seconds per closed-loop episode.

Usage: ``python -m rtvla.analysis.bench_mpc [--duration 10] [--out mpc_preamplification.png]
[--ticks 0] [--repeat 2] [--skip-acados]`` (about a minute; the first run also
compiles the C kernel and, with acados, its solvers)
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from rtvla.analysis.preamplification_figure import plot
from rtvla.diagrams.closed_loop import build, simulate
from rtvla.diagrams.logs import chunk_table, log_frame
from rtvla.diagrams.scenario import Scenario, load_scenario
from rtvla.diagrams.summary import summarize
from rtvla.models import arm
from rtvla.models.mpc import acados_backend as mpc_acados
from rtvla.systems.client.lag_mpc import LagMpc

# --------------------------------------------------------------- the command stage

def make_lag_mpc(s: Scenario, q0, backend=None, **kw):
    """The ``LagMpc`` that scenario ``s`` asks for (``command.kind: mpc``);
    ``backend`` overrides ``s.command.backend``."""

    args = s.command.lag_mpc_args(s.plant.tau)
    if backend is not None:
        args["backend"] = backend
    args.update(kw)
    sample_period = s.plant.plant_step if s.plant.kind == "arm" else s.servo_period
    return LagMpc(arm.NUM_JOINTS, s.executor.horizon, s.servo_period, t_proprio=s.delays.t_proprio,
                  sample_period=sample_period, initial_q=q0, **args)


def run_loop(s: Scenario):
    """Simulate ``closed_loop.build(s)``; returns ``(log, summary, loop, simulator)``."""

    loop = build(s)
    sim, wall = simulate(loop, progress_step=s.duration)
    context = sim.get_context()
    log = log_frame(loop, context)
    chunks = chunk_table(loop.executor.splice_log(loop.executor.GetMyContextFromRoot(context)))
    return log, summarize(log, chunks, s, wall_time=wall), loop, sim


def scenario_for(factor: float, kind: str, duration: float, plant: str = "arm", extra: str = "") -> Scenario:
    text = f"{{plant: {{kind: {plant}}}, speed: {{factor: {factor}}}, duration: {duration}, " \
           f"command: {{kind: {kind}{', ' + extra if extra else ''}}}}}"
    return load_scenario("default", text)


# ------------------------------------------------------------------ tick timing

def record_inputs(s: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Simulate ``s`` and return ``(times, references, readings)``: the
    command stage's two inputs at every tick, as its update there sees them."""

    loop = build(s, record_command_inputs=True)
    sim, _ = simulate(loop, progress_step=s.duration)
    ctx = sim.get_context()
    logs = [rec.FindLog(ctx) for rec in loop.recorders]
    return logs[0].sample_times(), logs[0].data().T.copy(), logs[1].data().T.copy()


def time_ticks(mpc, times, references, readings) -> tuple[np.ndarray, np.ndarray]:
    """Replay the inputs through ``mpc`` (a ``LagMpc``), one discrete update
    per tick in its own context; returns ``(seconds per tick, commands)``."""
    ctx = mpc.CreateDefaultContext()
    ref_port, jr_port = mpc.GetInputPort("reference"), mpc.GetInputPort("joint_reading")
    mpc.controller.reset()
    out = np.empty((len(times), mpc.num_joints))
    dt = np.empty(len(times))
    clock = time.perf_counter
    cmd_index = mpc.GetOutputPort("command")
    import gc

    gc.collect()
    gc_was = gc.isenabled()
    gc.disable()  # as a real-time loop would; the same for every back-end
    try:
        _replay(mpc, ctx, times, references, readings, ref_port, jr_port, cmd_index, clock, dt, out)
    finally:
        if gc_was:
            gc.enable()
    return dt, out


def _replay(mpc, ctx, times, references, readings, ref_port, jr_port, cmd_index, clock, dt, out):
    for k, t in enumerate(times):
        ctx.SetTime(t)
        ref_port.FixValue(ctx, references[k])
        jr_port.FixValue(ctx, readings[k])
        t0 = clock()
        values = mpc.EvalUniquePeriodicDiscreteUpdate(ctx)
        dt[k] = clock() - t0
        ctx.SetDiscreteState(values)
        out[k] = cmd_index.Eval(ctx)


class _Silenced:
    """Send this process's C-level stdout to /dev/null (OSQP 1.0 prints
    "Polishing not needed" even when not verbose)."""

    def __enter__(self):
        import os
        import sys

        sys.stdout.flush()
        self._fd = os.dup(1)
        self._null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(self._null, 1)
        return self

    def __exit__(self, *exc):
        import os

        os.dup2(self._fd, 1)
        os.close(self._fd)
        os.close(self._null)


def _stats(dt) -> dict:
    us = np.asarray(dt) * 1e6
    return {"median": float(np.median(us)), "p99": float(np.percentile(us, 99)), "max": float(us.max()),
            "mean": float(us.mean())}


def timing(horizons=(15, 20), duration: float = 10.0, skip_acados: bool = False, repeat: int = 2,
           ticks: int | None = None) -> tuple[dict, list[str]]:
    """Part 1: time per tick of every back-end on the same recorded inputs."""

    backends = [("dense", {}), ("dense-numpy", {"kernel": "numpy"}), ("osqp", {})]
    notes = []
    if skip_acados:
        notes.append("acados: skipped (--skip-acados)")
    elif not mpc_acados.available():
        notes.append("acados: skipped -- the optional package comma-deps-acados is not installed "
                     "(pip install 'rtvla[acados]' or pip install comma-deps-acados)")
    else:
        backends.append(("acados", {}))
    out = {}
    for N in horizons:
        s = scenario_for(3.0, "mpc", duration)
        s.executor.horizon = N
        times, refs, readings = record_inputs(s)
        if ticks:
            times, refs, readings = times[:ticks], refs[:ticks], readings[:ticks]
        q0 = arm.HOME_Q.copy()
        y_ref = None
        for name, opts in backends:
            kind = "dense" if name.startswith("dense") else name
            try:
                with _Silenced():  # acados and casadi print banners
                    mpc = make_lag_mpc(s, q0, backend=kind, backend_options=opts)
            except Exception as e:  # e.g. acados failing to build here
                notes.append(f"{name}: could not be built ({type(e).__name__}: {e})")
                continue
            best = None
            for _ in range(repeat):
                if name == "osqp":
                    with _Silenced():
                        dt, y_free = time_ticks(mpc, times, refs, readings)
                else:
                    dt, y_free = time_ticks(mpc, times, refs, readings)
                st = _stats(dt)
                st["ticks"] = len(dt)
                if best is None or st["p99"] < best["p99"]:
                    best = st
            if name == "dense":
                y_dense_free = y_free
            if name == "dense":
                best["kernel"] = mpc.controller.backend.kernel
                problems, y_ref = _tick_problems(mpc, times, refs, readings)
                best["dy0_max"] = 0.0
            else:
                # The same problems (the dense replay's parameter matrices, in
                # order, so warm starts see the same sequence).
                ctrl = mpc.controller
                ctrl.reset()
                if name == "osqp":
                    with _Silenced():
                        y = np.array([ctrl.solve(P).command for P in problems])
                else:
                    y = np.array([ctrl.solve(P).command for P in problems])
                best["dy0_max"] = float(np.max(np.abs(y - y_ref)))
            best["drift_max"] = float(np.max(np.abs(y_free - y_dense_free))) if name != "dense" else 0.0
            out[(name, N)] = best
    return out, notes


def _tick_problems(mpc, times, refs, readings):
    """Replay once more, recording the parameter matrix of every solve and its command."""
    ctrl = mpc.controller
    problems, commands = [], []
    solve = ctrl.solve

    def spy(P, target=None):
        res = solve(P, target)
        problems.append(P.copy())
        commands.append(res.command.copy())
        return res

    ctrl.solve = spy
    try:
        time_ticks(mpc, times, refs, readings)
    finally:
        del ctrl.solve
    return problems, np.array(commands)


def tracking(factors=(1.0, 2.0, 3.0), duration: float = 10.0, horizons=(15, 20)):
    """Part 2: closed-loop tracking on ArmPlant, baseline and MPC; also returns
    the 3x logs for the figure."""
    rows = {}
    logs = {}
    for f in factors:
        s = scenario_for(f, "reference", duration)
        log_b, sb, _, _ = run_loop(s)
        rows[(f, "baseline")] = dict(rms=sb["tracking_rms"], max=sb["tracking_max"], lag=sb["lag"], fallback=0)
        logs[(f, "baseline")] = log_b
        for N in horizons:
            s = scenario_for(f, "mpc", duration)
            s.executor.horizon = N
            log, sm, _, _ = run_loop(s)
            rows[(f, N)] = dict(rms=sm["tracking_rms"], max=sm["tracking_max"], lag=sm["lag"],
                                fallback=int(log["command.n_fallback"].iloc[-1]),
                                relaxed=int(log["command.n_relaxed"].iloc[-1]),
                                peak_acceleration=sm["peak_acceleration"])
            logs[(f, N)] = log
    return rows, logs


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds per episode (default 10)")
    p.add_argument("--out", default="mpc_preamplification.png", help="the figure's path")
    p.add_argument("--ticks", type=int, default=0, help="ticks timed per back-end (default: the whole episode)")
    p.add_argument("--repeat", type=int, default=2, help="timing runs per back-end; the best p99 is kept")
    p.add_argument("--skip-acados", action="store_true")
    a = p.parse_args(argv)

    times, notes = timing(duration=a.duration, skip_acados=a.skip_acados, repeat=a.repeat, ticks=a.ticks or None)
    print("Time per tick of LagMpc, 6 joints, one discrete update with Drake's dispatch included "
          "(3x ArmPlant episode replayed; best of --repeat runs by p99):")
    print(f"{'back-end':<12} {'N':>3} {'median us':>10} {'p99 us':>8} {'max us':>8} {'max |dy0| vs dense':>19} "
          f"{'replay drift':>13}")
    for (name, N), st in sorted(times.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        label = name + (f" ({st['kernel']})" if "kernel" in st else "")
        print(f"{label:<12} {N:>3} {st['median']:>10.1f} {st['p99']:>8.1f} {st['max']:>8.1f} {st['dy0_max']:>19.2e} "
              f"{st['drift_max']:>13.2e}")
    ticks_timed = next(iter(times.values()))["ticks"] if times else 0
    print(f"  max |dy0|: on the same {ticks_timed} tick problems (the dense replay's); replay drift: between the")
    print("  back-ends' own replays, whose command histories (and so their later problems) drift apart")
    for note in notes:
        print("  " + note)

    rows, logs = tracking(duration=a.duration)
    print()
    print("Closed-loop tracking on ArmPlant, realised q vs the executor's reference (rtvla.diagrams.summary):")
    print(f"{'speed':>5} {'command':<18} {'RMS (rad)':>10} {'max (rad)':>10} {'ratio':>6} {'fallbacks':>9}")
    for f in (1.0, 2.0, 3.0):
        b = rows[(f, "baseline")]
        print(f"{f:>4g}x {'reference':<18} {b['rms']:>10.4f} {b['max']:>10.4f} {1.0:>6.3f} {0:>9d}")
        for N in (15, 20):
            m = rows[(f, N)]
            print(f"{'':>5} {'MPC N=' + str(N):<18} {m['rms']:>10.4f} {m['max']:>10.4f} {m['rms'] / b['rms']:>6.3f} "
                  f"{m['fallback']:>9d}")
    fig = plot(logs[(3.0, 15)], logs[(3.0, "baseline")], a.out,
               title="ArmPlant at 3x, MPC N = 15: reference, pre-amplified command, realised paths")
    print(f"\nfigure: {fig}")

    result = {}
    for (name, N), st in times.items():
        key = f"{name.replace('-', '_')}_N{N}"
        result[f"median_us_{key}"] = round(st["median"], 1)
        result[f"p99_us_{key}"] = round(st["p99"], 1)
        result[f"max_us_{key}"] = round(st["max"], 1)
        result[f"dy0_max_{key}"] = float(f"{st['dy0_max']:.3g}")
        result[f"drift_max_{key}"] = float(f"{st['drift_max']:.3g}")
    result["acados"] = ("acados", 20) in times
    result["goal_same_command_1e-5"] = bool(all(st["dy0_max"] <= 1e-5 for st in times.values()))
    result["goal_p99_300us"] = bool(times[("dense", 20)]["p99"] <= 300.0)
    result["faster_than_acados"] = (bool(times[("dense", 20)]["p99"] < times[("acados", 20)]["p99"])
                                    if ("acados", 20) in times else None)
    for f in (1.0, 2.0, 3.0):
        b, m = rows[(f, "baseline")], rows[(f, 15)]
        tag = f"{f:g}x"
        result[f"rms_baseline_{tag}"] = round(b["rms"], 5)
        result[f"rms_mpc_{tag}"] = round(m["rms"], 5)
        result[f"ratio_{tag}"] = round(m["rms"] / b["rms"], 4)
        result[f"max_baseline_{tag}"] = round(b["max"], 5)
        result[f"max_mpc_{tag}"] = round(m["max"], 5)
        result[f"n_fallback_{tag}"] = m["fallback"]
        result[f"ratio_N20_{tag}"] = round(rows[(f, 20)]["rms"] / b["rms"], 4)
    result["goal_ratio_3x"] = bool(result["ratio_3x"] <= 0.3)
    result["figure"] = fig
    result["duration"] = a.duration
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()

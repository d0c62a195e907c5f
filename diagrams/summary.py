"""Headline figures of one episode, from its logs.

``summarize`` returns a JSON-ready dict:

- ``duration`` (s): simulated time; ``wall_time`` (s) and ``realtime_factor``.
- ``tracking_rms`` / ``tracking_max`` (rad): error between the reference path
  (``executor.reference``) and the realised path (``plant.q``), over all
  joints and ticks; ``tracking_rms_per_joint`` / ``tracking_max_per_joint``.
- ``lag`` (s): the time shift that best aligns the realised path with the
  reference (``estimate_lag``) -- about tau for a first-order servo.
- ``peak_velocity`` / ``peak_acceleration`` / ``peak_jerk``: largest absolute
  joint velocity (rad/s), and its first and second differences over the servo
  period (rad/s^2, rad/s^3), realised path; ``peak_velocity_per_joint``.
- with a task: ``task``, ``success`` (bool), ``outcome`` (``success``,
  ``failure`` or ``running`` if the episode ended first), ``cycle_time`` (s,
  when it succeeded), ``failure_time`` (s), ``failure_phase`` (name),
  ``failure_cause``, ``progress`` (fraction of phases passed).
- with a task, interventions (``task.interventions``, the monitor counts a
  failure and the episode goes on): ``n_interventions``; ``interventions``,
  one record per intervention (``time`` s, ``phase``, ``phase_index``,
  ``cause``, ``s`` the plan's demonstration time, ``progress`` = s over the
  task's demonstration time); ``completed`` (every phase passed, with or
  without interventions); ``intervention_cost`` (s) = ``n_interventions`` x
  ``task.intervention_time``; ``episode_time`` (s, when completed): the time
  the last phase was passed plus that cost -- the episode's time on the
  operator's clock. ``success`` stays "done with no failure": an episode
  with an intervention is an ``outcome`` ``failure`` whose ``failure_*``
  fields name its first one. Without interventions ``completed`` =
  ``success``, ``episode_time`` = ``cycle_time`` and the count is 0.
- ``n_chunks`` (chunks spliced into the plan), ``n_rejected_chunks``,
  ``n_inferences`` (inferences the policy started), ``mean_latency`` (s, mean
  request-to-answer time of the spliced chunks), ``max_splice_late`` (s).
- ``policy_timeout`` (bool): a request stayed unanswered past the executor's
  deadline, so the arm finished its plan and held from then on;
  ``policy_timeout_time`` (s, the first tick that says so; NaN without one).
- ``splice_step_max`` / ``chunk_step_max`` (rad): the largest step-to-step
  change of the reference (``executor.reference``, any joint) from the tick
  before a splice to the splice's first tick, and the largest at every other
  tick (inside chunks); ``splice_jump_ratio`` = their ratio (<= 1: no jump at
  the chunk boundaries). See ``splice_steps``.
- ``limit_violations``: servo ticks whose command (``command.y``, what the
  servo is sent) breaks one of the arm's limits (``ARM_LIMITS``, any joint):
  outside the position range, or its first / second difference over the
  servo period above the velocity / acceleration limit;
  ``limit_violations_position`` / ``_velocity`` / ``_acceleration`` count
  each check apart (a tick may count in several). See ``limit_violations``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from rtvla.models.mpc.problem import MpcLimits
from rtvla.models.tasks import get_task
from rtvla.systems.world.task_monitor import CAUSES


def _cols(df: pd.DataFrame, prefix: str) -> np.ndarray:
    names = [c for c in df.columns if c.startswith(prefix + "[")]
    return df[names].to_numpy()


def estimate_lag(t: np.ndarray, reference: np.ndarray, realised: np.ndarray, max_lag: float = 1.0) -> float:
    """The delay d (s, a multiple of the sample period, >= 0) minimising the
    RMS of ``realised(t) - reference(t - d)``; nan if nothing moves."""
    dt = float(np.median(np.diff(t)))
    if np.ptp(reference, axis=0).max() < 1e-9:
        return float("nan")
    best, best_k = np.inf, 0
    for k in range(0, min(int(max_lag / dt), len(t) - 2) + 1):
        e = realised[k:] - reference[:len(t) - k]
        v = float(np.mean(e * e))
        if v < best:
            best, best_k = v, k
    return best_k * dt


def splice_steps(log: pd.DataFrame, chunks: pd.DataFrame, period: float) -> tuple[float, float]:
    """(largest reference step at a splice, largest elsewhere), rad.

    The logged ``executor.reference`` at time t is the reference the servo
    samples at t (the executor writes it one tick ahead), and a chunk's
    ``t_splice`` is the tick of its first sample; so the step at a splice is
    the change from the row before ``t_splice`` to the row at it. Splices
    outside the log (the episode ended first) are ignored; nan where there
    is nothing to measure."""
    r = _cols(log, "executor.reference")
    t = log["time"].to_numpy()
    if len(t) < 2:
        return float("nan"), float("nan")
    step = np.max(np.abs(np.diff(r, axis=0)), axis=1)  # step[i]: row i -> row i + 1
    at = np.zeros(step.size, dtype=bool)
    if len(chunks):
        ok = chunks[(chunks["rejected"] == "") & (chunks["step"] == 0)]
        rows = np.rint((ok["t_splice"].to_numpy(dtype=float) - t[0]) / period).astype(int)
        rows = rows[(rows >= 1) & (rows < len(t))]
        at[rows - 1] = True
    splice = float(step[at].max()) if at.any() else float("nan")
    inside = float(step[~at].max()) if (~at).any() else float("nan")
    return splice, inside


# The arm's limits, whatever the command stage (and whatever limits its
# scenario gives it): the URDF's position range and velocity limits, and as the
# acceleration limit the bound the MPC puts on the command's second difference
# by default (rtvla.models.mpc.problem.DEFAULT_ACCELERATION, chosen from the
# arm's effort over its inertia: what the arm can do). The retimer's a_max
# (30 / 60 rad/s^2) is a planning target, not the arm's limit; the baseline
# reference command enforces no acceleration limit at all.
ARM_LIMITS = MpcLimits.for_arm()
# Round-off allowance, relative to each limit (1e-9 rad on the range): a command
# the MPC clips exactly onto a limit differs from it by float round-off
# (< 1e-12 relative at the servo period), never by 1e-6.
LIMIT_RTOL = 1e-6


def limit_violations(log: pd.DataFrame, period: float, limits: MpcLimits = ARM_LIMITS) -> dict:
    """Ticks whose logged command breaks ``limits``: ``limit_violations`` (any
    check) and one count per check (module docstring). The differences are
    taken between consecutive log rows (one per servo tick of ``period`` s)."""
    y = _cols(log, "command.y")
    pos = np.any((y < limits.lower - 1e-9) | (y > limits.upper + 1e-9), axis=1)
    vel = np.zeros(len(y), bool)
    acc = np.zeros(len(y), bool)
    if len(y) > 1:
        vel[1:] = np.any(np.abs(np.diff(y, axis=0)) > period * limits.velocity * (1 + LIMIT_RTOL), axis=1)
    if len(y) > 2:
        acc[2:] = np.any(np.abs(np.diff(y, 2, axis=0)) > period ** 2 * limits.acceleration * (1 + LIMIT_RTOL),
                         axis=1)
    return {"limit_violations": int(np.count_nonzero(pos | vel | acc)),
            "limit_violations_position": int(pos.sum()), "limit_violations_velocity": int(vel.sum()),
            "limit_violations_acceleration": int(acc.sum())}


def task_outcome(log: pd.DataFrame, scenario, interventions: list | None = None) -> dict:
    """The task monitor's verdict from the log's ``monitor.*`` columns, and
    the monitor's intervention records (``TaskMonitor.intervention_records``)."""

    task = get_task(scenario.task.name)
    last = log.iloc[-1]
    judged = {1.0: "success", -1.0: "failure"}.get(float(last["monitor.outcome"]), "running")
    records = [dict(r, progress=float(np.clip(r["s"] / task.demo_time, 0.0, 1.0))) for r in interventions or []]
    completed = judged == "success"
    # An intervention is a failure the episode went on from (``completed`` says whether it got to the end).
    outcome = "failure" if records else judged
    done = log.index[log["monitor.outcome"] != 0]
    t_done = float(log.loc[done[0], "time"]) if len(done) else float("nan")
    failed = outcome == "failure" or bool(records)
    cost = len(records) * float(scenario.task.intervention_time)
    return {
        "task": task.name,
        "success": outcome == "success",
        "outcome": outcome,
        "cycle_time": t_done if outcome == "success" else float("nan"),
        "failure_time": float(last["monitor.failure_time"]) if failed else float("nan"),
        "failure_phase": task.phases[int(last["monitor.failure_phase"])].name if failed else "",
        "failure_cause": CAUSES[int(last["monitor.failure_cause"])] if failed else "",
        "progress": float(last["monitor.progress"]),
        "completed": completed,
        "n_interventions": len(records),
        "interventions": records,
        "intervention_cost": cost,
        "episode_time": t_done + cost if completed else float("nan"),
    }


def summarize(log: pd.DataFrame, chunks: pd.DataFrame, scenario, wall_time: float = float("nan"),
              interventions: list | None = None) -> dict:
    """The headline figures (module docstring); ``interventions``: the task
    monitor's records (``TaskMonitor.intervention_records``), if it made any."""
    t = log["time"].to_numpy()
    h = scenario.servo_period
    q = _cols(log, "plant.q")
    v = _cols(log, "plant.v")
    r = _cols(log, "executor.reference")
    err = r - q
    acc = np.diff(v, axis=0) / h
    jerk = np.diff(acc, axis=0) / h
    spliced = chunks[(chunks["rejected"] == "") & (chunks["step"] == 0)] if len(chunks) else chunks
    rejected = chunks[chunks["rejected"] != ""].drop_duplicates("chunk_id") if len(chunks) else chunks
    duration = float(t[-1] - t[0]) if len(t) else 0.0
    out = task_outcome(log, scenario, interventions) if scenario.task.name else {}
    splice_step, chunk_step = splice_steps(log, chunks, h)
    timed_out = log.index[log["executor.policy_timeout"] > 0.5]
    return out | {
        "scenario": scenario.name,
        "seed": scenario.seed,
        "duration": duration,
        "wall_time": float(wall_time),
        "realtime_factor": float(duration / wall_time) if wall_time and wall_time > 0 else float("nan"),
        "tracking_rms": float(np.sqrt(np.mean(err ** 2))),
        "tracking_max": float(np.max(np.abs(err))),
        "tracking_rms_per_joint": np.sqrt(np.mean(err ** 2, axis=0)).tolist(),
        "tracking_max_per_joint": np.max(np.abs(err), axis=0).tolist(),
        "lag": estimate_lag(t, r, q),
        "peak_velocity": float(np.max(np.abs(v))),
        "peak_velocity_per_joint": np.max(np.abs(v), axis=0).tolist(),
        "peak_acceleration": float(np.max(np.abs(acc))) if len(acc) else 0.0,
        "peak_jerk": float(np.max(np.abs(jerk))) if len(jerk) else 0.0,
        "n_chunks": int(len(spliced)),
        "n_rejected_chunks": int(len(rejected)),
        "n_inferences": int(log["policy.n_inferences"].iloc[-1]),
        "mean_latency": float((spliced["t_answer"] - spliced["t_request"]).mean()) if len(spliced) else float("nan"),
        "max_splice_late": float(spliced["late"].max()) if len(spliced) else float("nan"),
        "splice_step_max": splice_step,
        "chunk_step_max": chunk_step,
        "splice_jump_ratio": splice_step / chunk_step if chunk_step > 0 else float("nan"),
        "policy_timeout": bool(len(timed_out)),
        "policy_timeout_time": float(log.loc[timed_out[0], "time"]) if len(timed_out) else float("nan"),
    } | limit_violations(log, h)

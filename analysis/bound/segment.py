"""Segmenting a run: every instant is motion-bound, control-bound or slack.

- **motion-bound**: some joint's velocity, acceleration or jerk is within
  ``margin`` (10 %) of its limit (``MotionLimits``), or the chunk step running
  is at the retimer's lower bound on its duration (``retimer.dt_min``, or the
  velocity limit's ``|dq| / v_max``): the hardware's limits hold the speed.
  A task phase's own limit on the tool's speed or acceleration
  (``PhaseSpec.max_speed``, ``max_accel``: what the part or the cloth
  endures) counts too (``r_tool``), a limit of the motion as hard as the
  arm's; the per-phase table's motion bound (Toppra) has the arm's only.
- **control-bound**: not motion-bound, but the speed is within ``margin`` of
  the largest the control allows in the running phase (``s_control``,
  ``rtvla.analysis.bound.usable_chunk``), or the arm holds still waiting for
  a chunk (the policy is busy): a faster run would not have a usable chunk
  or enough fresh observations.
- **slack**: neither; the run could go faster.

``classify(...)`` works on arrays (a constructed trajectory or a run);
``segment_run(log, chunks, scenario)`` gathers them from a run's tables;
``phase_table(seg, scenario)`` gives per phase the achieved time, the motion
bound (``toppra_duration`` of the executed path), the control bound (the
phase's demonstration time at ``s_control``) and the time in each class.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy.signal import savgol_filter

from rtvla.analysis.bound.motion import limit_ratio, motion_limits, profiles, toppra_duration
from rtvla.analysis.bound.usable_chunk import phase_speed_limits
from rtvla.models.arm_kinematics import ToolKinematics
from rtvla.models.tasks import get_task

CLASSES = ("motion", "control", "slack")
MARGIN = 0.1


def _cols(df: pd.DataFrame, prefix: str) -> np.ndarray:
    cols = [c for c in df.columns if c.startswith(prefix + "[")]
    return df[sorted(cols, key=lambda c: int(c[len(prefix) + 1:-1]))].to_numpy(float)


def classify(q, h: float, limits, speed=None, s_control=None, step_at_bound=None, waiting=None,
             margin: float = MARGIN, tool_ratio=None) -> dict:
    """Classes of the samples of a path ``q`` (T, n) taken every ``h`` s.

    Args:
        limits: ``MotionLimits``.
        speed: (T,) the speed-up running (demonstration seconds per second), or None.
        s_control: (T,) the largest speed-up the control allows, or None (never binds).
        step_at_bound: (T,) bool, the retimer's step is at its lower bound, or None.
        waiting: (T,) bool, the arm holds for a chunk, or None.
        tool_ratio: (T,) the tool's speed or acceleration over the phase's limit, or None.

    Returns ``{"cls": (T,) str, "ratio": (T, 3) |v|,|a|,|j| over limits,
    "profiles": {"v","a","j"}}``.
    """
    q = np.asarray(q, float)
    T = q.shape[0]
    prof = profiles(q, h)
    ratio = limit_ratio(prof, limits)
    motion = ratio.max(axis=1) >= 1.0 - margin
    if step_at_bound is not None:
        motion |= np.asarray(step_at_bound, bool)
    if tool_ratio is not None:
        motion |= np.asarray(tool_ratio, float) >= 1.0 - margin
    control = np.zeros(T, bool)
    if speed is not None and s_control is not None:
        control |= np.asarray(speed, float) >= (1.0 - margin) * np.asarray(s_control, float)
    if waiting is not None:
        control |= np.asarray(waiting, bool)
    cls = np.where(motion, "motion", np.where(control, "control", "slack"))
    return {"cls": cls, "ratio": ratio, "profiles": prof}


def step_at_lower_bound(log: pd.DataFrame, chunks: pd.DataFrame, scenario) -> np.ndarray:
    """(T,) bool: the running chunk step lasts no more than its lower bound
    ``max(dt_min, max_j |dq_j| / v_max_j)`` (within 0.1 %)."""
    t = log["time"].to_numpy(float)
    out = np.zeros(t.size, bool)
    if chunks.empty:
        return out
    active = log["executor.active_chunk_id"].to_numpy(float).round().astype(int)
    lim = scenario.retimer.limits()
    ok = chunks[(chunks["rejected"] == "") & (chunks["step"] >= 0)]
    qcols = sorted([c for c in ok.columns if c.startswith("q[")], key=lambda c: int(c[2:-1]))
    vmax = lim.v_max_for(len(qcols))
    for cid, c in ok.groupby("chunk_id", sort=False):
        rows = np.flatnonzero(active == int(cid))
        if rows.size == 0:
            continue
        c = c.sort_values("step")
        tc, dt, w = c["t"].to_numpy(float), c["dt"].to_numpy(float)[:-1], c[qcols].to_numpy(float)
        lo = np.maximum(lim.dt_min, np.max(np.abs(np.diff(w, axis=0)) / vmax, axis=1))
        at = dt <= lo * (1.0 + 1e-3)
        k = np.searchsorted(tc, t[rows], side="right") - 1
        inside = (k >= 0) & (k < dt.size)
        out[rows[inside]] = at[k[inside]]
    return out


def tool_limit_ratio(q, h: float, phase_index, task) -> np.ndarray:
    """(T,) the tool's speed over its phase's ``max_speed`` or its
    acceleration over ``max_accel``, whichever is larger (0 in phases with neither)."""
    out = np.zeros(len(q))
    lim_v = np.array([p.max_speed or math.inf for p in task.phases])[phase_index]
    lim_a = np.array([p.max_accel or math.inf for p in task.phases])[phase_index]
    limited = np.isfinite(lim_v) | np.isfinite(lim_a)
    if not limited.any():
        return out
    kin = ToolKinematics()
    x = np.array([kin.position(qi) for qi in q])
    prof = profiles(x, h)
    speed, acc = np.linalg.norm(prof["v"], axis=1), np.linalg.norm(prof["a"], axis=1)
    out[limited] = np.maximum(speed / lim_v, acc / lim_a)[limited]
    return out


def tool_speed_limit(log: pd.DataFrame, scenario) -> float:
    """The largest uniform speed-up at which the tool would keep within every
    phase's ``max_speed`` and ``max_accel`` (the task's own motion limits),
    from a run at ``speed.factor`` (no transit schedule): tool speed scales
    with the speed-up, its acceleration with its square. inf without a task or limits."""
    if not scenario.task.name or scenario.speed.transit_factor > 0:
        return math.inf
    task = get_task(scenario.task.name)
    h = scenario.servo_period
    log = log[log["time"] <= run_end(log) + 1e-9]
    q = _cols(log, "plant.q")
    s = log["executor.s"].to_numpy(float)
    idx = np.minimum(np.searchsorted(task.phase_ends(), s, side="right"), len(task.phases) - 1)
    kin = ToolKinematics()
    prof = profiles(np.array([kin.position(qi) for qi in q]), h)
    speed, acc = np.linalg.norm(prof["v"], axis=1), np.linalg.norm(prof["a"], axis=1)
    lim_v = np.array([p.max_speed or math.inf for p in task.phases])[idx]
    lim_a = np.array([p.max_accel or math.inf for p in task.phases])[idx]
    with np.errstate(divide="ignore"):
        out = min(float(np.min(lim_v / speed)), float(np.min(np.sqrt(lim_a / acc))))
    return out * scenario.speed.factor


def run_end(log: pd.DataFrame) -> float:
    """The time the task was judged (success or failure), else the log's end."""
    t = log["time"].to_numpy(float)
    if "monitor.outcome" in log.columns:
        judged = np.flatnonzero(np.abs(log["monitor.outcome"].to_numpy(float)) > 0.5)
        if judged.size:
            return float(t[judged[0]])
    return float(t[-1])


def segment_run(log: pd.DataFrame, chunks: pd.DataFrame, scenario, margin: float = MARGIN) -> pd.DataFrame:
    """One row per servo tick up to ``run_end``: ``time``, ``s`` (the plan's
    demonstration time), ``speed``, ``phase_index``, ``s_control``,
    ``step_at_bound``, ``waiting``, the limit ratios ``r_v, r_a, r_j, r_tool``, ``cls``,
    and ``q[i]``, ``v[i]``, ``a[i]``, ``j[i]`` of the true arm."""
    h = scenario.servo_period
    end = run_end(log)
    log = log[log["time"] <= end + 1e-9].reset_index(drop=True)
    q = _cols(log, "plant.q")
    s = log["executor.s"].to_numpy(float)
    win = min(11, len(s) - (1 - len(s) % 2))
    speed = savgol_filter(s, win, 1, deriv=1, delta=h) if win >= 3 else np.gradient(s, h)
    phases = phase_speed_limits(scenario)
    if scenario.task.name:
        task = get_task(scenario.task.name)
        idx = np.minimum(np.searchsorted(task.phase_ends(), s, side="right"), len(task.phases) - 1)
        tool = tool_limit_ratio(q, h, idx, task)
    else:
        idx = np.zeros(len(s), int)
        tool = np.zeros(len(s))
    s_ctrl = phases["s_control"].to_numpy(float)[idx]
    at_bound = step_at_lower_bound(log, chunks, scenario)
    waiting = (log["executor.holding"].to_numpy(float) > 0.5) & (log["policy.busy"].to_numpy(float) > 0.5)
    res = classify(q, h, motion_limits(scenario, q.shape[1]), speed, s_ctrl, at_bound, waiting, margin, tool)
    out = pd.DataFrame({"time": log["time"].to_numpy(float), "s": s, "speed": speed, "phase_index": idx,
                        "s_control": s_ctrl, "step_at_bound": at_bound, "waiting": waiting,
                        "r_v": res["ratio"][:, 0], "r_a": res["ratio"][:, 1], "r_j": res["ratio"][:, 2], "r_tool": tool,
                        "cls": res["cls"]})
    for name, arr in (("q", q), ("v", res["profiles"]["v"]), ("a", res["profiles"]["a"]),
                      ("j", res["profiles"]["j"])):
        for i in range(arr.shape[1]):
            out[f"{name}[{i}]"] = arr[:, i]
    return out


def class_times(cls, h: float) -> dict:
    """Seconds in each class (one tick per sample)."""
    cls = np.asarray(cls)
    return {c: float(np.sum(cls == c) * h) for c in CLASSES}


def phase_table(seg: pd.DataFrame, scenario) -> pd.DataFrame:
    """Per phase the run reached: timing, bounds and time in each class (s)."""
    h = scenario.servo_period
    phases = phase_speed_limits(scenario).set_index("phase_index")
    limits = motion_limits(scenario)
    qcols = [c for c in seg.columns if c.startswith("q[")]
    rows = []
    for i, g in seg.groupby("phase_index", sort=True):
        p = phases.loc[i]
        t = g["time"].to_numpy(float)
        achieved = float(t[-1] - t[0] + h)
        motion = toppra_duration(t, g[qcols].to_numpy(float), limits) if len(g) >= 2 else 0.0
        control = float(p["demo_duration"] / p["s_control"]) if p["s_control"] > 0 else math.inf
        ct = class_times(g["cls"], h)
        rows.append({"phase_index": int(i), "phase": p["phase"], "kind": p["kind"], "t_start": float(t[0]),
                     "t_end": float(t[-1] + h), "achieved": achieved, "motion_bound": motion,
                     "control_bound": control, "bound": max(motion, control),
                     "speed": float(g["speed"].median()), "s_control": float(p["s_control"]),
                     "time_motion": ct["motion"], "time_control": ct["control"], "time_slack": ct["slack"],
                     "bound_share": (ct["motion"] + ct["control"]) / achieved,
                     "over_limits": bool(max(g["r_v"].max(), g["r_a"].max()) > 1.0)})
    return pd.DataFrame(rows)

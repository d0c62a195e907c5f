r"""The usable chunk: how much of a chunk the arm can act on, in closed form and measured.

A chunk of ``H`` waypoints at the demonstration step ``dt_demo``, sped up by
``s``, spans ``(H - 1) dt_demo / s`` seconds of wall time from its first
waypoint. Two parts of it cannot be used:

- **the buried prefix** ``D``: from the exposure of the frame a chunk is made
  from until the chunk acts on the arm. A chunk must carry the arm for that
  long after the *next* frame is taken, before a chunk made from that frame
  can take over; that much of every chunk is spent waiting. In this stack

      D = t_camera + t_readout + 1 / (2 fps) - h + P

  ``t_camera + t_readout``: exposure to arrival at the policy; ``1 / (2 fps)
  - h``: the newest frame is on average half a frame period old when the
  policy starts (one servo tick ``h`` after the request it answers: it polls
  requests each tick); ``P``: request to splice. With real-time chunking
  (``executor.mode: rtc``) the executor freezes the plan up to the predicted
  start, ``predicted_latency`` rounded up to the servo grid, and splices
  there unless the chunk comes later: ``P = E_L[max(ceil_h(predicted_latency),
  ceil_h(h + L) + 2 h)]`` (the answer ``h + L`` after the request, on the
  grid; it is received at the next tick and spliced at the one after). The
  baselines (``naive``, ``sync``) splice on receipt: ``P = E_L[ceil_h(h + L) +
  2 h]``. The expectation is over the inference latency's distribution.
  The joint reading's delay ``t_proprio`` does not bury anything: the policy
  never waits for a reading (with delay compensation it takes the reading at
  the frame's exposure if it has arrived, else the newest); it costs accuracy
  instead (the pairing error), which is not a timing term.
- **the unreliable tail**: the policy's waypoint ``u`` demonstration seconds
  into a chunk is off by ``tail_drift * u^2`` rad (``rtvla.models.surrogate_vla``),
  moving the tool by ``gain * tail_drift * u^2`` metres, where ``gain`` is the
  tool's displacement per radian along a random joint direction at the home
  pose (RMS over directions). Within a phase of tolerance ``tol`` the chunk
  is trusted for ``u_R = sqrt(tol / (gain * tail_drift))`` demonstration
  seconds (the reliable horizon, at most the chunk): the tail beyond that,
  ``((H - 1) dt_demo - u_R) / s`` seconds, is not used.

What is left, ``U(s) = (H - 1) dt_demo / s - D - tail(s) = u_R / s - D``, is
the usable chunk (s); the loop works only while ``U > 0``, i.e. below
``s_U = u_R / D``.

Precision phases also need fresh observations before their end: the arm
settles on the goal during the phase's dwell (``dwell / s`` seconds), and an
observation taken then acts ``D`` later; requests go out every
``cycle(s) = P + e / s`` (``e`` = ``executor.execute_demo``, the execution
horizon, or the plan left at ``trigger_remaining`` if that comes first), so
``n(s) = (dwell / s - D) / cycle(s)`` fresh observations act within the dwell.
Each fresh frame keeps ``memory`` of the belief; without delay compensation
the frames taken while the arm moved saw the objects shifted by the tool's
motion over the reading's misalignment, and it takes ``n_min = ceil(ln 0.1 /
ln memory)`` (at least 1) frames at rest to forget 90 % of that. With
compensation (``policy.compensate_delays``) the objects, which do not move,
are seen without that bias from the first frame on: ``n_min = 0``. ``max_speed`` is the largest ``s`` with ``U(s) > 0`` and, for
a precise kind (``rtvla.models.tasks.PRECISE_KINDS``), ``n(s) >= n_min``.

Functions: ``usable_chunk(scenario, speed, tolerance, dwell)`` (closed form),
``max_speed(...)``, ``phase_speed_limits(scenario)`` (per phase and kind of
the scenario's task), ``measured_usable_chunk(chunks, frames, scenario)``
(the same quantity per chunk from a run's ``chunks.parquet`` and
``frames.parquet``). Times in seconds, tolerances in metres.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd
from scipy.stats import norm

from rtvla.models import arm
from rtvla.models.arm_kinematics import ToolKinematics
from rtvla.models.tasks import PRECISE_KINDS, get_task

# Fraction of an old belief error the fresh observations must remove.
_FORGET = 0.1
_EPS = 1e-9


@dataclass(frozen=True)
class UsableChunk:
    """The closed form at one speed (seconds unless noted).

    Attributes:
        speed: the speed-up factor s.
        chunk_time: ``(H - 1) dt_demo / s``.
        buried_prefix: D.
        unreliable_tail: ``((H - 1) dt_demo - u_R) / s``.
        usable: ``chunk_time - buried_prefix - unreliable_tail``.
        reliable_horizon: u_R (demonstration seconds).
        cycle: time between requests.
        fresh_observations: ``n(s)`` within the dwell (nan without a dwell).
    """

    speed: float
    chunk_time: float
    buried_prefix: float
    unreliable_tail: float
    usable: float
    reliable_horizon: float
    cycle: float
    fresh_observations: float

    def as_dict(self) -> dict:
        return asdict(self)


@functools.cache
def drift_gain() -> float:
    """Tool displacement (m) per radian of joint motion along a random unit
    direction at ``arm.HOME_Q``: ``sqrt(trace(J^T J) / n)`` (RMS over directions)."""
    kin = ToolKinematics()
    q0 = np.asarray(arm.HOME_Q, float)
    eps = 1e-6
    jac = np.column_stack([(kin.position(q0 + eps * e) - kin.position(q0 - eps * e)) / (2 * eps)
                           for e in np.eye(q0.size)])
    return float(math.sqrt(np.trace(jac.T @ jac) / q0.size))


def _ceil_tick(x, h: float):
    return np.ceil(np.asarray(x, float) / h - _EPS) * h


def _latency_samples(lat) -> np.ndarray:
    """Quadrature points of the inference latency (``InferenceLatency``'s law), equal weights."""
    u = (np.arange(400) + 0.5) / 400
    if lat.kind == "constant":
        x = np.full(1, lat.mean)
    elif lat.kind == "uniform":
        x = lat.mean + lat.spread * (2 * u - 1)
    else:
        x = np.minimum(lat.mean + lat.spread * norm.ppf(u), lat.mean + 4 * lat.spread)
    return np.maximum(x, lat.minimum)


def splice_prefix(scenario) -> float:
    """P: expected time from a request to the splice of its chunk (s)."""
    h = scenario.servo_period
    arrive = _ceil_tick(h + _latency_samples(scenario.policy.latency), h) + 2 * h
    if scenario.executor.mode == "rtc":
        arrive = np.maximum(arrive, _ceil_tick(scenario.executor.predicted_latency, h))
    return float(np.mean(arrive))


def buried_prefix(scenario) -> float:
    """D: expected time from a frame's exposure until its chunk acts (s)."""
    d = scenario.delays
    return float(d.t_camera + d.t_readout + 0.5 / scenario.camera.fps - scenario.servo_period
                 + splice_prefix(scenario))


def reliable_horizon(scenario, tolerance: float) -> float:
    """u_R (demonstration seconds): where the tail drift reaches ``tolerance``
    (m), at most the chunk's span ``(H - 1) dt_demo``."""
    span = (scenario.policy.horizon - 1) * scenario.policy.dt_demo
    drift = scenario.policy.tail_drift
    if drift <= 0 or not math.isfinite(tolerance):
        return span
    if not (tolerance > 0):
        raise ValueError(f"reliable_horizon: tolerance must be > 0 m, got {tolerance!r}")
    return float(min(span, math.sqrt(tolerance / (drift_gain() * drift))))


def effective_speed(scenario, speed: float) -> float:
    """The speed a chunk actually runs at: a retimer that keeps ``dt >=
    retimer.dt_min`` (every method but ``uniform``) caps it at ``dt_demo / dt_min``."""
    if scenario.retimer.method == "uniform":
        return float(speed)
    return float(min(speed, scenario.policy.dt_demo / scenario.retimer.dt_min))


def request_cycle(scenario, speed: float) -> float:
    """Seconds between requests at a chunk speed ``speed`` (see the module docstring)."""
    s = float(speed)
    ex = scenario.executor
    span = (scenario.policy.horizon - 1) * scenario.policy.dt_demo / s
    run = max(0.0, span - ex.trigger_remaining)
    if ex.execute_demo > 0:
        run = min(run, ex.execute_demo / s)
    return splice_prefix(scenario) + run


def required_observations(scenario) -> int:
    """n_min: fresh observations in a precise phase's dwell (module docstring)."""
    if scenario.policy.compensate_delays:
        return 0
    m = scenario.policy.memory
    if m <= 0:
        return 1
    return max(1, int(math.ceil(math.log(_FORGET) / math.log(m) - _EPS)))


def usable_chunk(scenario, speed: float, tolerance: float = math.inf, dwell: float = math.nan,
                 retimer_cap: bool = True) -> UsableChunk:
    """The closed form at speed-up ``speed`` for a phase of ``tolerance`` (m)
    and ``dwell`` (demonstration seconds; nan: none); see the module docstring.
    ``retimer_cap``: the speed the chunk runs at is ``effective_speed``; False:
    ``speed`` itself (the control's view, without the retimer's motion limit)."""
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"usable_chunk: speed must be a finite number > 0, got {speed!r}")
    s = effective_speed(scenario, speed) if retimer_cap else float(speed)
    span = (scenario.policy.horizon - 1) * scenario.policy.dt_demo
    u_r = reliable_horizon(scenario, tolerance)
    d = buried_prefix(scenario)
    cycle = request_cycle(scenario, s)
    fresh = (dwell / s - d) / cycle if math.isfinite(dwell) else math.nan
    return UsableChunk(speed=float(speed), chunk_time=span / s, buried_prefix=d, unreliable_tail=(span - u_r) / s,
                       usable=span / s - d - (span - u_r) / s, reliable_horizon=u_r, cycle=cycle,
                       fresh_observations=fresh)


def max_speed(scenario, tolerance: float = math.inf, dwell: float = math.nan, precise: bool = False,
              cap: float = 100.0) -> float:
    """The largest speed-up with a positive usable chunk and, if ``precise``,
    enough fresh observations in the dwell; ``cap`` if none binds below it.
    The control's limit alone: the retimer's step bound is a motion limit."""
    def ok(s):
        u = usable_chunk(scenario, s, tolerance, dwell, retimer_cap=False)
        return u.usable > 0 and (not precise or not math.isfinite(dwell)
                                 or u.fresh_observations >= required_observations(scenario))

    if not ok(1e-3):
        return 0.0
    if ok(cap):
        return cap
    lo, hi = 1e-3, cap
    for _ in range(60):  # both conditions are monotone in s
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def phase_speed_limits(scenario) -> pd.DataFrame:
    """Per phase of the scenario's task: kind, tolerance, dwell, reliable
    horizon, the usable chunk at the phase's scheduled speed and the largest
    speed the control allows (``s_control``); without a task one row ``run``
    (kind ``transit``, no tolerance). ``kind_limits`` aggregates it per kind."""
    rows = []
    if scenario.task.name:
        task = get_task(scenario.task.name)
        for i, p in enumerate(task.phases):
            sp = scenario.speed.transit_factor if (p.kind == "transit" and scenario.speed.transit_factor > 0) \
                else scenario.speed.factor
            rows.append(_phase_row(scenario, i, p.name, p.kind, p.tolerance, p.dwell, p.duration, sp))
    else:
        rows.append(_phase_row(scenario, 0, "run", "transit", math.inf, math.nan, scenario.duration,
                               scenario.speed.factor))
    return pd.DataFrame(rows)


def _phase_row(scenario, i, name, kind, tol, dwell, duration, speed) -> dict:
    precise = kind in PRECISE_KINDS
    dw = dwell if (precise and dwell > 0) else math.nan
    u = usable_chunk(scenario, speed, tol, dw)
    return {"phase_index": i, "phase": name, "kind": kind, "precise": precise, "tolerance": tol,
            "dwell": dwell, "demo_duration": duration, "speed": speed, "usable": u.usable,
            "buried_prefix": u.buried_prefix, "reliable_horizon": u.reliable_horizon,
            "fresh_observations": u.fresh_observations,
            "s_control": max_speed(scenario, tol, dw, precise)}


def kind_limits(phases: pd.DataFrame) -> pd.DataFrame:
    """The largest speed-up per phase kind: the smallest ``s_control`` of its phases."""
    return (phases.groupby("kind", sort=False)
            .agg(phases=("phase", "size"), tolerance=("tolerance", "min"), s_control=("s_control", "min"))
            .reset_index())


def measured_usable_chunk(chunks: pd.DataFrame, frames: pd.DataFrame, scenario) -> pd.DataFrame:
    """Per spliced chunk made from a frame, the same terms measured from a
    run's tables: ``buried_prefix`` = splice time - the frame's exposure;
    ``speed`` = the chunk's demonstration span over its wall span;
    ``reliable_span`` = wall time from the chunk's first waypoint to where its
    demonstration time has advanced by u_R (interpolated on its own retimed
    waypoints, so a non-uniform retiming counts as it ran); ``usable`` =
    reliable_span - buried_prefix. The tolerance is that of the phase at the
    chunk's first waypoint (none without a task)."""
    if chunks.empty:
        return pd.DataFrame(columns=["chunk_id", "t_splice", "speed", "buried_prefix", "reliable_span", "usable"])
    ok = chunks[(chunks["rejected"] == "") & (chunks["step"] >= 0)]
    exposure = dict(zip(frames["index"].astype(int), frames["t_exposure"]))
    task = get_task(scenario.task.name) if scenario.task.name else None
    rows = []
    for cid, c in ok.groupby("chunk_id", sort=True):
        c = c.sort_values("step")
        fi = int(c["frame_index"].iloc[0])
        if fi < 0 or fi not in exposure:
            continue  # made before any frame had arrived: nothing was observed
        t, s = c["t"].to_numpy(float), c["s"].to_numpy(float)
        tol = task.phases[task.phase_at(s[0])].tolerance if task else math.inf
        u_r = reliable_horizon(scenario, tol)
        t_rel = float(np.interp(s[0] + u_r, s, t))
        d = float(c["t_splice"].iloc[0] - exposure[fi])
        rows.append({"chunk_id": int(cid), "t_splice": float(c["t_splice"].iloc[0]),
                     "speed": float((s[-1] - s[0]) / (t[-1] - t[0])), "tolerance": tol,
                     "buried_prefix": d, "reliable_span": t_rel - t[0], "usable": t_rel - t[0] - d})
    return pd.DataFrame(rows)

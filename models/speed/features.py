"""The speed model's input: features of one chunk from what the server holds.

A speed model decides how fast a chunk may run from the messages the server
side has when the chunk is made, and nothing else: the chunk itself (its
waypoints, and the tool path they imply), the request it answers (where
along the demonstration it starts, when it was asked for, the prefix end
``q_start`` = waypoint 0), the joint reading the policy paired with the
frame, and what the policy perceived in that frame (object positions, with
its perception noise). All of it travels on the ``ActionChunk``
(``rtvla.systems.messages``). No phase index or kind, no true world state, no
task tolerances or limits: the function is not given a task at all, so it
cannot depend on them (``tests/test_speed_features.py`` checks it).

``chunk_features(chunk, kinematics)`` -> ``(len(FEATURE_NAMES),)`` float64:

- ``s_start`` (s): the request's demonstration time (how far along the plan is).
- ``tool_v_first``, ``tool_v_mean``, ``tool_v_max``, ``tool_v_last`` (m/s at
  1x): tool speed along the chunk's path, sampled at ``N_TOOL_SAMPLES``
  waypoints (forward kinematics of every waypoint would be most of the
  adapter's per-chunk budget).
- ``tool_a_max`` (m/s^2 at 1x): largest tool acceleration between samples.
- ``path_length``, ``net_displacement``, ``net_dz`` (m): of the tool path.
- ``joint_v_max``, ``joint_v_mean`` (rad/s at 1x), ``joint_a_max``
  (rad/s^2 at 1x): from every waypoint (cheap).
- ``log_obj_dist_start``, ``log_obj_dist_end``, ``log_obj_dist_min``:
  ``log10`` of the distance (m, + 1 mm) from the tool at the chunk's start,
  end, and nearest point to the nearest perceived object: approaches to an
  object are where precision is needed.
- ``obj_height_end``, ``obj_horizontal_end`` (m): the chunk's end relative
  to the object nearest to it (above it by; beside it by).
- ``log_plan_to_reading`` : ``log10`` of (tool distance between the reading
  and the plan's start ``q_start``, m, + 1 mm): how far the arm lags its plan.
- ``reading_age``, ``frame_age`` (s): ``t_request`` minus the reading's and
  the frame's stamps; ``predicted_latency`` (s): ``t_start - t_request``.

Fallbacks (documented, so that no value is ever nan): before the first frame
the policy has perceived nothing (``perceived`` nan or empty): object
distances are 1 m, heights and offsets 0, ``frame_age`` 1 s; with no
recorded reading, the plan-to-reading distance is 0 and ``reading_age`` 0.

Bump ``FEATURE_VERSION`` whenever a feature's meaning changes: model files
carry it and refuse to load under another.
"""

from __future__ import annotations

import numpy as np

FEATURE_VERSION = 1
FEATURE_NAMES = (
    "s_start",
    "tool_v_first", "tool_v_mean", "tool_v_max", "tool_v_last", "tool_a_max",
    "path_length", "net_displacement", "net_dz",
    "joint_v_max", "joint_v_mean", "joint_a_max",
    "log_obj_dist_start", "log_obj_dist_end", "log_obj_dist_min",
    "obj_height_end", "obj_horizontal_end",
    "log_plan_to_reading", "reading_age", "frame_age", "predicted_latency",
)
N_TOOL_SAMPLES = 11
_FLOOR = 1e-3  # m, added before a log: distances below a millimetre read alike
_NO_OBJECT = 1.0  # m, the distance used before anything is perceived


def _sample_indices(horizon: int) -> np.ndarray:
    return np.unique(np.round(np.linspace(0, horizon - 1, min(N_TOOL_SAMPLES, horizon))).astype(int))


def chunk_features(chunk, kinematics) -> np.ndarray:
    """Features (``FEATURE_NAMES``) of ``chunk`` (an ``ActionChunk``).

    Args:
        chunk: the chunk, with the reading and perception it was made from.
        kinematics: a ``rtvla.models.arm_kinematics.ToolKinematics``.
    """
    # Written for speed (the adapter's budget is 0.5 ms a chunk, see
    # analysis/bench_speed_adapter.py): few numpy calls on small arrays, norms
    # as sqrt of sums (np.linalg.norm costs more).
    w = np.asarray(chunk.waypoints, float)
    dt = float(chunk.dt_demo)
    idx = _sample_indices(w.shape[0])
    position = kinematics.position
    tool = np.array([position(w[i]) for i in idx])
    u = dt * np.diff(idx)
    seg = tool[1:] - tool[:-1]
    seg_len = np.sqrt((seg * seg).sum(axis=1))
    v_vec = seg / u[:, None]
    v = seg_len / u
    if len(u) > 1:
        dv = v_vec[1:] - v_vec[:-1]
        a_max = float((np.sqrt((dv * dv).sum(axis=1)) / (0.5 * (u[:-1] + u[1:]))).max())
    else:
        a_max = 0.0
    dq = (w[1:] - w[:-1]) / dt
    jv_max = float(np.abs(dq).max())
    ja_max = float(np.abs(dq[1:] - dq[:-1]).max()) / dt if dq.shape[0] > 1 else 0.0
    jv_mean = float(np.sqrt((dq * dq).sum(axis=1)).mean())

    objs = np.asarray(chunk.perceived, float)
    if objs.size and objs.size % 3 == 0 and np.isfinite(objs).all():
        objs = objs.reshape(-1, 3)
        diff = tool[:, None, :] - objs[None, :, :]
        dist = np.sqrt((diff * diff).sum(axis=2))  # (samples, K)
        d_start, d_end, d_min = dist[0].min(), dist[-1].min(), dist.min()
        near = objs[int(np.argmin(dist[-1]))]
        height = float(tool[-1, 2] - near[2])
        horizontal = float(np.hypot(tool[-1, 0] - near[0], tool[-1, 1] - near[1]))
    else:
        d_start = d_end = d_min = _NO_OBJECT
        height = horizontal = 0.0

    reading = np.asarray(chunk.reading, float)
    if reading.size == w.shape[1] + 1 and np.isfinite(reading).all():
        r = position(reading[1:]) - tool[0]
        lag = float(np.sqrt(r @ r))
        reading_age = float(chunk.t_request - reading[0])
    else:
        lag, reading_age = 0.0, 0.0
    frame_age = float(chunk.t_request - chunk.frame_stamp) if np.isfinite(chunk.frame_stamp) else 1.0
    net = tool[-1] - tool[0]
    logs = np.log10(np.array([d_start, d_end, d_min, lag]) + _FLOOR)

    return np.array([
        float(chunk.s_start),
        v[0], v.mean(), v.max(), v[-1], a_max,
        seg_len.sum(), np.sqrt(net @ net), net[2],
        jv_max, jv_mean, ja_max,
        logs[0], logs[1], logs[2],
        height, horizontal,
        logs[3], reading_age, frame_age, float(chunk.t_start - chunk.t_request),
    ], dtype=float)

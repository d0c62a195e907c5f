"""Synthetic "measured" logs with hidden effects, for testing the workflow.

A truth model -- the replay model (``model.ServoModel``) with zero, one or
two effects the nominal model lacks -- is driven by a random command path
(minimum-jerk moves of all joints between random poses around the arm's home
pose, fast and slow, with dwells: reversals, high speeds and accelerations,
creeping, changing gravity load). Its readings are then made to look like a
real arm's: host sampling about every 5 ms with jitter, sensor noise,
encoder quantisation (fine, below the noise), dropped readings (empty
cells) and dropped rows, and camera frames at 30 fps measuring each joint's
link position with noise (every log has them, so their presence tells
nothing). The workflow is not told which effect is hidden.

Note: the truth is generated with the same discretisation as the replay
model (readings and camera frames alike), so these logs test identification,
not the replay's fidelity to ``ArmPlant`` or to a real camera, which sees the
link move continuously where the replay reads a 4 ms grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtvla.analysis.gap.data import ArmLog
from rtvla.analysis.gap.fit import GapData, arm_gravity
from rtvla.analysis.gap.model import (ServoModel, command_grid, link_grid, predict_camera, predict_readings,
                                      simulate_grid)
from rtvla.models import arm as arm_model
from rtvla.models.servo.lag import DEFAULT_SERVO_PERIOD, DEFAULT_TAU

# Hidden-effect magnitudes (three each): name -> list of {param: value}.
MAGNITUDES = {
    "dead_time": [{"d": 0.008}, {"d": 0.015}, {"d": 0.03}],
    "lag_tau": [{"tau": 0.11}, {"tau": 0.20}, {"tau": 0.26}],
    "second_order": [{"wn": 20.0, "zeta": 0.35}, {"wn": 14.0, "zeta": 0.5}, {"wn": 10.0, "zeta": 0.25}],
    "velocity_saturation": [{"vmax": 1.4}, {"vmax": 1.0}, {"vmax": 0.6}],
    "acceleration_saturation": [{"amax": 12.0}, {"amax": 7.0}, {"amax": 4.0}],
    "coulomb_friction": [{"e_c": 0.003}, {"e_c": 0.006}, {"e_c": 0.012}],
    "stiction": [{"e_s": 0.006, "e_c": 0.002}, {"e_s": 0.010, "e_c": 0.003}, {"e_s": 0.016, "e_c": 0.005}],
    "backlash": [{"b": 0.005}, {"b": 0.010}, {"b": 0.020}],
    "gravity_sag": [{"c": 0.001}, {"c": 0.002}, {"c": 0.004}],
    "quantisation": [{"delta": 0.003}, {"delta": 0.006}, {"delta": 0.012}],
    "camera_offset": [{"o": 0.01}, {"o": -0.02}, {"o": 0.035}],
}


@dataclass
class SyntheticLog:
    log: ArmLog
    truth: ServoModel
    hidden: list


MOVE_TIMES = (0.35, 0.6, 1.0, 2.0)  # s, of the random moves; the first is the fastest


def command_path(rng, t, home, amplitude=0.4, move_times=MOVE_TIMES):
    """Min-jerk moves of all joints between random poses near ``home``.

    Moves in the fastest move time swing every joint over the whole range,
    to the opposite end (``home -+ A``), and the path opens with one such
    swing, ``home - s A`` to ``home + s A`` (random signs ``s``), the way an
    identification run on a real arm would: every log then reaches the speeds
    and accelerations of the effect library's saturations, in its training
    blocks and in its held-out blocks alike. With random targets only, a path
    may stay below them (``make_log(seed=1)``, the benchmark's first, peaked at 11.4 rad/s^2
    against a 12 rad/s^2 limit): the saturation is then absent from the log,
    not hidden in it. Dwells of 0.1-0.5 s follow every move."""
    n = home.size
    q = np.empty((t.size, n))
    sign = rng.choice([-1.0, 1.0], n)
    low, high = home - sign * amplitude, home + sign * amplitude
    segs = [(t[0], t[0] + 0.3, home, home), (t[0] + 0.3, t[0] + 0.9, home, low),
            (t[0] + 0.9, t[0] + 1.1, low, low), (t[0] + 1.1, t[0] + 1.1 + move_times[0], low, high)]
    t_cur, p_cur = segs[-1][1], high
    while t_cur < t[-1]:
        T = rng.choice(move_times)
        target = home + rng.uniform(-amplitude, amplitude, n)
        if T == move_times[0]:  # a swing to the far end of the range
            side = np.where(p_cur >= home, -1.0, 1.0)
            target = home + side * amplitude
        segs.append((t_cur, t_cur + T, p_cur, target))
        t_cur += T
        dwell = rng.uniform(0.1, 0.5)
        segs.append((t_cur, t_cur + dwell, target, target))
        t_cur += dwell
        p_cur = target
    for (a, b, p0, p1) in segs:
        m = (t >= a) & (t < b)
        s = (t[m] - a) / (b - a)
        s = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
        q[m] = p0 + (p1 - p0) * s[:, None]
    q[t >= t_cur] = p_cur
    return q


def make_log(hidden=(), seed: int = 0, duration: float = 12.0, tau: float = DEFAULT_TAU, period: float = DEFAULT_SERVO_PERIOD,
             t_proprio: float = 0.05, noise: float = 0.0003, quantum: float = 0.0001, sample: float = 0.005,
             jitter: float = 0.0008, drop_reading: float = 0.01, drop_row: float = 0.005,
             num_joints: int = 6, camera: bool = True, fps: float = 30.0, t_camera: float = 0.055,
             camera_noise: float = 0.0005, drop_frame: float = 0.02, commands=None, move_times=None,
             amplitude: float = 0.4) -> SyntheticLog:
    """A measured-looking log from a truth model with the ``hidden`` effects.

    Args:
        hidden: a sequence of (effect name, {param: value}) (same value on every joint).
        seed: seeds the path, sampling, noise and drops.
        noise: sensor noise standard deviation (rad); quantum: encoder step (rad).
        sample, jitter: host sampling period (s) and its jitter (s, uniform +-).
        drop_reading, drop_row: fractions of readings / whole rows dropped.
        camera: also camera frames at ``fps``: exposed at ``t_exp``, stamped
            ``t_exp + t_camera`` (+ the hidden ``camera_offset``), each
            joint's link position at ``t_exp`` measured with ``camera_noise``
            (rad); ``drop_frame`` of them lost.
        commands: (t, q) -- a command trajectory (s from its start, rad;
            e.g. ``excitation.read_excitation``'s) played instead of the random
            path, the latest command at each sample; ``move_times``,
            ``amplitude``: the random path's (default ``MOVE_TIMES``, 0.4 rad).
    """

    rng = np.random.default_rng(seed)
    # one generator, drawn in a fixed order (sampling jitter, path, drops and noise, camera): every seed's log depends on it
    t = _sample_times(rng, duration, sample, jitter)
    home = np.asarray(arm_model.HOME_Q, dtype=float)[:num_joints]
    if commands is None:
        cmd = command_path(rng, t, home, amplitude, move_times or MOVE_TIMES)
    else:
        tc, qc = (np.asarray(x, dtype=float) for x in commands)
        idx = np.clip(np.searchsorted(tc, t - t[0] + 1e-9, side="right") - 1, 0, tc.size - 1)
        cmd = qc[idx][:, :num_joints]
    truth = _truth_model(hidden, tau, period, t_proprio, noise, num_joints)
    K = int(math.ceil((t[-1] - t[0]) / period)) + 1
    y = np.column_stack([command_grid(t, cmd[:, j], t[0], period, K) for j in range(num_joints)])
    q0 = cmd[0].copy()
    gravity = None
    if any(n == "gravity_sag" for n, _ in hidden):
        gravity = arm_gravity(simulate_grid(ServoModel(tau, period, t_proprio), y, q0))
    data = GapData(t[0], y, q0, [t] * num_joints, [None] * num_joints, t[-1], gravity)
    pred = predict_readings(truth, data, skip=("quantisation",))
    tc, c, tr, r = _measured_readings(rng, truth, pred, t, cmd, noise, quantum, drop_reading, drop_row, num_joints)
    log = ArmLog(tc, c, tr, r, f"synthetic seed={seed} hidden={[n for n, _ in hidden]}")
    if camera:
        _add_camera_frames(rng, log, truth, data, t, duration, fps, t_camera, camera_noise, drop_frame, num_joints)
    return SyntheticLog(log, truth, [n for n, _ in hidden])


def _sample_times(rng, duration: float, sample: float, jitter: float) -> np.ndarray:
    """The host's sample stamps: period ``sample`` +- ``jitter``, from 1 s for ``duration``."""
    steps = np.full(int(duration / sample) + 1, sample) + rng.uniform(-jitter, jitter, int(duration / sample) + 1)
    t = 1.0 + np.cumsum(steps)
    return t[t < 1.0 + duration]


def _truth_model(hidden, tau: float, period: float, t_proprio: float, noise: float, num_joints: int) -> ServoModel:
    """The nominal servo with the ``hidden`` effects, the same values on every joint."""
    truth = ServoModel(tau, period, t_proprio)
    for name, values in hidden:
        truth = truth.with_effect(name, {k: np.full(num_joints, v) for k, v in values.items()})
    if "quantisation" in truth.effects:
        # the sensor noise is what jitters the position before the encoder rounds it
        truth = truth.with_effect("quantisation", {**truth.effects["quantisation"],
                                                   "dither": np.full(num_joints, noise)})
    return truth


def _measured_readings(rng, truth: ServoModel, pred: list, t: np.ndarray, cmd: np.ndarray, noise: float,
                       quantum: float, drop_reading: float, drop_row: float, num_joints: int) -> tuple:
    """Per joint (command stamps, commands, reading stamps, readings): the
    predicted readings with noise and the encoder's rounding, rows and
    readings dropped (never the first five)."""
    tc, c, tr, r = [], [], [], []
    keep_row = rng.random(t.size) >= drop_row
    keep_row[:5] = True
    for j in range(num_joints):
        x = pred[j] + rng.normal(0.0, noise, t.size)
        if "quantisation" in truth.effects:
            dq = truth.effects["quantisation"]["delta"][j]
            x = dq * np.round(x / dq)
        elif quantum > 0:
            x = quantum * np.round(x / quantum)
        keep = keep_row & (rng.random(t.size) >= drop_reading)
        keep[:5] = True
        tc.append(t[keep_row])
        c.append(cmd[keep_row, j])
        tr.append(t[keep])
        r.append(x[keep])
    return tc, c, tr, r


def _add_camera_frames(rng, log: ArmLog, truth: ServoModel, data: GapData, t: np.ndarray, duration: float,
                       fps: float, t_camera: float, camera_noise: float, drop_frame: float, num_joints: int) -> None:
    """Camera frames into ``log`` (and their stamps into ``data``)."""
    # Exposures on the camera's own clock, phase random; a frame is logged
    # only while the log runs. The hidden offset moves the stamps, not the exposures.
    o = float(truth.effects["camera_offset"]["o"][0]) if "camera_offset" in truth.effects else 0.0
    t_exp = t[0] + rng.uniform(0, 1 / fps) + np.arange(int(duration * fps)) / fps
    stamps = t_exp + t_camera + o
    keep = (stamps < t[-1]) & (rng.random(t_exp.size) >= drop_frame)
    t_exp, stamps = t_exp[keep], stamps[keep]
    # What the frames saw, in the replay's own camera model (as the
    # readings above): the link side at stamp - t_camera - o.
    data.t_camera, data.camera_delay = [stamps] * num_joints, t_camera
    pred_c = predict_camera(truth, data, link_grid(truth, data))
    log.t_camera = [stamps] * num_joints
    log.camera = [p + rng.normal(0.0, camera_noise, p.size) for p in pred_c]

"""A command trajectory that tells look-alike explanations apart.

When two sets of effects explain a log about equally well, the log lacks the
moves where they differ. ``suggest_excitation`` builds a trajectory from a
library of test segments -- a move out and back at several amplitudes and
durations, with dwells (fast swings: delays, lags, saturations; slow creeps
and small steps: friction, stiction, backlash), and sine bursts -- each
starting and ending at rest at the log's median pose. Every segment is
replayed through each candidate model (``model.simulate_grid`` and the
readings' delay, ``model.predict_readings``); the segments where the
candidates' predicted readings differ most per second are strung together
until the trajectory is ``duration`` long. Moves stay inside the log's own
range of commanded positions, and below its peak commanded speed and
acceleration, so that the trajectory asks the arm for nothing the logged
motion did not.

``write_excitation`` writes it as CSV (``time`` in s, ``commanded[j]`` in rad,
every ``sample`` s): play it on the arm, log as before, run ``rtvla gap`` on
the new log.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rtvla.analysis.gap.fit import GapData
from rtvla.analysis.gap.model import command_grid, predict_readings

AMPLITUDES = (1.0, 0.4, 0.1, 0.02, 0.006)  # fractions of the log's half range per joint
MOVE_TIMES = (0.25, 0.4, 0.7, 1.2, 2.5)  # s, one way
DWELLS = (0.1, 0.4, 1.0)  # s, at each end
SINE_FREQUENCIES = (0.5, 1.0, 2.0, 4.0)  # Hz, bursts of 2 s
MIN_JERK_PEAK_VELOCITY = 1.875  # x amplitude / move time
MIN_JERK_PEAK_ACCELERATION = 5.7735  # x amplitude / move time^2


@dataclass
class Excitation:
    t: np.ndarray  # (K,) s, from 0
    commands: np.ndarray  # (K, n) rad
    separation: float  # RMS of the largest difference between the candidates' predicted readings on it (rad)
    separation_log: float  # the same on the log's own commands (rad)
    segments: list  # (kind, amplitude fraction, time, dwell) of each segment used


def _min_jerk(s):
    return 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5


def _segment(kind: str, amp: np.ndarray, T: float, dwell: float, center: np.ndarray, dt: float) -> np.ndarray:
    """Commands (k, n) every ``dt`` of one segment, from rest at ``center`` back to rest there."""
    if kind == "sine":
        t = np.arange(0.0, 2.0, dt)
        f = 1.0 / T
        # a raised-cosine envelope starts and ends the burst smoothly
        env = np.sin(np.pi * t / 2.0) ** 2
        x = center + amp * env[:, None] * np.sin(2 * np.pi * f * t)[:, None]
        return np.vstack([x, np.repeat(center[None], int(dwell / dt), 0)])
    sign = 1.0 if kind == "out+" else -1.0
    s = _min_jerk(np.arange(0.0, T, dt) / T)[:, None]
    out = center + sign * amp * s
    back = center + sign * amp * (1 - s)
    hold = int(round(dwell / dt))
    return np.vstack([np.repeat(center[None], hold, 0), out, np.repeat((center + sign * amp)[None], hold, 0), back,
                      np.repeat(center[None], hold, 0)])


def _readings(model, cmd: np.ndarray, dt: float, period: float, q0: np.ndarray) -> list:
    """The model's predicted readings of commands ``cmd`` sent every ``dt``, read every ``dt``."""
    t = np.arange(cmd.shape[0]) * dt
    K = int(math.ceil(t[-1] / period)) + 1
    y = np.column_stack([command_grid(t, cmd[:, j], 0.0, period, K) for j in range(cmd.shape[1])])
    n = cmd.shape[1]
    data = GapData(0.0, y, q0, [t + model.t_proprio] * n, [None] * n, t[-1])
    return predict_readings(model, data, skip=("gravity_sag", "quantisation"))


def _separation(models, cmd, dt, period, q0) -> tuple[float, float]:
    """(mean square, RMS) of the largest pairwise difference between the models' predicted readings."""
    preds = [np.column_stack(_readings(m, cmd, dt, period, q0)) for m in models]
    worst = 0.0
    for a, b in itertools.combinations(preds, 2):
        worst = max(worst, float(np.mean((a - b) ** 2)))
    return worst, math.sqrt(worst)


def suggest_excitation(models, data: GapData, duration: float = 20.0, sample: float = 0.005) -> Excitation:
    """The trajectory (module docstring) that separates ``models`` (two or
    more ``ServoModel``), within the range and speeds of ``data``'s commands."""
    if len(models) < 2:
        raise ValueError("suggest_excitation: needs at least two candidate models to separate")
    if not (duration > 0 and sample > 0):
        raise ValueError(f"suggest_excitation: duration and sample must be > 0 s, got {duration!r}, {sample!r}")
    y = data.y_grid
    h = models[0].period
    center = np.median(y, axis=0)
    # out and back from the median pose, as far as the log went on the nearer side
    half = np.maximum(np.minimum(y.max(axis=0) - center, center - y.min(axis=0)), 0.0)
    vel = np.abs(np.diff(y, axis=0)) / h
    v_peak = np.max(vel, axis=0) + 1e-9
    a_peak = np.max(np.abs(np.diff(y, 2, axis=0)), axis=0) / h ** 2 + 1e-9
    # The held target steps once per command, so its raw second difference
    # overstates the arm's acceleration: a move is allowed if its smooth
    # profile stays below the logged peak speed and the acceleration
    # implied by that speed reached over the log's fastest move (about 1/4 s).
    a_peak = np.minimum(a_peak, v_peak / 0.25 * MIN_JERK_PEAK_ACCELERATION / MIN_JERK_PEAK_VELOCITY)
    q0 = center.copy()
    options = []
    for frac, T, dwell in itertools.product(AMPLITUDES, MOVE_TIMES, DWELLS):
        amp = frac * half
        if (np.any(MIN_JERK_PEAK_VELOCITY * amp / T > v_peak)
                or np.any(MIN_JERK_PEAK_ACCELERATION * amp / T ** 2 > a_peak)):
            continue
        for kind in ("out+", "out-"):
            options.append((kind, frac, T, dwell))
    for frac, f, dwell in itertools.product(AMPLITUDES, SINE_FREQUENCIES, DWELLS[:1]):
        amp = frac * half
        w = 2 * np.pi * f
        if np.any(amp * w > v_peak) or np.any(amp * w * w > a_peak):
            continue
        options.append(("sine", frac, 1.0 / f, dwell))
    scored = []
    for opt in options:
        kind, frac, T, dwell = opt
        seg = _segment(kind, frac * half, T, dwell, center, sample)
        ms, _ = _separation(models, np.vstack([np.repeat(center[None], 10, 0), seg]), sample, h, q0)
        scored.append((ms, opt, seg))  # mean square per sample: separation per second of recording
    if not scored:
        raise ValueError("suggest_excitation: the log's commands do not move (no range or speed to excite within)")
    scored.sort(key=lambda x: -x[0])
    # The best segments, each at most twice, both directions, until the duration is filled.
    pieces, used, total = [np.repeat(center[None], int(0.5 / sample), 0)], [], 0.5
    pool = [x for x in scored if x[0] >= 0.25 * scored[0][0]] or scored[:1]
    for ms, opt, seg in itertools.cycle(pool[:max(2, min(len(pool), 8))]):
        if total >= duration:
            break
        pieces.append(seg)
        used.append(opt)
        total += seg.shape[0] * sample
    cmd = np.vstack(pieces)
    t = np.arange(cmd.shape[0]) * sample
    sep = _separation(models, cmd, sample, h, q0)[1]
    # the same measure on the log's own commands (its grid, read every servo period)
    t_log = np.arange(y.shape[0]) * h
    sep_log = _separation(models, y, h, h, data.q0)[1] if t_log.size > 1 else 0.0
    return Excitation(t, cmd, sep, sep_log, used)


def write_excitation(path, exc: Excitation) -> None:
    """The trajectory as CSV: ``time`` (s), ``commanded[j]`` (rad)."""
    import pandas as pd

    path = Path(path)
    n = exc.commands.shape[1]
    df = pd.DataFrame({"time": exc.t, **{f"commanded[{j}]": exc.commands[:, j] for j in range(n)}})
    with path.open("w") as f:
        f.write("# rtvla gap --suggest-excitation: a command trajectory (s, rad) that separates the look-alike "
                "explanations; play it on the arm, log as before, run rtvla gap on the new log.\n")
        f.write(f"# predicted readings of the candidates differ by {exc.separation * 1e3:.3f} mrad RMS on it "
                f"({exc.separation_log * 1e3:.3f} mrad on the analysed log's commands).\n")
        df.to_csv(f, index=False, float_format="%.7f")


def read_excitation(path) -> tuple[np.ndarray, np.ndarray]:
    """(t, commands) of a CSV written by ``write_excitation``."""
    import pandas as pd

    df = pd.read_csv(path, comment="#")
    cols = [c for c in df.columns if c.startswith("commanded[")]
    if "time" not in df.columns or not cols:
        raise ValueError(f"{path}: an excitation CSV needs a 'time' column and 'commanded[j]' columns")
    return df["time"].to_numpy(float), df[cols].to_numpy(float)

"""t_proprio and the servo lag (tau, t_motion) from a film of the sinusoidal sway.

The rig (``rtvla.systems.rigs.sway_rig``, paper section 3.2): the arm sways as
``sin(w t)``; a screen with its own latency ``L`` shows three track bars --
the phase of the system time, the reported joint position, the commanded
target -- and a fast camera films the bars and the arm tip. Per frame, one
line of pixels per track gives the marker's position (sub-pixel); over the
recording each track is a sinusoid of time, and its phase says how late it is.

Extraction (``extract_tracks``): for each track's line, the marker is the
peak above the line's median (background); its position is the vertex of the
parabola through the logarithms of the three pixels around the peak (exact
for a Gaussian spot), so it is sub-pixel. A line whose peak is not above the
noise gives NaN (marker not found); a flat-topped peak (two or more pixels at
255) is *saturated* and also NaN: its vertex is biased.

Phases (``fit_sine``): each track, against the frames' stamps ``s = t_exp +
t_camera``, fitted with a sinusoid of the sway frequency; ``D`` is the fitted
delay relative to ``sin(w s)``. With ``t_camera`` of this camera (from the
LED strip) and ``phi0`` the time bar's phase at t = 0:

- time bar ``sin(w t_sent + phi0)``, shown at ``t_sent + L``:
  ``D_time = t_camera + L - phi0 / w``, so **L = D_time + phi0 / w - t_camera**
  (the screen latency: the track bar's latency minus the LED latency).
- command bar: the commands sent at the ticks, each shown for one period
  ``h_c`` (a staircase lags its samples by ``h_c / 2``):
  ``D_cmd = t_camera + L + h_c / 2 + d_cmd`` (``d_cmd``: the commands' own
  delay, 0 if they are ``sin(w t_k + phi0)``).
- arm tip, filmed directly: ``D_tip = t_camera + d_tip``.
- reported bar: readings stamped ``t_m`` hold ``q(t_m - t_proprio)``, shown
  from ``t_m + L`` for one reading period ``h_r``:
  ``D_rep = t_camera + L + h_r / 2 + t_proprio + d_tip``.

Hence **t_motion = d_tip - d_cmd = D_tip - D_cmd + h_c/2 + L** (the tip's
delay behind the command at the sway frequency) and **t_proprio = D_rep -
D_tip - L - h_r/2**; **tau** is the first-order lag whose phase at ``w`` is
``w t_motion`` (``lag_model``: the discrete lag at the servo period the MPC
uses, exact for a lag behind a held command).

Why sub-frame: the phase of a sinusoid fitted to N frames is as precise as
``sigma_x / (A sqrt(N / 2))`` whatever the frame period; stamp jitter and
marker noise average out the same way. The h/2 corrections are exact for
staircases sampled at instants spread over the period (a camera whose frame
rate is not locked to the servo).

Uncertainty: standard error of each combination of the fits, linearised
frame by frame (``delay_combination_se``): the tracks of one frame share its
stamp jitter, which cancels in their differences (taking the fits as
independent overstated the errors of t_motion, t_proprio and tau about 2.2x
when jitter dominates), combined with the standard error of ``t_camera``
(an independent measurement).

Held bars (``held_bars``, the rig's screen): what separates a staircase from
the smooth curve ``h/2`` late is not noise but a sawtooth of each frame's
step phase, known from the time bar's edges and the camera's clock; counted
as noise it made the errors of t_motion, t_proprio and tau ~2.4x their
scatter. It is removed before the command and reported bars are refitted
(``staircase``); the refits follow the time bar through the edges, which the
combinations' errors include (and which makes them ~20 % more precise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Optional, Union

import numpy as np

from rtvla.analysis.calibration.estimate import Estimate, SineFit, check_times, delay_combination_se, fit_sine, wrap
from rtvla.analysis.calibration.lag_model import propagate, tau_from_phase
from rtvla.analysis.calibration.staircase import EDGE_SIGMAS, exposure_clock, held_part, through_clock
from rtvla.models.servo.lag import ramp_lag
from rtvla.systems.rigs.sway_rig import TRACKS, SwayRigLayout

SATURATED = 254.5
MIN_FRAMES = 40


@dataclass(frozen=True)
class TrackLine:
    """Where a track is in the image: one line of pixels.

    Args:
        row: the image row.
        channel: colour channel (0, 1, 2), or -1 for the mean of the channels.
        col0, col1: the columns to read, half-open; col1 = 0 means to the end.
        sign: +1, or -1 if the marker moves the other way (e.g. a mirrored tip).
    """

    row: int
    channel: int = -1
    col0: int = 0
    col1: int = 0
    sign: float = 1.0


def tracks_from_layout(layout: SwayRigLayout = SwayRigLayout()) -> dict:
    """The track lines of a ``SwayRig`` image."""
    rows, ch = layout.track_rows, layout.track_channels
    return {name: TrackLine(rows[name], ch[name]) for name in TRACKS}


def marker_positions(lines: np.ndarray, what: str = "track") -> tuple[np.ndarray, np.ndarray]:
    """Sub-pixel marker position along each line (N, W); NaN where no marker.

    Returns ``(x, saturated)``: ``saturated`` flags lines whose peak clips."""
    p = np.asarray(lines, dtype=float)
    n, w = p.shape
    if w < 5:
        raise ValueError(f"{what}: the line is only {w} pixels long")
    bg = np.median(p, axis=1, keepdims=True)
    q = p - bg
    noise = 1.4826 * np.median(np.abs(q), axis=1) + 1.0
    sm = q.copy()
    sm[:, 1:-1] = 0.25 * q[:, :-2] + 0.5 * q[:, 1:-1] + 0.25 * q[:, 2:]
    i = np.clip(np.argmax(sm, axis=1), 1, w - 2)
    rows = np.arange(n)
    y0, y1, y2 = q[rows, i - 1], q[rows, i], q[rows, i + 1]
    found = y1 > 6 * noise
    lo = np.clip(i - 2, 0, w)
    sat = np.array([np.count_nonzero(p[r, lo[r]:i[r] + 3] >= SATURATED) >= 2 for r in range(n)])
    with np.errstate(divide="ignore", invalid="ignore"):
        l0, l1, l2 = np.log(np.maximum(y0, 1e-3)), np.log(np.maximum(y1, 1e-3)), np.log(np.maximum(y2, 1e-3))
        den = l0 - 2 * l1 + l2
        dx = np.where(den < 0, 0.5 * (l0 - l2) / den, 0.0)
    x = i + np.clip(dx, -1.0, 1.0)
    x = np.where(found & ~sat, x, np.nan)
    return x, sat & found


def extract_tracks(images, tracks: Optional[Mapping[str, TrackLine]] = None,
                   max_bad_fraction: float = 0.1) -> dict:
    """Marker position (px) of each track in each frame: ``{name: (N,)}``.

    ``images``: (N, H, W, C) or (N, H, W) uint8. ``tracks`` defaults to the
    ``SwayRig`` layout. A track whose line saturates in more than
    ``max_bad_fraction`` of the frames, or has no marker in more than that
    fraction, is a ValueError naming it."""
    a = np.asarray(images)
    if a.ndim == 3:
        a = a[..., None]
    if a.ndim != 4:
        raise ValueError(f"sway frames: expected images (N, H, W[, C]), got shape {a.shape}")
    tracks = tracks_from_layout() if tracks is None else tracks
    n, h, w, c = a.shape
    out = {}
    for name, tl in tracks.items():
        if not 0 <= tl.row < h:
            raise ValueError(f"sway frames: track {name!r} is on row {tl.row}, outside the {h}-row image")
        if tl.channel >= c:
            raise ValueError(f"sway frames: track {name!r} reads channel {tl.channel}, the images have {c}")
        col1 = tl.col1 if tl.col1 > 0 else w
        line = a[:, tl.row, tl.col0:col1, :].astype(float)
        line = line.mean(axis=-1) if tl.channel < 0 else line[..., tl.channel]
        x, sat = marker_positions(line, f"track {name!r}")
        if sat.mean() > max_bad_fraction:
            first = np.flatnonzero(sat)[:5].tolist()
            raise ValueError(f"sway frames: track {name!r} is saturated (its marker clips at 255) in "
                             f"{int(sat.sum())} of {n} frames (frames {first}...); reduce the exposure or the "
                             f"screen brightness")
        missing = np.isnan(x) & ~sat
        if missing.mean() > max_bad_fraction:
            first = np.flatnonzero(missing)[:5].tolist()
            raise ValueError(f"sway frames: no marker found on track {name!r} (row {tl.row}) in "
                             f"{int(missing.sum())} of {n} frames (frames {first}...)")
        out[name] = tl.sign * (x + tl.col0)
    return out


@dataclass(frozen=True)
class SwayEstimate:
    """Result of ``estimate_sway``.

    Attributes:
        screen_latency, t_proprio, t_motion, tau: ``Estimate``s (s).
            ``t_motion`` is the tip's phase delay behind the command at the
            sway frequency; ``tau`` the first-order lag with that phase.
        ramp_lag: the lag model's delay on a ramp, ``h / (1 - exp(-h/tau))`` (s).
        fits: the ``SineFit`` of each track.
        frequency: the sway frequency used (Hz).
    """

    screen_latency: Estimate
    t_proprio: Estimate
    t_motion: Estimate
    tau: Estimate
    ramp_lag: float
    frequency: float
    fits: dict = field(repr=False)


def estimate_sway(stamps, tracks: Mapping[str, np.ndarray], frequency: float, servo_period: float,
                  t_camera: Union[Estimate, float], *, time_phase: float = 0.0,
                  command_hold: Optional[float] = None, reading_hold: Optional[float] = None,
                  harmonics: int = 3, fit_frequency: bool = False, held_bars: bool = True,
                  min_frames: int = MIN_FRAMES) -> SwayEstimate:
    """Screen latency, t_proprio, t_motion and tau from the four tracks.

    Args:
        stamps: (N,) frame stamps (s, the system clock), increasing.
        tracks: marker positions (px), ``{"time", "command", "reported", "tip"}``,
            each (N,), NaN where the marker was not found (``extract_tracks``).
        frequency: the sway frequency f (Hz).
        servo_period: h (s): the command period, and the lag model's step.
        t_camera: this camera's ``t_camera`` (from the LED strip): an
            ``Estimate`` (its standard error is propagated) or seconds.
        time_phase: phi0, the time bar's phase at t = 0 (rad).
        command_hold, reading_hold: how long the screen shows each command /
            reading (s); default ``servo_period``.
        harmonics: harmonics fitted per track.
        fit_frequency: refine f on the time bar (a camera clock at another rate).
        held_bars: the command and reported bars are staircases (each value
            held from its servo tick ``k h`` plus L, as on the rig's screen):
            their deterministic staircase is modelled (``staircase``). False:
            a screen that shows them smooth, ``h / 2`` late.
        min_frames: fewest frames accepted.
    """
    stamps = check_times(stamps, "sway frames: stamp")
    missing = [k for k in TRACKS if k not in tracks]
    if missing:
        raise ValueError(f"sway: tracks {missing} are missing; need {list(TRACKS)}")
    if stamps.size < min_frames:
        raise ValueError(f"sway: too few frames: {stamps.size}, need at least {min_frames}")
    for name in TRACKS:
        if np.asarray(tracks[name]).shape != stamps.shape:
            raise ValueError(f"sway: track {name!r} has {np.asarray(tracks[name]).size} values for "
                             f"{stamps.size} stamps")
    if not (math.isfinite(servo_period) and servo_period > 0):
        raise ValueError(f"sway: servo_period must be a finite number > 0 s, got {servo_period!r}")
    cam = t_camera if isinstance(t_camera, Estimate) else Estimate("t_camera", float(t_camera), 0.0, 0)
    h_c = servo_period if command_hold is None else float(command_hold)
    h_r = servo_period if reading_hold is None else float(reading_hold)
    kw = dict(harmonics=harmonics, min_samples=min_frames)
    fits: dict[str, SineFit] = {}
    fits["time"] = fit_sine(stamps, tracks["time"], frequency, name="sway track 'time'",
                            fit_frequency=fit_frequency, **kw)
    f = fits["time"].frequency
    for name in ("command", "reported", "tip"):
        fits[name] = fit_sine(stamps, tracks[name], f, name=f"sway track {name!r}", **kw)
    w = 2 * math.pi * f
    T = 1.0 / f
    # Frames with every marker found (the held bars' refits leave out a few near their step edges).
    n = int(min(v.n for v in fits.values()))
    held = _fit_held_bars(stamps, tracks, fits, time_phase, {"command": h_c, "reported": h_r}, kw) \
        if held_bars else {}
    n_frames, unheld = stamps.size, (0.0, np.zeros(stamps.size))
    (c_cmd, e_cmd), (c_rep, e_rep) = held.get("command", unheld), held.get("reported", unheld)
    D = {k: v.delay for k, v in fits.items()}
    L = float(wrap(D["time"] + time_phase / w - cam.value, T, -T / 4))
    L_se = delay_combination_se([(1, fits["time"])], n_frames, cam.uncertainty)
    if L < -max(3 * L_se, 1e-3):
        raise ValueError(f"sway: the screen latency comes out negative ({L * 1e3:.2f} ms): the time bar is seen "
                         f"earlier than t_camera = {cam.value * 1e3:.2f} ms allows. Is t_camera that of the camera "
                         f"that filmed the sway, and time_phase the time bar's phase?")
    t_motion = float(wrap(D["tip"] - D["command"] + h_c / 2 + L, T, -T / 4))
    # A modelled held bar's delay follows the time bar's (its step edges), by c.
    tm_se = delay_combination_se([(1, fits["tip"]), (-1, fits["command"]), (1 - c_cmd, fits["time"])], n_frames,
                                 cam.uncertainty, extra=-e_cmd)
    t_p = float(wrap(D["reported"] - D["tip"] - L - h_r / 2, T, -T / 4))
    tp_se = delay_combination_se([(1, fits["reported"]), (-1, fits["tip"]), (c_rep - 1, fits["time"])], n_frames,
                                 cam.uncertainty, extra=e_rep)
    tau = tau_from_phase(w * t_motion, w, servo_period, "sway: arm tip")
    tau_se = propagate(lambda x: tau_from_phase(w * x, w, servo_period, "sway: arm tip"), t_motion, tm_se)
    res = max(v.residual for v in fits.values())
    mk = lambda name, v, s, how: Estimate(name, v, s, n, res, "px", how)  # noqa: E731
    return SwayEstimate(
        screen_latency=mk("screen_latency", L, L_se, "time bar phase minus the LED t_camera"),
        t_proprio=mk("t_proprio", t_p, tp_se, "reported bar minus tip, minus screen latency and hold/2"),
        t_motion=mk("t_motion", t_motion, tm_se, f"tip behind the command bar at {f:g} Hz (phase delay)"),
        tau=mk("tau", tau, tau_se, f"first-order lag (step {servo_period:g} s) with the tip's phase at {f:g} Hz"),
        ramp_lag=ramp_lag(tau, servo_period), frequency=f, fits=fits)


def _fit_held_bars(stamps, tracks, fits, time_phase, holds, kw) -> dict:
    """Refit the held bars with their staircase's deterministic part removed
    and the frames whose step is ambiguous left out (``staircase.held_part``;
    ``fits`` updated in place).

    Returns ``{name: (c_edge, per_frame)}``: the refitted delay's dependence
    on the time bar's delay (through the step edges) and, per frame, its
    linearised error through the camera clock (from the stamp's residual to
    the clock). Empty if the edges are too uncertain to model (then the
    staircase stays in the residuals: conservative)."""
    time = fits["time"]
    w = 2 * math.pi * time.frequency
    clock, slots = exposure_clock(stamps)
    n = stamps.size
    dof = n - 2 if slots is not None else n
    stamp_err = (stamps - clock) * math.sqrt(n / max(dof, 1))
    # The clock's own error (a line through n stamps) moves the edges too.
    clock_se = 2 * float(np.sqrt(np.mean(stamp_err ** 2))) / math.sqrt(n)
    edge, edge_se = time.delay + time_phase / w, math.hypot(time.delay_se, clock_se)
    if any(EDGE_SIGMAS * edge_se > hold / 4 for hold in holds.values()):
        return {}
    out = {}
    for name, hold in holds.items():
        idx = fits[name].sample_index
        part, amb, d_edge, d_clock = held_part(fits[name], stamps, clock, edge, edge_se, hold)
        if amb.mean() > 0.5:
            raise ValueError(f"sway: track {name!r}: {int(amb.sum())} of {amb.size} frames are exposed within "
                             f"{EDGE_SIGMAS * edge_se * 1e6:.0f} us of a step edge of the held bar, which step they "
                             f"show is ambiguous (is the camera locked to the {hold * 1e3:g} ms servo? film at a "
                             f"frame period that is not a multiple of it, or pass held_bars=False)")
        x = np.array(tracks[name], dtype=float)
        x[idx] -= part
        x[idx[amb]] = np.nan
        fit = fit_sine(stamps, x, time.frequency, name=f"sway track {name!r}", **kw)
        keep = ~amb
        # x_c = x - part: the delay moves by -influence . d part.
        c_edge = -float(fit.delay_influence @ d_edge[keep])
        u = np.zeros(n)
        u[idx[keep]] = -fit.delay_influence * d_clock[keep]
        fits[name] = fit
        out[name] = (c_edge, through_clock(u, slots) * stamp_err)
    return out

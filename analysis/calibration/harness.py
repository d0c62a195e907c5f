"""The calibration rigs in simulation: film them with ``DelayedCamera``, with noise.

``simulate_led``: ``LedStrip`` -> ``DelayedCamera``. ``simulate_sway``:
``SampledSine`` -> plant (``LagPlant`` or ``ArmPlant``) -> ``ProprioSensor``,
all three into ``SwayRig`` -> ``DelayedCamera`` (the fast camera); the
diagrams come from ``rtvla.diagrams.calibration_rigs``. Both
return what a real recording gives (uint8 frames with stamps and arrival
times; for the sway also the host's log of commands and readings) plus the
true values, so the estimators can be scored.

The camera exposes instantaneously on an exact schedule, and its content is
exact. The real-world imperfections are added here, seeded
(``Imperfections``); each models one thing:

- ``pixel_noise``: sensor read/shot noise, Gaussian, in grey levels, added to
  every pixel; then the frame is rounded and clipped to uint8 (quantisation,
  saturation at 255).
- ``stamp_jitter``: the host stamps a frame a variable time after the
  exposure: ``stamp = t_exp + t_camera + e``, ``e ~ N(0, stamp_jitter)``
  (truncated at 3 sigma), independent per frame. ``t_camera`` is the mean.
- ``exposure_jitter``: the sensor's exposure instant wanders around its
  nominal schedule while the stamp is computed from the schedule: the rig is
  rendered for ``t_exp + d``, ``d ~ N(0, exposure_jitter)`` truncated at 3
  sigma, per frame (keyed to the frame's index) -- exact for the LEDs and the
  screen, first order for the arm tip (``SwayRig``).
- ``readout_jitter``: transfer time varies: ``t_available = stamp +
  t_readout + r``, ``r ~ N(0, readout_jitter)`` truncated at 3 sigma.
- ``drop_fraction``: frames lost in transfer (irregular frame intervals);
  each frame is dropped with this probability.

The sway plant: ``LagPlant`` runs at a fine ``plant_step`` (default 0.1 ms)
behind the command held for the servo period, so that between ticks the arm
moves (almost) continuously as a real arm does; at the ticks it is exactly the
MPC's discrete lag with the same ``tau``. (``LagPlant`` at the servo period
itself would be a 4 ms staircase, whose filmed position leads its samples by
half a period: 2 ms, more than the 1 ms goal.) ``ProprioSensor`` at that
step realises ``t_proprio`` to within one step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from pydrake.systems.analysis import Simulator

from rtvla.analysis.calibration.readers import FrameSet, JointLog
from rtvla.models.servo.lag import DEFAULT_SERVO_PERIOD, DEFAULT_TAU, lag_phase
from rtvla.diagrams.calibration_rigs import build_led_rig, build_sway_rig
from rtvla.systems.rigs.led_strip import LedStripLayout
from rtvla.systems.rigs.sway_rig import SwayRigLayout


@dataclass(frozen=True)
class Imperfections:
    """Seeded imperfections added to a simulated recording (module docstring).

    Args:
        pixel_noise: grey levels (std) on every pixel.
        stamp_jitter, exposure_jitter, readout_jitter: s (std, truncated at 3 sigma).
        drop_fraction: probability that a frame is lost.
    """

    pixel_noise: float = 2.0
    stamp_jitter: float = 0.0003
    exposure_jitter: float = 0.0003
    readout_jitter: float = 0.0005
    drop_fraction: float = 0.02


NONE = Imperfections(0.0, 0.0, 0.0, 0.0, 0.0)


def _normal(rng, sigma, n):
    if sigma <= 0:
        return np.zeros(n)
    return np.clip(rng.normal(0.0, sigma, n), -3 * sigma, 3 * sigma)


def _capture(diagram, camera, n_frames, fps, phase):
    """Step to just after each exposure and collect ``last_capture`` rows."""
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    cam_ctx = camera.GetMyContextFromRoot(ctx)
    sim.Initialize()
    rows = []
    port = camera.GetOutputPort("last_capture")
    for k in range(n_frames):
        sim.AdvanceTo(phase + (k + 0.5) / fps)
        row = port.Eval(cam_ctx)
        if int(row[0]) != k:
            raise RuntimeError(f"harness: expected exposure {k}, the camera's last capture is {int(row[0])}")
        rows.append((row[:4].copy(), np.asarray(row[4:], dtype=np.float32)))
    return rows


def _finish(rows, shape, imp: Imperfections, rng, start_time=0.0):
    meta = np.array([r[0] for r in rows])
    content = np.stack([r[1] for r in rows]).reshape((len(rows),) + tuple(shape))
    n = len(rows)
    if imp.pixel_noise > 0:
        content = content + rng.normal(0.0, imp.pixel_noise, content.shape).astype(np.float32)
    images = np.clip(np.round(content), 0, 255).astype(np.uint8)
    t_exp = meta[:, 1]
    stamps = meta[:, 2] + _normal(rng, imp.stamp_jitter, n)
    avail = stamps + (meta[:, 3] - meta[:, 2]) + _normal(rng, imp.readout_jitter, n)
    keep = (rng.random(n) >= imp.drop_fraction) & (t_exp >= start_time)
    # Jittered stamps of neighbouring frames cannot cross: 3 sigma << frame period.
    return FrameSet(images[keep], stamps[keep], avail[keep], meta[keep, 0].astype(int)), t_exp[keep]


@dataclass(frozen=True)
class LedRecording:
    frames: FrameSet
    layout: LedStripLayout
    t_exposure: np.ndarray  # true nominal exposure times of the kept frames
    truth: dict


def simulate_led(t_camera: float, t_readout: float, *, fps: float = 30.0, phase: float = 0.0,
                 duration: float = 10.0, layout: LedStripLayout = LedStripLayout(),
                 imperfections: Imperfections = Imperfections(), seed: int = 0) -> LedRecording:
    """Film the LED strip with a ``DelayedCamera(fps, t_camera, t_readout, phase)``."""
    rng = np.random.default_rng(seed)
    n_frames = int(math.floor(duration * fps))
    offsets = _normal(rng, imperfections.exposure_jitter, n_frames + 2)

    def time_offset(t):
        k = int(round((t - phase) * fps))
        return float(offsets[k]) if 0 <= k < offsets.size else 0.0

    diagram, cam = build_led_rig(layout, fps, t_camera, t_readout, phase, time_offset)
    rows = _capture(diagram, cam, n_frames, fps, phase)
    frames, t_exp = _finish(rows, layout.shape, imperfections, rng)
    return LedRecording(frames, layout, t_exp, {"t_camera": t_camera, "t_readout": t_readout})


@dataclass(frozen=True)
class SwayConfig:
    """A simulated sway recording.

    Args:
        plant: ``lag`` (``LagPlant`` at ``plant_step``) or ``arm`` (``ArmPlant``).
        tau: the servo's lag time constant (s).
        t_proprio: the joint reading's delay (s).
        t_camera: the fast camera's exposure-to-stamp delay (s).
        t_readout: the fast camera's stamp-to-arrival delay (s).
        display_latency: the screen's latency (s).
        frequency: sway frequency (Hz); amplitude (rad); joint: the swaying
            joint (``arm``: 0..5; ``lag``: a single joint).
        servo_period: h (s). plant_step: the plant's step (s); 0 = default
            (``lag``: 0.1 ms, ``arm``: 1 ms).
        fps, camera_phase: the fast camera's rate and first exposure (s). The
            default 120000/1001 (119.88) fps, as phones film "120 fps": a
            camera whose clock is not locked to the servo's. At exactly 120
            fps every exposure falls on one of only 12 phases of the 4 ms servo
            grid, and the screen's held bars alias by up to 1/6 ms.
        duration: filmed time (s) after ``settle`` (s) of sway that is not used;
            ``settle`` None = ``max(1 s, 8 tau)``, for the lag's start-up transient
            (``exp(-t / tau)``) to die out: it would bias the phases.
        time_phase: the time bar's and the command's phase at t = 0 (rad).
    """

    plant: str = "lag"
    tau: float = DEFAULT_TAU
    t_proprio: float = 0.05
    t_camera: float = 0.02
    t_readout: float = 0.01
    display_latency: float = 0.03
    frequency: float = 0.5
    amplitude: float = 0.3
    joint: int = 0
    servo_period: float = DEFAULT_SERVO_PERIOD
    plant_step: float = 0.0
    fps: float = 120000.0 / 1001.0
    camera_phase: float = 0.0
    duration: float = 8.0
    settle: Optional[float] = None
    time_phase: float = 0.0
    layout: SwayRigLayout = field(default_factory=SwayRigLayout)


@dataclass(frozen=True)
class SwayRecording:
    frames: FrameSet
    log: JointLog
    config: SwayConfig
    truth: dict


def simulate_sway(cfg: SwayConfig = SwayConfig(), imperfections: Imperfections = Imperfections(),
                  seed: int = 0) -> SwayRecording:
    """Film the sway rig (module docstring); frames before ``settle`` are dropped."""
    rng = np.random.default_rng(seed)
    settle = max(1.0, 8.0 * cfg.tau) if cfg.settle is None else float(cfg.settle)
    n_frames = int(math.floor((settle + cfg.duration) * cfg.fps))
    offsets = _normal(rng, imperfections.exposure_jitter, n_frames + 2)
    time_offset = None
    if imperfections.exposure_jitter > 0:
        if imperfections.exposure_jitter * 3 >= cfg.display_latency:
            raise ValueError("simulate_sway: exposure_jitter must be well below the display latency")

        def time_offset(t):
            k = int(round((t - cfg.camera_phase) * cfg.fps))
            return float(offsets[k]) if 0 <= k < offsets.size else 0.0

    sway = build_sway_rig(cfg.plant, cfg.tau, cfg.servo_period, cfg.plant_step, cfg.t_proprio, cfg.joint,
                          cfg.amplitude, cfg.frequency, cfg.time_phase, cfg.display_latency, cfg.layout, cfg.fps,
                          cfg.t_camera, cfg.t_readout, cfg.camera_phase, time_offset)
    j, step, cam, h = (cfg.joint if cfg.plant == "arm" else 0), sway.plant_step, sway.camera, cfg.servo_period
    # The arm starts at rest at the sway's centre (the sensor too).
    sim = Simulator(sway.diagram)
    ctx = sim.get_mutable_context()
    sway.set_initial_state(ctx)
    cam_ctx = cam.GetMyContextFromRoot(ctx)
    sim.Initialize()
    port = cam.GetOutputPort("last_capture")
    rows = []
    for k in range(n_frames):
        sim.AdvanceTo(cfg.camera_phase + (k + 0.5) / cfg.fps)
        row = port.Eval(cam_ctx)
        rows.append((row[:4].copy(), np.asarray(row[4:], dtype=np.float32)))
    frames, _ = _finish(rows, sway.rig.shape, imperfections, rng, start_time=settle)
    lc, lr = sway.log_command.FindLog(ctx), sway.log_reading.FindLog(ctx)
    tc, yc = lc.sample_times(), lc.data()[j]
    rep = lr.data()
    keep_c = tc >= settle
    # Each logged row holds the newest reading; keep each stamp once.
    stamps, first = np.unique(rep[0], return_index=True)
    keep_r = stamps >= settle
    log = JointLog(tc[keep_c], yc[keep_c], stamps[keep_r], rep[1 + j, first][keep_r], "simulate_sway")
    w = 2 * math.pi * cfg.frequency
    d_real = math.floor(cfg.t_proprio / step + 1e-9) * step
    truth = {"t_camera": cfg.t_camera, "t_readout": cfg.t_readout, "screen_latency": cfg.display_latency,
             "t_proprio": cfg.t_proprio, "t_proprio_realised": d_real, "tau": cfg.tau,
             "t_motion": lag_phase(cfg.tau, w, h) / w if cfg.plant == "lag" else float("nan"),
             "plant_step": step}
    return SwayRecording(frames, log, cfg, truth)



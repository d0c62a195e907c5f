"""``rtvla calibrate``: the estimators on recordings, writing a delays YAML.

- ``rtvla calibrate led FRAMES_DIR [--layout F] [--out delays.yaml]``:
  ``t_camera`` from a folder of LED-strip frames (``readers.read_frames``),
  and ``t_readout`` if ``frames.csv`` has a ``t_available`` column.
- ``rtvla calibrate sway SOURCE ...``: SOURCE is either
  a *folder* of frames of the sway rig -- the paper's method: needs this
  camera's ``t_camera`` (``--t-camera`` or ``--led-frames DIR`` filmed by the
  same camera); gives ``t_proprio``, ``tau`` (and the screen latency,
  ``t_motion`` as comments) -- or a *joint log* (CSV / parquet, with
  ``--columns`` and ``--units``): gives ``tau`` and ``t_proprio`` split by the
  first-order lag's gain, or with ``--t-proprio`` given, ``tau`` from the phase.

The output (``delays_yaml``) is accepted by ``rtvla simulate --set "$(cat
delays.yaml)"``; ``--merge`` updates an existing file instead of replacing it.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from rtvla.analysis.calibration.delays_yaml import write_delays_yaml
from rtvla.analysis.calibration.estimate import Estimate
from rtvla.analysis.calibration.lag_log import estimate_lag_from_log
from rtvla.analysis.calibration.led import estimate_t_camera
from rtvla.analysis.calibration.readers import (INDEX_FILE, LAYOUT_FILE, LedLayoutFile, SwayLayoutFile, check_file,
                                                led_layout_from_file, load_layout, read_frames, read_joint_log,
                                                sway_tracks_from_file)
from rtvla.analysis.calibration.readout import estimate_t_readout
from rtvla.analysis.calibration.sway import estimate_sway, extract_tracks
from rtvla.models.servo.lag import DEFAULT_SERVO_PERIOD
from rtvla.systems.rigs.led_strip import LedStripLayout


def _led_layout(folder: Path, layout_arg):
    path = Path(layout_arg) if layout_arg else folder / LAYOUT_FILE
    if layout_arg:
        check_file(path, "layout file")
    if not path.is_file():
        return LedStripLayout(), None
    f = load_layout(path)
    if not isinstance(f, LedLayoutFile):
        raise ValueError(f"{path}: is a {f.kind!r} layout, expected an 'led' layout")
    return led_layout_from_file(f)


# What a camera's timing plausibly is (s): outside, ``timing_warnings`` warns.
FRAME_INTERVAL_RANGE = (1e-3, 1.0)  # 1000 fps .. 1 fps
DELAY_RANGE = (0.0, 1.0)  # a camera delay or readout time


def timing_warnings(stamps, estimates, what: str, stamp_unit: str) -> list:
    """Warnings (text) for a film whose frame stamps are not plausibly a
    camera's (median interval outside ``FRAME_INTERVAL_RANGE``: most often
    stamps in another unit than ``--stamp-unit``) and for delays estimated
    outside ``DELAY_RANGE``. Warnings, not errors: a rig may be unusual, and
    the numbers are still printed and written, with the warning beside them."""
    out = []
    d = np.diff(np.asarray(stamps, dtype=float))
    if d.size:
        dt = float(np.median(d))
        lo, hi = FRAME_INTERVAL_RANGE
        if not lo <= dt <= hi:
            out.append(f"{what}: the frame stamps are {dt:.3g} s apart ({1 / dt:.3g} frames/s), not a camera's "
                       f"{lo:g}..{hi:g} s; is --stamp-unit right (read as {stamp_unit!r})?")
    lo, hi = DELAY_RANGE
    for e in estimates:
        if e is not None and not lo <= e.value <= hi:
            out.append(f"{what}: {e.name} = {e.value:.6g} s is outside a camera's plausible {lo:g}..{hi:g} s; check "
                       f"the stamps' unit and clock (--stamp-unit {stamp_unit!r}) and the layout")
    return out


def _warn(warnings) -> None:
    for w in warnings:
        print(f"rtvla calibrate: warning: {w}", file=sys.stderr)


def _led_estimates(folder, layout_arg, stamp_unit):
    """``(t_camera, t_readout or None, warnings)`` of the LED strip film in ``folder``."""

    folder = Path(folder)
    frames = read_frames(folder, stamp_unit)
    layout, boxes = _led_layout(folder, layout_arg)
    cam = estimate_t_camera(frames.images, frames.stamps, layout, boxes)
    ro = estimate_t_readout(frames.stamps, frames.t_available) if frames.t_available is not None else None
    return cam, ro, timing_warnings(frames.stamps, (cam, ro), f"LED film {str(folder)!r}", stamp_unit)


def _print(e: Estimate, note: str = "") -> None:
    print(f"  {e.name:<16} {e.value * 1e3:10.3f} ms  +- {e.uncertainty * 1e3:.3f} ms (standard error, n = {e.n})"
          + (f"  {note}" if note else ""))


def run_led(args) -> int:
    cam, ro, warnings = _led_estimates(args.frames, args.layout, args.stamp_unit)
    print(f"LED strip film {args.frames}:")
    found = [cam] + ([ro] if ro is not None else [])
    for e in found:
        _print(e)
    if ro is None:
        print("  (no t_available column in frames.csv: t_readout not estimated)")
    _warn(warnings)
    if args.out:
        write_delays_yaml(args.out, found, "led", warnings=warnings, merge=args.merge)
        print(f"wrote {args.out}")
    return 0


def _sway_layout(folder: Path, layout_arg):
    path = Path(layout_arg) if layout_arg else folder / LAYOUT_FILE
    if layout_arg:
        check_file(path, "layout file")
    if not path.is_file():
        return None, None
    f = load_layout(path)
    if not isinstance(f, SwayLayoutFile):
        raise ValueError(f"{path}: is a {f.kind!r} layout, expected a 'sway' layout")
    return f, sway_tracks_from_file(f)


# The numeric options of ``calibrate sway``: flag -> (attribute, lower bound, bound included, what it is).
SWAY_OPTIONS = {
    "--frequency": ("frequency", 0.0, False, "the sway's frequency, Hz"),
    "--servo-period": ("servo_period", 0.0, False, "a period, s"),
    "--t-camera": ("t_camera", 0.0, True, "a delay, s"),
    "--t-camera-se": ("t_camera_se", 0.0, True, "a standard error, s"),
    "--time-phase": ("time_phase", -math.inf, False, "a phase, rad"),
    "--t-proprio": ("t_proprio", 0.0, True, "a delay, s"),
    "--t-proprio-se": ("t_proprio_se", 0.0, True, "a standard error, s"),
}


def check_number(value, flag: str, lower: float, inclusive: bool, what: str) -> None:
    """A ``ValueError`` unless ``value`` is a finite number > ``lower`` (>= if ``inclusive``)."""
    ok = math.isfinite(value) and (value >= lower if inclusive else value > lower)
    if not ok:
        bound = "finite" if lower == -math.inf else f"{'>=' if inclusive else '>'} {lower:g}"
        raise ValueError(f"{flag} must be {bound} ({what}), got {value!r}")


def check_sway_options(args) -> None:
    """Each numeric option given (``SWAY_OPTIONS``) in its range."""
    for flag, (attr, lower, inclusive, what) in SWAY_OPTIONS.items():
        value = getattr(args, attr, None)
        if value is not None:
            check_number(value, flag, lower, inclusive, what)


def run_sway(args) -> int:
    check_sway_options(args)
    source = Path(args.source)
    if not source.exists():
        raise ValueError(f"sway: {str(source)!r} does not exist (a folder of frames, or a joint log file)")
    extras, notes, warnings = [], [], []
    if source.is_dir():
        if not (source / INDEX_FILE).is_file():
            raise ValueError(f"sway: {str(source)!r} is a folder, so it is read as a film of the sway, but it has no "
                             f"{INDEX_FILE}; a joint log is given as its file")

        lf, tracks = _sway_layout(source, args.layout)
        freq = args.frequency if args.frequency is not None else (lf.frequency if lf else None)
        period = args.servo_period if args.servo_period is not None else (lf.servo_period if lf else DEFAULT_SERVO_PERIOD)
        phase = args.time_phase if args.time_phase is not None else (lf.time_phase if lf else 0.0)
        if freq is None:
            raise ValueError("sway: give --frequency (Hz), or a layout.yaml with 'frequency'")
        if lf is not None:  # the layout's values (the options are checked above)
            for key, value, positive in (("frequency", freq, True), ("servo_period", period, True),
                                         ("time_phase", phase, False)):
                if not (math.isfinite(value) and (value > 0 or not positive)):
                    raise ValueError(f"layout file {str(args.layout or source / 'layout.yaml')!r}: {key} must be "
                                     f"{'> 0' if positive else 'finite'}, got {value!r} (or give "
                                     f"--{key.replace('_', '-')})")
        if args.t_camera is not None:
            cam = Estimate("t_camera", args.t_camera, args.t_camera_se or 0.0, 0, method="given")
        elif args.led_frames:
            cam, _, led_warnings = _led_estimates(args.led_frames, None, args.stamp_unit)
            warnings += led_warnings
        else:
            raise ValueError("sway: the film needs the t_camera of the camera that filmed it: give --t-camera "
                             "SECONDS or --led-frames DIR (LED strip filmed by the same camera)")
        frames = read_frames(source, args.stamp_unit)
        warnings += timing_warnings(frames.stamps, (), f"sway film {str(source)!r}", args.stamp_unit)
        est = estimate_sway(frames.stamps, extract_tracks(frames.images, tracks), freq, period, cam,
                            time_phase=phase, fit_frequency=args.fit_frequency)
        print(f"sway film {source} ({len(frames)} frames, {est.frequency:g} Hz; this camera's t_camera "
              f"{cam.value * 1e3:.3f} ms):")
        for e in (est.screen_latency, est.t_motion, est.t_proprio, est.tau):
            _print(e)
        print(f"  ramp lag of the fitted lag model: {est.ramp_lag * 1e3:.3f} ms")
        found = [est.t_proprio, est.tau]
        extras = [est.screen_latency, est.t_motion, Estimate("sway_camera_t_camera", cam.value, cam.uncertainty,
                                                             cam.n)]
        source_name = "sway film"
    else:
        if not args.columns:
            raise ValueError("sway: a joint log needs --columns time=...,commanded=...,reported=...")
        if args.frequency is None:
            raise ValueError("sway: give --frequency, the sway's frequency (Hz)")
        header = {"auto": "auto", "yes": True, "no": False}[args.header]
        log = read_joint_log(source, args.columns, args.units, header)
        tp = None if args.t_proprio is None else Estimate("t_proprio", args.t_proprio, args.t_proprio_se or 0.0, 0)
        est = estimate_lag_from_log(log, args.frequency, DEFAULT_SERVO_PERIOD if args.servo_period is None else args.servo_period,
                                    tp)
        print(f"sway log {source} ({log.t_commanded.size} commands, {log.t_reported.size} readings, "
              f"{args.frequency:g} Hz; split: {est.split}):")
        for e in (est.total, est.t_motion, est.t_proprio, est.tau):
            _print(e)
        print(f"  gain reported/commanded {est.gain:.5f} +- {est.gain_se:.5f}; ramp lag {est.ramp_lag * 1e3:.3f} ms")
        found = [est.tau] if tp is not None else [est.t_proprio, est.tau]
        extras = [est.total, est.t_motion]
        if tp is None:
            notes = ["t_proprio and tau split by the gain of a first-order lag (no camera)"]
        source_name = "sway log"
    _warn(warnings)
    if args.out:
        write_delays_yaml(args.out, found, source_name, extras, notes, warnings=warnings, merge=args.merge)
        print(f"wrote {args.out}")
    return 0


def run(args) -> int:
    try:
        return {"led": run_led, "sway": run_sway}[args.what](args)
    except ValueError as e:
        print(f"rtvla: error: {e}", file=sys.stderr)
        return 2

"""Benchmark: every delay recovered from simulated calibration rigs, over random true delays.

For each of ``--sets`` random sets of true delays (seeded; all continuous, so
never multiples of a frame period), with noise (``Imperfections()``: pixel
noise 2 grey levels, stamp jitter 0.3 ms, exposure jitter 0.3 ms, readout
jitter 0.5 ms, 2 % dropped frames):

1. the robot's camera (30 fps, ``t_camera`` 20-90 ms, ``t_readout`` 10-60 ms)
   films the LED strip for 10 s: ``t_readout`` (stamps vs arrivals) and
   ``t_camera`` (LEDs vs stamps);
2. the fast camera (119.88 fps, its own ``t_camera`` 10-60 ms) films the LED
   strip for 3 s: its ``t_camera``, needed to remove the screen latency;
3. it films the sway rig for 8 s (after max(1 s, 8 tau) of settling): LagPlant (``tau``
   80-250 ms) at a 0.1 ms step behind a 4 ms servo hold, ``t_proprio``
   5-80 ms, screen latency 15-80 ms, 0.5 Hz, 0.3 rad: screen latency,
   ``t_proprio``, ``t_motion`` and ``tau`` from the pixels;
4. the host's log of the same sway (commands and readings): ``tau`` and
   ``t_proprio`` split by the gain (no camera), for comparison.

Then one set on ``ArmPlant`` (tau = 0.15 s; its true ramp lag is 0.152 s), at
0.5 Hz and 0.25 Hz, to show how the sway's tau relates to the ramp lag.

Prints the table of true vs estimated delays and errors (ms), then one line of
JSON with the headline figures:

- ``max_abs_error_ms``: per delay (``t_readout``, ``t_camera``,
  ``sway_camera_t_camera``, ``screen_latency``, ``t_proprio``, ``t_motion``,
  ``tau``; and ``log_t_proprio``, ``log_tau`` for the camera-less log
  estimator), the largest |estimate - truth| over the sets, in ms.
  ``t_proprio`` is scored against the configured value (the sensor realises it
  to within its 0.1 ms step); ``t_motion`` against the lag model's phase
  delay at the sway frequency.
- ``max_abs_z``: the largest |error| / standard error over all delays and sets
  (how honest the uncertainties are; ~3 or below expected).
- ``goal_ms``: 1.0; ``within_goal``: every camera-based error below it.
- ``n_sets``; ``seed``.
- ``arm``: ``tau_ms`` at 0.5 and 0.25 Hz, ``ramp_lag_ms`` of the fitted lag
  model, ``t_proprio_error_ms``; the ArmPlant's true ramp lag 152 ms.
- ``wall_s``: wall time of the benchmark.

Usage: ``python -m rtvla.analysis.bench_calibration [--sets 20] [--seed 0] [--jobs 2] [--no-arm]``
"""

from __future__ import annotations

import argparse
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from rtvla.analysis.calibration.harness import Imperfections, SwayConfig, simulate_led, simulate_sway
from rtvla.analysis.calibration.lag_log import estimate_lag_from_log
from rtvla.analysis.calibration.led import estimate_t_camera
from rtvla.analysis.calibration.readout import estimate_t_readout
from rtvla.analysis.calibration.sway import estimate_sway, extract_tracks
from rtvla.models.servo.lag import DEFAULT_TAU, lag_phase

KEYS = ("t_readout", "t_camera", "sway_camera_t_camera", "screen_latency", "t_proprio", "t_motion", "tau",
        "log_t_proprio", "log_tau")
CAMERA_KEYS = KEYS[:7]
FAST_FPS = 120000.0 / 1001.0


def draw(seed: int) -> dict:
    rng = np.random.default_rng([seed, 6])
    u = rng.uniform
    return {"t_camera": u(0.020, 0.090), "t_readout": u(0.010, 0.060), "sway_camera_t_camera": u(0.010, 0.060),
            "screen_latency": u(0.015, 0.080), "t_proprio": u(0.005, 0.080), "tau": u(0.080, 0.250),
            "camera_phase": u(0, 1 / 30), "fast_phase": u(0, 1 / FAST_FPS)}


def run_set(seed: int) -> dict:
    d = draw(seed)
    imp = Imperfections()
    main = simulate_led(d["t_camera"], d["t_readout"], fps=30.0, phase=d["camera_phase"], duration=10.0,
                        imperfections=imp, seed=seed * 10 + 1)
    est = {"t_readout": estimate_t_readout(main.frames.stamps, main.frames.t_available),
           "t_camera": estimate_t_camera(main.frames.images, main.frames.stamps, main.layout)}
    fast = simulate_led(d["sway_camera_t_camera"], 0.005, fps=FAST_FPS, phase=d["fast_phase"], duration=3.0,
                        imperfections=imp, seed=seed * 10 + 2)
    cam = estimate_t_camera(fast.frames.images, fast.frames.stamps, fast.layout)
    est["sway_camera_t_camera"] = cam
    cfg = SwayConfig(plant="lag", tau=d["tau"], t_proprio=d["t_proprio"], t_camera=d["sway_camera_t_camera"],
                     t_readout=0.005, display_latency=d["screen_latency"], fps=FAST_FPS,
                     camera_phase=d["fast_phase"], duration=8.0)
    rec = simulate_sway(cfg, imp, seed=seed * 10 + 3)
    s = estimate_sway(rec.frames.stamps, extract_tracks(rec.frames.images), cfg.frequency, cfg.servo_period, cam)
    est.update(screen_latency=s.screen_latency, t_proprio=s.t_proprio, t_motion=s.t_motion, tau=s.tau)
    lg = estimate_lag_from_log(rec.log, cfg.frequency, cfg.servo_period)
    est.update(log_t_proprio=lg.t_proprio, log_tau=lg.tau)
    w = 2 * math.pi * cfg.frequency
    truth = dict(d, t_motion=lag_phase(d["tau"], w, cfg.servo_period) / w, log_t_proprio=d["t_proprio"],
                 log_tau=d["tau"])
    return {"seed": seed, "truth": {k: truth[k] for k in KEYS},
            "estimate": {k: est[k].value for k in KEYS}, "se": {k: est[k].uncertainty for k in KEYS},
            "frames": {"main": len(main.frames), "fast_led": len(fast.frames), "sway": len(rec.frames)}}


def run_arm(seed: int = 1000) -> dict:
    d = draw(seed)
    imp = Imperfections()
    fast = simulate_led(d["sway_camera_t_camera"], 0.005, fps=FAST_FPS, phase=d["fast_phase"], duration=3.0,
                        imperfections=imp, seed=seed + 2)
    cam = estimate_t_camera(fast.frames.images, fast.frames.stamps, fast.layout)
    out = {"t_proprio_ms": d["t_proprio"] * 1e3}
    for f, dur in ((0.5, 8.0), (0.25, 8.0)):
        cfg = SwayConfig(plant="arm", tau=DEFAULT_TAU, t_proprio=d["t_proprio"], t_camera=d["sway_camera_t_camera"],
                         t_readout=0.005, display_latency=d["screen_latency"], fps=FAST_FPS, frequency=f,
                         camera_phase=d["fast_phase"], duration=dur, joint=0, amplitude=0.3)
        rec = simulate_sway(cfg, imp, seed=seed + 3)
        s = estimate_sway(rec.frames.stamps, extract_tracks(rec.frames.images), f, cfg.servo_period, cam)
        out[f"{f:g}Hz"] = {"tau_ms": s.tau.value * 1e3, "tau_se_ms": s.tau.uncertainty * 1e3,
                           "t_motion_ms": s.t_motion.value * 1e3, "ramp_lag_ms": s.ramp_lag * 1e3,
                           "t_proprio_error_ms": (s.t_proprio.value - d["t_proprio"]) * 1e3,
                           "t_proprio_realised_error_ms": (s.t_proprio.value - rec.truth["t_proprio_realised"]) * 1e3,
                           "screen_latency_error_ms": (s.screen_latency.value - d["screen_latency"]) * 1e3}
    return out


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sets", type=int, default=20, help="random sets of true delays (default 20)")
    p.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--no-arm", action="store_true", help="skip the ArmPlant set")
    a = p.parse_args(argv)
    t0 = time.time()
    seeds = list(range(a.seed, a.seed + a.sets))
    with ProcessPoolExecutor(max_workers=max(1, a.jobs)) as ex:
        results = list(ex.map(run_set, seeds))
        arm = ex.submit(run_arm).result() if not a.no_arm else None
    short = {"t_readout": "t_ro", "t_camera": "t_cam", "sway_camera_t_camera": "t_cam_s",
             "screen_latency": "L_scr", "t_proprio": "t_prop", "t_motion": "t_mot", "tau": "tau",
             "log_t_proprio": "log_tp", "log_tau": "log_tau"}
    print("True vs estimated delays (ms); err = estimate - truth (ms); camera-based rows first, then the "
          "camera-less log estimator (log_*)")
    head = f"{'seed':>4}  " + "  ".join(f"{short[k]:>21}" for k in KEYS)
    print(head)
    print(f"{'':>4}  " + "  ".join(f"{'true   est    err':>21}" for _ in KEYS))
    errs = {k: [] for k in KEYS}
    zs = []
    for r in results:
        cells = []
        for k in KEYS:
            t, e, se = r["truth"][k] * 1e3, r["estimate"][k] * 1e3, r["se"][k] * 1e3
            errs[k].append(e - t)
            if k in CAMERA_KEYS and se > 0:
                zs.append(abs(e - t) / se)
            cells.append(f"{t:6.1f} {e:7.2f} {e - t:+6.3f}")
        print(f"{r['seed']:>4}  " + "  ".join(f"{c:>21}" for c in cells))
    print()
    print(f"{'delay':<22} {'max |err| ms':>12} {'RMS err ms':>11} {'mean err ms':>12} {'median SE ms':>13}")
    summary = {}
    for k in KEYS:
        e = np.array(errs[k])
        se = np.median([r["se"][k] for r in results]) * 1e3
        summary[k] = float(np.max(np.abs(e)))
        print(f"{k:<22} {summary[k]:>12.3f} {math.sqrt(np.mean(e ** 2)):>11.3f} {np.mean(e):>+12.3f} {se:>13.3f}")
    within = all(summary[k] < 1.0 for k in CAMERA_KEYS)
    print(f"goal: every delay within 1 ms over {len(results)} sets: {'met' if within else 'NOT met'} "
          f"(largest |err|/SE {max(zs):.2f})")
    out = {"max_abs_error_ms": {k: round(v, 4) for k, v in summary.items()}, "max_abs_z": round(float(max(zs)), 2),
           "goal_ms": 1.0, "within_goal": bool(within), "n_sets": len(results), "seed": a.seed}
    if arm is not None:
        print()
        print(f"ArmPlant (tau = 150 ms, true ramp lag 152 ms), t_proprio {arm['t_proprio_ms']:.2f} ms:")
        for f in ("0.5Hz", "0.25Hz"):
            r = arm[f]
            print(f"  {f:>6}: tau {r['tau_ms']:.2f} +- {r['tau_se_ms']:.2f} ms, t_motion (phase delay) "
                  f"{r['t_motion_ms']:.2f} ms, ramp lag of the fitted lag {r['ramp_lag_ms']:.2f} ms; t_proprio err "
                  f"{r['t_proprio_error_ms']:+.3f} ms ({r['t_proprio_realised_error_ms']:+.3f} vs the 1 ms-step "
                  f"realised), screen latency err {r['screen_latency_error_ms']:+.3f} ms")
        out["arm"] = {f: {k: round(v, 3) for k, v in arm[f].items()} for f in ("0.5Hz", "0.25Hz")}
    out["wall_s"] = round(time.time() - t0, 1)
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()

"""The sway estimator's standard errors against Monte-Carlo scatter.

``python -m rtvla.analysis.calibration.se_check [--sets N]`` films the four
sway tracks ``N`` times (``synthetic_sway``: seeded; the camera's start phase,
each frame's stamp jitter -- shared by the tracks of a frame -- and the marker
noise drawn per film), estimates each film once (``estimate_sway``), and
prints, per quantity, the bias and standard deviation of the estimates, the
mean reported standard error and its ratio to the standard deviation, for
three cases (``CASES``): a screen whose held bars are smooth (shown h/2 late:
what the estimator's hold correction assumes on average), the rig's staircase
estimated as if it were smooth (``held_bars=False``), and the staircase
modelled (``held_bars=True``, the default); then one JSON line. The ratio's
own relative standard error is ``1 / sqrt(2 (N - 1))``.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from rtvla.analysis.calibration.estimate import Estimate
from rtvla.analysis.calibration.sway import estimate_sway
from rtvla.models.servo.lag import lag_phase

H, F = 0.004, 0.5
QUANTITIES = ("screen_latency", "t_proprio", "t_motion", "tau")
# The true values of the synthetic rig (s).
TRUTH = dict(t_camera=0.0211, screen_latency=0.0373, t_proprio=0.0437, tau=0.1433)
TRUTH["t_motion"] = lag_phase(TRUTH["tau"], 2 * math.pi * F, H) / (2 * math.pi * F)
# (name, staircase screen, held bars modelled by the estimator)
CASES = (("smooth", False, False), ("stair-raw", True, False), ("staircase", True, True))


def synthetic_sway(seed: int, staircase: bool, n: int = 900, fps: float = 119.88, stamp_jitter: float = 3e-4,
                   marker_noise: float = 0.05):
    """``(stamps, tracks)``: the four tracks (px) of a film of ``n`` frames
    built from the sway's formulas (``rtvla.analysis.calibration.sway``).
    ``staircase``: the command and reported bars are held for h, as on the
    rig's screen; else shown smooth, h/2 late."""
    rng = np.random.default_rng(seed)
    w = 2 * math.pi * F
    t_exp = rng.uniform(0.0, 1.0) + np.arange(n) / fps
    stamps = t_exp + TRUTH["t_camera"] + rng.normal(0.0, stamp_jitter, n)
    d_tip = lag_phase(TRUTH["tau"], w, H) / w
    ts = t_exp - TRUTH["screen_latency"]
    held = np.floor(ts / H) * H if staircase else ts - H / 2
    u = {"time": np.sin(w * ts), "command": np.sin(w * held),
         "reported": np.sin(w * (held - TRUTH["t_proprio"] - d_tip)), "tip": np.sin(w * (t_exp - d_tip))}
    return stamps, {k: 100 + 80 * v + rng.normal(0.0, marker_noise, n) for k, v in u.items()}


def se_versus_scatter(n_sets: int, staircase: bool, held_bars: bool | None = None) -> dict:
    """Per quantity ``(scatter, mean reported SE, bias)`` (s) over films
    ``0 .. n_sets - 1``; ``held_bars`` (default: ``staircase``) is passed to
    ``estimate_sway``."""
    held_bars = staircase if held_bars is None else held_bars
    values, ses = {k: [] for k in QUANTITIES}, {k: [] for k in QUANTITIES}
    for seed in range(n_sets):
        stamps, tracks = synthetic_sway(seed, staircase)
        e = estimate_sway(stamps, tracks, F, H, Estimate("t_camera", TRUTH["t_camera"], 0.0, 600),
                          held_bars=held_bars)
        for k in QUANTITIES:
            values[k].append(getattr(e, k).value)
            ses[k].append(getattr(e, k).uncertainty)
    return {k: (float(np.std(values[k], ddof=1)), float(np.mean(ses[k])), float(np.mean(values[k]) - TRUTH[k]))
            for k in QUANTITIES}


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sets", type=int, default=2000, help="films per case (default 2000)")
    args = p.parse_args(argv)
    out = {"sets": args.sets, "ratio_precision": 1 / math.sqrt(2 * (args.sets - 1))}
    print(f"{'case':<10} {'quantity':<15} {'bias (us)':>10} {'scatter (us)':>13} {'mean SE (us)':>13} "
          f"{'SE / scatter':>13}")
    for case, staircase, held_bars in CASES:
        for k, (scatter, se, bias) in se_versus_scatter(args.sets, staircase, held_bars).items():
            print(f"{case:<10} {k:<15} {bias * 1e6:10.2f} {scatter * 1e6:13.2f} {se * 1e6:13.2f} "
                  f"{se / scatter:13.3f}")
            out[f"{case}.{k}"] = se / scatter
            out[f"{case}.{k}.scatter_us"] = scatter * 1e6
            out[f"{case}.{k}.bias_us"] = bias * 1e6
    print(f"(stair-raw: the staircase screen estimated as smooth, held_bars=False; staircase: modelled. "
          f"The ratio's own relative standard error: {out['ratio_precision']:.3f})")
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()

"""Benchmark of the gap workflow on synthetic logs with hidden effects.

For every effect of the library, at each of its magnitudes
(``synthetic.MAGNITUDES``) and seeds, a log is generated from a truth model
with that effect hidden (sensor noise, ~5 ms jittered sampling, encoder
quantisation, dropped samples, camera frames at 30 fps), plus logs with no
hidden effect and, optionally, with two hidden effects; the workflow is not
told which (every log carries the same signals).

Shrink: held-out residual RMS, 1 - after / before, on the channels the hidden
effect acts on: the camera positions for ``camera_offset`` (it does not touch
the joint readings), the joint readings for every other effect (the camera's
positions, noisier and 7x sparser, would only dilute it). The workflow itself
ranks on all channels pooled (``pooled_shrink``).

The bound: the truth model itself (``oracle_shrink``) cannot shrink the
residual below the sensor noise. Where even the truth falls short of 80 %,
the effect is not identifiable to that precision at that magnitude and the
log is listed as *unattainable*; it is still counted in the headline rates.
Known such case: ``quantisation`` with sensor noise before the encoder
(0.3 mrad against steps of 3-12 mrad). Which of two steps a reading near a
boundary lands on is random, so even the best predictor (the expected
reading, which the workflow uses) leaves an error of about
``sqrt(0.33 * noise * delta)``: shrinks of roughly 40-70 % at most.

Inactive: a saturation the log's motion never reaches leaves the log as the
nominal model predicts it (the truth's own shrink is then ~0): no method can
name it from that log. Such logs (oracle shrink < 10 %) are listed as
*unidentifiable* and still counted as misses in ``identification_rate``;
``identification_rate_identifiable`` leaves them out. The synthetic path
swings every joint over its whole range in its fastest moves
(``synthetic.command_path``), so that every saturation level is reached;
before it did, seed 0 stayed below ``velocity_saturation`` at 1.4 rad/s and
``acceleration_saturation`` at 12 rad/s^2.

Prints one row per log and a summary, and ends with one line of JSON:

- ``identification_rate``: fraction of one-effect logs whose first named effect is the hidden one;
- ``identification_rate_identifiable``, ``n_identifiable``: the same over the logs whose oracle shrink is >= 10 %;
- ``median_shrink``, ``min_shrink``: held-out shrink (above) on those logs;
- ``fraction_shrink_ge_80``: fraction of them with a shrink >= 80 %;
- ``fraction_shrink_ge_80_attainable``, ``n_attainable``: the same over the logs whose oracle shrink is >= 80 %;
- ``false_alarm_rate``: fraction of no-effect logs in which some effect was named;
- ``two_effect_rate``: fraction of two-effect logs in which both hidden effects were named (or null);
- ``n_logs``, ``seconds``: counts and wall time.

Usage: ``python -m rtvla.analysis.gap.bench_gap [--seeds 1] [--levels 0,1,2] [--effects a,b] [--none 3]
[--pairs] [--duration 8] [--jobs 1]``
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from rtvla.analysis.gap.fit import analyse_gap, arm_gravity, pooled_rms, prepare, residuals
from rtvla.analysis.gap.model import EFFECTS, ServoModel
from rtvla.analysis.gap.synthetic import MAGNITUDES, make_log
from rtvla.models.servo.lag import DEFAULT_SERVO_PERIOD, DEFAULT_TAU

PAIRS = [("dead_time", "backlash"), ("lag_tau", "coulomb_friction"), ("gravity_sag", "dead_time"),
         ("stiction", "camera_offset")]


def one_case(case):
    hidden_names, level, seed, duration = case
    hidden = [(n, MAGNITUDES[n][level]) for n in hidden_names]
    s = make_log(hidden, seed=1000 * seed + 17 * level + len(hidden_names), duration=duration)
    t = time.perf_counter()
    data = prepare(s.log, DEFAULT_SERVO_PERIOD, 0.05, gravity_fn=arm_gravity)
    nominal = ServoModel(DEFAULT_TAU, DEFAULT_SERVO_PERIOD, 0.05)
    r = analyse_gap(data, nominal)
    n = data.num_joints
    test = data.mask("test")
    channels = slice(n, 2 * n) if list(hidden_names) == ["camera_offset"] else slice(0, n)

    def rms(model, which):
        return pooled_rms(residuals(model, data)[which], test[which])

    before, after, oracle = (rms(m, channels) for m in (nominal, r.final, s.truth))
    allc = slice(0, len(test))
    return dict(hidden=list(hidden_names), level=level, seed=seed, found=r.found,
                shrink=1 - after / before, oracle_shrink=1 - oracle / before,
                pooled_shrink=1 - rms(r.final, allc) / rms(nominal, allc), rms_before=before, rms_after=after,
                seconds=time.perf_counter() - t)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--levels", default="0,1,2")
    p.add_argument("--effects", default=",".join(EFFECTS))
    p.add_argument("--none", type=int, default=3, help="number of no-effect logs")
    p.add_argument("--pairs", action="store_true", help="also logs with two hidden effects")
    p.add_argument("--duration", type=float, default=8.0)
    p.add_argument("--jobs", type=int, default=1)
    a = p.parse_args(argv)
    levels = [int(x) for x in a.levels.split(",")]
    cases = [((e,), lv, s, a.duration) for e in a.effects.split(",") for lv in levels for s in range(a.seeds)]
    cases += [((), 0, s, a.duration) for s in range(a.none)]
    if a.pairs:
        cases += [(pr, 1, 0, a.duration) for pr in PAIRS]
    t0 = time.perf_counter()
    print(f"{'hidden':<32} {'lvl':>3} {'seed':>4}  {'found':<40} {'shrink':>7} {'oracle':>7} {'pooled':>7} {'s':>5}")
    rows = []
    with ProcessPoolExecutor(a.jobs) as ex:
        for r in ex.map(one_case, cases):  # printed as they come, in order
            rows.append(r)
            print(f"{'+'.join(r['hidden']) or '(none)':<32} {r['level']:>3} {r['seed']:>4}  "
                  f"{'+'.join(r['found']) or '(none)':<40} {100 * r['shrink']:6.1f}% "
                  f"{100 * r['oracle_shrink']:6.1f}% {100 * r['pooled_shrink']:6.1f}% {r['seconds']:5.1f}", flush=True)
    single = [r for r in rows if len(r["hidden"]) == 1]
    none = [r for r in rows if not r["hidden"]]
    pairs = [r for r in rows if len(r["hidden"]) == 2]
    ok = [bool(r["found"]) and r["found"][0] == r["hidden"][0] for r in single]
    attainable = [r for r in single if r["oracle_shrink"] >= 0.8]
    shr = np.array([r["shrink"] for r in single]) if single else np.array([np.nan])
    ident = [k for r, k in zip(single, ok) if r["oracle_shrink"] >= 0.1]
    out = dict(identification_rate=float(np.mean(ok)) if ok else None,
               identification_rate_identifiable=float(np.mean(ident)) if ident else None,
               n_identifiable=len(ident),
               median_shrink=float(np.median(shr)), min_shrink=float(np.min(shr)),
               fraction_shrink_ge_80=float(np.mean(shr >= 0.8)),
               fraction_shrink_ge_80_attainable=float(np.mean([r["shrink"] >= 0.8 for r in attainable]))
               if attainable else None, n_attainable=len(attainable),
               false_alarm_rate=float(np.mean([bool(r["found"]) for r in none])) if none else None,
               two_effect_rate=float(np.mean([set(r["found"][:2]) == set(r["hidden"]) for r in pairs]))
               if pairs else None,
               n_logs=len(rows), seconds=time.perf_counter() - t0)
    wrong = [(r["hidden"][0], r["level"], r["found"]) for r, k in zip(single, ok) if not k]
    print(f"identified {sum(ok)}/{len(ok)}; misses: {wrong}")
    print("unidentifiable (the truth model itself shrinks < 10 %: the effect is inactive in the log): "
          f"{[(r['hidden'][0], r['level']) for r in single if r['oracle_shrink'] < 0.1]}")
    print("unattainable (the truth model itself shrinks < 80 %): "
          f"{[(r['hidden'][0], r['level'], round(r['oracle_shrink'], 3)) for r in single if r['oracle_shrink'] < 0.8]}")
    print(f"shrink < 80 %: {[(r['hidden'][0], r['level'], round(r['shrink'], 3)) for r in single if r['shrink'] < 0.8]}")
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()

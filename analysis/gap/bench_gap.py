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

The harder bench (``--all-pairs``, ``--mismatch``): every pair of library
effects hidden together (at their middle magnitude, ``--pair-seeds`` seeds
each), and logs whose truth's own tau and reading delay are off the
scenario's by 20-40 % (either sign, drawn per log) with one more effect
hidden (the effect, a lag and a dead time are then all to be named). A pair
is *separable* if the truth model itself earns both effects: without either
one (the other kept at its true values) the truth's held-out RMS rises by
more than the 10 % an effect must cut (``fit.analyse_gap``'s rule). Pairs
that are not (e.g. ``lag_tau`` + ``second_order``: the second order replaces
the lag; ``coulomb_friction`` + ``stiction``) are listed and not judged.

Parameters: for every hidden effect the workflow named, each parameter's
relative error |fitted - truth| / |truth|, the median over the joints
(a quantiser's dither, a property of the noise, is left out; gravity sag
on joints 0 and 5, which carry no gravity load, is left out).

Prints one row per log and a summary, and ends with one line of JSON:

- ``identification_rate``: fraction of one-effect logs whose first named effect is the hidden one;
- ``identification_rate_identifiable``, ``n_identifiable``: the same over the logs whose oracle shrink is >= 10 %;
- ``median_shrink``, ``min_shrink``: held-out shrink (above) on those logs;
- ``fraction_shrink_ge_80``: fraction of them with a shrink >= 80 %;
- ``fraction_shrink_ge_80_attainable``, ``n_attainable``: the same over the logs whose oracle shrink is >= 80 %;
- ``false_alarm_rate``: fraction of no-effect logs in which some effect was named;
- ``two_effect_rate``: fraction of two-effect logs in which both hidden effects were named (or null);
- ``pair_rate_separable``, ``n_pairs_separable``, ``n_pairs_not_separable``: the same over the separable pair logs;
- ``mismatch_effect_rate``, ``mismatch_all_rate``, ``n_mismatch``: mismatch logs whose extra effect was named,
  and whose effect, lag and dead time were all named;
- ``param_error_median``, ``param_error_p90``, ``n_param``: the parameters' relative errors (above);
- ``n_logs``, ``seconds``: counts and wall time.

``--records FILE`` writes one JSON object per log (hidden effects and true
values, the verdict's text, the chosen set's and its look-alikes' fitted
values and the bounds their fits used) for ``tests/test_gap_bench_reports.py``.

Usage: ``python -m rtvla.analysis.gap.bench_gap [--seeds 1] [--levels 0,1,2] [--effects a,b] [--none 3]
[--pairs] [--all-pairs] [--pair-seeds 3] [--mismatch 0] [--duration 8] [--jobs 1] [--records FILE]``
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from rtvla.analysis.gap.fit import analyse_gap, arm_gravity, pooled_rms, prepare, residuals
from rtvla.analysis.gap.model import EFFECTS, ServoModel
from rtvla.analysis.gap.synthetic import MAGNITUDES, make_log
from rtvla.models.servo.lag import DEFAULT_SERVO_PERIOD, DEFAULT_TAU

PAIRS = [("dead_time", "backlash"), ("lag_tau", "coulomb_friction"), ("gravity_sag", "dead_time"),
         ("stiction", "camera_offset")]


NOMINAL_TAU, NOMINAL_T_PROPRIO, PERIOD = DEFAULT_TAU, 0.05, DEFAULT_SERVO_PERIOD
MISMATCH_EFFECTS = ("velocity_saturation", "acceleration_saturation", "coulomb_friction", "stiction", "backlash",
                    "gravity_sag", "quantisation", "camera_offset")
NO_GRAVITY_LOAD = (0, 5)  # joints whose gravity load is ~0 along the synthetic paths: c is not observable there


def _mismatch(seed: int) -> tuple[float, float]:
    """The truth's tau and t_proprio of a mismatch log: off by 20-40 %, signs drawn."""
    rng = np.random.default_rng(7919 + seed)
    f_tau, f_tp = rng.uniform(0.2, 0.4, 2) * rng.choice([-1.0, 1.0], 2)
    return NOMINAL_TAU * (1 + f_tau), NOMINAL_T_PROPRIO * (1 + f_tp)


def _true_params(hidden: list, tau: float, t_proprio: float) -> dict:
    """What the workflow should find: the hidden effects' values, and for a
    mismatch log the lag and dead time that make up for the scenario's."""
    out = {n: dict(v) for n, v in hidden}
    if not math.isclose(tau, NOMINAL_TAU):
        out["lag_tau"] = {"tau": tau}
    if not math.isclose(t_proprio, NOMINAL_T_PROPRIO):
        out["dead_time"] = {"d": t_proprio - NOMINAL_T_PROPRIO}
    return out


def _param_errors(truth: dict, model) -> dict:
    """effect -> param -> median over joints of |fitted - truth| / |truth| (module docstring)."""
    out = {}
    for name, values in truth.items():
        if name not in model.effects:
            continue
        for k, v in values.items():
            if name == "quantisation" and k == "dither":
                continue
            fit = np.ravel(np.asarray(model.effects[name][k], dtype=float))
            if name == "gravity_sag":
                fit = np.delete(fit, [j for j in NO_GRAVITY_LOAD if j < fit.size])
            if name == "stiction" and k == "e_c":  # the replay uses min(e_c, e_s)
                fit = np.minimum(fit, np.ravel(model.effects[name]["e_s"]))
            out.setdefault(name, {})[k] = float(np.median(np.abs(fit - v) / abs(v)))
    return out


def _record_set(c) -> dict:
    return dict(names=list(c.names), score=c.score, ratio=c.ratio,
                params={e: {k: np.ravel(v).tolist() for k, v in c.params[e].items()} for e in c.names},
                bounds=[[e, p, lo, hi] for (e, p), (lo, hi) in c.bounds.items()],
                widened=[list(x) for x in c.widened])


def one_case(case):
    hidden_names, level, seed, duration, kind = case
    hidden = [(n, MAGNITUDES[n][level]) for n in hidden_names]
    tau, t_proprio = _mismatch(seed) if kind == "mismatch" else (NOMINAL_TAU, NOMINAL_T_PROPRIO)
    log_seed = 1000 * seed + 17 * level + len(hidden_names) + (500000 if kind == "mismatch" else 0)
    if kind == "pair":
        log_seed += 100003 + 31 * sorted(MAGNITUDES).index(hidden_names[0]) + sorted(MAGNITUDES).index(hidden_names[1])
    s = make_log(hidden, seed=log_seed, duration=duration, tau=tau, t_proprio=t_proprio)
    t = time.perf_counter()
    data = prepare(s.log, PERIOD, NOMINAL_T_PROPRIO, gravity_fn=arm_gravity)
    nominal = ServoModel(NOMINAL_TAU, PERIOD, NOMINAL_T_PROPRIO)
    r = analyse_gap(data, nominal)
    seconds = time.perf_counter() - t
    n = data.num_joints
    test = data.mask("test")
    channels = slice(n, 2 * n) if list(hidden_names) == ["camera_offset"] else slice(0, n)

    def rms(model, which):
        return pooled_rms(residuals(model, data)[which], test[which])

    before, after, oracle = (rms(m, channels) for m in (nominal, r.final, s.truth))
    allc = slice(0, len(test))
    separable = None
    if kind == "pair":
        full = rms(s.truth, allc)
        separable = all(full <= 0.9 * rms(type(s.truth)(s.truth.tau, s.truth.period, s.truth.t_proprio,
                                                        {k: v for k, v in s.truth.effects.items() if k != e}), allc)
                        for e in hidden_names)
    truth = _true_params(hidden, tau, t_proprio)
    return dict(hidden=list(hidden_names), kind=kind, level=level, seed=seed, found=r.found,
                truth={k: {p: float(x) for p, x in v.items()} for k, v in truth.items()},
                tau=tau, t_proprio=t_proprio, separable=separable,
                shrink=1 - after / before, oracle_shrink=1 - oracle / before,
                pooled_shrink=1 - rms(r.final, allc) / rms(nominal, allc), rms_before=before, rms_after=after,
                param_errors=_param_errors(truth, r.final), verdict=verdict(r),
                chosen=_record_set(r.chosen) if r.chosen is not None else None,
                lookalikes=[_record_set(c) for c in r.lookalikes], seconds=seconds)


def _case_label(r) -> str:
    h = "+".join(r["hidden"]) or "(none)"
    if r["kind"] == "mismatch":
        h += f" tau{100 * (r['tau'] / NOMINAL_TAU - 1):+.0f}%,tp{100 * (r['t_proprio'] / NOMINAL_T_PROPRIO - 1):+.0f}%"
    return h


def summary(rows: list) -> dict:
    """The headline numbers (module docstring) of the bench's rows."""
    single = [r for r in rows if r["kind"] == "single"]
    none = [r for r in rows if r["kind"] == "none"]
    pairs = [r for r in rows if r["kind"] in ("pair", "pair4")]
    mism = [r for r in rows if r["kind"] == "mismatch"]
    ok = [bool(r["found"]) and r["found"][0] == r["hidden"][0] for r in single]
    attainable = [r for r in single if r["oracle_shrink"] >= 0.8]
    shr = np.array([r["shrink"] for r in single]) if single else np.array([np.nan])
    ident = [k for r, k in zip(single, ok) if r["oracle_shrink"] >= 0.1]
    both = [set(r["hidden"]) <= set(r["found"]) for r in pairs]
    sep = [b for r, b in zip(pairs, both) if r["separable"] is not False]
    errs = [e for r in rows for per in r["param_errors"].values() for e in per.values()]
    return dict(identification_rate=float(np.mean(ok)) if ok else None,
                identification_rate_identifiable=float(np.mean(ident)) if ident else None,
                n_identifiable=len(ident),
                median_shrink=float(np.median(shr)), min_shrink=float(np.min(shr)),
                fraction_shrink_ge_80=float(np.mean(shr >= 0.8)),
                fraction_shrink_ge_80_attainable=float(np.mean([r["shrink"] >= 0.8 for r in attainable]))
                if attainable else None, n_attainable=len(attainable),
                false_alarm_rate=float(np.mean([bool(r["found"]) for r in none])) if none else None,
                two_effect_rate=float(np.mean(both)) if both else None,
                pair_rate_separable=float(np.mean(sep)) if sep else None, n_pairs_separable=len(sep),
                n_pairs_not_separable=len(pairs) - len(sep),
                mismatch_effect_rate=float(np.mean([r["hidden"][0] in r["found"] for r in mism])) if mism else None,
                mismatch_all_rate=float(np.mean([set(r["truth"]) <= set(r["found"]) for r in mism])) if mism else None,
                n_mismatch=len(mism),
                param_error_median=float(np.median(errs)) if errs else None,
                param_error_p90=float(np.quantile(errs, 0.9)) if errs else None, n_param=len(errs),
                n_logs=len(rows))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--levels", default="0,1,2")
    p.add_argument("--effects", default=",".join(EFFECTS))
    p.add_argument("--none", type=int, default=3, help="number of no-effect logs")
    p.add_argument("--pairs", action="store_true", help="also the four logs with two hidden effects of before")
    p.add_argument("--all-pairs", action="store_true", help="also every pair of the library's effects")
    p.add_argument("--pair-seeds", type=int, default=3, help="seeds per pair with --all-pairs")
    p.add_argument("--mismatch", type=int, default=0,
                   help="seeds per effect of logs with tau and t_proprio off by 20-40 %% and an effect hidden")
    p.add_argument("--duration", type=float, default=8.0)
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--records", metavar="FILE", default=None, help="write one JSON line per log here")
    a = p.parse_args(argv)
    levels = [int(x) for x in a.levels.split(",")]
    effects = [e for e in a.effects.split(",") if e]
    cases = [((e,), lv, s, a.duration, "single") for e in effects for lv in levels for s in range(a.seeds)]
    cases += [((), 0, s, a.duration, "none") for s in range(a.none)]
    if a.pairs:
        cases += [(pr, 1, 0, a.duration, "pair4") for pr in PAIRS]
    if a.all_pairs:
        cases += [(pr, 1, s, a.duration, "pair") for pr in itertools.combinations(effects, 2)
                  for s in range(a.pair_seeds)]
    cases += [((e,), 1, s, a.duration, "mismatch") for e in MISMATCH_EFFECTS if e in effects for s in range(a.mismatch)]
    t0 = time.perf_counter()
    print(f"{'hidden':<46} {'lvl':>3} {'seed':>4}  {'found':<52} {'shrink':>7} {'oracle':>7} {'sep':>3} {'s':>5}")
    rows = []
    rec = open(a.records, "w") if a.records else None
    try:
        with ProcessPoolExecutor(a.jobs) as ex:
            for r in ex.map(one_case, cases):  # printed as they come, in order
                rows.append(r)
                sep = "-" if r["separable"] is None else "yes" if r["separable"] else "no"
                print(f"{_case_label(r):<46} {r['level']:>3} {r['seed']:>4}  "
                      f"{'+'.join(r['found']) or '(none)':<52} {100 * r['shrink']:6.1f}% "
                      f"{100 * r['oracle_shrink']:6.1f}% {sep:>3} {r['seconds']:5.1f}", flush=True)
                if rec:
                    rec.write(json.dumps(r) + "\n")
                    rec.flush()
    finally:
        if rec:
            rec.close()
    out = summary(rows)
    out["seconds"] = time.perf_counter() - t0
    single = [r for r in rows if r["kind"] == "single"]
    wrong = [(r["hidden"][0], r["level"], r["found"]) for r in single
             if not (r["found"] and r["found"][0] == r["hidden"][0])]
    print(f"single effects: first named is the hidden one in {len(single) - len(wrong)}/{len(single)}; misses: {wrong}")
    print("unidentifiable (the truth model itself shrinks < 10 %: the effect is inactive in the log): "
          f"{[(r['hidden'][0], r['level']) for r in single if r['oracle_shrink'] < 0.1]}")
    print("unattainable (the truth model itself shrinks < 80 %): "
          f"{[(r['hidden'][0], r['level'], round(r['oracle_shrink'], 3)) for r in single if r['oracle_shrink'] < 0.8]}")
    pairs = [r for r in rows if r["kind"] == "pair"]
    if pairs:
        apart = sorted(("+".join(r["hidden"]), r["seed"]) for r in pairs if r["separable"] is False)
        print(f"pairs the truth model does not separate (not judged, {len(apart)}): {apart}")
        missed = [("+".join(r["hidden"]), r["seed"], r["found"]) for r in pairs
                  if r["separable"] and not set(r["hidden"]) <= set(r["found"])]
        print(f"separable pairs not both named: {missed}")
    none = [r for r in rows if r["kind"] == "none"]
    print(f"false alarms: {[(r['seed'], r['found']) for r in none if r['found']]}")
    mism = [r for r in rows if r["kind"] == "mismatch"]
    if mism:
        print("mismatch logs not all named: "
              f"{[(_case_label(r), r['seed'], r['found']) for r in mism if not set(r['truth']) <= set(r['found'])]}")
    errs = sorted(((e, f"{r['kind']}:{'+'.join(r['hidden'])}:{r['seed']}", name, k) for r in rows
                   for name, per in r["param_errors"].items() for k, e in per.items()), reverse=True)
    print(f"largest parameter errors: {[(round(e, 3), w, n, k) for e, w, n, k in errs[:12]]}")
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()

"""The gap workflow on synthetic logs with a hidden effect (small, seeded; the
full sweep is analysis/gap/bench_gap.py)."""

import numpy as np
import pytest

from rtvla.analysis.gap.fit import analyse_gap, arm_gravity, pooled_rms, prepare, residuals
from rtvla.analysis.gap.model import ServoModel
from rtvla.analysis.gap.synthetic import MAGNITUDES, make_log

NOMINAL = ServoModel(0.15, 0.004, 0.05)
SOME = ["dead_time", "lag_tau", "backlash", "coulomb_friction", "gravity_sag", "quantisation"]


def _run(hidden, seed, candidates=SOME, duration=5.0, max_effects=2):
    s = make_log(hidden, seed=seed, duration=duration)
    data = prepare(s.log, 0.004, 0.05, gravity_fn=arm_gravity)
    r = analyse_gap(data, NOMINAL, candidates=candidates, max_effects=max_effects)
    # the shrink of the joint readings' held-out RMS (the camera's positions, noisier, would dilute it)
    n, test = data.num_joints, data.mask("test")
    before, after = (pooled_rms(residuals(m, data)[:n], test[:n]) for m in (NOMINAL, r.final))
    return r, 1 - after / before


@pytest.mark.parametrize("name,level", [("dead_time", 0), ("backlash", 1), ("gravity_sag", 1), ("quantisation", 1)])
def test_names_the_hidden_effect_and_the_gap_shrinks(name, level):
    r, shrink = _run([(name, MAGNITUDES[name][level])], seed=level + 7, duration=6.0)
    assert r.found[:1] == [name]
    # quantisation: sensor noise before the encoder flips roundings the replay cannot predict
    assert shrink >= (0.25 if name == "quantisation" else 0.8)
    fitted = r.final.effects[name]
    for k, v in MAGNITUDES[name][level].items():
        if name != "gravity_sag":  # joints without gravity load cannot tell c
            assert np.median(fitted[k]) == pytest.approx(v, rel=0.25)


def test_no_hidden_effect_says_none_needed():
    r, _ = _run([], seed=3)
    assert r.found == []
    assert r.steps and r.steps[0].accepted is None


def test_two_hidden_effects_found_in_turn():
    r, shrink = _run([("dead_time", MAGNITUDES["dead_time"][1]), ("backlash", MAGNITUDES["backlash"][1])], seed=5,
                     candidates=["dead_time", "backlash", "lag_tau", "coulomb_friction"], max_effects=3)
    assert set(r.found) == {"dead_time", "backlash"}
    assert shrink >= 0.8


def test_camera_offset_found_and_fitted():
    # Every synthetic log carries camera frames; here their stamps are 20 ms late.
    r, _ = _run([("camera_offset", {"o": -0.02})], seed=11, candidates=["camera_offset", "dead_time", "lag_tau"])
    assert r.found == ["camera_offset"]
    assert r.final.effects["camera_offset"]["o"][0] == pytest.approx(-0.02, abs=0.002)
    before, after = r.table(NOMINAL), r.table(r.final)
    cam = lambda t: np.sqrt(np.mean(t["camera_rms"] ** 2))  # noqa: E731
    assert cam(after) < 0.2 * cam(before)  # the camera's gap closes
    assert np.allclose(after["rms"], before["rms"])  # the joint readings never had one


def test_quantiser_predicts_the_expected_reading():
    from rtvla.models.servo.effects import quantise

    rng = np.random.default_rng(0)
    x = np.linspace(0, 0.02, 41)
    delta, sigma = 0.004, 0.0008
    draws = delta * np.round((x[None, :] + rng.normal(0, sigma, (20000, x.size))) / delta)
    assert np.max(np.abs(draws.mean(axis=0) - quantise(x, delta, sigma))) < 5e-5
    assert np.array_equal(quantise(x, delta), delta * np.round(x / delta))


@pytest.mark.parametrize("hidden", ["stiction", "coulomb_friction"])
def test_stiction_and_coulomb_friction_told_apart(hidden):
    # They predict the same except at breakaway; the tie-break judges them where they differ.
    # Stiction with e_s = e_c is Coulomb friction, so hidden Coulomb friction must be named
    # in every log. Hidden stiction shows only where a joint gets stuck and breaks away in the
    # held-out part; where a log holds no such moment (Coulomb friction's best fit does as
    # well as the truth where the two fits differ most), no method can tell them apart and
    # the simpler one is the right call: such logs are not judged, but three of six must be.
    judged = 0
    for seed in range(17, 23):
        s = make_log([(hidden, MAGNITUDES[hidden][0])], seed=seed, duration=5.0)
        data = prepare(s.log, 0.004, 0.05, gravity_fn=arm_gravity)
        r = analyse_gap(data, NOMINAL, candidates=["coulomb_friction", "stiction"], max_effects=1)
        other = next(f for f in r.steps[0].candidates if f.name != hidden)
        test = data.mask("test")

        def held_out(model):
            return np.concatenate([x[m] for x, m in zip(residuals(model, data), test)])

        truth, alt = held_out(s.truth), held_out(other.model)
        diff = np.abs(alt - held_out(next(f for f in r.steps[0].candidates if f.name == hidden).model))
        sel = diff >= np.quantile(diff, 0.95)
        if hidden == "stiction" and np.sqrt(np.mean(alt[sel] ** 2)) < 1.1 * np.sqrt(np.mean(truth[sel] ** 2)):
            continue  # indistinguishable in this log
        judged += 1
        assert r.found == [hidden], f"seed {seed}"
    assert judged >= 3

"""Words built from the fitted numbers, and the bound flags."""

import math

import numpy as np
import pytest

from rtvla.analysis.gap.model import ServoModel
from rtvla.analysis.gap.words import bound_flags, describe, equivalences, flag_text, second_order_poles

NOMINAL = ServoModel(0.15, 0.004, 0.05)


def test_under_damped_second_order_rings():
    text = describe("second_order", {"wn": np.full(6, 20.0), "zeta": np.full(6, 0.3)}, NOMINAL)
    assert "under-damped" in text and "ringing" in text and "overshoot of about 37.2 %" in text
    assert "over-damped" not in text and "two real poles" not in text
    # ringing at the damped frequency wn sqrt(1 - zeta^2) / 2 pi
    assert f"{20.0 * math.sqrt(1 - 0.09) / (2 * math.pi):.3g} Hz" in text


def test_over_damped_second_order_is_a_lag_plus_a_fast_pole_not_ringing():
    text = describe("second_order", {"wn": np.full(6, 20.0), "zeta": np.full(6, 1.5)}, NOMINAL)
    slow, fast = second_order_poles(20.0, 1.5)
    assert slow * fast == pytest.approx(400.0) and slow < fast
    assert "over-damped" in text and "no overshoot or ringing" in text and "two real poles" in text
    assert "ringing at" not in text and "under-damped" not in text
    assert f"a lag of {1e3 / slow:.3g} ms plus a faster pole of {1e3 / fast:.3g} ms" in text
    assert f"dead time of about the fast pole's time constant ({1e3 / fast:.3g} ms)" in text


def test_second_order_words_per_joint_regime():
    zeta = np.array([0.3, 0.3, 1.0, 2.0, 2.0, 2.0])
    text = describe("second_order", {"wn": np.full(6, 15.0), "zeta": zeta}, NOMINAL)
    assert "joints 0, 1: under-damped" in text
    assert "joint 2: critically damped" in text
    assert "joints 3, 4, 5: over-damped" in text


def test_negative_dead_time_says_the_reading_delay_is_too_long():
    text = describe("dead_time", {"d": np.full(6, -0.012)}, NOMINAL)
    assert "negative dead time" in text and "t_proprio (50.0 ms) is too long by 12 ms" in text
    pos = describe("dead_time", {"d": np.full(6, 0.015)}, NOMINAL)
    assert "too long" not in pos and "lag the replay by 15 ms more" in pos


def test_lag_words_say_slower_or_faster():
    assert "slower than the scenario's 150.0 ms" in describe("lag_tau", {"tau": np.full(6, 0.2)}, NOMINAL)
    assert "faster than the scenario's 150.0 ms" in describe("lag_tau", {"tau": np.full(6, 0.1)}, NOMINAL)


def test_stiction_without_breakaway_is_coulomb_friction():
    text = describe("stiction", {"e_s": np.full(6, 0.004), "e_c": np.full(6, 0.004)}, NOMINAL)
    assert "no breakaway" in text and "breaks away at" not in text
    text = describe("stiction", {"e_s": np.full(6, 0.01), "e_c": np.full(6, 0.003)}, NOMINAL)
    assert "breaks away at 10 mrad" in text


def test_a_parameter_within_1_percent_of_its_bound_is_flagged():
    # zeta's search range is [0.05, 1.5]: 1 % of it is 0.0145
    for z, flagged in ((1.5, True), (1.49, True), (1.48, False), (0.7, False), (0.06, True)):
        flags = bound_flags("second_order", {"wn": np.full(6, 20.0), "zeta": np.full(6, z)})
        assert bool([f for f in flags if f[0] == "zeta"]) == flagged, z
    flags = bound_flags("second_order", {"wn": np.full(6, 20.0), "zeta": np.array([1.5, 1.0, 1.0, 1.0, 1.0, 1.5])})
    assert flags == [("zeta", "upper", [0, 5], 1.5)]
    assert flag_text("second_order", flags) == "zeta at its upper bound (1.5 -) on joints 0, 5: not an identification"
    # the bounds the fit used (widened) decide
    assert bound_flags("second_order", {"wn": np.full(6, 20.0), "zeta": np.full(6, 1.5)},
                       {("second_order", "zeta"): (0.01, 6.0)}) == []
    # a physical lower bound: the effect is absent on that joint, said so
    flags = bound_flags("backlash", {"b": np.array([0.0, 0.01, 0.01, 0.01, 0.01, 0.01])})
    assert "b at its lower bound (0 mrad) on joint 0 (the effect is absent there)" in flag_text("backlash", flags)


def test_known_equivalences_are_named():
    assert "dead time vs a fast extra pole" in " ".join(equivalences(("dead_time",), ("second_order",)))
    both = equivalences(("lag_tau", "backlash"), ("dead_time", "backlash"))
    assert "lag time constant vs dead time" in " ".join(both)
    assert "Coulomb friction vs stiction" in " ".join(equivalences(("coulomb_friction",), ("stiction",)))
    assert equivalences(("backlash",), ("gravity_sag",)) == []

"""What-if predictions from a segmented run: each class scales as its bound does."""

import numpy as np
import pandas as pd
import pytest

from rtvla.analysis.bound.usable_chunk import buried_prefix
from rtvla.analysis.bound.whatif import predict_cycle
from rtvla.diagrams.scenario import load_scenario


def _seg(cls, r=(0.0, 0.0, 0.0), step=False, phase=0):
    n = len(cls)
    return pd.DataFrame({"cls": cls, "r_v": np.full(n, r[0]), "r_a": np.full(n, r[1]), "r_j": np.full(n, r[2]),
                         "r_tool": np.zeros(n), "step_at_bound": np.full(n, step), "phase_index": np.full(n, phase)})


BASE = "{speed: {factor: 4.0}, retimer: {method: accel_sqp}}"


def test_slack_does_not_change():
    s = load_scenario("default", BASE)
    seg = _seg(["slack"] * 100)
    faster = load_scenario("default", BASE + "")
    faster.retimer.v_max = [10.0]
    assert predict_cycle(seg, s, faster) == pytest.approx(100 * s.servo_period)


def test_control_bound_time_scales_with_the_buried_prefix():
    s = load_scenario("default", BASE)
    half = load_scenario("default", BASE + "")
    half.delays.t_camera /= 2
    seg = _seg(["control"] * 50)
    assert predict_cycle(seg, s, half) == pytest.approx(50 * s.servo_period * buried_prefix(half) / buried_prefix(s))


@pytest.mark.parametrize("which,power", [(0, 1.0), (1, 0.5), (2, 1.0 / 3.0)])
def test_joint_limit_bound_time_scales_with_the_limit(which, power):
    s = load_scenario("default", BASE)
    up = load_scenario("default", "{speed: {factor: 4.0}, retimer: {method: accel_sqp, "
                       "v_max: [4.71, 4.71, 4.71, 9.42, 9.42, 9.42], a_max: [45.0, 45.0, 45.0, 90.0, 90.0, 90.0]}}")
    r = [0.5, 0.5, 0.5]
    r[which] = 0.95
    seg = _seg(["motion"] * 40, r=r)
    # The jerk limit is the acceleration limit over a fixed ramp: x1.5 as well.
    assert predict_cycle(seg, s, up) == pytest.approx(40 * s.servo_period / 1.5 ** power)


def test_retimer_step_bound_follows_dt_min():
    s = load_scenario("default", BASE)  # asks 4x, dt_min caps at 25 / 8 = 3.125x
    shorter = load_scenario("default", "{speed: {factor: 4.0}, retimer: {method: accel_sqp, dt_min: 0.005}}")
    seg = _seg(["motion"] * 40, step=True)
    assert predict_cycle(seg, s, shorter) == pytest.approx(40 * s.servo_period * 3.125 / 4.0)

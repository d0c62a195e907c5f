"""Look-ahead labels: each chunk gets the slowest factor of what it covers."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from rtvla.models.speed.labels import lookahead_min


def test_a_fast_step_does_not_carry_its_speed_into_the_slow_step_after_it():
    t = np.arange(8) * 0.15  # one request every 0.15 s
    run = np.array([4.0, 4.0, 4.0, 4.0, 2.0, 2.0, 4.0, 4.0])  # the person slowed for chunks 4-5
    lab = lookahead_min(t, run, 0.3)  # this chunk and the two after it
    assert lab.tolist() == [4.0, 4.0, 2.0, 2.0, 2.0, 2.0, 4.0, 4.0]
    assert lookahead_min(t, run, 0.0).tolist() == run.tolist()  # no window: the factor it ran at
    assert lookahead_min([], [], 0.45).size == 0


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.lists(st.floats(0.3, 4.0), min_size=1, max_size=30), st.floats(0.0, 2.0))
def test_labels_only_ever_slow_down_and_never_below_what_ran_in_the_window(factors, window):
    t = np.arange(len(factors)) * 0.15
    f = np.array(factors)
    lab = lookahead_min(t, f, window)
    assert np.all(lab <= f)
    assert np.all(np.isin(lab, f))
    assert np.all(lab[:-1] >= np.minimum(f[:-1], lab[1:]) - 1e-12)  # a running minimum over the window


def test_bad_input_names_what_is_wrong():
    with pytest.raises(ValueError, match="window"):
        lookahead_min([0.0], [1.0], -0.1)
    with pytest.raises(ValueError, match="one value per chunk"):
        lookahead_min([0.0, 0.1], [1.0], 0.1)
    with pytest.raises(ValueError, match="time order"):
        lookahead_min([0.2, 0.1], [1.0, 1.0], 0.1)

"""analysis/bench_splice.compare: the jump figures from an episode table."""

import numpy as np
import pandas as pd
import pytest

from rtvla.analysis.bench_splice import compare


def test_compare_counts_episodes_whose_splice_step_exceeds_the_in_chunk_step():
    t = pd.DataFrame({
        "task": ["latch"] * 5, "speed": [1.0] * 5, "mode": ["rtc", "rtc", "naive", "naive", "naive"],
        "splice_step_max": [0.001, 0.002, 0.05, 0.001, np.nan],
        "chunk_step_max": [0.002, 0.002, 0.002, 0.002, 0.002],
    })
    out = compare(t)
    rtc, naive = out["latch 1x rtc"], out["latch 1x naive"]
    assert rtc["episodes"] == 2 and rtc["with_jump"] == 0.0 and rtc["max_ratio"] == pytest.approx(1.0)
    assert naive["episodes"] == 3 and naive["measured"] == 2  # an episode with no splice is not counted
    assert naive["with_jump"] == pytest.approx(0.5) and naive["max_ratio"] == pytest.approx(25.0)
    assert naive["median_ratio"] == pytest.approx((25.0 + 0.5) / 2)

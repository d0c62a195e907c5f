"""The fault sweep's table on constructed episode rows."""

import math

import pandas as pd
import pytest

from rtvla.analysis.fault_table import FaultTableError, fault_table, label_faults, markdown, totals


def _row(seed, success, cycle, rate=None, fault="camera_drop", violations=0, n_faults=0, named=""):
    row = {"task": "pick_and_latch", "speed": 2.0, "mode": "rtc", "plant": "lag", "delay_scale": 1.0,
           "seed": seed, "success": success, "outcome": "success" if success else "failure",
           "cycle_time": cycle if success else float("nan"), "limit_violations": violations,
           "n_faults": n_faults, "failure_faults": named, "failure_cause": "" if success else "tolerance missed"}
    if rate is not None:
        row[f"faults.{fault}.rate"] = rate
    return row


def test_rows_compare_each_fault_with_the_same_seeds_without_it():
    rows = [_row(0, True, 20.0), _row(1, True, 21.0), _row(2, False, 0),
            _row(0, True, 22.5, rate=0.1, n_faults=4), _row(1, False, 0, rate=0.1, n_faults=6, named="camera_drop"),
            _row(2, False, 0, rate=0.1, n_faults=2, violations=3)]
    table = label_faults(pd.DataFrame(rows))
    out = fault_table(table)
    assert list(out["fault"]) == ["none", "camera_drop"]
    f = out.iloc[1]
    assert f["successes"] == 1 and f["episodes"] == 3
    assert f["time_lost"] == pytest.approx(2.5)          # seed 0: 22.5 - 20.0; seed 1 failed with the fault
    assert f["success_lost"] == pytest.approx(2 / 3 - 1 / 3)
    assert f["limit_violations"] == 3
    assert f["faults_per_episode"] == pytest.approx(4.0)
    assert (f["failures"], f["failures_naming_fault"]) == (2, 1)
    t = totals(table, out)
    assert t["faulted_episodes"] == 3 and t["baseline_episodes"] == 3
    assert t["failures_not_naming_fault"] == 1 and t["limit_violations"] == 3
    assert math.isnan(out.iloc[0]["time_lost"])


def test_a_row_with_two_faults_on_is_refused():
    row = _row(0, True, 20.0, rate=0.1) | {"faults.mpc_failure.rate": 0.2}
    with pytest.raises(FaultTableError, match="2 faults on"):
        label_faults(pd.DataFrame([row]))


def test_a_rate_of_zero_is_the_baseline():
    table = label_faults(pd.DataFrame([_row(0, True, 20.0, rate=0.0)]))
    assert list(table["fault"]) == ["none"]


def test_the_markdown_table_has_a_row_per_task_fault_and_rate():
    rows = [_row(0, True, 20.0), _row(0, False, 0, rate=0.1, n_faults=6, named="camera_drop")]
    text = markdown(fault_table(label_faults(pd.DataFrame(rows))))
    lines = text.splitlines()
    assert len(lines) == 4
    assert lines[2].startswith("| pick_and_latch | none | 0 | 1/1 | 20.00 |")
    assert lines[3].endswith("| 0 | 6.0 | 1/1 |")

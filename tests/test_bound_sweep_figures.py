"""Sweep figures of the bound analysis on a constructed episode table."""

import json

import numpy as np
import pandas as pd

from rtvla.analysis.bound.sweep_figures import delay_speed, delay_speed_figure, main


def _table(tmp_path):
    rows = []
    # latch: passes 1.5 and 2 at delay 0.5, only 1.5 at delay 2; 3 never.
    for scale, passing in ((0.5, (1.5, 2.0)), (2.0, (1.5,))):
        for speed in (1.5, 2.0, 3.0):
            for seed in range(10):
                ok = speed in passing or (speed == 3.0 and seed == 0)  # 10 % at 3x: not enough
                rows.append({"task": "pick_and_latch", "speed": speed, "delay_scale": scale, "seed": seed,
                             "success": ok, "outcome": "success" if ok else "failure", "mode": "rtc",
                             "cycle_time": 20.0 if ok else np.nan})
    path = tmp_path / "episodes.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def test_largest_passing_speed_per_delay_and_the_closed_form_falls_with_delay(tmp_path):
    measured, curves = delay_speed(_table(tmp_path), min_success=0.9)
    m = measured.set_index("delay_scale")
    assert m.loc[0.5, "max_speed"] == 2.0 and m.loc[2.0, "max_speed"] == 1.5
    assert m.loc[0.5, "buried_prefix"] < m.loc[2.0, "buried_prefix"]
    assert m.loc[0.5, "closed_form"] > m.loc[2.0, "closed_form"]
    c = curves.sort_values("buried_prefix")
    assert np.all(np.diff(c["closed_form"]) <= 1e-9)
    assert delay_speed_figure(measured, curves, tmp_path / "f.png").stat().st_size > 0


def test_cli_writes_table_and_json(tmp_path, capsys):
    assert main(["delay-speed", str(_table(tmp_path)), "--out", str(tmp_path / "f.png"),
                 "--table", str(tmp_path / "t.csv")]) == 0
    rows = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert len(rows) == 2 and len(pd.read_csv(tmp_path / "t.csv")) == 2


def test_modes_table_counts_a_timeout_at_its_pace(tmp_path):
    from rtvla.analysis.bound.sweep_figures import modes, modes_figure

    rows = []
    for lat in (0.0, 0.3):
        for mode in ("sync", "rtc"):
            slow = mode == "sync" and lat > 0
            rows.append({"task": "pick_and_latch", "speed": 1.0, "mode": mode, "seed": 0, "policy.latency.mean": lat,
                         "success": not slow, "outcome": "failure" if slow else "success",
                         "cycle_time": np.nan if slow else 50.0, "failure_cause": "timeout" if slow else "",
                         "failure_time": 76.0 if slow else np.nan, "failure_progress": 0.8 if slow else np.nan})
    path = tmp_path / "episodes.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    table = modes([path]).set_index(["mode", "latency"])
    assert table.loc[("sync", 0.3), "success_rate"] == 0.0
    assert table.loc[("sync", 0.3), "median_pace"] == 95.0  # 76 s for 80 % of the task
    assert table.loc[("rtc", 0.3), "median_pace"] == 50.0
    assert modes_figure(table.reset_index(), tmp_path / "m.png").stat().st_size > 0

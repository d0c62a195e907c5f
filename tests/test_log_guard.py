"""analysis/log_guard.py's comparison: exact, and --added-columns lets NEW only add."""

import json

import pandas as pd

from rtvla.analysis.log_guard import compare


def _episode(folder, q, extra=None, summary=None):
    folder.mkdir(parents=True)
    df = pd.DataFrame({"time": [0.0, 0.004], "plant.q[0]": q})
    if extra:
        df["monitor.new"] = extra
    df.to_parquet(folder / "log.parquet")
    (folder / "summary.json").write_text(json.dumps({"wall_time": q[0], "success": True, **(summary or {})}))


def test_identical_sets_pass_and_wall_clock_keys_are_ignored(tmp_path):
    _episode(tmp_path / "a" / "x", [1.0, 2.0])
    _episode(tmp_path / "b" / "x", [1.0, 2.0])
    (tmp_path / "b" / "x" / "summary.json").write_text(json.dumps({"wall_time": 9.0, "success": True}))
    assert compare(tmp_path / "a", tmp_path / "b") == 0


def test_a_changed_value_in_the_last_bit_is_a_difference(tmp_path, capsys):
    _episode(tmp_path / "a" / "x", [1.0, 2.0])
    _episode(tmp_path / "b" / "x", [1.0, 2.0000000000000004])
    assert compare(tmp_path / "a", tmp_path / "b") == 1
    assert "differs: x/log.parquet" in capsys.readouterr().out


def test_added_columns_and_keys_pass_only_when_allowed(tmp_path):
    _episode(tmp_path / "a" / "x", [1.0, 2.0])
    _episode(tmp_path / "b" / "x", [1.0, 2.0], extra=[0.0, 0.0], summary={"n_interventions": 0})
    assert compare(tmp_path / "a", tmp_path / "b") == 2
    assert compare(tmp_path / "a", tmp_path / "b", added_columns=True) == 0

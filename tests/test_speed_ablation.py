"""The ablation table from episode tables."""

import numpy as np
import pandas as pd
import pytest

from rtvla.analysis.speed_ablation import ablation_rows, seed_list


def _episodes(path, ok, cycle=20.0):
    n = len(ok)
    pd.DataFrame({"task": "pick_and_latch", "speed": 1.0, "seed": range(n), "success": ok,
                  "outcome": ["success" if s else "failure" for s in ok],
                  "cycle_time": [cycle if s else np.nan for s in ok],
                  "failure_time": [np.nan if s else 5.0 for s in ok],
                  "failure_phase": ["" if s else "grasp_piece0" for s in ok],
                  "failure_cause": ["" if s else "tolerance missed" for s in ok]}).to_csv(path, index=False)
    return str(path)


def test_each_ingredient_off_is_a_row_beside_the_full_chain_on_the_same_seeds(tmp_path):
    assert seed_list("0-2,7") == [0, 1, 2, 7]
    full = _episodes(tmp_path / "full.csv", [True] * 6)
    off = _episodes(tmp_path / "off.csv", [True, False, False, True, True, False])
    rows = ablation_rows("pick_and_latch", full, [0, 1, 2, 3, 4], {"no mpc": off})
    assert rows["condition"].tolist() == ["full chain", "no mpc"]
    assert rows["successes"].tolist() == [5, 3] and rows["episodes"].tolist() == [5, 5]
    assert rows["top_failure"].tolist() == ["", "grasp_piece0 (tolerance missed)"]
    assert rows["throughput"].iloc[0] == pytest.approx(3600 * 5 / (5 * 30.0))
    with pytest.raises(SystemExit, match="holds 6 of the 7 seeds"):
        ablation_rows("pick_and_latch", full, list(range(7)), {})

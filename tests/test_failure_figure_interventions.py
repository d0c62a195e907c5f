"""The failure-distribution figure with interventions: every failure of an episode, not only its first."""

import numpy as np
import pandas as pd

from rtvla.analysis.failure_figure import failure_distribution_data, phase_bands, plot_failure_distribution
from rtvla.analysis.rollout import intervention_list


def _row(seed, speed, phases=(), stop_phase=""):
    bands = phase_bands("latch").set_index("phase")
    places = [float((bands.loc[p, "start"] + bands.loc[p, "end"]) / 2) for p in phases]
    first = phases[0] if phases else stop_phase
    return {"task": "pick_and_latch", "speed": speed, "mode": "rtc", "plant": "lag", "delay_scale": 1.0,
            "seed": seed, "success": not first, "outcome": "failure" if first else "success",
            "failure_phase": first, "failure_kind": bands.loc[first, "kind"] if first else "",
            "failure_progress": places[0] if places else (float(bands.loc[first, "start"]) if first else np.nan),
            "completed": not stop_phase, "n_interventions": len(phases),
            "intervention_phases": ";".join(phases), "intervention_progress": ";".join(f"{x:.5f}" for x in places)}


def test_every_intervention_is_a_failure_at_its_phase(tmp_path):
    table = pd.DataFrame([
        _row(0, 3.0, ("place_piece0", "place_piece1", "align_latch")),
        _row(1, 3.0, ("place_piece1",)),
        _row(2, 3.0, stop_phase="grasp_piece0"),  # a stop without interventions: its one failure
        _row(3, 3.0),
        _row(4, 1.0),
    ])
    assert intervention_list(table.iloc[0], "intervention_phases") == ["place_piece0", "place_piece1", "align_latch"]
    per_phase, failures = failure_distribution_data(table, "latch", speeds=(1.0, 3.0))
    at3 = per_phase[per_phase["speed"] == 3.0].set_index("phase")
    assert at3.loc["place_piece1", "failures"] == 2 and at3.loc["place_piece1", "rate"] == 0.5
    assert at3.loc["place_piece0", "failures"] == 1 and at3.loc["align_latch", "failures"] == 1
    assert at3.loc["grasp_piece0", "failures"] == 1 and at3["failures"].sum() == 5 and (at3["episodes"] == 4).all()
    assert len(failures) == 5 and sorted(failures["seed"]) == [0, 0, 0, 1, 2]
    bands = phase_bands("latch").set_index("phase")
    for f in failures.itertuples():
        assert bands.loc[f.failure_phase, "start"] <= f.failure_progress <= bands.loc[f.failure_phase, "end"]
        assert f.failure_kind == bands.loc[f.failure_phase, "kind"]
    assert per_phase.loc[per_phase["speed"] == 1.0, "failures"].sum() == 0
    png = plot_failure_distribution(table, "latch", tmp_path / "f.png", speeds=(1.0, 3.0))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

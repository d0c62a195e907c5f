"""`rtvla gap MEASURED --scenario S --out DIR`: report, figure and the scenario with the effects."""

import re
from pathlib import Path

import numpy as np
import pytest

from rtvla.cli import main

FIXTURE = Path(__file__).parent / "fixtures" / "gap_example.csv"
# A few candidates keep these tests fast; the whole library is the bench's and test_gap_fit's business.
FEW = "dead_time,lag_tau,backlash,camera_offset"


def test_gap_cli_on_the_example_writes_what_simulate_uses(tmp_path, capsys):
    from rtvla.diagrams.closed_loop import build
    from rtvla.diagrams.scenario import load_scenario

    out = tmp_path / "gap"
    rc = main(["gap", str(FIXTURE), "--scenario", "lag", "--out", str(out), "--max-effects", "2", "--effects", FEW])
    assert rc == 0
    text = capsys.readouterr().out
    assert "found: dead_time;" in text  # the example hides a 15 ms dead time, nothing else
    for f in ("gap.md", "gap.png", "scenario.yaml", "measured_against.yaml"):
        assert (out / f).is_file()
    md = (out / "gap.md").read_text()
    assert "dead_time" in md and "RMS before" in md and "Re-simulated in Drake" in md
    s = load_scenario(str(out / "scenario.yaml"))
    assert [e.name for e in s.plant.effects] == ["dead_time"]
    assert np.allclose(s.plant.effects[0].params["d"], 0.015, atol=0.002)
    assert build(s).diagram.HasSubsystemNamed("plant_effects")  # `rtvla simulate` runs the effect


def test_gap_cli_camera_offset_goes_into_t_camera(tmp_path, capsys):
    from rtvla.diagrams.scenario import load_scenario

    out = tmp_path / "gap"
    rc = main(["gap", str(FIXTURE.with_name("gap_camera_example.csv")), "--scenario", "lag", "--out", str(out),
               "--max-effects", "1", "--effects", FEW])
    assert rc == 0
    assert "found: camera_offset" in capsys.readouterr().out
    s = load_scenario(str(out / "scenario.yaml"))
    assert s.delays.t_camera == pytest.approx(0.055 + 0.020, abs=0.002)  # the fixture's frames are 20 ms late
    assert s.plant.effects == []
    # One value for the camera, as the effect is documented (before: six identical values)
    md = (out / "gap.md").read_text()
    assert re.search(r"\*\*camera_offset\*\*.* Fitted: o = 2\d(\.\d)? ms\.", md)
    assert "o = [" not in md


def test_gap_cli_clear_error(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,c0,r0\n0,1,1\n1,1,1\n2,1,1\n")
    rc = main(["gap", str(bad), "--out", str(tmp_path / "o")])
    assert rc == 2
    assert "mismatched joint count" in capsys.readouterr().err
    rc = main(["gap", str(FIXTURE), "--out", str(tmp_path / "o"), "--effects", "dead_time,friction"])
    assert rc == 2
    assert "unknown effects ['friction']" in capsys.readouterr().err
    rc = main(["gap", str(FIXTURE.with_name("gap_camera_example.csv")), "--header", "yes", "--out",
               str(tmp_path / "o")])  # a file without a header: its first line is data
    assert rc == 2
    assert "the first line is all numbers, i.e. data, not column names" in capsys.readouterr().err
    rc = main(["gap", str(FIXTURE.parent), "--out", str(tmp_path / "o")])
    assert rc == 2
    assert "is a folder, not a file" in capsys.readouterr().err
    rc = main(["gap", str(FIXTURE), "--columns", "time=time,commanded=foo,reported=bar", "--out", str(tmp_path / "o")])
    assert rc == 2
    assert "column 'foo' (commanded joint 0) not found; the columns are time, commanded[0]" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_a_log_too_short_to_split_is_a_clear_error_not_nan_figures(tmp_path, capsys):
    # Before, a 20 ms log gave "no effect needed" with NaN residuals and wrote its report.
    lines = FIXTURE.read_text().splitlines()
    first = next(i for i, line in enumerate(lines) if not line.startswith("#"))
    short = tmp_path / "short.csv"
    short.write_text("\n".join(lines[:first + 6]) + "\n")  # the header and 5 samples
    out = tmp_path / "gap"
    assert main(["gap", str(short), "--scenario", "lag", "--out", str(out), "--effects", FEW]) == 2
    err = capsys.readouterr().err
    assert "joint 0 has 5 readings to fit on and 0 held out" in err and "record a longer one" in err
    assert not out.exists()


@pytest.mark.parametrize("flag,value,message", [
    ("--min-improvement", "-0.1", "--min-improvement must be a fraction in \\[0, 1\\).*got -0.1"),
    ("--min-improvement", "5", "--min-improvement must be a fraction in \\[0, 1\\).*got 5.0"),
    ("--min-improvement", "1", "--min-improvement must be a fraction"),
    ("--min-improvement", "nan", "--min-improvement must be a fraction"),
    ("--max-effects", "0", "--max-effects must be an integer >= 1, got 0"),
    ("--max-effects", "-3", "--max-effects must be an integer >= 1, got -3"),
])
def test_gap_options_are_checked(tmp_path, capsys, flag, value, message):
    # Before, a negative --min-improvement accepted effects that made the held-out
    # residual worse, 5 always said "no effect needed", and --max-effects 0 was taken.
    import re

    out = tmp_path / "gap"
    assert main(["gap", str(FIXTURE), "--scenario", "lag", "--out", str(out), flag, value]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rtvla gap: error: ") and re.search(message, err) and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_gap_options_are_checked_in_the_library_too():
    from rtvla.analysis.gap import run_gap
    from rtvla.analysis.gap.fit import analyse_gap
    from rtvla.diagrams.scenario import load_scenario

    with pytest.raises(ValueError, match="--min-improvement must be a fraction in \\[0, 1\\)"):
        run_gap(FIXTURE, load_scenario("lag"), min_improvement=-0.2)
    with pytest.raises(ValueError, match="--max-effects must be an integer >= 1, got 2.5"):
        run_gap(FIXTURE, load_scenario("lag"), max_effects=2.5)
    with pytest.raises(ValueError, match="--max-effects must be an integer >= 1, got 0"):
        analyse_gap(None, None, max_effects=0)  # checked before the data are looked at


def test_report_never_says_minus_zero_percent():
    # Before: "would cut what remains by only -0.0 %" when the best further candidate did not cut it at all.
    from rtvla.analysis.gap import run_gap
    from rtvla.analysis.gap.report import markdown
    from rtvla.diagrams.scenario import load_scenario

    result = run_gap(FIXTURE, load_scenario("lag"), candidates=["dead_time", "lag_tau"], max_effects=2)
    assert result.found == ["dead_time"] and result.steps[-1].accepted is None
    best = result.steps[-1].candidates[0]
    for ratio, text in ((1.0004, "would not cut what remains."), (0.9996, "would not cut what remains."),
                        (0.95, "would cut what remains by only 5.0 %.")):
        best.test_rms = ratio * result.chosen.test_rms  # what the further set leaves of what the chosen one left
        md = markdown(result)
        assert f"Stopped: the best further candidate ({best.name}) {text}" in md
        assert "-0.0" not in md
    result.steps, result.chosen = result.steps[-1:], None  # as if nothing had been accepted: "No effect needed"
    best.ratio = 1.0004
    assert f"(the best, {best.name}, does not cut it)." in markdown(result)


def _fixture_with(tmp_path, name, change):
    """The example log with its position columns changed by ``change(frame)``."""
    import pandas as pd

    df = pd.read_csv(FIXTURE, comment="#")
    change(df)
    path = tmp_path / name
    df.to_csv(path, index=False)
    return path


def test_a_log_in_degrees_read_as_radians_is_an_error(tmp_path, capsys):
    # Before, 1e9-rad commands (or a log in degrees read as rad) were fitted without a word.
    def to_degrees(df):
        for c in df.columns[1:]:
            df[c] = np.degrees(df[c])

    path = _fixture_with(tmp_path, "deg.csv", to_degrees)
    out = tmp_path / "gap"
    assert main(["gap", str(path), "--scenario", "lag", "--out", str(out), "--effects", FEW]) == 2
    err = capsys.readouterr().err
    assert re.search(r"commanded joint 1 reaches -39\.\d+ rad at t = [\d.]+ s; beyond 12.6 rad \(two turns\) it is "
                     r"not a joint angle in rad: are the position units right\? \(--units position=deg", err), err
    assert not out.exists()
    # ... and read with its units it is the example again
    assert main(["gap", str(path), "--scenario", "lag", "--units", "position=deg", "--out", str(out),
                 "--max-effects", "1", "--effects", FEW]) == 0
    captured = capsys.readouterr()
    assert "found: dead_time" in captured.out and "warning" not in captured.err


def test_positions_outside_the_arms_limits_are_a_warning(tmp_path, capsys):
    def offset_joint_1(df):  # joint 1's limits are [-2.9, 0.2] rad
        for c in ("commanded[1]", "reported[1]"):
            df[c] = df[c] + 1.0

    path = _fixture_with(tmp_path, "offset.csv", offset_joint_1)
    out = tmp_path / "gap"
    assert main(["gap", str(path), "--scenario", "lag", "--out", str(out), "--max-effects", "1",
                 "--effects", FEW]) == 0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and all(line.startswith("rtvla gap: warning: ") for line in err)
    assert "commanded joint 1 spans" in err[0] and "reported joint 1 spans" in err[1]
    assert "outside the model arm's limits [-2.900, 0.200] rad" in err[0]
    md = (out / "gap.md").read_text()
    assert "## Warnings about the log" in md and "- commanded joint 1 spans" in md


def test_check_joint_range_alone():
    from rtvla.analysis.gap.data import ArmLog, check_joint_range

    t = [np.array([0.0, 1.0])]
    inside = ArmLog(t, [np.array([0.0, 0.5])], t, [np.array([0.0, 0.5])])
    assert check_joint_range(inside, [-1.0], [1.0]) == []
    assert check_joint_range(inside, [-1.0], [0.45]) == []  # within the margin
    assert len(check_joint_range(inside, [-1.0], [0.3])) == 2
    camera = ArmLog(t, [np.array([0.0, 0.5])], t, [np.array([0.0, 0.5])], t_camera=t, camera=[np.array([0.0, -20.0])])
    with pytest.raises(ValueError, match=r"camera joint 0 reaches -20 rad at t = 1 s"):
        check_joint_range(camera, [-1.0], [1.0])


def test_gap_cli_suggest_excitation_writes_a_trajectory(tmp_path, capsys):
    from rtvla.analysis.gap.excitation import read_excitation

    path = tmp_path / "excite.csv"
    rc = main(["gap", str(FIXTURE), "--scenario", "lag", "--out", str(tmp_path / "gap"), "--max-effects", "2",
               "--effects", "dead_time,lag_tau", "--suggest-excitation", str(path)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "excitation: the candidates' readings differ by" in out and f"wrote excitation {path}" in out
    t, q = read_excitation(path)
    assert q.shape[1] == 6 and t[0] == 0.0 and np.all(np.diff(t) > 0) and t[-1] >= 19.0
    assert main(["gap", str(FIXTURE), "--scenario", "lag", "--out", str(tmp_path / "gap2"),
                 "--suggest-excitation", str(tmp_path)]) == 2
    assert "--suggest-excitation" in capsys.readouterr().err

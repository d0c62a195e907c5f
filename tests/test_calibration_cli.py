"""``rtvla calibrate``: recordings in, a delays YAML a scenario accepts out."""

import subprocess
import sys
from pathlib import Path

import pytest

from rtvla.analysis.calibration.delays_yaml import delays_yaml, parse
from rtvla.analysis.calibration.estimate import Estimate
from rtvla.cli import main
from rtvla.diagrams.scenario import load_scenario

FIX = Path(__file__).resolve().parent / "fixtures"
TRUTH = {k: float(v) for k, v in (line.split(": ") for line in (FIX / "truth.yaml").read_text().splitlines()
                                  if line and not line.startswith("#"))}


def test_help_names_both_rigs():
    r = subprocess.run([sys.executable, "-m", "rtvla.cli", "calibrate", "sway", "--help"], capture_output=True,
                       text=True)
    assert r.returncode == 0
    for word in ("--columns", "--units", "--t-camera", "--led-frames", "--out", "--merge"):
        assert word in r.stdout
    assert main(["calibrate"]) == 2


def test_led_then_sway_film_build_one_delays_file(tmp_path, capsys):
    out = tmp_path / "delays.yaml"
    assert main(["calibrate", "led", str(FIX / "led_frames"), "--out", str(out)]) == 0
    assert main(["calibrate", "sway", str(FIX / "sway_frames"), "--led-frames", str(FIX / "sway_led_frames"),
                 "--out", str(out), "--merge"]) == 0
    printed = capsys.readouterr().out
    assert "screen_latency" in printed and "wrote" in printed
    text = out.read_text()
    assert "# +- " in text and "standard errors" in text and "not a scenario field: screen_latency" in text
    s = load_scenario("default", text)  # what `rtvla simulate --set "$(cat delays.yaml)"` does
    assert abs(s.delays.t_camera - TRUTH["led_t_camera"]) < 2e-4
    assert abs(s.delays.t_readout - TRUTH["led_t_readout"]) < 3e-4
    assert abs(s.delays.t_proprio - TRUTH["t_proprio"]) < 5e-4
    assert abs(s.plant.tau - TRUTH["tau"]) < 6e-4
    assert s.command.lag_mpc_args(s.plant.tau)["tau"] == s.plant.tau  # the MPC compensates the lag measured
    entries, _ = parse(text)
    assert set(entries) == {("delays", "t_camera"), ("delays", "t_readout"), ("delays", "t_proprio"),
                            ("plant", "tau")}  # one tau: the arm's


def test_sway_log(tmp_path, capsys):
    out = tmp_path / "d.yaml"
    assert main(["calibrate", "sway", str(FIX / "sway_log.csv"), "--columns",
                 "time=t_ms,commanded=cmd_deg,reported=pos_deg", "--units", "time=ms,position=deg",
                 "--frequency", "0.5", "--out", str(out)]) == 0
    s = load_scenario("lag", out.read_text())
    assert abs(s.plant.tau - TRUTH["tau"]) < 2e-4 and abs(s.delays.t_proprio - TRUTH["t_proprio"]) < 2e-4
    assert "split by the gain" in out.read_text()
    assert main(["calibrate", "sway", str(FIX / "sway_log.csv"), "--columns",
                 "time=t_ms,commanded=cmd_deg,reported=pos_deg", "--units", "time=ms,position=deg",
                 "--frequency", "0.5", "--t-proprio", str(TRUTH["t_proprio"]), "--out", str(out)]) == 0
    s = load_scenario("lag", out.read_text())
    assert abs(s.plant.tau - TRUTH["tau"]) < 2e-4 and s.delays.t_proprio == 0.05  # not re-estimated


@pytest.mark.parametrize("argv,message", [
    (["calibrate", "led", "nope"], "does not exist"),
    (["calibrate", "led", str(FIX / "sway_log.csv")], "frames folder '.*sway_log.csv' is a file, not a folder"),
    (["calibrate", "led", str(FIX / "led_frames"), "--layout", str(FIX)], "layout file '.*' is a folder, not a file"),
    (["calibrate", "sway", str(FIX / "sway_frames"), "--led-frames", str(FIX / "sway_log.csv")],
     "frames folder '.*sway_log.csv' is a file, not a folder"),
    (["calibrate", "sway", str(FIX / "sway_frames"), "--t-camera", "0.05", "--layout", str(FIX)],
     "layout file '.*' is a folder, not a file"),
    (["calibrate", "sway", str(FIX), "--t-camera", "0.05"], "is a folder, so it is read as a film of the sway, but "
     "it has no frames.csv; a joint log is given as its file"),
    (["calibrate", "sway", str(FIX / "sway_frames")], "needs the t_camera of the camera that filmed it"),
    (["calibrate", "sway", str(FIX / "sway_log.csv"), "--frequency", "0.5"], "needs --columns"),
    (["calibrate", "sway", str(FIX / "sway_log.csv"), "--columns", "time=t_ms,commanded=cmd,reported=pos_deg",
      "--frequency", "0.5"], "column 'cmd' \\(commanded\\) not found"),
    (["calibrate", "sway", str(FIX / "sway_log.csv"), "--columns", "time=t_ms,commanded=cmd_deg,reported=pos_deg",
      "--frequency", "0.5"], "cannot resolve a 0.5 Hz sinusoid .* right unit"),  # ms read as s
    (["calibrate", "sway", str(FIX / "sway_log.csv"), "--columns", "time=t_ms,commanded=cmd_deg,reported=t_ms",
      "--units", "time=ms", "--frequency", "0.5"], "reported: does not look like a 0.5 Hz sinusoid"),
])
def test_errors_are_one_line_not_a_traceback(tmp_path, capsys, argv, message):
    assert main(argv + ["--out", str(tmp_path / "d.yaml")]) == 2
    import re

    assert re.search(message, capsys.readouterr().err)
    assert not (tmp_path / "d.yaml").exists()


def test_broken_recordings_are_one_line_errors_naming_the_file(tmp_path, capsys):
    import shutil

    d = tmp_path / "frames"
    shutil.copytree(FIX / "led_frames", d)
    (d / "frame_00002.png").write_text("text, not a PNG\n")
    assert main(["calibrate", "led", str(d)]) == 2
    assert "frame_00002.png' is not a readable image" in capsys.readouterr().err
    shutil.copy(FIX / "led_frames" / "frame_00002.png", d / "frame_00002.png")
    (d / "layout.yaml").write_text("")
    assert main(["calibrate", "led", str(d)]) == 2
    assert "layout.yaml' is empty" in capsys.readouterr().err
    (d / "layout.yaml").unlink()
    (d / "frames.csv").write_text("")
    assert main(["calibrate", "led", str(d)]) == 2
    assert "frames.csv: the file is empty" in capsys.readouterr().err


FILM = ["calibrate", "sway", str(FIX / "sway_frames"), "--t-camera", "0.05"]
LOG_ARGS = ["calibrate", "sway", str(FIX / "sway_log.csv"), "--columns", "time=t_ms,commanded=cmd_deg,reported=pos_deg",
            "--units", "time=ms,position=deg", "--frequency", "0.5"]


@pytest.mark.parametrize("argv,message", [
    (FILM + ["--t-camera", "-0.01"], "--t-camera must be >= 0 \\(a delay, s\\), got -0.01"),
    (FILM + ["--t-camera-se", "-1"], "--t-camera-se must be >= 0"),
    (FILM + ["--servo-period", "0"], "--servo-period must be > 0 \\(a period, s\\), got 0.0"),
    (FILM + ["--frequency", "0"], "--frequency must be > 0"),  # was ignored for the layout's frequency
    (FILM + ["--time-phase", "nan"], "--time-phase must be finite"),
    # was "give --frequency", as if it were missing
    (LOG_ARGS + ["--frequency", "0"], "--frequency must be > 0 \\(the sway's frequency, Hz\\), got 0.0"),
    (LOG_ARGS + ["--servo-period", "-0.004"], "--servo-period must be > 0"),
    (LOG_ARGS + ["--t-proprio", "-1"], "--t-proprio must be >= 0 \\(a delay, s\\), got -1.0"),  # was about a phase lag
    (LOG_ARGS + ["--t-proprio", "0.05", "--t-proprio-se", "-0.001"], "--t-proprio-se must be >= 0"),
    (LOG_ARGS + ["--frequency", "inf"], "--frequency must be > 0"),
])
def test_numeric_sway_options_are_checked(tmp_path, capsys, argv, message):
    import re

    assert main(argv + ["--out", str(tmp_path / "d.yaml")]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err) and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "d.yaml").exists()


def test_a_zero_frequency_in_the_layout_is_named(tmp_path, capsys):
    import shutil

    d = tmp_path / "film"
    shutil.copytree(FIX / "sway_frames", d)
    text = (d / "layout.yaml").read_text()
    (d / "layout.yaml").write_text("\n".join("frequency: 0.0" if line.startswith("frequency:") else line
                                             for line in text.splitlines()) + "\n")
    assert main(["calibrate", "sway", str(d), "--t-camera", "0.05"]) == 2
    assert "layout.yaml': frequency must be > 0, got 0.0 (or give --frequency)" in capsys.readouterr().err


def test_a_log_without_motion(tmp_path, capsys):
    p = tmp_path / "still.csv"
    p.write_text("t,y,q\n" + "".join(f"{0.004 * i:.3f},0.1,0.1\n" for i in range(1000)))
    assert main(["calibrate", "sway", str(p), "--columns", "time=t,commanded=y,reported=q", "--frequency",
                 "0.5"]) == 2
    assert "commanded: no motion at 0.5 Hz" in capsys.readouterr().err


def test_yaml_rejects_non_scenario_fields_and_merges(capsys):
    e = Estimate("t_camera", 0.05, 1e-5, 10)
    with pytest.raises(ValueError, match="not a scenario field"):
        delays_yaml([Estimate("screen_latency", 0.03, 1e-5, 10)], "x")
    a = delays_yaml([e], "led")
    b = delays_yaml([Estimate("tau", 0.14, 1e-5, 10)], "sway", merge_into=a)
    s = load_scenario("default", b)
    assert s.delays.t_camera == 0.05 and s.plant.tau == 0.14 and ("command", "tau") not in parse(b)[0]
    # a file written when the MPC's tau was a field of its own (always equal to plant.tau): a new tau
    # replaces plant.tau, the old command.tau is dropped, the rest is kept
    old = "delays:\n  t_camera: 0.050000\nplant:\n  tau: 0.130000\ncommand:\n  tau: 0.130000\n"
    new = delays_yaml([Estimate("tau", 0.16, 1e-5, 10)], "sway", merge_into=old)
    assert set(parse(new)[0]) == {("delays", "t_camera"), ("plant", "tau")}
    assert "note: delays_yaml: the file merged into has command.tau (0.13)" in capsys.readouterr().err
    s = load_scenario("default", new)
    assert s.delays.t_camera == 0.05 and s.plant.tau == 0.16
    # ... and so does a merge that does not measure tau
    new = delays_yaml([Estimate("t_readout", 0.03, 1e-5, 10)], "led", merge_into=old)
    assert set(parse(new)[0]) == {("delays", "t_camera"), ("delays", "t_readout"), ("plant", "tau")}
    s = load_scenario("default", new)
    assert s.plant.tau == 0.13 and s.delays.t_readout == 0.03
    # a command.tau that differs from plant.tau (an MPC with another model than the arm) is refused
    with pytest.raises(ValueError, match="command.tau = 0.12.*plant: {tau: ...}"):
        delays_yaml([e], "led", merge_into="plant:\n  tau: 0.130000\ncommand:\n  tau: 0.120000\n")


def test_stamps_in_another_unit_are_a_warning_kept_with_the_numbers(tmp_path, capsys):
    # Before, --stamp-unit ms on stamps in seconds printed t_camera = 3.1 s without a word.
    out = tmp_path / "d.yaml"
    assert main(["calibrate", "led", str(FIX / "led_frames"), "--out", str(out)]) == 0
    assert "warning" not in capsys.readouterr().err and "warning" not in out.read_text()
    assert main(["calibrate", "led", str(FIX / "led_frames"), "--stamp-unit", "ms", "--out", str(out)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and all(line.startswith("rtvla calibrate: warning: LED film ") for line in err)
    assert "frame stamps are 3.33e-05 s apart" in err[0] and "is --stamp-unit right (read as 'ms')?" in err[0]
    assert "t_camera = 3.1" in err[1] and "outside a camera's plausible 0..1 s" in err[1]
    text = out.read_text()
    assert text.count("# warning (led): ") == 2
    assert load_scenario("default", text).delays.t_camera > 3.0  # written, as printed, with the warning beside it
    # a new calibration of the same rig replaces its warnings with its numbers; another rig's are kept
    assert main(["calibrate", "sway", str(FIX / "sway_log.csv"), "--columns",
                 "time=t_ms,commanded=cmd_deg,reported=pos_deg", "--units", "time=ms,position=deg",
                 "--frequency", "0.5", "--out", str(out), "--merge"]) == 0
    assert out.read_text().count("# warning (led): ") == 2
    assert main(["calibrate", "led", str(FIX / "led_frames"), "--out", str(out), "--merge"]) == 0
    text = out.read_text()
    assert "warning" not in text and abs(load_scenario("default", text).delays.t_camera - 0.057) < 0.002
    assert ("plant", "tau") in parse(text)[0]  # the sway's entries are kept

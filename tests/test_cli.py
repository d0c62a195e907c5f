"""The command line, as a user runs it."""

import json
import subprocess
import sys

import pandas as pd
import pytest

from rtvla.cli import main


def test_help_explains_every_command(capsys):
    assert main([]) == 2
    out = capsys.readouterr().out
    assert "simulate" in out and "scenarios" in out
    r = subprocess.run([sys.executable, "-m", "rtvla.cli", "simulate", "--help"], capture_output=True, text=True)
    assert r.returncode == 0
    for word in ("--scenario", "--set", "--out", "log.parquet", "summary.json"):
        assert word in r.stdout


def test_simulate_writes_the_episode(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--scenario", "lag", "--set", "{duration: 2.0}", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "tracking error" in printed and "wrote log" in printed
    for f in ("log.parquet", "chunks.parquet", "frames.parquet", "scenario.yaml", "summary.json"):
        assert (out / f).is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "lag" and summary["duration"] == 2.0
    assert len(pd.read_parquet(out / "log.parquet")) == 501
    assert "duration: 2.0" in (out / "scenario.yaml").read_text()


def test_bad_input_is_a_clear_error_not_a_traceback(tmp_path, capsys):
    assert main(["simulate", "--scenario", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown scenario 'nope'" in capsys.readouterr().err
    assert main(["simulate", "--set", "{camera: {fps: 0}}", "--out", str(tmp_path)]) == 2
    assert "scenario.camera.fps" in capsys.readouterr().err
    assert main(["simulate", "--set", "{speed: {fatcor: 2}}", "--out", str(tmp_path)]) == 2
    assert "unknown key 'speed.fatcor'" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_scenarios_lists_and_resolves(capsys):
    assert main(["scenarios", "--set", "{seed: 3}"]) == 2  # overrides without a scenario: not ignored
    assert "--set applies to a scenario: give its NAME" in capsys.readouterr().err
    assert main(["scenarios"]) == 0
    assert {"default", "lag", "fast3x"} <= set(capsys.readouterr().out.split())
    assert main(["scenarios", "fast3x", "--set", "{seed: 3}"]) == 0
    out = capsys.readouterr().out
    assert "factor: 3.0" in out and "seed: 3" in out


def _must_not_run(*args, **kwargs):
    raise AssertionError("the command started its work despite an unusable --out")


@pytest.mark.parametrize("argv, work", [
    (["simulate", "--scenario", "lag", "--out", "{file}"], "rtvla.diagrams.closed_loop.run"),
    (["simulate", "--scenario", "lag", "--out", "{file}/sub"], "rtvla.diagrams.closed_loop.run"),
    (["gap", "{fixtures}/gap_example.csv", "--scenario", "lag", "--out", "{file}"], "rtvla.analysis.gap.run_gap"),
    (["rollout", "--task", "latch", "--speed", "1", "--episodes", "1", "--mode", "rtc",
      "--out", "{file}/episodes.parquet"], "rtvla.analysis.rollout.rollout"),
    (["rollout", "--task", "latch", "--speed", "1", "--episodes", "1", "--mode", "rtc",
      "--out", "{folder}.csv"], "rtvla.analysis.rollout.rollout"),
    (["sweep", "--task", "latch", "--speeds", "1", "--delay-scale", "1", "--modes", "rtc", "--episodes", "1",
      "--out", "{file}"], "rtvla.analysis.sweep.sweep"),
    (["calibrate", "sway", "{fixtures}/sway_log.csv", "--columns", "time=t_ms,commanded=cmd_deg,reported=pos_deg",
      "--units", "time=ms,position=deg", "--frequency", "0.5", "--out", "{file}/delays.yaml"],
     "rtvla.analysis.calibration.command.run_sway"),
])
def test_an_unusable_out_is_a_clear_error_before_any_work(argv, work, tmp_path, monkeypatch, capsys):
    # Before, the work ran (a whole simulation, rollout or gap analysis) and
    # then the write failed with a traceback: its results were lost.
    from pathlib import Path

    module, name = work.rsplit(".", 1)
    monkeypatch.setattr(__import__(module, fromlist=[name]), name, _must_not_run)
    file = tmp_path / "a_file"
    file.write_text("not a folder")
    (tmp_path / "a_folder.csv").mkdir()
    fixtures = Path(__file__).parent / "fixtures"
    argv = [a.format(file=file, folder=tmp_path / "a_folder", fixtures=fixtures) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("rtvla: error: --out ") and "folder" in err, err
    assert file.read_text() == "not a folder"


@pytest.mark.parametrize("out", ["/proc/rtvla-nope", "/sys/rtvla-foo/bar"])
def test_an_out_the_system_refuses_is_refused_before_the_run(out, monkeypatch, capsys):
    # As root, permission bits say /proc and /sys are writable; the run then
    # ended in a traceback when it wrote its logs. A probe write refuses them.
    import rtvla.diagrams.closed_loop as closed_loop

    monkeypatch.setattr(closed_loop, "run", _must_not_run)
    assert main(["simulate", "--scenario", "lag", "--out", out]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"rtvla: error: --out {out!r} cannot be written"), err


def test_the_out_probe_leaves_nothing_behind(tmp_path):
    from rtvla.cli import _output_folder

    target = tmp_path / "a" / "b"
    assert _output_folder(target) == target
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "c").mkdir()
    _output_folder(tmp_path / "c")
    assert list((tmp_path / "c").iterdir()) == []


def test_summary_json_is_strict_json_with_null_where_a_figure_is_not_defined(tmp_path, capsys):
    # 0.1 s: the arm has not moved yet, so the lag that aligns the paths is not defined.
    out = tmp_path / "run"
    assert main(["simulate", "--scenario", "lag", "--set", "{duration: 0.1}", "--out", str(out), "--quiet"]) == 0

    def refuse(constant):
        raise AssertionError(f"{constant} is not JSON")

    summary = json.loads((out / "summary.json").read_text(), parse_constant=refuse)
    assert summary["lag"] is None and summary["splice_jump_ratio"] is None and summary["peak_velocity"] == 0.0
    assert isinstance(summary["tracking_rms"], float)


def test_simulate_says_a_task_outcome_and_a_policy_timeout(tmp_path, capsys):
    # The deadline (30 ms) passes before the first answer (~50 ms): the task fails with cause "policy timeout".
    argv = ["simulate", "--scenario", "latch", "--set", "{plant: {kind: lag}, executor: {deadline: 0.03}}",
            "--out", str(tmp_path / "latch"), "--quiet"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "pick_and_latch: failure at t = 0.036 s in phase to_piece0 (policy timeout)" in out
    assert "policy timeout at t = 0.036 s" in out and "lag not defined (the arm did not move)" in out
    # Without a task the timeout is in the summary and said too.
    argv = ["simulate", "--scenario", "lag", "--set", "{duration: 1, policy: {latency: {mean: 5}}}",
            "--out", str(tmp_path / "lag"), "--quiet"]
    assert main(argv) == 0
    assert "policy timeout at t = 0.504 s" in capsys.readouterr().out
    summary = json.loads((tmp_path / "lag" / "summary.json").read_text())
    assert summary["policy_timeout"] is True and summary["policy_timeout_time"] == 0.504
    assert main(["simulate", "--scenario", "lag", "--set", "{duration: 1}", "--out", str(tmp_path / "ok"),
                 "--quiet"]) == 0
    assert "policy timeout" not in capsys.readouterr().out
    summary = json.loads((tmp_path / "ok" / "summary.json").read_text())
    assert summary["policy_timeout"] is False and summary["policy_timeout_time"] is None


def test_sweep_figures_that_cannot_be_drawn_are_a_warning_on_stderr(tmp_path, monkeypatch, capsys):
    import pandas as pd

    from rtvla.analysis import sweep as sweep_module

    def fake_sweep(grid, out, **kwargs):  # the sweep's bookkeeping only: its episodes are the sweep tests' business
        assert kwargs["figures"] is True
        return sweep_module.SweepResult(table=pd.DataFrame(), summary=pd.DataFrame(), n_total=2, n_skipped=2,
                                        n_run=0, n_broken=0, missing=0,
                                        figure_error="several values of delay_scale: 1, 2")

    monkeypatch.setattr(sweep_module, "sweep", fake_sweep)
    out = tmp_path / "sw"
    assert main(["sweep", "--task", "latch", "--speeds", "1", "--delay-scale", "1,2", "--modes", "rtc",
                 "--episodes", "1", "--figures", "--quiet", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "no figures" not in captured.out
    assert captured.err.startswith("rtvla sweep: warning: no figures: several values of delay_scale: 1, 2")
    assert f"rtvla figures {out} --out DIR --where COLUMN=VALUE" in captured.err


def test_a_reader_that_goes_away_ends_without_a_traceback():
    # `rtvla scenarios default | head -1`: the reader closes the pipe; before, a BrokenPipeError traceback.
    import os
    import subprocess
    import sys

    r, w = os.pipe()
    os.close(r)  # the reader is gone before the first write
    try:
        p = subprocess.run([sys.executable, "-m", "rtvla.cli", "scenarios", "default"], stdout=w,
                           stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(w)
    assert p.returncode == 141 and "Traceback" not in p.stderr and "BrokenPipeError" not in p.stderr, p.stderr

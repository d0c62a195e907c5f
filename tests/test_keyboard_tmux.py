"""A person drives the throttle from the keyboard, in a real terminal (tmux), paced to the wall clock."""

import shutil
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pandas as pd
import pytest

pytestmark = pytest.mark.skipif(shutil.which("tmux") is None,
                                reason="tmux is not installed: the keyboard throttle needs a real terminal to test")

RTVLA = str(Path(sys.executable).with_name("rtvla"))


def _pane(session):
    return subprocess.run(["tmux", "capture-pane", "-p", "-t", session], capture_output=True, text=True).stdout


def _wait_for(session, text, limit=180.0):
    # A bound on waiting, not a timing assertion: the machine may be slow.
    end = time.monotonic() + limit
    while time.monotonic() < end:
        pane = _pane(session)
        if text in pane:
            return pane
        time.sleep(0.2)
    raise AssertionError(f"{text!r} never appeared in the terminal; it shows:\n{_pane(session)}")


def test_keys_typed_in_a_terminal_speed_the_robot_up(tmp_path):
    out = tmp_path / "run"
    session = f"rtvla-{uuid.uuid4().hex[:8]}"
    overrides = ("{plant: {kind: lag}, throttle: {kind: keyboard}, realtime_rate: 1.0, duration: 8.0}")
    # The pane stays open after rtvla ends (sleep), so that what it printed can be read.
    command = f"{RTVLA} simulate --scenario latch --set '{overrides}' --out {out}; echo RTVLA-DONE; sleep 600"
    subprocess.run(["tmux", "new-session", "-d", "-s", session, "-x", "160", "-y", "40", command], check=True)
    try:
        _wait_for(session, "simulate")  # the progress bar: the loop is running
        for _ in range(3):
            subprocess.run(["tmux", "send-keys", "-t", session, "+"], check=True)
        pane = _wait_for(session, "RTVLA-DONE")
    finally:
        subprocess.run(["tmux", "kill-session", "-t", session], capture_output=True)
    # Three notches up (keys read together may show as one change): 1.5 ** 0.75.
    assert "throttle 1.36x" in pane, pane
    log = pd.read_parquet(out / "log.parquet")
    throttle = log["throttle.value"].to_numpy()
    assert throttle[0] == 1.0 and throttle.max() == pytest.approx(1.5 ** 0.75)
    # The chunks taken after the keys ran faster than the demonstration.
    chunks = pd.read_parquet(out / "chunks.parquet")
    assert chunks["speed_factor"].max() == pytest.approx(1.5 ** 0.75)

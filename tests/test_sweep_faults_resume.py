"""A sweep under faults, killed mid-run (SIGKILL, no clean-up), resumes with nothing lost or redone."""

import os
import signal
import subprocess
import sys
import time

import pandas as pd

from rtvla.analysis.sweep import SweepGrid, sweep

# Every kind of fault at once, at rates that strike within 3 s; the grid adds a fifth.
FAULTS = ("{duration: 3.0, command: {kind: mpc}, executor: {deadline: 3.0}, faults: {camera_drop: {rate: 0.3}, "
          "reading_drop: {rate: 0.3}, inference_stall: {rate: 0.2}, malformed_chunk: {rate: 0.3}, "
          "mpc_failure: {rate: 0.1}}}")
ARGS = ["--task", "latch", "--speeds", "2", "--seeds", "0-3", "--plant", "lag", "--grid",
        "faults.server_silence.rate=0,0.5", "--set", FAULTS, "--jobs", "2", "--quiet"]
CLOCK = ["wall_time", "realtime_factor"]


def _rtvla(out, *extra):
    return [sys.executable, "-c", "import sys; from rtvla.cli import main; sys.exit(main(sys.argv[1:]))",
            "sweep", *ARGS, *extra, "--out", str(out)]


def test_a_killed_faulted_sweep_resumes_with_nothing_lost_or_redone(tmp_path):
    out = tmp_path / "killed"
    proc = subprocess.Popen(_rtvla(out), start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    store = out / "episodes"
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and len(list(store.glob("*.json"))) < 2 and proc.poll() is None:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its workers, mid-episode
    proc.wait()
    done = {f.name: (f.stat().st_mtime_ns, f.read_bytes()) for f in store.glob("*.json")}
    assert 2 <= len(done) < 8, "the kill should land with some episodes finished and some not"

    assert subprocess.run(_rtvla(out), stdout=subprocess.DEVNULL).returncode == 0
    files = {f.name: f for f in store.glob("*.json")}
    assert len(files) == 8
    for name, (mtime, content) in done.items():  # finished before the kill: not run again
        assert files[name].stat().st_mtime_ns == mtime and files[name].read_bytes() == content

    grid = SweepGrid(tasks=("latch",), speeds=(2.0,), fields=(("faults.server_silence.rate", (0, 0.5)),),
                     seeds=(0, 1, 2, 3), plant="lag", overrides=FAULTS)
    clean = sweep(grid, tmp_path / "clean", jobs=2, progress=False).table
    resumed = pd.read_parquet(out / "episodes.parquet")
    assert resumed["n_faults"].gt(0).all()  # every episode ran under faults
    pd.testing.assert_frame_equal(resumed.drop(columns=CLOCK), clean.drop(columns=CLOCK))

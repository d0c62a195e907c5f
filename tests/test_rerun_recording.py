"""rerun recordings of an episode, read back with rerun's own reader."""

import numpy as np
import pytest

from rtvla.cli import main
from rtvla.diagrams.closed_loop import run
from rtvla.diagrams.logs import save_episode
from rtvla.diagrams.scenario import load_scenario

pytest.importorskip("rerun", reason='rerun-sdk is not installed (pip install "rtvla[viz]")')

from rtvla.analysis.rerun_recording import PER_TICK, read_counts, trace_run_dir  # noqa: E402


@pytest.fixture(scope="module")
def episode(tmp_path_factory):
    r = run(load_scenario("fixture", "{plant: {kind: lag}, duration: 1.5, seed: 3}"))
    out = tmp_path_factory.mktemp("run")
    save_episode(r, out)
    return r, out


def test_trace_writes_every_signal_with_its_samples(episode, tmp_path):
    r, out = episode
    path = tmp_path / "episode.rrd"
    written = trace_run_dir(out, path)
    got = read_counts(path)
    assert got == written
    ticks = len(r.log)
    for i in range(6):
        for kind in PER_TICK:
            assert got[f"joint{i}/{kind}"] == ticks
    received = r.chunks.loc[r.chunks["step"] >= 0, "chunk_id"].nunique()
    spliced = r.summary["n_chunks"]
    assert received >= 4 and spliced >= 4
    assert got["chunks/joint0"] == got["chunks/joint5"] == received
    assert got["splice/jump"] == got["splice/late"] == got["joint3/splice"] == spliced
    assert got["inference/busy"] == ticks and got["inference/latency"] == received
    assert got["camera/index"] == len(r.frames) and got["camera/content/c38"] == len(r.frames)
    assert "camera/content/c39" not in got  # 6 joints + 11 objects x 3
    assert got["speed/factor"] >= spliced and got["task/progress"] == ticks


def test_simulate_rrd_and_trace_of_a_missing_run(tmp_path, capsys):
    path = tmp_path / "sim.rrd"
    assert main(["simulate", "--scenario", "default", "--set", "{plant: {kind: lag}, duration: 0.5}", "--quiet",
                 "--out", str(tmp_path / "run"), "--rrd", str(path)]) == 0
    got = read_counts(path)
    assert got["joint0/true"] == got["joint0/commanded"] == 126  # ticks 0, 4 ms, ..., 0.5 s
    assert "task/progress" not in got
    assert main(["trace", str(tmp_path / "nothing"), "--rrd", str(tmp_path / "x.rrd")]) == 2
    assert "not a run folder of `rtvla simulate --out`: no log.parquet" in capsys.readouterr().err

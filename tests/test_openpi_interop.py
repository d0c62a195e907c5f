"""Interop with the published openpi-client, in a venv of its own (numpy < 2):

- its WebsocketClientPolicy against ``rtvla serve`` (a subprocess): the
  metadata, 50 inferences, every action equal to the in-process model's;
- a minimal openpi-style server written with its own msgpack_numpy drives an
  rtvla episode through ``policy.kind: remote`` with the measured clock.

Loopback only; both servers stop by themselves (after one connection, or
their lifetime), and are killed if a test fails first. Skipped, with pip's
words, only where openpi-client cannot be installed."""

import json
import queue
import subprocess
import sys
import threading

import numpy as np
import pytest

from rtvla.analysis import openpi_env
from rtvla.analysis.bench_serve import observation_stream, save_stream
from rtvla.diagrams.chunk_models import initial_q
from rtvla.diagrams.closed_loop import run
from rtvla.diagrams.scenario import load_scenario



@pytest.fixture(scope="module")
def openpi_python():
    try:
        return openpi_env.python()
    except openpi_env.OpenpiEnvError as e:
        pytest.skip(f"openpi-client {openpi_env.VERSION} cannot be installed here: {e}")


class Process:
    """A server subprocess whose first line says its URL; killed on exit if still running."""

    def __init__(self, cmd):
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))
        self.lines.put(None)

    def url(self, timeout=120.0):
        seen = []
        while True:
            line = self.lines.get(timeout=timeout)
            if line is None:
                raise AssertionError("the server ended before it said its URL:\n" + "\n".join(seen))
            seen.append(line)
            if "ws://127.0.0.1:" in line:
                return "ws://" + line.split("ws://")[1].split()[0]

    def finish(self, timeout=60.0) -> list[str]:
        """Wait for it to stop by itself; its remaining output."""
        self.proc.wait(timeout=timeout)
        out = []
        while (line := self.lines.get(timeout=5)) is not None:
            out.append(line)
        return out

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)


def test_openpi_client_against_rtvla_serve(openpi_python, tmp_path):
    s = load_scenario("fixture")
    stream, expected = observation_stream(s)
    save_stream(stream, s, tmp_path / "obs.npz")
    with Process([sys.executable, "-m", "rtvla.cli", "serve", "--scenario", "fixture", "--port", "0",
                  "--max-connections", "1", "--lifetime", "300"]) as server:
        url = server.url()
        client = subprocess.run([str(openpi_python), str(openpi_env.SCRIPTS / "client_run.py"), url,
                                 str(tmp_path / "obs.npz"), str(tmp_path / "out.npz")],
                                capture_output=True, text=True, timeout=300)
        assert client.returncode == 0, client.stderr
        tail = server.finish()
    assert "stopped after 1 connection(s), 50 inference(s)" in "\n".join(tail)
    out = np.load(tmp_path / "out.npz")
    meta = json.loads(str(out["metadata"]))
    assert meta["server"] == "rtvla" and meta["policy"] == "surrogate" and meta["task"] == "place_into_fixture"
    assert (meta["horizon"], meta["action_dim"], meta["dt_demo"]) == (50, 6, 0.025)
    assert out["actions"].shape == (50, 50, 6) and out["actions"].dtype == np.float64
    np.testing.assert_array_equal(out["actions"], expected)  # bit for bit: the same model on the same inputs
    assert np.all(out["infer_ms"] > 0)


def test_openpi_style_server_drives_an_rtvla_episode(openpi_python):
    goal = [0.3, 0.2, -0.4, 0.1, 0.5, -0.2]
    step = 0.004
    with Process([str(openpi_python), str(openpi_env.SCRIPTS / "openpi_style_server.py"), "--horizon", "50", "--action-dim", "6",
                  "--step", str(step), "--goal", ",".join(map(str, goal)), "--lifetime", "300"]) as server:
        url = server.url()
        r = run(load_scenario("default", "{plant: {kind: lag}, duration: 2.0, "
                              "policy: {kind: remote, url: '%s', latency: measured}}" % url))
        tail = server.finish()
    assert f"inferences {r.summary['n_inferences']}" in tail
    assert r.summary["n_chunks"] >= 4 and r.summary["n_rejected_chunks"] == 0 and not r.summary["policy_timeout"]
    assert "policy_failures" not in r.summary
    q = r.chunks[[f"q[{i}]" for i in range(6)]].to_numpy()
    for _, rows in r.chunks.groupby("chunk_id"):
        w = q[rows.index]
        i = rows["step"].to_numpy()[:, None]
        np.testing.assert_allclose(w, w[0] + np.clip(np.array(goal) - w[0], -i * step, i * step), atol=1e-15)
    lat = r.log["policy.last_latency"].to_numpy()
    assert lat.max() > 0 and np.isfinite(lat).all()  # measured round trips were charged
    # The arm went toward the goal.
    q_end = r.log[[f"plant.q[{i}]" for i in range(6)]].to_numpy()[-1]
    assert np.linalg.norm(q_end - goal) < np.linalg.norm(initial_q(load_scenario("default")) - goal)

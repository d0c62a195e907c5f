"""policy.kind remote and rtvla serve, in this process: the protocol, the two
clocks, and every way a server can fail (loopback only; every server is
stopped by the test that started it)."""

import threading
import time

import msgpack
import numpy as np
import pandas as pd
import pytest
import websockets.sync.server

from rtvla.diagrams.closed_loop import run
from rtvla.diagrams.policy_server import PolicyServer
from rtvla.diagrams.scenario import ScenarioError, load_scenario
from rtvla.models.openpi_codec import packb, unpackb

FAST = "{plant: {kind: lag}, duration: 1.5}"


class Served:
    """A server on 127.0.0.1 in a thread, shut down on exit."""

    def __init__(self, server, url):
        self.server, self.url = server, url
        self.thread = threading.Thread(target=server.serve_forever, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.server.shutdown()
        self.thread.join(timeout=10)


def policy_server(scenario):
    s = PolicyServer(scenario, "127.0.0.1", 0)
    return Served(s, s.url)


def fake_server(mode, horizon=50, n=6, after=2, delay=0.0):
    """An openpi-style server that answers ``after`` requests well (hold at
    q_start) and then misbehaves as ``mode`` says."""
    calls = []

    def handle(ws):
        ws.send(packb({"server": "fake", "horizon": horizon, "action_dim": n}))
        while True:
            try:
                obs = unpackb(ws.recv())
            except websockets.exceptions.ConnectionClosed:
                return
            calls.append(obs)
            good = {"actions": np.tile(np.asarray(obs["plan/q_start"]), (horizon, 1))}
            if len(calls) <= after:
                ws.send(packb(good))
                continue
            if mode == "disconnect":
                ws.close()
                return
            if mode == "slow":
                time.sleep(delay)
                ws.send(packb(good))
            elif mode == "no_actions":
                ws.send(packb({"server_timing": {"infer_ms": 1.0}}))
            elif mode == "wrong_shape":
                ws.send(packb({"actions": np.zeros((horizon - 1, n))}))
            elif mode == "nan":
                a = good["actions"].copy()
                a[3, 2] = np.nan
                ws.send(packb({"actions": a}))
            elif mode == "not_msgpack":
                ws.send(b"\xc1\xc1 not msgpack")
            elif mode == "text":
                ws.send("Traceback (most recent call last): boom")

    server = websockets.sync.server.serve(handle, "127.0.0.1", 0, compression=None, max_size=None)
    served = Served(server, f"ws://127.0.0.1:{server.socket.getsockname()[1]}")
    served.calls = calls
    return served


def remote(url, extra=""):
    return load_scenario("default", "{plant: {kind: lag}, duration: 1.5, policy: {kind: remote, url: '%s'%s}}"
                         % (url, extra))


def test_codec_is_openpis_layout():
    a = np.arange(6, dtype=np.float32).reshape(2, 3)
    raw = msgpack.unpackb(packb({"a": a, "x": np.float32(2.5)}))  # (a float64 is a float: packed plain)
    assert raw["a"] == {b"__ndarray__": True, b"data": a.tobytes(), b"dtype": "<f4", b"shape": [2, 3]}
    assert raw["x"] == {b"__npgeneric__": True, b"data": 2.5, b"dtype": "<f4"}
    back = unpackb(packb({"a": a, "x": np.float64(2.5), "s": "hi"}))
    assert back["a"].dtype == np.float32 and np.array_equal(back["a"], a) and back["x"] == 2.5 and back["s"] == "hi"
    with pytest.raises(ValueError, match="unsupported dtype"):
        packb(np.array([object()]))


def test_modelled_clock_gives_the_in_process_episode_exactly():
    local = load_scenario("fixture", FAST)
    with policy_server(local) as srv:
        far = run(load_scenario("fixture", FAST[:-1] + ", policy: {kind: remote, url: '%s'}}" % srv.url))
    near = run(local)
    assert far.summary["n_chunks"] >= 4
    assert srv.server.inferences == far.summary["n_inferences"]
    pd.testing.assert_frame_equal(far.log, near.log)
    pd.testing.assert_frame_equal(far.chunks, near.chunks)


def test_measured_clock_charges_the_round_trip():
    local = load_scenario("default", FAST)
    with policy_server(local) as srv:
        r = run(load_scenario("default", FAST[:-1] + ", policy: {kind: remote, url: '%s', latency: measured}}"
                              % srv.url))
    lat = r.log["policy.last_latency"].to_numpy()
    served = np.unique(lat[lat > 0])
    assert r.summary["n_chunks"] >= 4 and r.summary["n_rejected_chunks"] == 0
    # Each charged latency is a real round trip: positive, far below the modelled 50 ms on loopback
    # for the scripted follower, and not all the same.
    assert served.size >= 3 and served.min() > 0 and served.max() < 0.5


@pytest.mark.parametrize("mode, reason", [
    ("no_actions", "has no 'actions'"),
    ("wrong_shape", "shape (49, 6), expected"),
    ("nan", "actions[3, 2] is nan"),
    ("not_msgpack", "not msgpack"),
    ("text", "sent text, not msgpack"),
])
def test_a_malformed_answer_is_a_rejected_chunk_with_its_reason(mode, reason):
    with fake_server(mode) as srv:
        r = run(remote(srv.url))
    assert r.summary["n_chunks"] == 2 and r.summary["n_rejected_chunks"] >= 1
    rejected = r.chunks.loc[r.chunks["rejected"] != "", "rejected"]
    assert rejected.str.contains(reason, regex=False).all()
    assert rejected.str.startswith("policy bad answer: ").all()
    assert reason in r.summary["policy_failures"]


def test_a_disconnect_is_a_policy_timeout():
    with fake_server("disconnect") as srv:
        r = run(remote(srv.url))
    assert r.summary["n_chunks"] == 2 and r.summary["policy_timeout"]
    assert "no answer: the connection to" in r.summary["policy_failures"]


def test_no_answer_within_the_timeout_is_a_policy_timeout():
    with fake_server("slow", delay=1.0) as srv:
        r = run(remote(srv.url, ", timeout: 0.2"))
    assert r.summary["n_chunks"] == 2 and r.summary["policy_timeout"]
    assert "did not answer within 0.2 s" in r.summary["policy_failures"]


def test_a_measured_answer_past_the_deadline_is_rejected_as_late():
    with fake_server("slow", delay=0.3) as srv:
        r = run(load_scenario("default", "{plant: {kind: lag}, duration: 1.5, executor: {deadline: 0.1}, "
                              "policy: {kind: remote, url: '%s', latency: measured}}" % srv.url))
    assert r.summary["policy_timeout"] and r.summary["n_chunks"] == 2
    assert r.chunks["rejected"].str.contains("came after the policy deadline").any()


def test_scenario_fields():
    with pytest.raises(ScenarioError, match="policy.url must be ws://HOST:PORT"):
        load_scenario("default", "{policy: {kind: remote}}")
    with pytest.raises(ScenarioError, match="'measured' needs policy.kind remote"):
        load_scenario("default", "{policy: {latency: measured}}")
    with pytest.raises(ScenarioError, match="policy.url is for policy.kind remote only"):
        load_scenario("default", "{policy: {url: 'ws://127.0.0.1:1'}}")
    s = load_scenario("fixture", "{policy: {kind: remote, url: 'ws://127.0.0.1:9', latency: measured}}")
    assert s.policy.latency.kind == "measured" and s.task.name == "place_into_fixture"


def test_an_unreachable_server_is_a_scenario_error_before_the_run():
    with pytest.raises(ScenarioError, match="policy.url: RemotePolicy: cannot connect to ws://127.0.0.1:9"):
        run(remote("ws://127.0.0.1:9"))


def test_a_server_of_another_horizon_is_refused():
    with fake_server("slow", horizon=10) as srv:
        with pytest.raises(ScenarioError, match="horizon = 10, the scenario expects 50"):
            run(remote(srv.url))


def test_serve_refuses_a_remote_scenario_and_answers_a_bad_observation_with_text():
    with pytest.raises(ScenarioError, match="serves a local model"):
        PolicyServer(load_scenario("default", "{policy: {kind: remote, url: 'ws://127.0.0.1:9'}}"), port=0)
    import websockets.sync.client

    with policy_server(load_scenario("default")) as srv:
        with websockets.sync.client.connect(srv.url) as ws:
            meta = unpackb(ws.recv(timeout=5))
            assert meta["horizon"] == 50 and meta["action_dim"] == 6 and meta["policy"] == "scripted"
            ws.send(packb({"observation/state": np.zeros(6)}))
            error = ws.recv(timeout=5)
    assert isinstance(error, str) and "observation has no 'plan/q_start'" in error

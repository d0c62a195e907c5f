"""``rtvla serve``: one of rtvla's chunk models behind openpi's websocket protocol.

The server side of ``rtvla.models.remote_policy`` (whose docstring lists the
observation keys), and of any openpi client (``openpi_client``'s
``WebsocketClientPolicy``). As openpi's ``WebsocketPolicyServer``: on each
connection the metadata map is sent first; then every observation message
gets one answer ``{"actions": (H, n) float64, "server_timing": {"infer_ms",
"prev_total_ms"}, "policy_timing": {"infer_ms"}}``; a message that cannot be
answered gets the error as a text frame and the connection is closed (code
1011). ``GET /healthz`` answers ``OK``.

Each connection gets a fresh model (the surrogate VLA or the scripted
follower of the scenario, ``rtvla.diagrams.chunk_models.local_chunk_model``):
a connection is an episode, and the surrogate's belief starts empty.

Observation keys read: ``observation/state`` (n,) rad, required;
``observation/frame`` (n + 3K,) the frame content, optional (the surrogate
holds until it has seen one); ``plan/s_start`` (s) and ``plan/q_start``
(n,) rad, required; ``prompt`` and ``observation/image`` are accepted and not
used (the models read the frame content, not pixels).
"""

from __future__ import annotations

import http
import threading
import time
import traceback

import numpy as np
import websockets.exceptions
import websockets.sync.server

from rtvla.diagrams.chunk_models import local_chunk_model, prompt
from rtvla.diagrams.scenario import Scenario, ScenarioError
from rtvla.models import arm
from rtvla.models.openpi_codec import packb, unpackb


class ObservationError(ValueError):
    """An observation the model cannot be asked with; the message names the key."""


def metadata(s: Scenario) -> dict:
    """What the server says first on every connection."""
    return {"server": "rtvla", "policy": "surrogate" if s.task.name else "scripted", "scenario": s.name,
            "task": s.task.name, "prompt": prompt(s), "seed": s.seed, "horizon": s.policy.horizon,
            "action_dim": arm.NUM_JOINTS, "dt_demo": s.policy.dt_demo, "actions": "joint_position_rad",
            "observation_keys": ["observation/state", "observation/frame", "plan/s_start", "plan/q_start",
                                 "prompt"]}


def _vector(obs: dict, key: str, size: int | None, required: bool = True):
    if key not in obs:
        if required:
            raise ObservationError(f"observation has no {key!r} (keys: {sorted(map(str, obs))})")
        return None
    try:
        v = np.asarray(obs[key], dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ObservationError(f"observation[{key!r}] is not an array of numbers") from None
    if size is not None and v.size != size:
        raise ObservationError(f"observation[{key!r}] has {v.size} values, expected {size}")
    if not np.isfinite(v).all():
        raise ObservationError(f"observation[{key!r}] is not finite")
    return v


def infer(model, obs) -> np.ndarray:
    """(H, n) actions of ``model`` for one decoded observation map."""
    if not isinstance(obs, dict):
        raise ObservationError(f"an observation must be a map, got {type(obs).__name__}")
    n = model.num_joints
    state = _vector(obs, "observation/state", n)
    q_start = _vector(obs, "plan/q_start", n)
    s_start = _vector(obs, "plan/s_start", 1)[0]
    frame = _vector(obs, "observation/frame", None, required=False)
    return np.asarray(model.make_chunk(s_start=s_start, q_start=q_start, frame_content=frame,
                                       reading=np.concatenate([[np.nan], state])), dtype=np.float64)


class PolicyServer:
    """Serve ``scenario``'s chunk model on ``host:port`` (0: any free port, see ``port``).

    ``max_connections`` > 0: stop after that many connections have closed;
    ``lifetime`` > 0: stop after that many wall-clock seconds."""

    def __init__(self, scenario: Scenario, host: str = "127.0.0.1", port: int = 8000, max_connections: int = 0,
                 lifetime: float = 0.0):
        if scenario.policy.kind == "remote":
            raise ScenarioError("scenario.policy.kind is 'remote': rtvla serve serves a local model "
                                "(the surrogate on a task, or the scripted follower)")
        self.scenario = scenario
        self.metadata = metadata(scenario)
        self.max_connections = int(max_connections)
        self.lifetime = float(lifetime)
        self.connections = 0
        self.inferences = 0
        self._lock = threading.Lock()
        self._server = websockets.sync.server.serve(self._handle, host, port, compression=None, max_size=None,
                                                    process_request=self._health)
        self.host, self.port = self._server.socket.getsockname()[:2]

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    @staticmethod
    def _health(connection, request):
        if request.path == "/healthz":
            return connection.respond(http.HTTPStatus.OK, "OK\n")
        return None

    def serve_forever(self) -> None:
        if self.lifetime > 0:
            timer = threading.Timer(self.lifetime, self.shutdown)
            timer.daemon = True
            timer.start()
        self._server.serve_forever()

    def shutdown(self) -> None:
        self._server.shutdown()

    def _handle(self, ws) -> None:
        model = local_chunk_model(self.scenario)
        try:
            ws.send(packb(self.metadata))
            prev_total = None
            while True:
                try:
                    message = ws.recv()
                except websockets.exceptions.ConnectionClosed:
                    break
                start = time.monotonic()
                try:
                    t0 = time.monotonic()
                    actions = infer(model, unpackb(message) if isinstance(message, bytes) else message)
                    infer_ms = (time.monotonic() - t0) * 1e3
                except Exception:  # as openpi's server: the error as text, then close
                    ws.send(traceback.format_exc())
                    ws.close(code=1011, reason="Internal server error. Traceback included in previous frame.")
                    break
                timing = {"infer_ms": infer_ms}
                if prev_total is not None:  # the previous answer's total, send included (as openpi)
                    timing["prev_total_ms"] = prev_total * 1e3
                ws.send(packb({"actions": actions, "server_timing": timing, "policy_timing": {"infer_ms": infer_ms}}))
                with self._lock:
                    self.inferences += 1
                prev_total = time.monotonic() - start
        except websockets.exceptions.ConnectionClosed:
            pass
        finally:
            with self._lock:
                self.connections += 1
                done = 0 < self.max_connections <= self.connections
            if done:  # shut down from another thread: this one is the server's
                threading.Thread(target=self.shutdown, daemon=True).start()

"""RemotePolicy: a chunk model that asks a policy server over openpi's protocol.

The protocol (openpi's ``serve_policy.py`` / ``openpi-client``): a websocket
carrying msgpack messages with numpy arrays (``rtvla.models.openpi_codec``).
The server sends its metadata (a map) as the first message after the
connection opens; then every observation map sent gets back one map holding
``actions`` of shape (horizon, action_dim), and the server's timing. A server
that fails sends a text frame (its traceback) and closes.

What rtvla sends per request (keys in openpi's style; rtvla's ``serve`` and
any server that reads them):

- ``observation/state`` (n,) float64: the joint reading paired with the frame (rad).
- ``observation/frame`` (n + 3K,) float64: the camera frame's content, the
  arm's joints at the exposure (rad) then each task object's position (m, xyz,
  in the task's object order); absent before the first frame has arrived.
- ``plan/s_start`` float64 (s) and ``plan/q_start`` (n,) float64 (rad): where
  the plan will be when the chunk starts (the end of the prefix that runs
  while the policy thinks); the chunk's waypoint 0 should be ``q_start``.
- ``prompt`` str: the instruction (the task's name, or "follow the demonstration").

The answer's ``actions`` are (H, n) joint positions (rad) at the
demonstration step, any float dtype. Failures are raised as
``rtvla.models.policy_errors``: ``NoAnswer`` (connection closed or lost, no
answer within ``timeout`` s of wall-clock time; the connection is then closed,
since an answer still in flight would be read as the next one's) and
``BadAnswer`` (text instead of msgpack, not msgpack, no ``actions``, wrong
shape, non-finite).

Args:
    url: ``ws://HOST:PORT``.
    horizon, num_joints, dt_demo: the chunk shape and step the scenario expects.
    prompt: sent with every observation.
    timeout: wall-clock seconds to wait for one answer.
    connect_timeout: wall-clock seconds to wait for the connection and metadata.
"""

from __future__ import annotations

import contextlib
import math
import time

import numpy as np
import websockets.exceptions
import websockets.sync.client

from rtvla.models.openpi_codec import packb, unpackb
from rtvla.models.policy_errors import BadAnswer, NoAnswer


class RemotePolicyError(ConnectionError):
    """The server cannot be reached or its metadata is unusable (before the run)."""


class RemotePolicy:
    def __init__(self, url: str, horizon: int, num_joints: int, dt_demo: float, prompt: str = "",
                 timeout: float = 10.0, connect_timeout: float = 10.0):
        if not (isinstance(url, str) and url.startswith(("ws://", "wss://"))):
            raise ValueError(f"RemotePolicy: url must start with ws:// or wss://, got {url!r}")
        if not (math.isfinite(timeout) and timeout > 0):
            raise ValueError(f"RemotePolicy: timeout must be a finite number > 0 s, got {timeout!r}")
        self.url = url
        self.horizon = int(horizon)
        self.num_joints = int(num_joints)
        self.dt_demo = float(dt_demo)
        self.prompt = prompt
        self.timeout = float(timeout)
        self.last_round_trip = math.nan  # s, wall clock, of the last answered request
        self.last_server_timing = {}
        self._ws = None
        self._stack = contextlib.ExitStack()  # the connection is a context manager; close() exits it
        try:
            # As openpi-client connects: no compression, no message size limit.
            self._ws = self._stack.enter_context(websockets.sync.client.connect(
                url, compression=None, max_size=None, open_timeout=connect_timeout))
            first = self._ws.recv(timeout=connect_timeout)
        except (OSError, TimeoutError, websockets.exceptions.WebSocketException) as e:
            self.close()
            raise RemotePolicyError(f"RemotePolicy: cannot connect to {url}: {type(e).__name__}: {e}") from None
        try:
            self.metadata = unpackb(first) if isinstance(first, bytes) else None
        except Exception:  # any decoding failure means the same thing here
            self.metadata = None
        if not isinstance(self.metadata, dict):
            self.close()
            raise RemotePolicyError(f"RemotePolicy: {url} did not send a msgpack map of metadata first "
                                    f"(got {first[:80]!r}): not an openpi policy server")
        for key, want in (("horizon", self.horizon), ("action_dim", self.num_joints)):
            got = self.metadata.get(key)
            if got is not None and int(got) != want:
                self.close()
                raise RemotePolicyError(f"RemotePolicy: {url} serves chunks with {key} = {got}, the scenario "
                                        f"expects {want} (policy.horizon / the arm's joints)")

    def close(self) -> None:
        self._ws = None
        self._stack.close()

    def observation(self, s_start, q_start, frame_content, reading) -> dict:
        """The observation map sent for one request (keys: module docstring)."""
        obs = {"observation/state": np.asarray(reading, np.float64)[1:].copy(),
               "plan/s_start": np.float64(s_start),
               "plan/q_start": np.asarray(q_start, np.float64).copy(),
               "prompt": self.prompt}
        if frame_content is not None:
            obs["observation/frame"] = np.asarray(frame_content, np.float64).copy()
        return obs

    def make_chunk(self, s_start: float, q_start, frame_content, reading) -> np.ndarray:
        """(H, n) waypoints from the server; raises ``NoAnswer`` / ``BadAnswer``."""
        if self._ws is None:
            raise NoAnswer(f"the connection to {self.url} was closed earlier")
        data = packb(self.observation(s_start, q_start, frame_content, reading))
        start = time.perf_counter()
        try:
            self._ws.send(data)
            reply = self._ws.recv(timeout=self.timeout)
        except TimeoutError:
            self.close()
            raise NoAnswer(f"{self.url} did not answer within {self.timeout} s (wall clock)") from None
        except (OSError, websockets.exceptions.WebSocketException) as e:
            self.close()
            raise NoAnswer(f"the connection to {self.url} was lost: {type(e).__name__}: {e}") from None
        self.last_round_trip = time.perf_counter() - start
        return self._actions(reply)

    def _actions(self, reply) -> np.ndarray:
        if isinstance(reply, str):  # an openpi server's traceback, sent before it closes
            raise BadAnswer(f"the server sent text, not msgpack: {reply[:300]!r}")
        try:
            answer = unpackb(reply)
        except Exception as e:  # msgpack raises several types for bytes that are not msgpack
            raise BadAnswer(f"the answer is not msgpack ({type(e).__name__}: {e})") from None
        if not isinstance(answer, dict) or "actions" not in answer:
            keys = sorted(map(str, answer)) if isinstance(answer, dict) else type(answer).__name__
            raise BadAnswer(f"the answer has no 'actions' (got {keys})")
        self.last_server_timing = answer.get("server_timing", {})
        try:
            actions = np.asarray(answer["actions"], dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise BadAnswer(f"the answer's 'actions' are not an array of numbers ({e})") from None
        want = (self.horizon, self.num_joints)
        if actions.shape != want:
            raise BadAnswer(f"the answer's 'actions' have shape {actions.shape}, expected (horizon, action_dim) "
                            f"= {want}")
        if not np.isfinite(actions).all():
            i, j = (int(x) for x in np.argwhere(~np.isfinite(actions))[0])
            raise BadAnswer(f"the answer's actions[{i}, {j}] is {float(actions[i, j])!r}, not a finite position")
        return actions


class MeasuredLatency:
    """The inference latency ``AsyncPolicy`` charges with ``latency: measured``:
    the wall-clock round trip of the request just answered by ``model``."""

    def __init__(self, model: RemotePolicy):
        self.model = model

    def draw(self, seed: int, request_id: int) -> float:
        return float(self.model.last_round_trip)

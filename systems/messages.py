"""Messages that cross system boundaries, each carrying the times it needs.

These are plain immutable values (frozen dataclasses holding read-only numpy
arrays): Drake caches and aliases abstract port values, so nothing that flows
through a port may be mutated after it is made (docs/design.md, Drake, used well).

What crosses the server/client seam (policy, speed adapter and retimer on one
side; executor, command stage and estimator on the other) is data only: an
``InferenceRequest`` (client to server) and a ``TimedChunk`` (server to client).

Times: every ``t_*`` field is in seconds on the robot's clock, which in
simulation is true world time. A *stamp* is what a device claims.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _frozen_array(x, name: str, ndim: int | None = None) -> np.ndarray:
    a = np.array(x, dtype=float, copy=True)
    if ndim is not None and a.ndim != ndim:
        raise ValueError(f"{name} must be a {ndim}-D array, got shape {a.shape}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Frame:
    """One camera frame.

    Attributes:
        index: frame number, 0 for the first exposure of the episode.
        t_exposure: true time of the exposure (s).
        stamp: the camera's claimed time, ``t_exposure + t_camera`` (s).
        t_available: when the frame reaches its consumer, ``stamp + t_readout`` (s).
        content: the snapshot of the world vector at ``t_exposure`` (read-only).
    """

    index: int
    t_exposure: float
    stamp: float
    t_available: float
    content: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "content", _frozen_array(self.content, "Frame.content", 1))


class RequestLayout:
    """Layout of the ``request`` vector the executor sends to the policy.

    ``[request_id, t_request, t_start, s_start, q_start[0..n-1]]``:

    - ``request_id``: 1, 2, ... (0 means "no request yet");
    - ``t_request``: when the executor asked (s);
    - ``t_start``: when the executor predicts the new chunk's first waypoint
      will execute (s), ``t_request + predicted_latency``;
    - ``s_start``: demonstration time (s) of the plan at ``t_start``, i.e. how
      far along the task the plan will be when the new chunk starts;
    - ``q_start``: the planned joint position at ``t_start`` (rad), the end of
      the prefix that runs while the policy thinks.
    """

    REQUEST_ID = 0
    T_REQUEST = 1
    T_START = 2
    S_START = 3
    Q_START = 4

    @staticmethod
    def size(num_joints: int) -> int:
        return 4 + num_joints


@dataclass(frozen=True)
class InferenceRequest:
    """A decoded ``request`` vector (see ``RequestLayout``)."""

    request_id: int
    t_request: float
    t_start: float
    s_start: float
    q_start: np.ndarray

    @staticmethod
    def from_vector(v: np.ndarray) -> "InferenceRequest":
        L = RequestLayout
        return InferenceRequest(
            request_id=int(round(v[L.REQUEST_ID])),
            t_request=float(v[L.T_REQUEST]),
            t_start=float(v[L.T_START]),
            s_start=float(v[L.S_START]),
            q_start=_frozen_array(v[L.Q_START:], "InferenceRequest.q_start", 1),
        )


@dataclass(frozen=True)
class ActionChunk:
    """``H`` waypoints at the demonstration step ``dt_demo``, as a policy emits them.

    Attributes:
        chunk_id: 1, 2, ... in the order the policy published them.
        request_id: the request it answers.
        waypoints: (H, n) joint positions (rad), read-only.
        dt_demo: demonstration step between waypoints (s).
        s_start: demonstration time of waypoint 0 (s).
        t_start: robot time at which waypoint 0 is planned to execute (s).
        t_request: when the request was made (s).
        t_answer: when the policy published the chunk (s).
        frame_index / frame_stamp: the camera frame the policy saw (-1 / nan if none).
        reading_stamp: stamp of the joint reading the policy saw (s).
        reading: (1 + n) that reading, ``[stamp, q]`` (s, rad), read-only;
            empty if not recorded.
        perceived: the object positions the policy perceived in that frame
            (3 K, m, in the task's object order, perception noise included),
            read-only; empty if the chunk model does not report them.
    """

    chunk_id: int
    request_id: int
    waypoints: np.ndarray
    dt_demo: float
    s_start: float
    t_start: float
    t_request: float
    t_answer: float
    frame_index: int = -1
    frame_stamp: float = float("nan")
    reading_stamp: float = float("nan")
    reading: np.ndarray | None = None
    perceived: np.ndarray | None = None

    def __post_init__(self):
        object.__setattr__(self, "waypoints", _frozen_array(self.waypoints, "ActionChunk.waypoints", 2))
        # None (the default: a numpy array cannot be a dataclass default) is "not recorded".
        for name in ("reading", "perceived"):
            v = getattr(self, name)
            object.__setattr__(self, name, _frozen_array(np.zeros(0) if v is None else v, f"ActionChunk.{name}", 1))

    @property
    def horizon(self) -> int:
        return self.waypoints.shape[0]

    @property
    def num_joints(self) -> int:
        return self.waypoints.shape[1]


@dataclass(frozen=True)
class SpeedProfile:
    """Per-step speed factors for one chunk: step i (waypoint i to i+1) runs
    ``factors[i]`` times faster than the demonstration. Shape (H-1,)."""

    chunk_id: int
    factors: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "factors", _frozen_array(self.factors, "SpeedProfile.factors", 1))


@dataclass(frozen=True)
class TimedChunk:
    """A retimed chunk: the same waypoints, with new step durations.

    Attributes:
        chunk: the policy's chunk (waypoints untouched: only time changes).
        step_durations: (H-1,) seconds between consecutive waypoints.
        speed_factors: (H-1,) the factors the durations were derived from.
        method: name of the retiming method that produced the durations.
    """

    chunk: ActionChunk
    step_durations: np.ndarray
    speed_factors: np.ndarray
    method: str

    def __post_init__(self):
        object.__setattr__(self, "step_durations", _frozen_array(self.step_durations, "TimedChunk.step_durations", 1))
        object.__setattr__(self, "speed_factors", _frozen_array(self.speed_factors, "TimedChunk.speed_factors", 1))

    @property
    def chunk_id(self) -> int:
        return self.chunk.chunk_id

    @property
    def times(self) -> np.ndarray:
        """(H,) robot times of the waypoints, starting at ``chunk.t_start``."""
        # Computed on every splice, so without np.concatenate's overhead; the
        # same numbers as ``t_start + concatenate([[0], cumsum(dt)])``.
        t = np.empty(self.step_durations.size + 1)
        t[0] = 0.0
        np.cumsum(self.step_durations, out=t[1:])
        t += self.chunk.t_start
        return t

    @property
    def demo_times(self) -> np.ndarray:
        """(H,) demonstration times of the waypoints."""
        return self.chunk.s_start + self.chunk.dt_demo * np.arange(self.chunk.horizon)

    @property
    def duration(self) -> float:
        return float(np.sum(self.step_durations))

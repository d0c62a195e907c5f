"""SurrogateVla: a chunk model that behaves like a VLA where it matters for timing.

Honest about what a VLA is (docs/design.md, The task world): it acts on what it sees, late; its
chunk is good near the start and drifts along the horizon; it corrects only
from fresh observations. Three parameters, each there for one reason:

- ``perception_noise`` (m): the error of one look at an object. Default
  0.1 mm: a VLA that does 0.2 mm insertions positions the gripper relative
  to the part it sees far better than its absolute localisation (1-2 px,
  1-2 mm); it is what the fusion of fresh looks averages away.
- ``memory`` (0..1): how much of its previous belief a fresh observation
  keeps (a VLA conditions on its recent context). Each *fresh* frame (one it
  has not acted on before) pulls the belief toward the truth; the error of
  an object first seen shrinks with every fresh frame the policy gets before
  the phase must be done -- phase duration / (latency + delays) of them, so
  speed-up and delay both cost precision (the control bound).
- ``tail_drift`` (rad/s^2): the chunk's waypoint at lookahead ``u`` seconds
  (demonstration time) is off by ``tail_drift * u^2`` in a direction drawn
  per chunk: the unreliable tail that real-time chunking must replace before
  it runs.

The chunk follows the demonstration of the task (min-jerk moves between
phase goals, then the phase's dwell), computed from the *perceived* object
positions through inverse kinematics, and starts exactly at the request's
``q_start`` (the end of the prefix that runs meanwhile): the difference
between where the plan will be and where the belief says it should be is
blended out over the chunk, as real-time chunking's inpainting does.

It localises objects *relative to the gripper it sees* and puts them in
the robot's frame with the joint reading it was given: the frame shows the
arm at the exposure (``frame_content``'s joints), so a reading from another
instant shifts every perceived object by the tool's motion in between
(``FK(reading) - FK(arm in the frame)``). Aligning the reading to the
exposure (delay compensation) removes that error; pairing the frame with the
newest reading (the baseline) leaves it -- larger the faster the arm moves.

Inputs per call (``AsyncPolicy``'s chunk-model interface): the request's
``s_start`` / ``q_start``, the frame's content ``[q (n), object positions
(3 K, in task.object_names order)]`` and the joint reading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtvla.models.arm_kinematics import ToolKinematics


@dataclass(frozen=True)
class SurrogateVlaParams:
    """See the module docstring for why each exists."""

    perception_noise: float = 0.0001
    memory: float = 0.3
    tail_drift: float = 0.002

    def __post_init__(self):
        if not (math.isfinite(self.perception_noise) and self.perception_noise >= 0):
            raise ValueError(f"SurrogateVlaParams.perception_noise must be >= 0 m, got {self.perception_noise!r}")
        if not (math.isfinite(self.memory) and 0 <= self.memory < 1):
            raise ValueError(f"SurrogateVlaParams.memory must be in [0, 1), got {self.memory!r}")
        if not (math.isfinite(self.tail_drift) and self.tail_drift >= 0):
            raise ValueError(f"SurrogateVlaParams.tail_drift must be >= 0 rad/s^2, got {self.tail_drift!r}")


def min_jerk(x):
    """The minimum-jerk blend 10x^3 - 15x^4 + 6x^5 on [0, 1], clipped outside."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))


class SurrogateVla:
    """A chunk model for ``AsyncPolicy`` (see the module docstring).

    Args:
        task: a ``rtvla.models.tasks.Task``.
        start_q: where the arm rests at t = 0 (rad); the demonstration starts there.
        horizon: H, waypoints per chunk.
        dt_demo: demonstration step (s).
        params: ``SurrogateVlaParams``.
        seed: seeds perception noise and drift (per frame / per chunk, so a
            rerun with the same seed is identical).
        kinematics: a ``ToolKinematics`` (made if not given).
    """

    def __init__(self, task, start_q, horizon: int, dt_demo: float, params=SurrogateVlaParams(), seed: int = 0,
                 kinematics=None):
        if int(horizon) != horizon or horizon < 2:
            raise ValueError(f"SurrogateVla: horizon H must be an integer >= 2, got {horizon!r}")
        if not (math.isfinite(dt_demo) and dt_demo > 0):
            raise ValueError(f"SurrogateVla: dt_demo must be > 0 s, got {dt_demo!r}")
        self.task = task
        self.horizon = int(horizon)
        self.dt_demo = float(dt_demo)
        self.params = params
        self.seed = int(seed)
        self.kin = kinematics or ToolKinematics()
        self.start_q = np.asarray(start_q, float)
        self.num_joints = self.start_q.size
        self.ends = task.phase_ends()
        self.starts = np.concatenate([[0.0], self.ends[:-1]])
        self._names = task.object_names
        self._offsets = np.array([p.offset for p in task.phases], float)
        self._targets = np.array([self._names.index(p.target) for p in task.phases])
        self._move = np.array([p.duration - p.dwell for p in task.phases])
        self.reset()

    @property
    def perceived_size(self) -> int:
        """Length of ``perceived()``: 3 K."""
        return 3 * len(self._names)

    def perceived(self) -> np.ndarray:
        """(3 K,) the believed object positions (m) the last chunk was planned
        from, in ``task.object_names`` order; nan before the first frame."""
        if self.belief is None:
            return np.full(self.perceived_size, np.nan)
        return self.belief.reshape(-1).copy()

    def reset(self) -> None:
        """Forget everything (a new episode)."""
        self.belief = None          # (K, 3) believed object positions
        self.last_frame = None      # content of the last frame acted on
        self.n_fresh = 0
        self._ik_cache = {}
        self._ik_seed = {}

    # ------------------------------------------------------------ perception
    def observe(self, frame_content, reading=None) -> np.ndarray:
        """Update the belief from a frame's content (and the joint reading
        paired with it, ``[stamp, q]``) if it is fresh; return it."""
        if frame_content is None:
            if self.belief is None:
                raise ValueError("SurrogateVla: no frame has arrived yet, so it cannot see the objects")
            return self.belief
        c = np.asarray(frame_content, float)
        k = len(self._names)
        if c.size != self.num_joints + 3 * k:
            raise ValueError(f"SurrogateVla: frame content has {c.size} values, expected n + 3K = "
                             f"{self.num_joints} + {3 * k}")
        if self.last_frame is not None and np.array_equal(c, self.last_frame):
            return self.belief  # not fresh: nothing new to correct from
        self.last_frame = c.copy()
        truth = c[self.num_joints:].reshape(k, 3)
        rng = np.random.default_rng([self.seed, 104729, self.n_fresh])
        seen = truth + rng.normal(0.0, self.params.perception_noise, truth.shape)
        if reading is not None:
            # Relative to the gripper in the image, placed with the reading given.
            seen += self.kin.position(np.asarray(reading, float)[1:]) - self.kin.position(c[:self.num_joints])
        m = self.params.memory
        self.belief = seen if self.belief is None else m * self.belief + (1.0 - m) * seen
        self.n_fresh += 1
        # Solutions for the old belief seed the new one's (see goal_q).
        self._ik_seed.update(self._ik_cache)
        self._ik_cache = {}
        return self.belief

    # ------------------------------------------------------------- planning
    def goal_q(self, p: int) -> np.ndarray:
        """Joint goal of phase ``p`` for the current belief (IK, cached per belief)."""
        if p < 0:
            return self.start_q
        if p not in self._ik_cache:
            goal = self.belief[self._targets[p]] + self._offsets[p]
            # Seed: this phase's solution for an earlier belief (the belief
            # moves by about the perception noise, so the arm keeps the same
            # configuration and one IK solve suffices); the first time, the
            # previous phase's goal, so the configuration follows the task.
            seed = self._ik_seed[p] if p in self._ik_seed else self.goal_q(p - 1)
            q = self.kin.inverse(goal, q_seed=seed)
            if q is None:
                raise ValueError(f"SurrogateVla: phase {self.task.phases[p].name!r}: the perceived goal "
                                 f"{goal.round(4).tolist()} is not reachable by the arm")
            self._ik_cache[p] = q
        return self._ik_cache[p]

    def demo_q(self, s) -> np.ndarray:
        """(m, n) the demonstration, as the current belief has it, at demo times ``s``."""
        s = np.atleast_1d(np.asarray(s, float))
        p = np.minimum(np.searchsorted(self.ends, s, side="right"), len(self.ends) - 1)
        frac = min_jerk((s - self.starts[p]) / self._move[p])
        out = np.empty((s.size, self.num_joints))
        for ph in np.unique(p):
            i = p == ph
            a, b = self.goal_q(ph - 1), self.goal_q(ph)
            out[i] = a + (b - a) * frac[i, None]
        return out

    def make_chunk(self, s_start: float, q_start, frame_content, reading) -> np.ndarray:
        """(H, n) waypoints from ``q_start`` along the believed demonstration.

        Before the first frame has arrived it has seen nothing, so it holds:
        H copies of ``q_start`` (the robot waits to see)."""
        if frame_content is None and self.belief is None:
            return np.tile(np.asarray(q_start, float), (self.horizon, 1))
        self.observe(frame_content, reading)
        u = self.dt_demo * np.arange(self.horizon)
        path = self.demo_q(s_start + u)
        # Real-time chunking's inpainting: start exactly at the prefix end and
        # blend the belief's correction in over the chunk.
        w = (1.0 - u / u[-1]) ** 2
        path += np.outer(w, np.asarray(q_start, float) - path[0])
        # The unreliable tail.
        rng = np.random.default_rng([self.seed, 7, int(round(s_start / self.dt_demo))])
        d = rng.normal(size=self.num_joints)
        path += np.outer(self.params.tail_drift * u * u, d / np.linalg.norm(d))
        return path

"""AsyncPolicy: a policy server that is triggered, thinks, and answers late.

The server half of the seam (docs/design.md, The server/client seam). Every servo tick it
checks its ``request`` input (a real server would check its socket). When a new request
arrives and it is idle, it takes the newest camera ``Frame`` and joint reading, asks its
chunk model for ``H`` waypoints starting where the plan will be when the chunk starts
(the request's ``s_start`` / ``q_start``: the end of the prefix that runs meanwhile), and
publishes the chunk once its inference latency has passed; the arm keeps moving meanwhile.

The chunk model is a plain object (``rtvla.models.scripted_policy``): ``horizon``,
``dt_demo``, ``num_joints`` and ``make_chunk(s_start, q_start, frame_content,
reading) -> (H, n)``; a scripted follower, a surrogate VLA or a remote policy
(``rtvla.models.remote_policy``) plug in without touching the timing. One
that raises ``NoAnswer`` (``rtvla.models.policy_errors``) leaves the request
unanswered (the executor's deadline makes it a policy timeout); ``BadAnswer``
publishes a chunk of NaN waypoints, which the executor rejects; either is
recorded in ``failures``. ``latency``: anything with ``draw(seed, request_id)
-> s``, drawn after the model answered. A model that says what it perceived
(``perceived_size``, ``perceived()``) has it carried in each chunk with the
reading it was made from (``ActionChunk.perceived`` / ``reading``).

Faults (``faults``, ``rtvla.models.server_faults``): stalls add to a request's
latency, malformed answers are published as garbage, and in a silence window
requests and a running inference are lost; each is a ``FaultEvent``
(``fault_events(context)``).

Timing: a request issued at tick ``t_k`` is seen here at ``t_{k+1}``, a chunk published at
``t_j`` is seen by the executor at ``t_{j+1}`` (one tick of transport each way), and the
chunk is published at the first tick at or after ``t_seen + latency``.

Ports:

- input  ``frame`` (abstract ``Frame`` or ``None``): the camera's output.
- input  ``joint_reading`` (1 + n): ``[stamp, q...]``.
- input  ``request`` (4 + n): see ``RequestLayout``.
- output ``chunk`` (abstract ``ActionChunk`` or ``None``): the newest published
  chunk; ``None`` before the first.
- output ``status`` (6): ``[chunk_id, busy, served_request_id, n_inferences,
  t_answer_pending, last_latency]``; a state output port.
- output ``chunk_id`` (1): the newest published chunk's id (0 before the
  first): the notification the executor polls; a state output port.

Delay compensation (``align_readings={t_camera, t_readout, t_proprio, fps}``,
the calibrated delays): the frame is paired with the reading of its true
exposure, interpolated from a history of readings (paper, section 3.2),
instead of the newest reading (the uncompensated baseline).

Args:
    model: the chunk model. period: servo period h (s) at which requests are polled.
    latency: an ``InferenceLatency``. seed: seeds the latency (one draw per request id).
    align_readings: the calibrated delays for compensation, or None (baseline). faults: ``ServerFaults`` or None.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from rtvla.models.arguments import positive_finite
from rtvla.models.faults import FaultEvent, in_window
from rtvla.models.inference_latency import InferenceLatency
from rtvla.models.joint_history import aligned_reading
from rtvla.models.policy_errors import BadAnswer, NoAnswer
from rtvla.models.server_faults import ServerFaults
from rtvla.systems.messages import ActionChunk, RequestLayout

_EPS = 1e-9


# Layout of a stored chunk: metadata, then H*n waypoints.
_META = ("chunk_id", "request_id", "s_start", "t_start", "t_request", "t_answer",
         "frame_index", "frame_stamp", "reading_stamp", "short")  # short: a malformed ``shape`` chunk
_M = len(_META)


class AsyncPolicy(LeafSystem):
    STATUS_FIELDS = ("chunk_id", "busy", "served_request_id", "n_inferences", "t_answer_pending", "last_latency")

    def __init__(self, model, period: float, latency: InferenceLatency, seed: int = 0,
                 align_readings: dict | None = None, faults: ServerFaults | None = None):
        super().__init__()
        self.faults = faults if faults is not None else ServerFaults()
        self.model = model
        self.horizon = H = int(model.horizon)
        self.num_joints = n = int(model.num_joints)
        self.dt_demo = float(model.dt_demo)
        if H < 2:
            raise ValueError(f"AsyncPolicy: the model's horizon H must be >= 2, got {H}")
        self.period = positive_finite(period, "AsyncPolicy: period")
        self.latency = latency
        self.seed = int(seed)
        # Requests the model could not answer (``rtvla.models.policy_errors``), in order:
        # {request_id, t, kind, reason}. Kept here, not in the context, like the model's own state.
        self.failures: list[dict] = []

        self._frame = self.DeclareAbstractInputPort("frame", AbstractValue.Make(None))
        self._reading = self.DeclareVectorInputPort("joint_reading", 1 + n)
        self._request = self.DeclareVectorInputPort("request", RequestLayout.size(n))
        self._status = self.DeclareDiscreteState(np.zeros(len(self.STATUS_FIELDS)))
        self._chunk_id = self.DeclareDiscreteState(1)
        # What the model perceived in the frame (see the module docstring); 0 if it cannot say.
        self.perceived_size = int(getattr(model, "perceived_size", 0))
        # One stored chunk: metadata, the waypoints, the reading, what was perceived.
        self._size = P = _M + H * n + 1 + n + self.perceived_size
        # Delay compensation (paper, section 3.2): pair each frame with the
        # joint reading of its true exposure, from a short history of readings.
        self.align = None
        if align_readings is not None:
            self.align = {k: float(align_readings[k]) for k in ("t_camera", "t_readout", "t_proprio", "fps")}
            for k, v in self.align.items():
                if not (math.isfinite(v) and v >= 0) or (k == "fps" and v <= 0):
                    raise ValueError(f"AsyncPolicy: align_readings[{k!r}] must be a finite delay >= 0 (fps > 0), "
                                     f"got {v!r}")
            a = self.align
            # Readings back to the oldest exposure a frame can still be the newest of.
            held = float(align_readings.get("held_frame_age", 0.0))  # s: how much older a frame may be (drops)
            self._hist_len = int(math.ceil((a["t_camera"] + a["t_readout"] + 2.0 / a["fps"] + held) / period)) + 4
        # [pending chunk (P) | published chunk (P) | reading history (1 + L (1 + n)), with
        # compensation] in one numpy array held as abstract state, updated in place by the
        # poll: Drake copies a leaf's whole discrete state into and out of every update, while
        # these change a few times a second. Only this system reads them; the chunk output
        # depends on ``chunk_id``, which changes exactly when the published chunk does; a
        # clone deep-copies the array.
        hist = 1 + self._hist_len * (1 + n) if self.align is not None else 0
        self._buffers = self.DeclareAbstractState(AbstractValue.Make(np.zeros(2 * P + hist)))
        self._events = self.DeclareAbstractState(AbstractValue.Make([]))
        self.DeclareAbstractOutputPort(
            "chunk", lambda: AbstractValue.Make(None), self._calc_chunk,
            prerequisites_of_calc={self.discrete_state_ticket(self._chunk_id)})
        self.DeclareStateOutputPort("status", self._status)
        self.DeclareStateOutputPort("chunk_id", self._chunk_id)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._poll)

    def _poll(self, context, discrete_state):
        # Hot path (every servo tick): idle, two pybind calls and two scalar compares;
        # busy, one call and the clock until the answer is due. With compensation it also
        # records the reading, last (in this event: no dispatch of its own), so an inference
        # started this tick sees the history before this tick plus the newest reading.
        status = discrete_state.get_mutable_value(self._status)
        buf = None
        if self.faults.silence and in_window(self.faults.silence, context.get_time()):
            self._silent(context, status)
            return
        if status.item(1) > 0.5:  # busy
            t = context.get_time()
            if t + _EPS < status.item(4):
                return
            # Publish the finished inference.
            buf = context.get_abstract_state(self._buffers).get_value()  # updated in place, see __init__
            P = self._size
            published = buf[P:2 * P]
            published[:] = buf[:P]
            published[0] = status[0] + 1.0  # chunk_id
            published[5] = t  # t_answer: when it actually became available
            status[0] += 1.0
            status[1] = 0.0
            discrete_state.get_mutable_value(self._chunk_id)[0] = status[0]
        request = self._request.Eval(context)
        if request.item(RequestLayout.REQUEST_ID) > status.item(2) + 0.5:
            if buf is None:
                buf = context.get_abstract_state(self._buffers).get_value()
            self._start_inference(context, context.get_time(), request, int(request[RequestLayout.REQUEST_ID] + 0.5),
                                  status, buf[:self._size])
        if self.align is not None:
            self._record(context, buf if buf is not None else context.get_abstract_state(self._buffers).get_value())

    def fault_events(self, context) -> list[FaultEvent]:
        """The faults this server injected so far: stalls and malformed
        answers as they were drawn, silence windows once begun."""
        t = context.get_time()
        windows = [FaultEvent("server_silence", a, b, f"server silent for {b - a:.3f} s")
                   for a, b in self.faults.silence if a <= t]
        return list(context.get_abstract_state(self._events).get_value()) + windows

    def _silent(self, context, status):
        # In a silence window a running inference and a new request are lost (a restart).
        request_id = int(self._request.Eval(context).item(RequestLayout.REQUEST_ID) + 0.5)
        t = context.get_time()
        if status.item(1) > 0.5 and math.isfinite(status.item(4)):
            self.failures.append({"request_id": int(status[2]), "t": t, "kind": "lost",
                                  "reason": "the server went silent while thinking"})
            status[1], status[4] = 0.0, math.inf
        if request_id > status.item(2) + 0.5:
            self.failures.append({"request_id": request_id, "t": t, "kind": "lost",
                                  "reason": "the request came while the server was silent"})
            status[2] = request_id

    def _history(self, buf) -> np.ndarray:
        return buf[2 * self._size:]

    def _record(self, context, buf):
        # Every tick, with compensation on: the newest reading into the ring.
        x = self._history(buf)
        c = int(x[0])
        w = 1 + self.num_joints
        slot = 1 + (c % self._hist_len) * w
        x[slot:slot + w] = self._reading.Eval(context)
        x[0] = c + 1

    def aligned_reading(self, context, frame, reading) -> np.ndarray:
        """``[stamp, q]`` of the reading at ``frame``'s true exposure (see
        ``rtvla.models.joint_history``), from the history plus the newest
        ``reading``; held at the nearest reading outside the history."""
        x = self._history(context.get_abstract_state(self._buffers).get_value())
        c, L, w = int(x[0]), self._hist_len, 1 + self.num_joints
        rows = x[1:].reshape(L, w)
        order = [(c - L + i) % L for i in range(L)] if c >= L else list(range(c))
        hist = np.vstack([rows[order], reading[None, :]]) if order else reading[None, :]
        keep = np.concatenate([np.diff(hist[:, 0]) > 0, [True]])  # repeated stamps: the newest one
        hist = hist[keep]
        a = self.align
        q = aligned_reading(hist[:, 0], hist[:, 1:], t_camera=a["t_camera"], t_proprio=a["t_proprio"],
                            frame_stamp=frame.stamp, beyond="hold")
        return np.concatenate([[frame.stamp - a["t_camera"] + a["t_proprio"]], q])

    def _start_inference(self, context, t, request, request_id, status, pending):
        L = RequestLayout
        frame = self._frame.Eval(context)
        reading = self._reading.Eval(context)
        if self.align is not None and frame is not None:
            reading = self.aligned_reading(context, frame, reading)
        s_start = float(request[L.S_START])
        q_start = np.asarray(request[L.Q_START:])
        try:
            waypoints = np.asarray(self.model.make_chunk(
                s_start=s_start, q_start=q_start,
                frame_content=None if frame is None else frame.content, reading=reading), dtype=float)
        except NoAnswer as e:  # never published: the executor's deadline makes it a policy timeout
            self.failures.append({"request_id": request_id, "t": t, "kind": "no answer", "reason": str(e)})
            status[1], status[2], status[3], status[4], status[5] = 1.0, request_id, status[3] + 1.0, math.inf, math.inf
            return
        except BadAnswer as e:  # published as a non-finite chunk, which the executor rejects
            self.failures.append({"request_id": request_id, "t": t, "kind": "bad answer", "reason": str(e)})
            waypoints = np.full((self.horizon, self.num_joints), math.nan)
        if waypoints.shape != (self.horizon, self.num_joints):
            raise ValueError(
                f"AsyncPolicy: the chunk model returned waypoints of shape {waypoints.shape}, "
                f"expected (H, n) = ({self.horizon}, {self.num_joints})")
        latency = self.latency.draw(self.seed, request_id)
        meta = [0.0, request_id, s_start, request[L.T_START], request[L.T_REQUEST], math.nan,
                -1 if frame is None else frame.index, math.nan if frame is None else frame.stamp, reading[0], 0.0]
        if self.faults.active:  # recorded in the abstract state _events, appended in place
            latency, waypoints = self._inject(context, t, request_id, latency, waypoints, meta)
        pending[:_M] = meta
        # Non-finite values are passed on as they are: rejecting a bad chunk is
        # the executor's job (it keeps the plan it has), as on a real client.
        w_end = _M + self.horizon * self.num_joints
        pending[_M:w_end] = waypoints.reshape(-1)
        pending[w_end:w_end + 1 + self.num_joints] = reading
        if self.perceived_size:
            pending[w_end + 1 + self.num_joints:] = self.model.perceived()
        status[1] = 1.0
        status[2] = request_id
        status[3] += 1.0
        status[4] = t + latency
        status[5] = latency

    def _inject(self, context, t, request_id, latency, waypoints, meta):
        """This request's stall and garbage (``rtvla.models.server_faults``),
        recorded as FaultEvents; returns the latency and waypoints to publish."""
        events = context.get_abstract_state(self._events).get_value()  # appended in place, see __init__
        stall = self.faults.stall(self.seed, request_id)
        if stall > 0:
            events.append(FaultEvent("inference_stall", t, t + latency + stall,
                                     f"request {request_id}: {stall:.3f} s added to its {latency:.3f} s"))
            latency += stall
        kind = self.faults.malformed(self.seed, request_id)
        if kind:
            events.append(FaultEvent("malformed_chunk", t + latency, t + latency,
                                     f"the answer to request {request_id} is malformed: {kind}"))
            waypoints = self.faults.corrupt(waypoints, kind)
            if kind == "time":
                meta[3] = self.faults.backwards(meta[4])  # t_start before the request
            meta[-1] = 1.0 if kind == "shape" else 0.0
        return latency, waypoints

    def _calc_chunk(self, context, output):
        P = self._size
        x = context.get_abstract_state(self._buffers).get_value()[P:2 * P]
        if x[0] < 0.5:
            output.set_value(None)
            return
        output.set_value(chunk_from_vector(x, self.horizon, self.num_joints, self.dt_demo))


def chunk_from_vector(x: np.ndarray, horizon: int, num_joints: int, dt_demo: float) -> ActionChunk:
    meta = dict(zip(_META, x[:_M].tolist()))  # Python floats in one conversion, not one per field
    w_end = _M + horizon * num_joints
    waypoints = x[_M:w_end].reshape(horizon, num_joints)
    return ActionChunk(
        chunk_id=int(round(meta["chunk_id"])), request_id=int(round(meta["request_id"])),
        waypoints=waypoints[:horizon // 2] if meta["short"] else waypoints, dt_demo=dt_demo,
        reading=x[w_end:w_end + 1 + num_joints], perceived=x[w_end + 1 + num_joints:],
        s_start=meta["s_start"], t_start=meta["t_start"], t_request=meta["t_request"], t_answer=meta["t_answer"],
        frame_index=int(round(meta["frame_index"])), frame_stamp=meta["frame_stamp"],
        reading_stamp=meta["reading_stamp"])

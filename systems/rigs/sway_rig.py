"""SwayRig: the screen with three track bars and the swaying arm tip, as an image.

The robot-delay rig of the paper (section 3.2): the arm sways as a sinusoid;
a screen shows three track bars -- the phase of the current (system) time,
the position the arm reports and the commanded target -- and a fast camera
films the screen together with the arm tip. Each bar is a bright marker on a
horizontal track whose position is ``center_px + amplitude_px * u`` with

- time bar: ``u = sin(2 pi f t_sent + phase)`` (the phase of the system time);
- command bar: ``u = (y - center) / amplitude``, the command as sent;
- reported bar: ``u = (q_reading - center) / amplitude``, the joint reading;

and the arm tip is a marker at the same scale for the true joint position
(``tip_gain`` scales it, as the tip's distance from the camera would).

The screen's own latency is exact: at time ``t`` the screen shows what it was
sent at ``t - display_latency``. What is sent: the time bar's phase of the
system time at the sending instant (continuous); the command sent at each
servo tick; each joint reading at its stamp (the reading is available from
its stamp on, ``ProprioSensor``). The rig samples its ``command`` and
``reading`` inputs every servo period ``h`` into a history of what was sent
and looks the display time up in it; the tip is the true position now (no
screen in between).

Image: ``shape = (height, width, 3)``, RGB, uint8 values carried as floats,
row-major (``image.reshape(shape)``). Top to bottom, one band of ``band_px``
rows per track, separated by ``gap_px`` dark rows: time bar (blue channel),
command bar (red), reported bar (green), arm tip (white: all channels). A
marker is a Gaussian of ``marker_sigma_px`` across the track, peak
``marker_level`` over a ``background`` level. ``SwayRigLayout.track_rows``
gives the centre row of each band, ``track_channels`` the colour channel to
read.

Ports:

- input  ``command`` (n, rad): the command being sent (e.g. ``SampledSine``).
- input  ``reading`` (1 + n): ``[stamp, q...]`` from ``ProprioSensor``.
- input  ``q_true`` (n, rad): the arm's true joint positions (the tip).
- output ``image`` (height * width * 3): the scene now. Depends directly on
  ``q_true`` only (command and reading go through the history).
- input  ``v_true`` (n, rad/s): only with ``time_offset``: the arm's true
  joint velocities, to move the tip by the offset.
- output ``sent`` (2): the newest sent ``[command, reading]`` of the swaying
  joint, for logging. A state output port.

Exposure jitter: ``time_offset(t)``, if given, shifts the instant the scene
is shown for: at ``t`` the rig shows the scene of ``t + d``, ``d =
time_offset(t)`` (with a per-frame offset keyed to the camera's schedule: a
sensor whose exposure wanders around its nominal schedule while the stamp
follows the schedule). The screen is exact (what was sent at ``t + d - L``
is in the history as long as ``|d| < L``); the tip, whose future the rig
cannot know, is moved to first order, ``q + d v`` (for ``|d|`` of a
millisecond on a sway, an error below 1e-5 of the swing).

Args:
    num_joints: n.
    joint: index of the swaying joint.
    period: h, the servo period (s): how often the command and the reading
        are sampled into the history.
    frequency: f (Hz) of the time bar (the sway's frequency).
    display_latency: the screen's latency (s), >= 0.
    center, amplitude: the sway's centre and amplitude (rad) for the swaying
        joint: they map positions to pixels (amplitude > 0).
    phase: the time bar's phase at t = 0 (rad); the sway command's phase.
    tip_gain: pixels of tip motion per pixel of bar motion (> 0).
    layout: ``SwayRigLayout``.
    time_offset: optional ``f(t) -> s`` (exposure jitter, see above).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from rtvla.models.arguments import whole_number

TRACKS = ("time", "command", "reported", "tip")


@dataclass(frozen=True)
class SwayRigLayout:
    width: int = 200
    band_px: int = 2
    gap_px: int = 1
    amplitude_px: float = 80.0
    marker_sigma_px: float = 1.6
    marker_level: float = 190.0
    background: float = 14.0

    def __post_init__(self):
        whole_number(self.width, "SwayRigLayout: width", 16, "pixels")
        whole_number(self.band_px, "SwayRigLayout: band_px", 1)
        whole_number(self.gap_px, "SwayRigLayout: gap_px", 0)
        if not (0 < self.amplitude_px < self.width / 2 - 3 * self.marker_sigma_px):
            raise ValueError(f"SwayRigLayout: amplitude_px must be > 0 and keep the marker inside the width "
                             f"({self.width} px), got {self.amplitude_px!r}")
        if not (self.marker_sigma_px > 0):
            raise ValueError(f"SwayRigLayout: marker_sigma_px must be > 0, got {self.marker_sigma_px!r}")
        if not (0 <= self.background < self.background + self.marker_level <= 255):
            raise ValueError("SwayRigLayout: need 0 <= background and background + marker_level <= 255, "
                             f"got {self.background!r} and {self.marker_level!r}")

    @property
    def shape(self) -> tuple[int, int, int]:
        return (len(TRACKS) * (self.band_px + self.gap_px) + self.gap_px, int(self.width), 3)

    @property
    def center_px(self) -> float:
        return (self.width - 1) / 2.0

    @property
    def track_rows(self) -> dict:
        """Centre row (int) of each track's band."""
        return {name: self.gap_px + i * (self.band_px + self.gap_px) + self.band_px // 2
                for i, name in enumerate(TRACKS)}

    @property
    def track_channels(self) -> dict:
        """Colour channel each track is read from (the tip is white: any)."""
        return {"time": 2, "command": 0, "reported": 1, "tip": 0}

    def render(self, u) -> np.ndarray:
        """The image for the four tracks' normalised positions ``u`` (time,
        command, reported, tip; each ``center_px + amplitude_px * u``):
        float pixel values, not rounded, shape ``self.shape``."""
        u = np.asarray(u, dtype=float)
        x = np.arange(self.width, dtype=float)
        pos = self.center_px + self.amplitude_px * u
        prof = self.marker_level * np.exp(-0.5 * ((x[None, :] - pos[:, None]) / self.marker_sigma_px) ** 2)
        img = np.full(self.shape, self.background)
        colours = ((2,), (0,), (1,), (0, 1, 2))
        for i, ch in enumerate(colours):
            r0 = self.gap_px + i * (self.band_px + self.gap_px)
            for c in ch:
                img[r0:r0 + self.band_px, :, c] += prof[i]
        return img


def _latest(times, values, t, default):
    """The value with the latest time <= t (a 1 ns tolerance), else default."""
    idx = np.flatnonzero(times <= t + 1e-9)
    return values[idx[np.argmax(times[idx])]] if idx.size else default


class SwayRig(LeafSystem):
    def __init__(self, num_joints: int, joint: int, period: float, frequency: float, display_latency: float,
                 center: float, amplitude: float, phase: float = 0.0, tip_gain: float = 1.0,
                 layout: SwayRigLayout = SwayRigLayout(), time_offset=None):
        super().__init__()
        n = int(num_joints)
        if not 0 <= joint < n:
            raise ValueError(f"SwayRig: joint must be in [0, {n}), got {joint!r}")
        for name, v in (("period", period), ("frequency", frequency), ("amplitude", amplitude),
                        ("tip_gain", tip_gain)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"SwayRig: {name} must be a finite number > 0, got {v!r}")
        if not (math.isfinite(display_latency) and display_latency >= 0):
            raise ValueError(f"SwayRig: display_latency must be a finite delay >= 0 s, got {display_latency!r}")
        self.num_joints, self.joint = n, int(joint)
        self.period, self.frequency = float(period), float(frequency)
        self.display_latency = float(display_latency)
        self.center, self.amplitude, self.phase = float(center), float(amplitude), float(phase)
        self.tip_gain = float(tip_gain)
        self.layout = layout
        self.shape = layout.shape
        # History of what was sent: rows [t_sent, command, stamp, reading]. A
        # reading stamped t_k is sampled at t_{k+1}, so the history must reach
        # back display_latency + 2 periods.
        self._cap = int(math.ceil(self.display_latency / self.period)) + 4
        init = np.tile([-np.inf, self.center, -np.inf, self.center], self._cap)
        self._hist = self.DeclareDiscreteState(init)
        self._count = self.DeclareDiscreteState(1)
        self._last = self.DeclareDiscreteState(np.array([self.center, self.center]))
        self._command = self.DeclareVectorInputPort("command", n)
        self._reading = self.DeclareVectorInputPort("reading", 1 + n)
        self._q_true = self.DeclareVectorInputPort("q_true", n)
        self._time_offset = time_offset
        prereq = {self.time_ticket(), self.xd_ticket(), self._q_true.ticket()}
        self._v_true = None
        if time_offset is not None:
            self._v_true = self.DeclareVectorInputPort("v_true", n)
            prereq.add(self._v_true.ticket())
        size = int(np.prod(self.shape))
        self.DeclareVectorOutputPort("image", BasicVector(size), self._calc_image, prerequisites_of_calc=prereq)
        self.DeclareStateOutputPort("sent", self._last)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._sample)

    def _sample(self, context, discrete_state):
        k = int(context.get_discrete_state(self._count).GetAtIndex(0))
        y = self._command.Eval(context)[self.joint]
        r = self._reading.Eval(context)
        row = [context.get_time(), y, r[0], r[1 + self.joint]]
        hist = discrete_state.get_mutable_vector(self._hist).get_mutable_value()
        slot = k % self._cap
        hist[4 * slot:4 * slot + 4] = row
        discrete_state.get_mutable_vector(self._count).SetAtIndex(0, k + 1.0)
        discrete_state.get_mutable_vector(self._last).SetFromVector([y, r[1 + self.joint]])

    def displayed(self, context) -> np.ndarray:
        """The normalised positions ``u`` (time, command, reported, tip) the scene shows now."""
        d = float(self._time_offset(context.get_time())) if self._time_offset is not None else 0.0
        t = context.get_time() + d
        td = t - self.display_latency
        h = context.get_discrete_state(self._hist).value().reshape(self._cap, 4)
        y = _latest(h[:, 0], h[:, 1], td, self.center)
        q_rep = _latest(h[:, 2], h[:, 3], td, self.center)
        q_tip = self._q_true.Eval(context)[self.joint]
        if d:
            q_tip += d * self._v_true.Eval(context)[self.joint]
        return np.array([
            math.sin(2 * math.pi * self.frequency * td + self.phase),
            (y - self.center) / self.amplitude,
            (q_rep - self.center) / self.amplitude,
            self.tip_gain * (q_tip - self.center) / self.amplitude,
        ])

    def _calc_image(self, context, output):
        output.SetFromVector(self.layout.render(self.displayed(context)).ravel())

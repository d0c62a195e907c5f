"""LedStrip: a strip of LEDs driven by the system clock, rendered as an image.

The camera-latency rig of the paper (section 3.2): LEDs show the system time;
a camera films them; the time the LEDs showed at the exposure, compared with
the frame's stamp, is the camera's ``t_camera``.

The strip (left to right):

- ``n_bits`` *code* LEDs: the cyclic Gray code of ``k = floor(t / bit_period)
  mod 2**n_bits``, most significant bit first. One LED changes per tick, so a
  frame exposed across a tick boundary is wrong by at most one tick (a plain
  binary counter can be wrong by half its range). The code repeats every
  ``2**n_bits * bit_period`` (the *wrap*, 4.096 s by default): a latency is
  recovered modulo the wrap.
- ``vernier`` *phase* LEDs (4, or 0 to switch them off): PWM-dimmed LEDs whose
  brightness follows ``(1 + sin(2 pi t / vernier_period + m pi / 2)) / 2`` for
  m = 0..3, so ``(b0 - b2, b1 - b3)`` is ``(sin, cos)`` of the phase: the time
  within one vernier period to a small fraction of a tick, whatever the
  exposure level (the four-phase difference cancels the LEDs' offset and a
  common gain). They make a single frame sub-tick accurate; without them the
  code alone gives sub-tick accuracy only on average, over frames whose
  exposure phases are spread.

Each LED is a square of ``led_px`` pixels on a dark background; an LED at
brightness ``b`` in [0, 1] has the pixel value ``off_level + b (on_level -
off_level)``.

Exposure integration (``exposure_time`` > 0): a real sensor integrates light
over its exposure window. The strip then shows, at time ``t``, each LED's mean
brightness over ``[t - exposure_time / 2, t + exposure_time / 2]`` (exact: a
code LED is a square wave, a phase LED a sinusoid), so that a camera that
samples it instantaneously at ``t`` sees what a camera with that exposure
window, centred on ``t``, would: a code LED that switches inside the window
is partly lit, the phase LEDs' swing shrinks by ``sinc`` but keeps its phase.
``DelayedCamera`` has no exposure window of its own, so the rig models it.

Exposure jitter: ``time_offset(t)``, if given, is added to the clock the
strip shows at ``t``. With a per-frame offset keyed to the camera's nominal
schedule it models a sensor whose actual exposure instant wanders around the
nominal schedule while the stamp is computed from the nominal schedule (see
``rtvla.analysis.calibration.harness``).

Image: ``shape = (height, width)``, grayscale, uint8 values carried as floats,
row-major (``image.reshape(shape)``).

Ports:

- output ``image`` (height * width): the strip as the camera sees it at the
  current time. Computed from the time only (no input, no state).

Args (``LedStripLayout``):
    n_bits: code LEDs (>= 2).
    bit_period: tick of the code (s).
    vernier: phase LEDs: 4 (on) or 0 (off).
    vernier_period: period of the phase LEDs (s); must be a whole multiple of
        ``bit_period``, at least 4 ticks (so that the code resolves which
        vernier period a frame is in) and divide the wrap.
    led_px: LED size (pixels).
    gap_px: dark gap between LEDs and around the strip (pixels).
    on_level, off_level: pixel values of a fully lit and of a dark LED.
    exposure_time: integration window (s), 0 = instantaneous.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

_EPS = 1e-12


@dataclass(frozen=True)
class LedStripLayout:
    n_bits: int = 12
    bit_period: float = 0.001
    vernier: int = 4
    vernier_period: float = 0.008
    led_px: int = 6
    gap_px: int = 2
    on_level: float = 220.0
    off_level: float = 12.0
    exposure_time: float = 0.0

    def __post_init__(self):
        def bad(field, why):
            raise ValueError(f"LedStripLayout: {field} {why}, got {getattr(self, field)!r}")

        if int(self.n_bits) != self.n_bits or not 2 <= self.n_bits <= 30:
            bad("n_bits", "must be an integer in [2, 30]")
        if not (math.isfinite(self.bit_period) and self.bit_period > 0):
            bad("bit_period", "must be a finite time > 0 s")
        if self.vernier not in (0, 4):
            bad("vernier", "must be 4 (phase LEDs on) or 0 (off)")
        if self.vernier:
            r = self.vernier_period / self.bit_period
            if not (math.isfinite(r) and abs(r - round(r)) < 1e-9 and round(r) >= 4):
                bad("vernier_period", f"must be a whole multiple (>= 4) of bit_period = {self.bit_period!r} s")
            if (2 ** self.n_bits) % round(r):
                bad("vernier_period", f"must divide the wrap 2**n_bits * bit_period = {self.wrap!r} s")
        if int(self.led_px) != self.led_px or self.led_px < 1:
            bad("led_px", "must be a positive integer")
        if int(self.gap_px) != self.gap_px or self.gap_px < 0:
            bad("gap_px", "must be an integer >= 0")
        if not (0 <= self.off_level < self.on_level <= 255):
            bad("on_level", f"must satisfy 0 <= off_level ({self.off_level!r}) < on_level <= 255")
        if not (math.isfinite(self.exposure_time) and 0 <= self.exposure_time < self.bit_period * 2 ** self.n_bits):
            bad("exposure_time", "must be a finite time >= 0 s, shorter than the wrap")

    # -- geometry ----------------------------------------------------------
    @property
    def n_leds(self) -> int:
        return int(self.n_bits) + int(self.vernier)

    @property
    def wrap(self) -> float:
        """The code repeats after this time (s)."""
        return self.bit_period * 2 ** int(self.n_bits)

    @property
    def shape(self) -> tuple[int, int]:
        pitch = self.led_px + self.gap_px
        return (self.led_px + 2 * self.gap_px, self.n_leds * pitch + self.gap_px)

    def led_boxes(self) -> list[tuple[int, int, int, int]]:
        """Pixel box ``(row0, row1, col0, col1)`` (half-open) of each LED, left to right."""
        pitch = self.led_px + self.gap_px
        r0 = self.gap_px
        return [(r0, r0 + self.led_px, self.gap_px + i * pitch, self.gap_px + i * pitch + self.led_px)
                for i in range(self.n_leds)]

    def led_index_map(self) -> np.ndarray:
        """(height, width) int array: the LED each pixel belongs to, -1 for background."""
        m = np.full(self.shape, -1, dtype=int)
        for i, (a, b, c, d) in enumerate(self.led_boxes()):
            m[a:b, c:d] = i
        return m

    # -- what the LEDs show --------------------------------------------------
    def brightness(self, t) -> np.ndarray:
        """LED brightness in [0, 1] at clock time(s) ``t``: shape ``t.shape + (n_leds,)``.
        With ``exposure_time`` > 0, the mean over the window centred on ``t``."""
        t = np.asarray(t, dtype=float)
        n = int(self.n_bits)
        # Code LED i (MSB first) is bit b = n-1-i of Gray(k mod 2^n). Bit b < n-1 of
        # Gray(k) is floor((k + 2^b) / 2^(b+1)) mod 2, a square wave in t of period
        # 2^(b+2) ticks; the top bit of Gray(k mod 2^n) is bit n-1 of k. Each is "on
        # when frac((t/T + o) / P) >= 1/2" (P, o in ticks).
        bits = np.arange(n - 1, -1, -1)
        period = np.where(bits < n - 1, 2.0 ** (bits + 2), 2.0 ** n)
        offset = np.where(bits < n - 1, 2.0 ** bits, 0.0)
        x = (t[..., None] / self.bit_period + offset) / period
        te = self.exposure_time
        if te > 0:
            w = te / self.bit_period / period
            code = (_square_integral(x + w / 2) - _square_integral(x - w / 2)) / w
        else:
            code = (np.mod(x, 1.0) >= 0.5 - _EPS).astype(float)
        if not self.vernier:
            return code
        theta = 2 * np.pi * t[..., None] / self.vernier_period + np.arange(4) * (np.pi / 2)
        gain = np.sinc(te / self.vernier_period) if te > 0 else 1.0  # np.sinc(x) = sin(pi x)/(pi x)
        phase = 0.5 * (1.0 + gain * np.sin(theta))
        return np.concatenate([code, phase], axis=-1)

    def render(self, t) -> np.ndarray:
        """The strip at time(s) ``t`` as pixel values (floats in [0, 255], not
        rounded): shape ``t.shape + (height, width)``."""
        b = self.brightness(t)
        levels = self.off_level + b * (self.on_level - self.off_level)
        idx = self.led_index_map()
        pad = np.concatenate([levels, np.zeros(levels.shape[:-1] + (1,))], axis=-1)
        return np.take(pad, np.where(idx >= 0, idx, self.n_leds), axis=-1)


def _square_integral(x):
    """Integral from 0 to x of the square wave that is 1 on [k + 1/2, k + 1)."""
    f = np.floor(x)
    return 0.5 * f + np.maximum(0.0, x - f - 0.5)


def gray_decode(code_bits) -> np.ndarray:
    """Gray-code bits (MSB first, last axis) -> integer."""
    code_bits = np.asarray(code_bits).astype(np.int64)
    b = code_bits[..., 0].copy()
    value = b.copy()
    for i in range(1, code_bits.shape[-1]):
        b = b ^ code_bits[..., i]
        value = (value << 1) | b
    return value


class LedStrip(LeafSystem):
    """The LED strip as a Drake system (see the module docstring).

    Args:
        layout: the strip (``LedStripLayout``).
        time_offset: optional ``f(t) -> s`` added to the clock the strip shows
            at ``t`` (emulates exposure jitter; see the module docstring).
    """

    def __init__(self, layout: LedStripLayout = LedStripLayout(),
                 time_offset: Optional[Callable[[float], float]] = None):
        super().__init__()
        self.layout = layout
        self.shape = layout.shape
        self._time_offset = time_offset
        self._idx = layout.led_index_map()
        size = self.shape[0] * self.shape[1]
        self.DeclareVectorOutputPort("image", BasicVector(size), self._calc_image,
                                     prerequisites_of_calc={self.time_ticket()})

    def clock_at(self, t: float) -> float:
        """The time the strip shows at true time ``t``."""
        return t + (self._time_offset(t) if self._time_offset is not None else 0.0)

    def _calc_image(self, context, output):
        output.SetFromVector(self.layout.render(self.clock_at(context.get_time())).ravel())

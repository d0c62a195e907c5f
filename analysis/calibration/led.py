"""t_camera from frames of the LED strip (``rtvla.systems.rigs.led_strip``).

Each frame shows the system time at its exposure. Decoding it and comparing
with the frame's stamp gives, per frame, ``stamp - t_shown = t_camera`` (+
stamp jitter). The estimate is the mean over frames, after rejecting frames
that decode badly (a robust 5-MAD cut around the median).

Decoding a frame:

1. each LED's level is the mean of the pixels inside its box (one pixel in
   from the edge);
2. code LEDs are thresholded half-way between the dark and lit levels (the
   5th and 95th percentiles of all code-LED levels of the recording) and the
   Gray code is read: tick ``k`` (mod ``2**n_bits``);
3. with the phase LEDs: ``theta = atan2(b0 - b2, b1 - b3)`` is the phase of
   the clock within one vernier period; the code's time ``(k + 1/2) T``
   selects which vernier period, so the frame's time is known to a small
   fraction of a tick (the level noise divided by the swing). Without them
   the frame's time is the middle of its tick, wrong by up to half a tick; the
   mean over frames whose exposure phases are spread (frame period not a
   multiple of the tick, jitter) is still sub-tick.

Why sub-frame: nothing here is quantised to the frame period -- each frame
gives its own time from the LEDs, to a fraction of a 1 ms tick, and the mean
of N frames has a standard error ``std / sqrt(N)``.

The latency is recovered modulo the code's wrap (``2**n_bits`` ticks, 4.096 s
by default); it must be shorter than the wrap.
"""

from __future__ import annotations

import math

import numpy as np

from rtvla.analysis.calibration.estimate import Estimate, check_times, wrap
from rtvla.systems.rigs.led_strip import LedStripLayout, gray_decode

MIN_FRAMES = 10
SATURATED = 254.5  # a pixel at 255 has clipped


def _as_gray(images: np.ndarray) -> np.ndarray:
    a = np.asarray(images)
    if a.ndim == 4:  # (N, H, W, C): the brightest channel
        a = a[..., :3].max(axis=-1)
    if a.ndim != 3:
        raise ValueError(f"LED frames: expected images of shape (N, H, W) or (N, H, W, C), got {a.shape}")
    return a.astype(float)


def led_levels(images, layout: LedStripLayout, boxes=None) -> tuple[np.ndarray, np.ndarray]:
    """Per frame and LED: mean level inside the LED's box, and the fraction of
    its pixels that are saturated. ``boxes`` (``(row0, row1, col0, col1)`` per
    LED) defaults to the layout's geometry; pass them for a real recording."""
    g = _as_gray(images)
    boxes = layout.led_boxes() if boxes is None else [tuple(int(v) for v in b) for b in boxes]
    if len(boxes) != layout.n_leds:
        raise ValueError(f"LED frames: {len(boxes)} LED boxes given, the layout has {layout.n_leds} LEDs "
                         f"({layout.n_bits} code + {layout.vernier} phase)")
    h, w = g.shape[1:]
    levels = np.empty((g.shape[0], len(boxes)))
    sat = np.empty_like(levels)
    for i, (r0, r1, c0, c1) in enumerate(boxes):
        if not (0 <= r0 < r1 <= h and 0 <= c0 < c1 <= w):
            raise ValueError(f"LED frames: LED {i}'s box {(r0, r1, c0, c1)} is outside the {h}x{w} image")
        if r1 - r0 > 2 and c1 - c0 > 2:  # one pixel in from the edge (blur, misregistration)
            r0, r1, c0, c1 = r0 + 1, r1 - 1, c0 + 1, c1 - 1
        roi = g[:, r0:r1, c0:c1].reshape(g.shape[0], -1)
        levels[:, i] = roi.mean(axis=1)
        sat[:, i] = (roi >= SATURATED).mean(axis=1)
    return levels, sat


def decode_times(levels: np.ndarray, layout: LedStripLayout, saturation: np.ndarray | None = None):
    """The clock time (mod ``layout.wrap``) each frame shows, from LED levels.

    Returns ``(times, ok)``: ``ok`` is False for frames that cannot be trusted
    (a saturated phase LED).

    Raises ValueError if the recording has no contrast or is saturated."""
    levels = np.asarray(levels, dtype=float)
    nb = int(layout.n_bits)
    code = levels[:, :nb]
    lo, hi = np.percentile(code, 5), np.percentile(code, 95)
    n = levels.shape[0]
    ok = np.ones(n, dtype=bool)
    if saturation is not None:
        frame_sat = np.asarray(saturation)
        # A frame whose dark LEDs are at 255 too is blown out.
        blown = frame_sat[:, :nb].mean(axis=1) > 0.75
        if blown.mean() > 0.1 or lo >= SATURATED:
            first = np.flatnonzero(blown)[:5].tolist()
            raise ValueError(f"LED frames are saturated: in {int(blown.sum())} of {n} frames most LEDs are at "
                             f"255 (frames {first}...); reduce the exposure or the LED brightness")
        ok &= ~blown
        if layout.vernier:
            clipped = frame_sat[:, nb:].max(axis=1) > 0
            if clipped.mean() > 0.1:
                first = np.flatnonzero(clipped)[:5].tolist()
                raise ValueError(f"LED frames are saturated: the phase LEDs clip at 255 in {int(clipped.sum())} "
                                 f"of {n} frames (frames {first}...), which bends their sinusoid; reduce the "
                                 f"exposure or the LED brightness")
            ok &= ~clipped
    if hi - lo < 20:
        raise ValueError(f"LED frames have no contrast: code LEDs span only {hi - lo:.1f} grey levels "
                         f"(5th-95th percentile {lo:.1f}..{hi:.1f}); are the LEDs in the boxes, on, and in focus?")
    bits = code > 0.5 * (lo + hi)
    k = gray_decode(bits)
    T = layout.bit_period
    t_code = (k + 0.5) * T
    if not layout.vernier:
        return t_code, ok
    v = levels[:, nb:nb + 4]
    s, c = v[:, 0] - v[:, 2], v[:, 1] - v[:, 3]
    swing = np.hypot(s, c)
    ok &= swing > 0.05 * (hi - lo)  # phase LEDs washed out (exposure as long as their period)
    Tv = layout.vernier_period
    t_fine = np.mod(np.arctan2(s, c) / (2 * np.pi) * Tv, Tv)  # clock time mod Tv
    t = t_code + wrap(t_fine - t_code, Tv, -Tv / 2)
    return np.mod(t, layout.wrap), ok


def estimate_t_camera(images, stamps, layout: LedStripLayout = LedStripLayout(), boxes=None,
                      min_frames: int = MIN_FRAMES) -> Estimate:
    """``t_camera`` from frames of the LED strip and their stamps.

    Args:
        images: (N, H, W) or (N, H, W, C) uint8 frames.
        stamps: (N,) the camera's stamps (s, system clock), increasing.
        layout: the strip that was filmed (code, phase LEDs, geometry).
        boxes: pixel boxes of the LEDs in a real recording (default: the layout's).
        min_frames: fewest usable frames accepted.

    Returns an ``Estimate`` (standard error of the mean over frames; residual:
    RMS scatter of the per-frame latency, s).

    Raises ValueError: too few frames, non-monotonic stamps, saturated or
    contrast-less frames, a latency that does not decode consistently.
    """
    stamps = check_times(stamps, "LED frames: stamp")
    images = np.asarray(images)
    if images.shape[0] != stamps.size:
        raise ValueError(f"LED frames: {images.shape[0]} images for {stamps.size} stamps")
    if stamps.size < min_frames:
        raise ValueError(f"LED frames: too few frames: {stamps.size}, need at least {min_frames}")
    levels, sat = led_levels(images, layout, boxes)
    shown, ok = decode_times(levels, layout, sat)
    lat = wrap(stamps - shown, layout.wrap, 0.0)
    # Latencies close to 0 or to the wrap would straddle it: centre on the median.
    med0 = np.median(lat[ok]) if ok.any() else 0.0
    lat = wrap(lat, layout.wrap, med0 - layout.wrap / 2)
    keep = ok.copy()
    if keep.sum() >= 3:
        med = np.median(lat[keep])
        mad = 1.4826 * np.median(np.abs(lat[keep] - med))
        cut = 5 * mad + (0.0 if layout.vernier else layout.bit_period) + 1e-6
        keep &= np.abs(lat - med) <= cut
    if keep.sum() < min_frames:
        raise ValueError(f"LED frames: only {int(keep.sum())} of {stamps.size} frames decode consistently, need "
                         f"at least {min_frames}")
    x = lat[keep]
    std = float(np.std(x, ddof=1))
    se = std / math.sqrt(x.size)
    if layout.vernier:
        method = "Gray code + quadrature phase LEDs, mean over frames"
    else:
        # The middle of the tick is right on average only if the frames sample
        # the tick's phases evenly. Frames at few distinct phases (a frame
        # period locked to the tick, no jitter) leave a bias of up to
        # T / (2 m) for m distinct phases: added to the uncertainty.
        m = np.unique(np.round(np.mod(x, layout.bit_period) / layout.bit_period * 100)).size
        bias = layout.bit_period / (2 * m) if m < 20 else 0.0
        se = math.hypot(se, bias)
        method = (f"Gray code (middle of the tick), mean over frames; {m} distinct tick phases"
                  + (f", dithering bias bound {bias * 1e3:.3f} ms included" if bias else ""))
    return Estimate("t_camera", float(np.mean(x)), se, int(x.size), std, "s", method)

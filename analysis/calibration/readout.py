"""t_readout from the camera's stamps and the system's arrival times.

Per frame, ``arrival - stamp`` is ``t_readout`` plus the transfer's jitter
(both on the system clock: the camera's stamp as it claims it, the arrival as
the host's clock reads it when the frame is handed to the consumer). The
estimate is the mean after a robust 5-MAD cut around the median (a stalled
transfer is not the typical latency), with the standard error of that mean.

Sub-frame: each frame gives its own difference of two clock readings; nothing
is quantised to the frame period.

A steady drift of the difference (camera and host clocks running at different
rates) would make the mean depend on the recording; it is reported in the
``method`` text when it exceeds 3 standard errors over the recording.
"""

from __future__ import annotations

import math

import numpy as np

from rtvla.analysis.calibration.estimate import Estimate, check_times

MIN_FRAMES = 10


def estimate_t_readout(stamps, arrivals, min_frames: int = MIN_FRAMES) -> Estimate:
    """``t_readout`` from per-frame camera stamps and arrival times (s).

    Raises ValueError: too few frames, sizes differ, non-monotonic stamps or
    arrivals, frames that arrive before their stamp on average."""
    stamps = check_times(stamps, "t_readout: camera stamp")
    arrivals = np.asarray(arrivals, dtype=float)  # may be out of order (a stalled transfer)
    if arrivals.ndim != 1 or not np.all(np.isfinite(arrivals)):
        bad = np.flatnonzero(~np.isfinite(arrivals.ravel()))
        raise ValueError(f"t_readout: arrival times must be a 1-D array of finite numbers"
                         + (f" (index {bad[0]} is {float(arrivals.ravel()[bad[0]])!r})" if bad.size else ""))
    if stamps.size != arrivals.size:
        raise ValueError(f"t_readout: {stamps.size} stamps but {arrivals.size} arrival times")
    if stamps.size < min_frames:
        raise ValueError(f"t_readout: too few frames: {stamps.size}, need at least {min_frames}")
    d = arrivals - stamps
    med = np.median(d)
    mad = 1.4826 * np.median(np.abs(d - med))
    keep = np.abs(d - med) <= 5 * mad + 1e-9
    x = d[keep]
    if x.size < min_frames:
        raise ValueError(f"t_readout: only {x.size} frames are within 5 MAD of the median delay, need {min_frames}")
    mean = float(np.mean(x))
    if mean < 0:
        raise ValueError(f"t_readout: frames arrive {-mean * 1e3:.3f} ms before their stamps on average: are the "
                         f"stamp and arrival columns swapped, or on different clocks?")
    std = float(np.std(x, ddof=1)) if x.size > 1 else 0.0
    se = std / math.sqrt(x.size)
    method = f"mean of arrival - stamp over {x.size} frames ({stamps.size - x.size} outliers cut)"
    ts = stamps[keep]
    if x.size > 3 and np.ptp(ts) > 0:
        slope, _ = np.polyfit(ts - ts.mean(), x, 1)
        drift = slope * np.ptp(ts)
        if abs(drift) > 3 * se and abs(drift) > 1e-6:
            method += f"; the delay drifts by {drift * 1e3:.3f} ms over the recording (clocks at different rates?)"
    return Estimate("t_readout", mean, se, int(x.size), std, "s", method)

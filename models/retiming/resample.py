"""The first-order hold through a chunk's waypoints at their retimed times,
sampled on a grid: the one interpolation both the server's retimer
(``Retiming.resample``) and the client's ``ChunkExecutor`` use. Pure array
math, so either side may import it."""

from __future__ import annotations

import numpy as np


def linear_resample(times: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``values`` (H, c) at increasing ``times`` (H,)
    onto ``grid`` (K,), held constant outside ``[times[0], times[-1]]``;
    ``H >= 2`` (a ValueError otherwise)."""
    if times.size < 2:
        raise ValueError(f"linear_resample: needs at least 2 samples to interpolate between, got {times.size}")
    # Once per chunk on the executor's splice, so written for small arrays,
    # where numpy's per-call overhead is most of the cost: in-place
    # np.maximum/np.minimum rather than np.clip (whose Python-level wrapper
    # costs more than the arithmetic), ``take`` rather than fancy indexing,
    # and the steps' differences formed once per waypoint rather than
    # gathered twice per sample. The values are the same to the bit
    # (``values[1:] - values[:-1]`` is what ``np.diff`` computes; clipping is
    # a max then a min).
    idx = np.searchsorted(times, grid, side="right") - 1
    np.maximum(idx, 0, out=idx)
    np.minimum(idx, times.size - 2, out=idx)
    t0 = times.take(idx)
    a = (grid - t0) / (times.take(idx + 1) - t0)
    np.maximum(a, 0.0, out=a)
    np.minimum(a, 1.0, out=a)
    return values.take(idx, axis=0) + a[:, None] * (values[1:] - values[:-1]).take(idx, axis=0)


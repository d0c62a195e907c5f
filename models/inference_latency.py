"""How long one inference takes (s): the policy server's latency model.

``draw(seed, request_id)`` is a pure function of its arguments, so an episode
is exactly repeatable and one request's latency never shifts another's.
The rare stalls of ``faults.inference_stall`` are added on top by the server
(``rtvla.models.server_faults``), not here: a stall is a fault, with its own
seeded stream and its own record.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

KINDS = ("constant", "uniform", "normal", "lognormal")


@dataclass(frozen=True)
class InferenceLatency:
    """How long one inference takes (s).

    ``constant``: always ``mean``. ``uniform``: in ``[mean - spread, mean +
    spread]``. ``normal``: ``mean + spread * N(0, 1)``, clipped to
    ``[minimum, mean + 4 spread]``. ``lognormal``: a heavy right tail, with
    ``mean`` and ``spread`` the mean and standard deviation of the latency
    itself (not of its logarithm), not clipped above. ``minimum`` bounds every
    draw from below.
    """

    kind: str = "constant"
    mean: float = 0.05
    spread: float = 0.0
    minimum: float = 0.0

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"InferenceLatency.kind must be one of {KINDS}, got {self.kind!r}")
        for name in ("mean", "spread", "minimum"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"InferenceLatency.{name} must be a finite number >= 0 s, got {v!r}")
        if self.kind == "uniform" and self.spread > self.mean:
            raise ValueError(f"InferenceLatency.spread ({self.spread}) must not exceed mean ({self.mean}) for uniform")
        if self.kind == "lognormal" and self.mean <= 0:
            raise ValueError(f"InferenceLatency.mean must be > 0 s for lognormal, got {self.mean!r}")

    def lognormal_parameters(self) -> tuple[float, float]:
        """(mu, sigma) of ``log(latency)`` that give the latency mean ``mean`` and standard deviation ``spread``."""
        sigma2 = math.log1p((self.spread / self.mean) ** 2)
        return math.log(self.mean) - 0.5 * sigma2, math.sqrt(sigma2)

    def draw(self, seed: int, request_id: int) -> float:
        """One latency, a pure function of (seed, request_id)."""
        if self.kind == "constant":
            return max(self.mean, self.minimum)
        rng = np.random.default_rng([int(seed), int(request_id)])
        if self.kind == "uniform":
            x = self.mean + self.spread * (2.0 * rng.random() - 1.0)
        elif self.kind == "normal":
            x = min(self.mean + self.spread * rng.standard_normal(), self.mean + 4.0 * self.spread)
        else:
            mu, sigma = self.lognormal_parameters()
            x = math.exp(mu + sigma * rng.standard_normal())
        return max(float(x), self.minimum)

    def worst(self) -> float:
        """A latency few draws exceed (s), to size buffers: ``mean + 4 spread``
        (for ``lognormal`` its 99.99th percentile, the tail being longer)."""
        if self.kind == "lognormal":
            mu, sigma = self.lognormal_parameters()
            return max(math.exp(mu + 3.72 * sigma), self.minimum)
        return max(self.mean + 4.0 * self.spread, self.minimum)

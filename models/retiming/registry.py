"""Method name -> class (``METHODS``) and ``make_method``, the one way callers
make a retiming method by name."""

from __future__ import annotations

from rtvla.models.retiming.accel_sqp import AccelSqp
from rtvla.models.retiming.base import RetimingMethod
from rtvla.models.retiming.errors import RetimingError
from rtvla.models.retiming.limits import RetimingLimits
from rtvla.models.retiming.paper_qp import PaperQp
from rtvla.models.retiming.toppra import ToppraTimeOptimal
from rtvla.models.retiming.uniform import UniformSqueeze

METHODS: dict[str, type[RetimingMethod]] = {
    "uniform": UniformSqueeze,
    "paper_qp": PaperQp,
    "accel_sqp": AccelSqp,
    "toppra": ToppraTimeOptimal,
}
"""Method name -> class; ``METHODS[name](limits=..., **options)`` makes one."""


def make_method(name: str, limits: RetimingLimits | None = None, **options) -> RetimingMethod:
    """A new method object by name; ``ValueError`` naming an unknown method or option."""
    if name not in METHODS:
        raise RetimingError(f"unknown retiming method {name!r}; the methods are {sorted(METHODS)}")
    try:
        return METHODS[name](limits=limits, **options)
    except TypeError as e:
        raise RetimingError(f"retiming method {name!r}: {e}") from None

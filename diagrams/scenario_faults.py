"""The scenario's ``faults`` section: one field per fault, each off by default.

Each fault is a dataclass with a ``rate`` (0 = off), the class attributes
``PER`` and ``WINDOWS`` (``validate_faults``) and its own parameters;
its draws are seeded by the scenario's seed and the fault's name
(``rtvla.models.faults``). The stage that injects a fault, and its defined
response, are in the fault's docstring and the README's fault table.
"""

import dataclasses
import math
import typing
from dataclasses import dataclass, field

from rtvla.models.mpc.failure import KINDS


@dataclass
class MpcFailureFault:
    """The MPC back-end fails on a servo tick (``rtvla.models.mpc.failure``).

    rate: probability per servo tick. kind: ``error`` (the solver errs),
    ``timeout`` (its answer comes too late for the tick) or ``mixed`` (each
    failure one or the other, even odds). Response (``LagMpc``): that tick's
    command is the fallback, the braking rate-limited step (``safe_step``),
    logged as ``command.code`` 3; without ``command.kind: mpc`` there is no
    back-end and nothing happens."""

    PER: typing.ClassVar[str] = "servo tick"
    WINDOWS: typing.ClassVar[tuple] = ()
    rate: float = 0.0
    kind: str = "error"

    def check(self, prefix, error) -> None:
        if self.kind not in KINDS:
            error(f"{prefix}.kind", f"must be one of {', '.join(KINDS)}", self.kind)


@dataclass
class FaultsConfig:
    """The faults injected in an episode (none by default)."""

    mpc_failure: MpcFailureFault = field(default_factory=MpcFailureFault)


def check_rate(value, field_name: str, per: str, error) -> None:
    """A fault's ``rate``: finite, >= 0, and <= 1 when it is a probability
    (``per`` an item such as "frame"); ``error(field, message, value)`` raises."""
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        error(field_name, "must be a finite number >= 0", value)
    if per != "second" and value > 1:
        error(field_name, f"is a probability per {per}: must be in [0, 1]", value)


def check_window(value, field_name: str, error) -> None:
    """A ``[shortest, longest]`` duration (s): two finite numbers, 0 <= shortest <= longest."""
    ok = (isinstance(value, (list, tuple)) and len(value) == 2
          and all(isinstance(x, (int, float)) and math.isfinite(x) for x in value) and 0 <= value[0] <= value[1])
    if not ok:
        error(field_name, "must be [shortest, longest] in seconds with 0 <= shortest <= longest", value)


def validate_faults(s, error) -> None:
    """Check ``s.faults``; ``error(field, message, value)`` raises the scenario's error.

    Every fault declares ``PER`` (what its ``rate`` counts: "second", or an
    item such as "frame", making it a probability) and ``WINDOWS`` (its
    ``[shortest, longest]`` duration fields); a fault with more to check has
    a ``check(prefix, error)`` method."""
    for f in dataclasses.fields(s.faults):
        fault, prefix = getattr(s.faults, f.name), f"faults.{f.name}"
        check_rate(fault.rate, f"{prefix}.rate", fault.PER, error)
        for name in fault.WINDOWS:
            check_window(getattr(fault, name), f"{prefix}.{name}", error)
        if hasattr(fault, "check"):
            fault.check(prefix, error)

"""The scenario's ``faults`` section: one field per fault, each off by default.

Each fault is a dataclass with a ``rate`` (0 = off), the class attributes
``PER`` and ``WINDOWS`` (``validate_faults``) and its own parameters;
its draws are seeded by the scenario's seed and the fault's name
(``rtvla.models.faults``). The stage that injects a fault, and its defined
response, are in the fault's docstring and the README's fault table.
"""

import dataclasses
import math
from dataclasses import dataclass


@dataclass
class FaultsConfig:
    """The faults injected in an episode (none by default)."""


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

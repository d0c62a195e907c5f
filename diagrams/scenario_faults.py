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

from rtvla.models.server_faults import MALFORMED_KINDS


@dataclass
class InferenceStallFault:
    """Inferences that take far longer. rate: probability per request;
    ``duration``: [shortest, longest] s added to that request's latency.
    Injected by the policy server; response: the executor pauses
    (``executor.pause_after``) and resumes on the next answer."""

    PER: typing.ClassVar[str] = "request"
    WINDOWS: typing.ClassVar[tuple] = ("duration",)
    rate: float = 0.0
    duration: list[float] = field(default_factory=lambda: [0.5, 2.0])


@dataclass
class ServerSilenceFault:
    """A policy server that answers nothing for a while, then comes back.
    rate: windows per second; ``duration``: [shortest, longest] s. Requests
    in a window are lost, like a restart; response: the executor pauses and
    asks again."""

    PER: typing.ClassVar[str] = "second"
    WINDOWS: typing.ClassVar[tuple] = ("duration",)
    rate: float = 0.0
    duration: list[float] = field(default_factory=lambda: [0.5, 2.0])


@dataclass
class MalformedChunkFault:
    """Answers that are garbage. rate: probability per answer; ``kinds``: the
    kinds drawn from, uniformly (``rtvla.models.server_faults``). Response:
    the executor rejects the chunk with a reason and keeps its plan."""

    PER: typing.ClassVar[str] = "answer"
    WINDOWS: typing.ClassVar[tuple] = ()
    rate: float = 0.0
    kinds: list[str] = field(default_factory=lambda: list(MALFORMED_KINDS))

    def check(self, prefix, error) -> None:
        if (not isinstance(self.kinds, list) or not self.kinds
                or any(k not in MALFORMED_KINDS for k in self.kinds)):
            error(f"{prefix}.kinds", f"must be a non-empty list of {list(MALFORMED_KINDS)}", self.kinds)


@dataclass
class FaultsConfig:
    """The faults injected in an episode (none by default)."""

    inference_stall: InferenceStallFault = field(default_factory=InferenceStallFault)
    server_silence: ServerSilenceFault = field(default_factory=ServerSilenceFault)
    malformed_chunk: MalformedChunkFault = field(default_factory=MalformedChunkFault)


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

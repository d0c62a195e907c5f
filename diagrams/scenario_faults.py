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

from rtvla.models.arguments import nonnegative_finite, one_of, positive_finite
from rtvla.models.mpc.failure import KINDS
from rtvla.models.server_faults import MALFORMED_KINDS


@dataclass
class CameraDropFault:
    """Frames that never arrive (injected by ``DelayedCamera``). rate:
    probability per frame. Response: the server keeps the newest frame that
    did arrive, with its own stamp (an older observation, still aligned)."""

    PER: typing.ClassVar[str] = "frame"
    WINDOWS: typing.ClassVar[tuple] = ()
    rate: float = 0.0


@dataclass
class CameraFreezeFault:
    """A frozen driver: the frame carries the previous frame's content with a
    new stamp (injected by ``DelayedCamera``). rate: probability per frame.
    Response: the server's ``FrameGuard`` finds the content bit-identical to
    the previous frame's and treats the frame as dropped."""

    PER: typing.ClassVar[str] = "frame"
    WINDOWS: typing.ClassVar[tuple] = ()
    rate: float = 0.0


@dataclass
class ReadingDropFault:
    """A joint reading that is not delivered (``ReadingFaults``). rate:
    probability per servo tick. Response: every consumer holds the last
    reading with its own, older stamp."""

    PER: typing.ClassVar[str] = "tick"
    WINDOWS: typing.ClassVar[tuple] = ()
    rate: float = 0.0


@dataclass
class ReadingStaleFault:
    """A reading that repeats the previous reading's q with a new stamp
    (``ReadingFaults``). rate: probability per servo tick. Response:
    ``ReadingGuard`` treats a bit-identical reading as dropped when the
    commands say the arm must have moved by more than ``resolution``."""

    PER: typing.ClassVar[str] = "tick"
    WINDOWS: typing.ClassVar[tuple] = ()
    rate: float = 0.0
    resolution: float = 1e-6  # rad: motion an encoder resolves (see ReadingGuard)

    def check(self, prefix) -> None:
        positive_finite(self.resolution, f"{prefix}.resolution", "rad")


@dataclass
class EffortSaturationFault:
    """Windows in which only ``scale`` of the joints' effort limits is
    available (a weak supply, a hot motor). rate: windows per second
    (Poisson), ``duration`` [shortest, longest] (s). ArmPlant: servo torques
    clipped to scale x limit; LagPlant: the servo's acceleration saturated at
    scale x the arm's torque-equivalent acceleration. The command is not changed."""

    PER: typing.ClassVar[str] = "second"
    WINDOWS: typing.ClassVar[tuple] = ("duration",)
    rate: float = 0.0
    duration: list[float] = field(default_factory=lambda: [0.5, 2.0])
    scale: float = 0.25  # on the LagPlant the saturation binds below ~0.27 (gravity on joint 1)

    def check(self, prefix) -> None:
        if positive_finite(self.scale, f"{prefix}.scale", "") > 1:
            raise ValueError(f"{prefix}.scale must be a fraction of the effort limits in (0, 1], got {self.scale!r}")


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

    def check(self, prefix) -> None:
        if (not isinstance(self.kinds, list) or not self.kinds
                or any(k not in MALFORMED_KINDS for k in self.kinds)):
            raise ValueError(f"{prefix}.kinds must be a non-empty list of {list(MALFORMED_KINDS)}, "
                             f"got {self.kinds!r}")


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

    def check(self, prefix) -> None:
        one_of(self.kind, f"{prefix}.kind", list(KINDS))


@dataclass
class FaultsConfig:
    """The faults injected in an episode (none by default)."""

    camera_drop: CameraDropFault = field(default_factory=CameraDropFault)
    camera_freeze: CameraFreezeFault = field(default_factory=CameraFreezeFault)
    reading_drop: ReadingDropFault = field(default_factory=ReadingDropFault)
    reading_stale: ReadingStaleFault = field(default_factory=ReadingStaleFault)
    effort_saturation: EffortSaturationFault = field(default_factory=EffortSaturationFault)
    inference_stall: InferenceStallFault = field(default_factory=InferenceStallFault)
    server_silence: ServerSilenceFault = field(default_factory=ServerSilenceFault)
    malformed_chunk: MalformedChunkFault = field(default_factory=MalformedChunkFault)
    mpc_failure: MpcFailureFault = field(default_factory=MpcFailureFault)


def check_rate(value, field_name: str, per: str) -> None:
    """A fault's ``rate``: finite, >= 0, and <= 1 when it is a probability
    (``per`` an item such as "frame"); a ``ValueError`` naming ``field_name`` if not."""
    if nonnegative_finite(value, field_name, "") > 1 and per != "second":
        raise ValueError(f"{field_name} is a probability per {per}: must be in [0, 1], got {value!r}")


def check_window(value, field_name: str) -> None:
    """A ``[shortest, longest]`` duration (s): two finite numbers, 0 <= shortest <= longest."""
    ok = (isinstance(value, (list, tuple)) and len(value) == 2
          and all(isinstance(x, (int, float)) and math.isfinite(x) for x in value) and 0 <= value[0] <= value[1])
    if not ok:
        raise ValueError(f"{field_name} must be [shortest, longest] in seconds with 0 <= shortest <= longest, "
                         f"got {value!r}")


def validate_faults(s) -> None:
    """Check ``s.faults``: a ``ValueError`` naming the field (``scenario.faults.<name>.<field>``)
    with the shared checks of ``rtvla.models.arguments`` where one fits.

    Every fault declares ``PER`` (what its ``rate`` counts: "second", or an
    item such as "frame", making it a probability) and ``WINDOWS`` (its
    ``[shortest, longest]`` duration fields); a fault with more to check has
    a ``check(prefix)`` method."""
    for f in dataclasses.fields(s.faults):
        fault, prefix = getattr(s.faults, f.name), f"scenario.faults.{f.name}"
        check_rate(fault.rate, f"{prefix}.rate", fault.PER)
        for name in fault.WINDOWS:
            check_window(getattr(fault, name), f"{prefix}.{name}")
        if hasattr(fault, "check"):
            fault.check(prefix)

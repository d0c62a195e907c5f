"""FrameGuard: the server's check for frozen frames, before the policy.

A frozen camera driver sends the previous frame's image again under a new
stamp. Paired as fresh, it would tell the policy that the world at the new
stamp looks as it did a frame earlier. The guard compares each new frame's
content with the last frame it passed on (a real stack compares image
hashes; the simulated content is compared bit for bit, ``is_frozen``): an
identical content under a new index is treated as a dropped frame -- the
guard keeps passing on the last distinct frame with its true stamp.

What it cannot catch (documented in the README's fault table): a repeat of a
frame the server never saw (a frozen frame right after a dropped one looks
distinct), a driver that freezes with changing noise, and, the other way, a
truly static scene without sensor noise is flagged (harmlessly: its content is
the same; only its stamp is older).

Ports:

- input  ``frame`` (abstract ``Frame`` or ``None``): the camera's output.
- output ``frame`` (abstract ``Frame`` or ``None``): the frame for the policy.

State (abstract, updated every ``period``, the policy's poll period): the last
frame passed on and the detections ``((t, frame index), ...)``; the output is
computed from the input and that state, so it adds no delay.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from rtvla.models.arguments import positive_finite


@dataclass(frozen=True)
class _GuardState:
    """The guard's abstract state: never mutated, only replaced. The
    simulator copies abstract state every tick, and pydrake copies a Python
    value with ``copy.deepcopy``: of a frame and a growing list of detections
    that cost ~10x the rest of a fixture episode at a freeze rate of 0.9.
    Being immutable, the value can be shared instead of copied."""

    last: object = None
    detections: tuple = ()

    def __deepcopy__(self, memo):
        return self


def is_frozen(frame, last) -> bool:
    """Whether ``frame`` is a new frame (another index) whose content is bit-identical to ``last``'s."""
    return (frame is not None and last is not None and frame.index != last.index
            and np.array_equal(frame.content, last.content))


class FrameGuard(LeafSystem):
    def __init__(self, period: float):
        super().__init__()
        self.period = positive_finite(period, "FrameGuard: period")
        self._in = self.DeclareAbstractInputPort("frame", AbstractValue.Make(None))
        self._state = self.DeclareAbstractState(AbstractValue.Make(_GuardState()))
        self.DeclareAbstractOutputPort("frame", lambda: AbstractValue.Make(None), self._calc)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.period, 0.0, self._update)

    def _passed(self, context):
        frame = self._in.Eval(context)
        last = context.get_abstract_state(self._state).get_value().last
        return (last, True) if is_frozen(frame, last) else (frame, False)

    def _calc(self, context, output):
        output.set_value(self._passed(context)[0])

    def _update(self, context, state):
        frame, frozen = self._passed(context)
        detections = context.get_abstract_state(self._state).get_value().detections
        if frozen and (not detections or detections[-1][1] != self._in.Eval(context).index):
            detections = detections + ((context.get_time(), self._in.Eval(context).index),)
        state.get_mutable_abstract_state(self._state).set_value(_GuardState(frame, detections))

    def detections(self, context) -> list[tuple[float, int]]:
        """``(t, frame index)`` of every frozen frame found, when first seen."""
        return list(context.get_abstract_state(self._state).get_value().detections)

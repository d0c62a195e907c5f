"""KeyboardThrottle: a person drives the throttle from the keyboard.

The same throttle the simulated operator pushes (``ThrottleOperator``), from
a terminal: in a run paced to the wall clock (``realtime_rate: 1``), a
person watching the robot presses

- ``+`` / ``=`` / ``k`` / up arrow: faster (one notch, ``bound ** 0.25``);
- ``-`` / ``j`` / down arrow: slower;
- ``0`` / space: back to the model's speed;

and the throttle is ``bound ** lever``, lever in [-1, 1] in quarter steps.
Each change is written to ``echo`` (stderr) as ``throttle 1.19x``.

Keys come from a key source: any object with ``read() -> str`` returning
the keys typed since the last call without waiting (``TerminalKeys`` reads
a terminal's stdin; tests pass their own).

Ports:

- output ``throttle`` (1): state output, 1 until a key is pressed.

Args:
    bound: the throttle's range factor (> 1).
    keys: the key source (default: ``TerminalKeys()`` on this process's stdin).
    period: how often the keys are read (s).
    echo: a text stream for the throttle's changes, or None.
"""

from __future__ import annotations

import atexit
import math
import os
import select
import sys

import numpy as np
from pydrake.systems.framework import LeafSystem

NOTCH = 0.25
_FASTER = ("+", "=", "k", "\x1b[A")
_SLOWER = ("-", "j", "\x1b[B")
_RESET = ("0", " ")


class TerminalKeys:
    """Keys typed on a terminal, read without waiting and without Enter.

    Puts the terminal (``fd``, default stdin) in cbreak mode (keys arrive
    one by one, not echoed) until ``close()`` or the end of the process."""

    def __init__(self, fd: int | None = None):
        import termios  # POSIX only, so imported where a terminal is actually used
        import tty

        no_terminal = ("KeyboardThrottle: stdin is not a terminal; the keyboard throttle needs one "
                       "(run rtvla in a terminal, e.g. under tmux)")
        try:
            self.fd = sys.stdin.fileno() if fd is None else int(fd)
        except (AttributeError, OSError, ValueError):  # stdin replaced (a test runner) or closed
            raise ValueError(no_terminal) from None
        if not os.isatty(self.fd):
            raise ValueError(no_terminal)
        self._saved = termios.tcgetattr(self.fd)
        self._termios = termios
        tty.setcbreak(self.fd)
        atexit.register(self.close)

    def read(self) -> str:
        out = b""
        while select.select([self.fd], [], [], 0)[0]:
            chunk = os.read(self.fd, 64)
            if not chunk:
                break
            out += chunk
        return out.decode(errors="ignore")

    def close(self) -> None:
        if self._saved is not None:
            self._termios.tcsetattr(self.fd, self._termios.TCSADRAIN, self._saved)
            self._saved = None


def lever_after(lever: float, keys: str) -> float:
    """The lever after ``keys`` (arrow keys are their escape sequences)."""
    i = 0
    while i < len(keys):
        k3 = keys[i:i + 3]
        if k3 in ("\x1b[A", "\x1b[B"):
            key, i = k3, i + 3
        else:
            key, i = keys[i], i + 1
        if key in _FASTER:
            lever = min(1.0, lever + NOTCH)
        elif key in _SLOWER:
            lever = max(-1.0, lever - NOTCH)
        elif key in _RESET:
            lever = 0.0
    return lever


class KeyboardThrottle(LeafSystem):
    def __init__(self, bound: float, keys=None, period: float = 0.02, echo=sys.stderr):
        super().__init__()
        if not (math.isfinite(bound) and bound > 1.0):
            raise ValueError(f"KeyboardThrottle: bound must be a finite number > 1, got {bound!r}")
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"KeyboardThrottle: period must be > 0 s, got {period!r}")
        self.bound = float(bound)
        self.keys = keys if keys is not None else TerminalKeys()
        self.echo = echo
        self._throttle = self.DeclareDiscreteState(np.ones(1))
        self._lever = self.DeclareDiscreteState(np.zeros(1))
        self.DeclareStateOutputPort("throttle", self._throttle)
        self.DeclarePeriodicDiscreteUpdateEvent(float(period), 0.0, self._read)

    def _read(self, context, discrete_state):
        typed = self.keys.read()
        if not typed:
            return
        held = discrete_state.get_mutable_value(self._lever)
        lever = lever_after(float(held[0]), typed)
        if lever != held[0]:
            held[0] = lever
            throttle = discrete_state.get_mutable_value(self._throttle)
            throttle[0] = self.bound ** lever
            if self.echo is not None:
                self.echo.write(f"\nthrottle {throttle[0]:.2f}x (t = {context.get_time():.1f} s)\n")
                self.echo.flush()

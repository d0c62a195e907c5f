"""What a chunk model may raise instead of returning a chunk.

``AsyncPolicy`` turns each into the outcome a real deployment sees, so that a
remote policy that fails is an event of the episode, never a crash:

- ``NoAnswer``: no answer will come for this request (the server closed the
  connection, or did not answer in time). The request stays outstanding and
  the executor's deadline makes it a policy timeout.
- ``BadAnswer``: an answer came but cannot be a chunk (no ``actions``, the
  wrong shape, non-finite values, not msgpack). It is published as a chunk
  the executor rejects, with this reason in the chunk table.
"""


class NoAnswer(RuntimeError):
    """The policy will not answer this request; the message says why."""


class BadAnswer(ValueError):
    """The policy's answer is not a usable chunk; the message says why."""

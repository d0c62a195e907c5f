"""The command line's list arguments: comma-separated items and seed lists.

Shared by every command module, so that ``--seeds 0-99`` means the same to
``rollout``, ``sweep`` and ``evaluate``: the parsing is
``rtvla.models.arguments.item_list`` / ``seed_list`` (which the analysis
scripts use too); here their ``ValueError`` becomes the commands'
``RolloutError``. Imports the error lazily, as every command module does (see
``rtvla.cli``: ``rtvla --help`` loads no Drake).
"""

from __future__ import annotations

from rtvla.models import arguments


def csv_list(text: str, what: str) -> list:
    """``arguments.item_list``, its error a ``RolloutError``."""
    return _as_rollout_error(arguments.item_list, text, what)


def seed_list(text: str, what: str = "--seeds") -> list:
    """``arguments.seed_list``, its error a ``RolloutError``."""
    return _as_rollout_error(arguments.seed_list, text, what)


def _as_rollout_error(parse, text, what):
    from rtvla.analysis.rollout import RolloutError

    try:
        return parse(text, what)
    except ValueError as e:
        raise RolloutError(str(e)) from None

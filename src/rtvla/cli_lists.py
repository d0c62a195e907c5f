"""The command line's list arguments: comma-separated items and seed lists.

Shared by every command module, so that ``--seeds 0-99`` means the same to
``rollout``, ``sweep`` and ``evaluate``. Imports the error lazily, as every
command module does (see ``rtvla.cli``: ``rtvla --help`` loads no Drake).
"""

from __future__ import annotations


def csv_list(text: str, what: str) -> list:
    """The comma-separated items of ``text``; an empty list or an empty item
    ("1,,2": a typo, not a value to drop) is an error naming ``what``."""
    from rtvla.analysis.rollout import RolloutError

    items = [t.strip() for t in str(text).split(",")]
    if not any(items):
        raise RolloutError(f"{what} has no values: {text!r}")
    if not all(items):
        raise RolloutError(f"{what}: an empty item in {text!r}")
    return items


def seed_list(text: str, what: str = "--seeds") -> list:
    """Seeds from ``text``: comma-separated integers and ranges ``A-B``
    (inclusive); a seed given twice (it would count twice) is an error."""
    from rtvla.analysis.rollout import RolloutError

    out = []
    for item in csv_list(text, what):
        first, dash, last = item.partition("-")
        try:
            seeds = range(int(first), int(last) + 1) if dash and first else [int(item)]
        except ValueError:
            raise RolloutError(f"{what}: {item!r} is not an integer or a range A-B") from None
        if dash and first and not seeds:
            raise RolloutError(f"{what}: the range {item!r} is empty (A-B needs A <= B)")
        for seed in seeds:
            if seed in out:  # the same episode twice would count twice
                raise RolloutError(f"{what}: seed {seed} is given twice in {text!r}")
            out.append(seed)
    return out

"""Output paths of the command line: checked before the work starts, so a bad
path fails at once with a clear error, not after a long run whose results it
would lose."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


class OutputPathError(ValueError):
    """An output path the command cannot write to."""


def output_folder(path, flag: str = "--out"):
    """Check that the folder ``path`` can be written to, or created, before
    the work starts: a bad path then fails at once with a clear error, not
    after a long run whose results it would lose. Nothing is left behind:
    the probe's folder and file are removed (bad arguments found later must
    leave no folder behind)."""
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise OutputPathError(f"{flag} {str(path)!r} exists and is not a folder")
    existing = next(p for p in (folder, *folder.absolute().parents) if p.exists())
    if not existing.is_dir():
        raise OutputPathError(f"{flag} {str(path)!r}: {str(existing)!r} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise OutputPathError(f"{flag} {str(path)!r}: {str(existing)!r} is not writable")
    _probe_write(folder, path, flag)
    return folder


def _probe_write(folder, path, flag: str) -> None:
    """Create ``folder`` and a file in it, then remove both: the only test
    that holds everywhere. Permission bits say yes to root on /proc and /sys,
    and to anyone on a read-only mount, where the write would fail after the
    run."""
    made = [p for p in (folder, *folder.absolute().parents) if not p.exists()]
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".rtvla-probe-"):
            pass
    except OSError as e:
        raise OutputPathError(f"{flag} {str(path)!r} cannot be written: {e.strerror or e}") from None
    finally:
        for p in made:  # deepest first: leave no folder behind
            try:
                p.rmdir()
            except OSError:
                pass


def output_file(path, flag: str = "--out"):
    """``output_folder`` for a file's folder; ``path`` itself must not be a folder."""
    file = Path(path)
    if file.is_dir():
        raise OutputPathError(f"{flag} {str(path)!r} is a folder; give a file name")
    output_folder(file.parent, flag=f"{flag} {str(path)!r}: its folder")
    return file

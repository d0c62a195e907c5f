"""A separate Python environment with the published ``openpi-client``.

openpi-client pins numpy < 2, so it cannot share rtvla's environment; the
interop tests and the round-trip benchmark run its ``WebsocketClientPolicy``
(and openpi-style servers written with its ``msgpack_numpy``) in a venv of
their own, made once into ``$RTVLA_CACHE/openpi-client-<version>`` (default
``~/.cache/rtvla``) and reused. Making it needs the package index (pip).
``typing_extensions`` is added because openpi-client 0.1.2 imports it
without declaring it.
"""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys
from pathlib import Path

VERSION = "0.1.2"
# Scripts run by that venv's interpreter (they import openpi_client, never rtvla).
SCRIPTS = Path(__file__).parent / "openpi_scripts"
REQUIREMENTS = (f"openpi-client=={VERSION}", "typing_extensions")


class OpenpiEnvError(RuntimeError):
    """The environment could not be made (most often: no package index); the message has pip's words."""


def env_dir() -> Path:
    return Path(os.environ.get("RTVLA_CACHE", Path.home() / ".cache" / "rtvla")) / f"openpi-client-{VERSION}"


def python(timeout: float = 900.0) -> Path:
    """The venv's interpreter, making the venv first if it is not there (or was left half made)."""
    root = env_dir()
    exe, done = root / "bin" / "python", root / ".complete"
    if done.is_file() and exe.is_file():
        return exe
    root.parent.mkdir(parents=True, exist_ok=True)
    with open(root.parent / f".{root.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another process may be making it
        if done.is_file() and exe.is_file():
            return exe
        steps = ([sys.executable, "-m", "venv", "--clear", str(root)],
                 [str(exe), "-m", "pip", "install", "--quiet", "--disable-pip-version-check", *REQUIREMENTS],
                 [str(exe), "-c", "from openpi_client import msgpack_numpy, websocket_client_policy"])
        for cmd in steps:
            try:
                r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
            except subprocess.TimeoutExpired:
                raise OpenpiEnvError(f"{' '.join(cmd[:4])} ... took over {timeout:.0f} s") from None
            if r.returncode != 0:
                tail = "\n".join((r.stderr or r.stdout).strip().splitlines()[-5:])
                raise OpenpiEnvError(f"{' '.join(cmd[:4])} ... failed (exit {r.returncode}):\n{tail}")
        done.write_text(" ".join(REQUIREMENTS) + "\n")
    return exe

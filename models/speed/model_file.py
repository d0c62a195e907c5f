"""Speed-model files: the weights, the training configuration, the feature version.

A file (``torch.save`` of plain data, read back with ``weights_only=True``,
so loading runs no pickled code) holds::

    {"format": "rtvla-speed-model", "format_version": 1,
     "kind": "regression" | "failure_rate",
     "feature_version": FEATURE_VERSION, "feature_names": [...],
     "network": {"num_inputs": int, "hidden": [int, ...]},
     "state_dict": {...},                 # SpeedMlp weights and standardisation
     "settings": {...},                   # what inference needs (kind-specific)
     "training": {...}}                   # how it was trained (config, data, command)

``save_model_file(path, kind, net, settings, training)`` writes one;
``read_model_file(path)`` returns ``(contents, net)`` or raises
``SpeedModelError`` naming the file and what is wrong: missing, not a model
file (corrupt, truncated, another format), another feature version or
feature list than this rtvla computes, an unknown kind, weights that do not
fit the network. ``load_speed_model(path)`` (in ``rtvla.models.speed``'s
``loading`` module) turns a file into the model of its kind.
"""

from __future__ import annotations

import io
from pathlib import Path

import torch

from rtvla.models.speed.features import FEATURE_NAMES, FEATURE_VERSION
from rtvla.models.speed.mlp import SpeedMlp

FORMAT = "rtvla-speed-model"
FORMAT_VERSION = 1
KINDS = ("regression", "failure_rate")


class SpeedModelError(ValueError):
    """A speed-model file that cannot be used (the message names it)."""


def save_model_file(path, kind: str, net: SpeedMlp, hidden, settings: dict, training: dict) -> Path:
    """Write a model file (parents created); returns its path."""
    if kind not in KINDS:
        raise SpeedModelError(f"speed model kind must be one of {KINDS}, got {kind!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    contents = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "kind": kind,
        "feature_version": FEATURE_VERSION, "feature_names": list(FEATURE_NAMES),
        "network": {"num_inputs": int(net.mean.numel()), "hidden": [int(h) for h in hidden]},
        "state_dict": {k: v.detach().clone() for k, v in net.state_dict().items()},
        "settings": settings, "training": training,
    }
    buf = io.BytesIO()
    torch.save(contents, buf)
    path.write_bytes(buf.getvalue())
    return path


def read_model_file(path) -> tuple[dict, SpeedMlp]:
    """``(contents, net)`` of the model file at ``path`` (see the module docstring)."""
    path = Path(path)
    where = f"speed model file {str(path)!r}"
    if not path.is_file():
        raise SpeedModelError(f"{where} does not exist")
    try:
        contents = torch.load(io.BytesIO(path.read_bytes()), weights_only=True)
    except Exception as e:  # torch's own message says what it could not read
        raise SpeedModelError(f"{where} is not a readable model file (corrupt or truncated?): "
                              f"{type(e).__name__}: {str(e).strip()[:200]}") from None
    if not isinstance(contents, dict) or contents.get("format") != FORMAT:
        raise SpeedModelError(f"{where} is not an rtvla speed model (no format {FORMAT!r})")
    if contents.get("format_version") != FORMAT_VERSION:
        raise SpeedModelError(f"{where} has format version {contents.get('format_version')!r}, "
                              f"this rtvla reads {FORMAT_VERSION}")
    if contents.get("kind") not in KINDS:
        raise SpeedModelError(f"{where} has kind {contents.get('kind')!r}, expected one of {KINDS}")
    if contents.get("feature_version") != FEATURE_VERSION or contents.get("feature_names") != list(FEATURE_NAMES):
        raise SpeedModelError(f"{where} was trained on feature version {contents.get('feature_version')!r}, "
                              f"this rtvla computes version {FEATURE_VERSION} ({len(FEATURE_NAMES)} features): "
                              f"retrain it")
    try:
        spec = contents["network"]
        net = SpeedMlp(int(spec["num_inputs"]), tuple(int(h) for h in spec["hidden"]))
        net.load_state_dict(contents["state_dict"])
    except Exception as e:
        raise SpeedModelError(f"{where}: its weights do not fit its network: {type(e).__name__}: "
                              f"{str(e).strip()[:200]}") from None
    net.eval()
    for key in ("settings", "training"):
        if not isinstance(contents.get(key), dict):
            raise SpeedModelError(f"{where} lacks its {key!r} mapping")
    return contents, net

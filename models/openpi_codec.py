"""The openpi wire format: msgpack with numpy arrays as tagged maps.

openpi's ``openpi_client.msgpack_numpy`` packs an array as the map
``{b"__ndarray__": True, b"data": raw bytes, b"dtype": dtype.str, b"shape": shape}``
and a numpy scalar as ``{b"__npgeneric__": True, b"data": value, b"dtype": dtype.str}``;
object, void and complex dtypes are refused (no pickle, ever). These are the
same few lines, so that rtvla speaks it without depending on openpi-client
(which pins numpy < 2). Why not the ``msgpack-numpy`` package: its maps use
other keys (``b"nd"``, ``b"type"``, ``b"kind"``), so openpi peers cannot read
what it writes, and it falls back to pickle for object arrays.
"""

from __future__ import annotations

import msgpack
import numpy as np


def _pack(obj):
    if isinstance(obj, (np.ndarray, np.generic)) and obj.dtype.kind in ("V", "O", "c"):
        raise ValueError(f"openpi wire format: unsupported dtype {obj.dtype}")
    if isinstance(obj, np.ndarray):
        return {b"__ndarray__": True, b"data": obj.tobytes(), b"dtype": obj.dtype.str, b"shape": obj.shape}
    if isinstance(obj, np.generic):
        return {b"__npgeneric__": True, b"data": obj.item(), b"dtype": obj.dtype.str}
    return obj


def _unpack(obj):
    if b"__ndarray__" in obj:
        return np.ndarray(buffer=obj[b"data"], dtype=np.dtype(obj[b"dtype"]), shape=obj[b"shape"])
    if b"__npgeneric__" in obj:
        return np.dtype(obj[b"dtype"]).type(obj[b"data"])
    return obj


def packb(obj) -> bytes:
    """``obj`` (dicts, lists, numbers, strings, numpy arrays and scalars) as bytes."""
    return msgpack.packb(obj, default=_pack)


def unpackb(data: bytes):
    """The object ``data`` holds; arrays come back read-only, as openpi's do."""
    return msgpack.unpackb(data, object_hook=_unpack)

r"""The dense back-end's active-set loop in C, compiled on first use (optional).

``DenseActiveSetBackend`` runs the same algorithm in numpy; a numpy call
costs a microsecond or more whatever its size, and one active-set iteration
takes ~25 of them, so the C version (the identical algorithm: the same
tolerances, warm start, merged ``y_0`` row and refinement) makes a
constrained tick far cheaper. The source, ``gi_kernel.c``, ships beside this
module as package data; ``load()`` compiles it once with the system C
compiler (``$CC`` or ``cc``, ``FLAGS``) into ``$RTVLA_CACHE`` (default
``~/.cache/rtvla``), keyed by a hash of the source and the flags, and loads
it with ``ctypes``. Without a compiler ``load()`` returns None and the
back-end uses numpy (``kernel="auto"``).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import tempfile
import warnings
from importlib import resources
from pathlib import Path

import numpy as np

from rtvla.models.mpc.problem import OK

FLAGS = ["-O3", "-std=c99", "-shared", "-fPIC"]
_LIB = None
_TRIED = False


def source() -> str:
    """The kernel's C source (``gi_kernel.c``, package data)."""
    return resources.files("rtvla.models.mpc").joinpath("gi_kernel.c").read_text()


def _cache_dir() -> Path:
    return Path(os.environ.get("RTVLA_CACHE", Path.home() / ".cache" / "rtvla"))


def load():
    """The compiled kernel (a ``ctypes.CDLL``), or None if it cannot be built."""
    global _LIB, _TRIED
    if _TRIED:
        return _LIB
    _TRIED = True
    code = source()
    key = hashlib.sha1((code + " ".join(FLAGS)).encode()).hexdigest()[:12]
    out = _cache_dir() / f"rtvla_gi_{key}.so"
    try:
        if not out.exists():
            out.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory() as tmp:
                src = Path(tmp) / "gi.c"
                src.write_text(code)
                obj = Path(tmp) / "gi.so"
                cc = os.environ.get("CC", "cc")
                subprocess.run([cc, *FLAGS, "-o", str(obj), str(src), "-lm"],
                               check=True, capture_output=True, timeout=120)
                os.replace(obj, out)  # atomic: concurrent builders race harmlessly
        lib = ctypes.CDLL(str(out))
    except (OSError, subprocess.SubprocessError) as e:
        warnings.warn(f"rtvla: the C active-set kernel could not be built ({e}); using numpy", RuntimeWarning)
        return None
    vp, dp, ip = ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p
    lib.rtvla_create.restype = vp
    lib.rtvla_create.argtypes = [ip, ctypes.c_double] + [dp] * 11 + [ip]
    lib.rtvla_destroy.argtypes = [vp]
    lib.rtvla_reset.argtypes = [vp]
    lib.rtvla_solve.restype = ctypes.c_int
    lib.rtvla_solve.argtypes = [vp, dp, vp, vp, dp, ip, ip]
    _LIB = lib
    return lib


class CKernel:
    """The compiled loop bound to one ``DenseActiveSetBackend``'s constant
    data (the kernel points into arrays this object keeps alive).

    Args:
        lib: ``load()``'s library.
        backend: the ``DenseActiveSetBackend`` whose data it solves with.
    """

    def __init__(self, lib, backend):
        f64 = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
        be = backend
        n, N = be.num_joints, be.problem.horizon
        keep = dict(W=f64(be._W), off=f64(be._off), sgn8=f64(be._sgn8), mid=f64(be._mid),
                    half=f64(be._half), half_rel=f64(be._half_rel), lohi=f64(be._lohi),
                    lohi_rel=f64(be._lohi_rel), S=f64(be.S), HCT=f64(be._HCT), diagS=f64(be._diagS),
                    shift=np.ascontiguousarray(be._shift, dtype=np.int32),
                    dims=np.array([n, N, be._B.shape[0], be.max_iterations], dtype=np.int32))
        addr = {k: v.ctypes.data for k, v in keep.items()}
        self._lib = lib
        self._handle = lib.rtvla_create(addr["dims"], be.tol, *(addr[k] for k in (
            "W", "off", "sgn8", "mid", "half", "half_rel", "lohi", "lohi_rel", "S", "HCT", "diagS", "shift")))
        self._keep = keep
        self._PinT = np.zeros((be.problem.num_params, n))
        self._Yout = np.zeros((n, N))
        self._st = np.zeros(n, np.int32)
        self._it = np.zeros(n, np.int32)
        self._rel = np.zeros(n, np.uint8)
        self._whi = np.zeros(n, np.uint8)
        self._addr = [self._PinT.ctypes.data, self._rel.ctypes.data, self._whi.ctypes.data,
                      self._Yout.ctypes.data, self._st.ctypes.data, self._it.ctypes.data]
        self._ok = np.zeros(n, int)
        self._ok.setflags(write=False)

    def __del__(self):
        if getattr(self, "_handle", None) is not None:
            self._lib.rtvla_destroy(self._handle)
            self._handle = None

    def reset(self) -> None:
        """Forget the warm start."""
        self._lib.rtvla_reset(self._handle)

    def solve(self, P, relax, which):
        """``(Y, status, iterations, all_ok, total_iterations)``, as
        ``DenseActiveSetBackend.solve`` (plus its two summaries)."""
        a = self._addr
        np.copyto(self._PinT, P.T)  # a plain copy when P is the transpose of a C array (LagMpc's)
        rel = 0
        whi = 0
        if relax is not None and np.any(relax):
            self._rel[:] = relax
            rel = a[1]
        if which is not None:
            self._whi[:] = which
            whi = a[2]
        code = self._lib.rtvla_solve(self._handle, a[0], rel, whi, a[3], a[4], a[5])
        worst = code & 15
        return (self._Yout.copy(), (self._ok if worst == OK else self._st.astype(int)), self._it.astype(int),
                worst == OK, code >> 4)

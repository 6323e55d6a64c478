"""Native code for hot CasADi functions, called through ctypes with preallocated buffers.

A CasADi Function called from Python costs ~20-25 us per call, whatever it computes; the 1 kHz
loop calls the plant 65,000 times per tour. The generated C code of the same Function, compiled
with the machine's C compiler and called through ctypes, costs a few microseconds. The C source is
CasADi's own code generation of the one model definition, so nothing is written twice. Without
a compiler (or with RDIP_NO_COMPILE=1) the interpreted Function is used: same numbers, slower.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME", str(Path.home() / ".cache"))
    return Path(os.environ.get("RDIP_JIT_CACHE", Path(base) / "rdip" / "native"))


class NativeFunction:
    """Call a single-output CasADi Function with dense vector inputs via its compiled C code.
    `__call__(*inputs)` takes 1-D float arrays / floats and returns a new (n_out,) array."""

    def __init__(self, fn: ca.Function, lib: ctypes.CDLL):
        self._lib = lib
        self._fn = getattr(lib, fn.name())
        self._fn.restype = ctypes.c_int
        n_in = fn.n_in()
        self._in = [np.zeros(fn.nnz_in(i)) for i in range(n_in)]
        self._out = np.zeros(fn.nnz_out(0))
        dp = ctypes.POINTER(ctypes.c_double)
        # Functions that call others need sz_arg / sz_res slots, not only their own inputs.
        self._arg = (dp * max(n_in, fn.sz_arg(), 1))(*[a.ctypes.data_as(dp) for a in self._in])
        self._res = (dp * max(1, fn.sz_res()))(self._out.ctypes.data_as(dp))
        self._iw = (ctypes.c_longlong * max(fn.sz_iw(), 1))()
        self._w = (ctypes.c_double * max(fn.sz_w(), 1))()

    def __call__(self, *inputs) -> np.ndarray:
        for buf, val in zip(self._in, inputs, strict=True):
            buf[:] = val
        if self._fn(self._arg, self._res, self._iw, self._w, 0):
            raise RuntimeError("native function failed")
        return self._out.copy()


def native(fn: ca.Function):
    """A fast callable for `fn` (NativeFunction), or None when no C compiler is available."""
    if os.environ.get("RDIP_NO_COMPILE") or shutil.which("cc") is None:
        return None
    cg = ca.CodeGenerator(fn.name() + ".c", {"with_header": False, "casadi_int": "long long"})
    cg.add(fn)
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / (fn.name() + ".c")
        cg.generate(tmp + os.sep)
        code = src.read_text()
        key = hashlib.sha256(code.encode()).hexdigest()[:16]
        lib_path = _cache_dir() / f"{fn.name()}_{key}.so"
        if not lib_path.exists():
            lib_path.parent.mkdir(parents=True, exist_ok=True)
            tmp_lib = Path(tmp) / "lib.so"
            proc = subprocess.run(
                ["cc", "-O2", "-shared", "-fPIC", str(src), "-o", str(tmp_lib), "-lm"],
                capture_output=True,
                text=True,
            )
            if proc.returncode != 0:
                return None
            # a name of this process's own: two processes building the same function at once
            # would otherwise write into one temporary and swap in a half-written library
            tmp_dst = lib_path.with_name(f"{lib_path.name}.{os.getpid()}.tmp")
            shutil.copyfile(tmp_lib, tmp_dst)
            os.replace(tmp_dst, lib_path)
    try:
        return NativeFunction(fn, ctypes.CDLL(str(lib_path)))
    except OSError:
        return None

"""Native code for hot CasADi functions, called through ctypes with preallocated buffers.

A CasADi Function called from Python costs ~20-25 us per call, whatever it computes; the 1 kHz
loop calls the plant 65,000 times per tour. The generated C code of the same Function, compiled
with the machine's C compiler and called through ctypes, costs a few microseconds. The C source is
CasADi's own code generation of the one model definition, so nothing is written twice. Without
a compiler (or with RDIP_NO_COMPILE=1) the interpreted Function is used: same numbers, slower.
"""

from __future__ import annotations

import ctypes
import os
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from rdip.core.cbuild import BuildError, build_library, compiler

# the flags the plant and identification functions have always been built with (CasADi's
# generated code is not held to cbuild.STRICT_C99)
NATIVE_FLAGS = ("-O2", "-lm")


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
    """A fast callable for `fn` (NativeFunction), or None when no C compiler is available or
    it rejects the code (rdip.core.cbuild builds and caches the library)."""
    if os.environ.get("RDIP_NO_COMPILE") or compiler() is None:
        return None
    cg = ca.CodeGenerator(fn.name() + ".c", {"with_header": False, "casadi_int": "long long"})
    cg.add(fn)
    with tempfile.TemporaryDirectory() as tmp:
        cg.generate(tmp + os.sep)
        try:
            lib = build_library([Path(tmp) / (fn.name() + ".c")], fn.name(), NATIVE_FLAGS)
        except (BuildError, OSError):
            return None
    return NativeFunction(fn, lib)

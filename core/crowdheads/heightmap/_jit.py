"""Numba compilation helpers shared by the height-map kernels.

:func:`slp_vectorized` compiles (on first call) the kernels of this package with LLVM's
SLP vectoriser switched on.  Numba turns it off by default because of miscompilations in
some patterns (numba PR #8852); the kernels here are short, float32, straight-line inner
loops over 8 histogram bins or over the labels, which SLP turns into 256-bit vector
operations (measured 1.7x on the DAISY distance), and each kernel is checked against a
pure-numpy reference in the tests.  Set ``CROWDHEADS_NUMBA_SLP=0`` to compile without it.
The flag is read by numba's code generator when a function is optimised, so it only
matters while a kernel is being compiled; cached kernels are reused as compiled.
"""

from __future__ import annotations

import os
import threading
from contextlib import contextmanager

import numba

_lock = threading.RLock()


@contextmanager
def slp_vectorized():
    """Context in which numba compiles with SLP vectorisation (unless disabled by env)."""
    if os.environ.get("CROWDHEADS_NUMBA_SLP", "1") == "0":
        yield
        return
    with _lock:
        old = numba.config.SLP_VECTORIZE
        numba.config.SLP_VECTORIZE = 1
        try:
            yield
        finally:
            numba.config.SLP_VECTORIZE = old

"""Numba compilation helpers shared by the height-map kernels.

:func:`slp_vectorized` compiles (on first call) the kernels of this package with LLVM's
SLP vectoriser switched on.  Numba turns it off by default because of miscompilations in
some patterns (numba PR #8852); the kernels here are short, float32, straight-line inner
loops over 8 histogram bins or over the labels, which SLP turns into 256-bit vector
operations (measured 1.7x on the DAISY distance), and each kernel is checked
against a pure-numpy reference in the tests.  Set ``CROWDHEADS_NUMBA_SLP=0`` to compile without it
(on by default, see *Determinism* below).
The flag is read by numba's code generator when a function is optimised, so it only
matters while a kernel is being compiled; cached kernels are reused as compiled.

``slp_vectorized(loop=False)`` also switches LLVM's *loop* vectoriser off for the kernel.
On AVX-512 machines it vectorises the loop over the S histograms of a DAISY distance with
``vgatherqps`` (one gather per orientation bin, since each histogram lives at its own row
offset), which is slower than the 8-bin contiguous loads SLP makes of the inner loop: the
cost volume of the dense scene at 960x540 took 0.52 s instead of 0.88 s, with identical
output (``benchmarks/bench_heightmap.py``; ``cost_volume`` and the ground evidence use it).

The flags are global numba settings, so :func:`run_vectorized` switches them only while the
kernel is compiled (or loaded from numba's cache) for the types of its arguments, under a
lock, and runs the kernel afterwards: a kernel another thread compiles during that short
window (the first call of a process only) gets the same flags.  ``loop=False`` is honoured
either way.

**Determinism.**  With fastmath's ``reassoc`` flag (numba 0.68.1 / llvmlite 0.50) a process
that compiles the cost kernel (:mod:`.cost`) with SLP and a process that loads the same kernel
from numba's cache sum the DAISY distances in different orders, and at a near tie of two labels
compute a different height for a pixel (1.875 vs 1.85 m), so a serial run on a cold cache and
its Dask workers would disagree (``tests/test_cli_detect.py``).  The cost kernel therefore
uses fastmath without ``reassoc`` and a fixed summation tree over the 8 bins that SLP
vectorises as written (:data:`STRICT_FASTMATH`; the ground evidence kernel of :mod:`.ground`
too), and SLP is on by default (``CROWDHEADS_NUMBA_SLP=0`` turns it off): fresh and cached
kernels give identical labels, and the serial / 2-worker Dask test passes on a cold cache.
The eight histogram distances of a cost are computed in explicit vector code
(:func:`crowdheads.heightmap.cost._dist8`, which SLP does not touch).  Cost volume of the dense
scene at 960x540 on a 2-core machine (``python benchmarks/bench_cost_kernel.py``, best of the
repeats): 0.72 s without SLP and 0.69 s with, the same MD5 for the four processes (compiled or
cached, SLP on or off).
"""

from __future__ import annotations

import os
import threading
from contextlib import contextmanager

import numba

_lock = threading.RLock()

#: fastmath flags without ``reassoc`` (see *Determinism* above), for the kernels that sum DAISY
#: distances (:mod:`.cost`, :mod:`.ground`): every vectorisation computes the same sums in the
#: same order, so a kernel gives the same result compiled fresh and loaded from the cache
STRICT_FASTMATH = {"nnan", "ninf", "nsz", "arcp", "afn", "contract"}


@contextmanager
def slp_vectorized(loop: bool = True):
    """Context in which numba compiles with SLP vectorisation unless ``CROWDHEADS_NUMBA_SLP=0``.

    Parameters
    ----------
    loop : bool
        Keep LLVM's loop vectoriser on (numba's default); ``False`` turns it off (see the
        module docstring).
    """
    slp = os.environ.get("CROWDHEADS_NUMBA_SLP", "1") != "0"
    with _lock:
        old = numba.config.SLP_VECTORIZE
        old_loop = numba.config.LOOP_VECTORIZE
        if slp:
            numba.config.SLP_VECTORIZE = 1
        if not loop:
            numba.config.LOOP_VECTORIZE = 0
        try:
            yield
        finally:
            numba.config.SLP_VECTORIZE = old
            numba.config.LOOP_VECTORIZE = old_loop


def compile_vectorized(kernel, *args, loop: bool = True):
    """Compile (or load from the cache) ``kernel`` for the types of ``args`` inside
    :func:`slp_vectorized`; a no-op once that signature exists.  Returns ``kernel``."""
    sig = tuple(numba.typeof(a) for a in args)
    if sig not in kernel.overloads:
        with slp_vectorized(loop):
            kernel.compile(sig)
    return kernel


def run_vectorized(kernel, *args, loop: bool = True):
    """``kernel(*args)``, compiled by :func:`compile_vectorized` (the flags are not held while
    it runs)."""
    compile_vectorized(kernel, *args, loop=loop)
    return kernel(*args)

"""One BLAS thread for rodsim's loops: ``one_blas_thread()``, a context manager.

numpy's bundled OpenBLAS and the system BLAS/OpenMP of CHOLMOD keep thread pools whose
idle threads spin or sleep between calls. On two cores, alternating them with each other
or with numba's kernels made every BLAS call wait for its pool: the eigen-solve of
blub_fish 4x slower (the Lanczos part 8.5 s -> 2.2 s at one thread), and in the run loop a
32,000-long dot product (a frame's gravity potential) took 1-15 ms instead of 10 us.
threadpoolctl limits the pools while the context lasts; without it, nothing changes.

The command line sets ``OPENBLAS_NUM_THREADS`` and friends to 1 before numpy loads
(``rodsim.cli``), so every pool starts with one thread; it then says so with
``pools_started_single()`` and the context does nothing: threadpoolctl's first call scans
every loaded library, 0.19 s of a 0.7 s ``rodsim run``.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys

VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
_single_from_start = False


def pools_started_single() -> bool:
    """Note that the pools start with one thread, when ``VARIABLES`` all say 1 and no
    BLAS has loaded yet (numpy is not imported); returns whether they do."""
    global _single_from_start
    if "numpy" not in sys.modules and all(os.environ.get(name) == "1" for name in VARIABLES):
        _single_from_start = True
    return _single_from_start


def one_blas_thread():
    """A context in which BLAS and OpenMP pools use one thread (threadpoolctl, when
    installed and the pools did not start single; else a context that does nothing)."""
    if _single_from_start:
        return contextlib.nullcontext()
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return contextlib.nullcontext()
    return threadpool_limits(limits=1)


def with_one_blas_thread(function):
    """``function`` run inside ``one_blas_thread()`` at every call."""
    @functools.wraps(function)
    def limited(*args, **kwargs):
        with one_blas_thread():
            return function(*args, **kwargs)

    return limited

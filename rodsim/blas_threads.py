"""One BLAS thread for rodsim's loops: ``one_blas_thread()``, a context manager.

numpy's bundled OpenBLAS and the system BLAS/OpenMP of CHOLMOD keep thread pools whose
idle threads spin or sleep between calls. On two cores, alternating them with each other
or with numba's kernels made every BLAS call wait for its pool: the eigen-solve of
blub_fish 4x slower (the Lanczos part 8.5 s -> 2.2 s at one thread), and in the run loop a
32,000-long dot product (a frame's gravity potential) took 1-15 ms instead of 10 us.
threadpoolctl limits the pools while the context lasts; without it, nothing changes.
"""

from __future__ import annotations

import contextlib
import functools


def one_blas_thread():
    """A context in which BLAS and OpenMP pools use one thread (threadpoolctl, when
    installed; else a context that does nothing)."""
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

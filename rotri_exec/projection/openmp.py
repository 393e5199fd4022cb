"""OpenMP threads around the QP solver.

proxsuite's dense solver is built with OpenMP (Eigen's products run in parallel regions). On
the projection's QPs (a few hundred variables) the parallel regions gain nothing, and on a
loaded machine their threads spin-wait for descheduled partners: one closed-loop projection took
117-254 s with OpenMP's default threads against 2.6-4.5 s with one thread (the same input, both
with other processes on the two cores). :func:`openmp_threads` sets the calling thread's OpenMP
thread count for the duration of a solve and restores it afterwards, so that a torch policy in
the same process (torch may share the libgomp runtime) keeps its own setting.
"""

from __future__ import annotations

import ctypes
import logging
from contextlib import contextmanager

log = logging.getLogger(__name__)
_LIB: list = []  # [libgomp handle or None], resolved once


def _libgomp():
    if not _LIB:
        try:
            lib = ctypes.CDLL("libgomp.so.1")
            lib.omp_get_max_threads.restype = ctypes.c_int
            lib.omp_set_num_threads.argtypes = [ctypes.c_int]
            _LIB.append(lib)
        except (OSError, AttributeError) as e:  # no GNU OpenMP runtime (e.g. macOS): nothing to limit
            log.debug("OpenMP thread limit unavailable: %s", e)
            _LIB.append(None)
    return _LIB[0]


@contextmanager
def openmp_threads(n: int):
    """Run the block with ``n`` OpenMP threads in the calling thread (n <= 0: unchanged)."""
    lib = _libgomp() if n > 0 else None
    if lib is None:
        yield
        return
    prev = int(lib.omp_get_max_threads())
    lib.omp_set_num_threads(int(n))
    try:
        yield
    finally:
        lib.omp_set_num_threads(prev)


def max_threads() -> int | None:
    """OpenMP's thread count for the calling thread (None without a GNU OpenMP runtime)."""
    lib = _libgomp()
    return None if lib is None else int(lib.omp_get_max_threads())

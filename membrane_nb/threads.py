"""Run a serial kernel over blocks of realizations on several threads.

The step kernels are serial ``nogil`` functions that advance realizations ``r0 .. r1 - 1``.
:func:`over_realizations` splits the ensemble into one contiguous block per thread and runs the
blocks concurrently: the calling thread takes the first block, a shared pool the others. Every
realization has its own noise stream and its own scratch, so the result is the same bit for bit
whatever the number of threads or the split.

Why not ``numba.prange``: a parallel driver compiles its loop body a second time as a gufunc,
which cost 2-5 s of the cold compilation (docs/performance.md, "Compilation"), while the thread
pool costs nothing to compile and only tens of microseconds per kernel call.

The number of threads is numba's setting, ``numba.get_num_threads()``: ``NUMBA_NUM_THREADS`` or
``numba.set_num_threads`` choose it, as they would for a ``prange`` kernel.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

_lock = threading.Lock()
_pool: ThreadPoolExecutor | None = None
_pool_size = 0


def _reset_after_fork() -> None:
    # a forked child inherits the pool object but none of its threads
    global _pool, _pool_size
    _pool, _pool_size = None, 0


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_reset_after_fork)


def n_threads() -> int:
    """Threads a kernel call may use: numba's ``get_num_threads()``."""
    import numba  # here, so that importing this module compiles and loads nothing

    return int(numba.get_num_threads())


def blocks(n: int, parts: int) -> list[tuple[int, int]]:
    """Split ``range(n)`` into ``min(parts, n)`` contiguous blocks whose sizes differ by at most one."""
    parts = max(1, min(parts, n))
    q, rem = divmod(n, parts)
    out, start = [], 0
    for i in range(parts):
        stop = start + q + (1 if i < rem else 0)
        out.append((start, stop))
        start = stop
    return out


def _get_pool(workers: int) -> ThreadPoolExecutor:
    global _pool, _pool_size
    with _lock:
        if _pool is None or _pool_size < workers:
            if _pool is not None:
                _pool.shutdown(wait=True)
            _pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="membrane_nb")
            _pool_size = workers
        return _pool


def over_realizations(kernel, n_real: int, *args, threads: int | None = None) -> None:
    """Call ``kernel(*args, r0, r1)`` for contiguous blocks covering realizations 0 .. n_real - 1.

    Parameters
    ----------
    kernel : callable
        A ``nogil`` numba kernel (or its Python function, with the JIT off) whose last two
        arguments are the block ``r0, r1``; blocks must touch disjoint data.
    n_real : int
        Number of realizations.
    *args
        The kernel's other arguments, the same for every block.
    threads : int, optional
        Default :func:`n_threads`. With the JIT disabled every block runs in the calling thread
        (Python kernels hold the GIL, and NumPy's error state is per thread).
    """
    from .kernels._jit import jit_disabled

    t = n_threads() if threads is None else threads
    parts = blocks(n_real, 1 if jit_disabled() else t)
    if len(parts) == 1:
        kernel(*args, *parts[0])
        return
    pool = _get_pool(len(parts) - 1)
    futures = [pool.submit(kernel, *args, r0, r1) for r0, r1 in parts[1:]]
    error = None
    try:
        kernel(*args, *parts[0])
    except BaseException as exc:  # wait for the other blocks before raising: they write the same arrays
        error = exc
    for f in futures:
        try:
            f.result()
        except BaseException as exc:
            error = error or exc
    if error is not None:
        raise error

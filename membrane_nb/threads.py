"""Run a serial kernel over blocks of realizations on several threads.

The step kernels are serial ``nogil`` functions that advance realizations ``r0 .. r1 - 1``.
:func:`over_realizations` splits the ensemble into one contiguous block per thread and runs the
blocks concurrently: the calling thread takes the first block, a shared pool the others. Every
realization has its own noise stream and its own scratch, so the result is the same bit for bit
whatever the number of threads or the split.

Why not ``numba.prange``: a parallel driver compiles its loop body a second time as a gufunc,
which cost about 3 s of every cold start (docs/performance.md, "Compilation"), while the thread
pool costs nothing to compile.

The number of threads is numba's setting, ``numba.get_num_threads()``: ``NUMBA_NUM_THREADS`` or
``numba.set_num_threads`` choose it, as they would for a ``prange`` kernel.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor, wait

from .files import SIGNALS

PARALLELISM = "thread pool over nogil kernels"  # how kernels use threads, for provenance and benchmarks
_PREFIX = "membrane_nb"
_lock = threading.Lock()
_pool: ThreadPoolExecutor | None = None


def _reset_after_fork() -> None:
    # a forked child inherits the pool object but none of its threads, and maybe a held lock
    global _pool, _lock
    _pool, _lock = None, threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_reset_after_fork)


def n_threads() -> int:
    """Threads a kernel call may use: numba's ``get_num_threads()`` for the calling thread.

    numba loads its threading layer to answer (no kernel uses it); where no layer can be loaded
    this falls back to ``NUMBA_NUM_THREADS``.
    """
    import numba  # here, so that importing this module compiles and loads nothing

    try:
        return int(numba.get_num_threads())
    except (ValueError, ImportError):  # e.g. NUMBA_THREADING_LAYER names a layer that is not installed
        return int(numba.config.NUMBA_NUM_THREADS)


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


def _get_pool() -> ThreadPoolExecutor:
    """The shared pool, created once with ``NUMBA_NUM_THREADS - 1`` workers (never resized)."""
    global _pool
    with _lock:
        if _pool is None:
            import numba

            workers = max(1, int(numba.config.NUMBA_NUM_THREADS) - 1)
            _pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix=_PREFIX)
        return _pool


def _on_pool_thread() -> bool:
    return threading.current_thread().name.startswith(_PREFIX)


@contextlib.contextmanager
def _signals_after() -> Iterator[None]:
    """In the main thread: record SIGINT, SIGTERM and SIGHUP during the block, deliver them after.

    While blocks run on the pool, an interruption must not leave the caller before every block
    has finished (they write the caller's arrays). A handler that raised at any point between
    two submissions would lose track of a block already queued; recording the signal and
    raising it once the block is over has no such gap. The original handlers are back in place
    before a recorded signal is raised again, so it has its usual effect, just later (at most
    one chunk of kernel work, about 0.1 s). Elsewhere than in the main thread signals are not
    delivered at all, and nothing changes.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    seen: list[int] = []
    old = {}
    try:  # from the first swap on: a signal during the swaps still finds every handler restored
        for s in SIGNALS:
            handler = signal.getsignal(s)
            if callable(handler):  # Python's own SIGINT handler, signal.default_int_handler, included
                old[s] = handler
                signal.signal(s, lambda signum, frame: seen.append(signum))
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        for s in dict.fromkeys(seen):
            signal.raise_signal(s)


def over_realizations(kernel, n_real: int, *args, threads: int | None = None) -> None:
    """Call ``kernel(*args, r0, r1)`` for contiguous blocks covering realizations 0 .. n_real - 1.

    Returns, or raises, only after every block has finished, also when the calling thread is
    interrupted (Ctrl-C) while it waits: no block is still writing the arrays afterwards.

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
        Default :func:`n_threads`. Every block runs in the calling thread with the JIT disabled
        (Python kernels hold the GIL, and NumPy's error state is per thread) and when the caller
        is itself one of the pool's threads (a nested call must not wait on its own pool).
    """
    from .kernels._jit import jit_disabled

    t = n_threads() if threads is None else threads
    serial = jit_disabled() or _on_pool_thread()
    parts = blocks(n_real, 1 if serial else t)
    if len(parts) == 1:
        kernel(*args, *parts[0])
        return
    pool = _get_pool()
    with _signals_after():  # an interruption takes effect once every block has finished
        futures = [pool.submit(kernel, *args, *block) for block in parts[1:]]
        error = None
        try:
            kernel(*args, *parts[0])
        except BaseException as exc:  # the other blocks write the same arrays: wait for them first
            error = exc
        wait(futures)
        for f in futures:
            failure = f.exception()
            if failure is not None and error is None:
                error = failure
    if error is not None:
        raise error

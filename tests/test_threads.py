"""The thread pool that runs kernels over blocks of realizations."""

import os
import signal
import threading
import time

import numpy as np
import pytest

from membrane_nb.kernels._jit import jit_disabled
from membrane_nb.threads import blocks, over_realizations

needs_threads = pytest.mark.skipif(jit_disabled(), reason="with the JIT off every block runs in the calling thread")


@pytest.fixture(autouse=True)
def _ctrl_c_raises():
    """Ctrl-C as in an interactive Python: a shell starts background jobs with SIGINT ignored."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


@pytest.mark.parametrize("n", [0, 1, 2, 3, 7, 64])
@pytest.mark.parametrize("parts", [1, 2, 3, 8])
def test_blocks_cover_every_realization_once_in_order(n, parts):
    b = blocks(n, parts)
    covered = [r for r0, r1 in b for r in range(r0, r1)]
    assert covered == list(range(n))
    sizes = [r1 - r0 for r0, r1 in b]
    assert len(b) == max(1, min(parts, n))
    assert max(sizes) - min(sizes) <= 1


@needs_threads
def test_each_block_runs_once_and_concurrently():
    seen, names = [], set()
    barrier = threading.Barrier(2, timeout=10)

    def kernel(out, r0, r1):
        names.add(threading.current_thread().name)
        barrier.wait()  # both blocks must be running at the same time to get past this
        out[r0:r1] += 1
        seen.append((r0, r1))

    out = np.zeros(7, int)
    over_realizations(kernel, 7, out, threads=2)
    assert sorted(seen) == [(0, 4), (4, 7)]
    np.testing.assert_array_equal(out, 1)
    assert len(names) == 2


@needs_threads
@pytest.mark.parametrize("failing", [0, 2])
def test_an_error_in_one_block_is_raised_after_every_block_finished(failing):
    done = []

    def kernel(r0, r1):
        if r0 == failing:
            raise MemoryError(f"block {r0}")
        time.sleep(0.2)  # the other block is still running when the error is raised
        done.append(r0)

    with pytest.raises(MemoryError, match=f"block {failing}"):
        over_realizations(kernel, 4, threads=2)
    assert done == [2 - failing]


@needs_threads
def test_ctrl_c_while_waiting_returns_only_after_every_block_finished():
    done = []

    def kernel(r0, r1):
        if r0 > 0:  # the pool's block: interrupt the caller, which is waiting for it
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.3)
            done.append(r0)

    with pytest.raises(KeyboardInterrupt):
        over_realizations(kernel, 2, threads=2)
    assert done == [1]


@needs_threads
def test_ctrl_c_right_after_a_block_is_queued_still_waits_for_it(monkeypatch):
    """The gap between queueing a block and waiting for it: the signal lands in it, every time."""
    from membrane_nb import threads

    pool = threads._get_pool()
    real_submit = pool.submit
    done = []

    def submit(*a, **k):
        future = real_submit(*a, **k)
        os.kill(os.getpid(), signal.SIGINT)  # handled at the next bytecode of the caller
        return future

    def kernel(r0, r1):
        if r0 > 0:
            time.sleep(0.2)
            done.append(r0)

    monkeypatch.setattr(pool, "submit", submit)
    with pytest.raises(KeyboardInterrupt):
        over_realizations(kernel, 2, threads=2)
    assert done == [1]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handler is back


@needs_threads
def test_a_call_from_a_pool_thread_runs_its_blocks_in_that_thread():
    inner = []

    def inner_kernel(r0, r1):
        inner.append((threading.current_thread().name, r0, r1))

    def outer(r0, r1):
        if r0 > 0:
            over_realizations(inner_kernel, 4, threads=2)

    caller = threading.Thread(target=over_realizations, args=(outer, 2), kwargs={"threads": 2}, daemon=True)
    caller.start()
    caller.join(timeout=10)
    assert not caller.is_alive(), "the nested call deadlocked"
    assert len(inner) == 1 and inner[0][1:] == (0, 4) and inner[0][0].startswith("membrane_nb")

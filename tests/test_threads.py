"""The thread pool that runs kernels over blocks of realizations."""

import threading

import numpy as np
import pytest

from membrane_nb.threads import blocks, over_realizations


@pytest.mark.parametrize("n", [0, 1, 2, 3, 7, 64])
@pytest.mark.parametrize("parts", [1, 2, 3, 8])
def test_blocks_cover_every_realization_once_in_order(n, parts):
    b = blocks(n, parts)
    covered = [r for r0, r1 in b for r in range(r0, r1)]
    assert covered == list(range(n))
    sizes = [r1 - r0 for r0, r1 in b]
    assert len(b) == max(1, min(parts, n))
    assert max(sizes) - min(sizes) <= 1


def test_each_block_runs_once_and_concurrently():
    seen, names = [], set()
    barrier = threading.Barrier(3, timeout=10)

    def kernel(out, r0, r1):
        names.add(threading.current_thread().name)
        barrier.wait()  # all three blocks must be running at the same time to pass
        out[r0:r1] += 1
        seen.append((r0, r1))

    out = np.zeros(7, int)
    over_realizations(kernel, 7, out, threads=3)
    assert sorted(seen) == [(0, 3), (3, 5), (5, 7)]
    np.testing.assert_array_equal(out, 1)
    assert len(names) == 3


def test_an_error_in_one_block_is_raised_after_every_block_finished():
    done = []

    def kernel(r0, r1):
        if r0 == 0:
            raise MemoryError("block 0")
        done.append(r0)

    with pytest.raises(MemoryError, match="block 0"):
        over_realizations(kernel, 4, threads=2)
    assert done == [2]

"""The counter-based generator: statistics, tails, key separation, compiled vs Python bits."""

import math

import numpy as np
import pytest
from scipy import stats

from membrane_nb.kernels._jit import kernel_errstate
from membrane_nb.kernels.counter_rng import fill_uniform
from membrane_nb.rng import Stream, stream_key, stream_keys

from .helpers import fill_normal_pairs

KEY = np.uint64(stream_key(2012, Stream.NOISE, 0))


def test_uniforms_are_uniform_and_in_range():
    u = np.empty(200_000)
    fill_uniform(KEY, 0, u)
    assert u.min() >= 0.0 and u.max() < 1.0
    assert stats.kstest(u, "uniform").pvalue > 1e-3
    assert abs(u.mean() - 0.5) < 5 * math.sqrt(1 / 12 / u.size)
    # neighbouring counters are uncorrelated
    assert abs(np.corrcoef(u[:-1], u[1:])[0, 1]) < 5 / math.sqrt(u.size)


def test_normals_have_gaussian_moments_and_documented_tails():
    z = np.empty((500_000, 2))
    fill_normal_pairs(KEY, 0, z)
    x = z.ravel()
    n = x.size
    assert abs(x.mean()) < 5 / math.sqrt(n)
    assert abs(x.var() - 1) < 5 * math.sqrt(2 / n)
    assert abs(stats.kurtosis(x)) < 5 * math.sqrt(24 / n)
    assert stats.kstest(x, "norm").pvalue > 1e-3
    # sqrt(-2 ln 2^-32) = sqrt(64 ln 2), plus float32 rounding of the transform
    assert np.abs(x).max() <= math.sqrt(64 * math.log(2)) * (1 + 1e-6)
    assert abs(np.corrcoef(z[:, 0], z[:, 1])[0, 1]) < 5 / math.sqrt(z.shape[0])


def test_streams_and_realizations_get_distinct_uncorrelated_keys():
    keys = {stream_key(s, st, r) for s in (0, 1, 2**40) for st in Stream for r in range(50)}
    assert len(keys) == 3 * len(Stream) * 50
    a, b = np.empty(100_000), np.empty(100_000)
    k = stream_keys(5, Stream.KAPPA, [0, 1])
    fill_uniform(k[0], 0, a)
    fill_uniform(k[1], 0, b)
    assert abs(np.corrcoef(a, b)[0, 1]) < 5 / math.sqrt(a.size)


@pytest.mark.parametrize("counter0", [0, 12345, 2**40 + 7])
def test_compiled_and_python_generators_give_the_same_bits(counter0):
    a, b = np.empty(64), np.empty(64)
    fill_uniform(KEY, counter0, a)
    with kernel_errstate():
        fill_uniform.py_func(KEY, counter0, b)
    np.testing.assert_array_equal(a, b)
    za, zb = np.empty((32, 2)), np.empty((32, 2))
    fill_normal_pairs(KEY, counter0, za)
    with kernel_errstate():
        fill_normal_pairs.py_func(KEY, counter0, zb)
    np.testing.assert_array_equal(za, zb)


def test_keys_reject_negative_seeds():
    with pytest.raises(ValueError):
        stream_key(-1, Stream.NOISE, 0)


def test_float32_log_and_sincos_match_numpy_to_float32_rounding():
    from membrane_nb.kernels._jit import jit
    from membrane_nb.kernels.counter_rng import cos_sin_turn32, log32

    @jit(cache=False)
    def logs(x, out):
        for i in range(x.shape[0]):
            out[i] = log32(x[i])

    @jit(cache=False)
    def turns(k, c, s):
        for i in range(k.shape[0]):
            c[i], s[i] = cos_sin_turn32(k[i])

    rng = np.random.default_rng(3)
    # the arguments Box-Muller feeds it: (j + 1) 2^-32, j a 32-bit integer
    j = np.concatenate([np.arange(3000), rng.integers(0, 2**32, 50_000), [2**31 - 1, 2**31, 2**32 - 1]])
    x = ((j + 1).astype(np.float32) * np.float32(2.0**-32)).astype(np.float32)
    got = np.empty_like(x)
    logs(x, got)
    exact = np.log(x.astype(np.float64))
    # a few float32 ulps of |ln x| (and of 1 near x = 1, where ln x -> 0)
    np.testing.assert_allclose(got, exact, rtol=4 * 2.0**-23, atol=2.0**-24)
    k = np.concatenate(
        [np.arange(3000), rng.integers(0, 2**32, 50_000), [2**30 - 1, 2**30, 2**31, 3 * 2**30, 2**32 - 1]]
    ).astype(np.uint64)
    c, s = np.empty(k.size, np.float32), np.empty(k.size, np.float32)
    turns(k, c, s)
    angle = 2 * np.pi * k.astype(np.float64) / 2**32
    np.testing.assert_allclose(c, np.cos(angle), atol=3 * 2.0**-24)
    np.testing.assert_allclose(s, np.sin(angle), atol=3 * 2.0**-24)


def test_kernel_noise_rows_are_the_reference_normal_pairs():
    """The two-loop row generator of the step kernel gives exactly normal_pair's numbers."""
    from membrane_nb.kernels._jit import jit
    from membrane_nb.kernels.step import row_noise

    @jit(cache=False)
    def row(key, step, n, N, bits, z):
        row_noise(key, step, n, N, bits, z)

    N, step, n = 64, 12345, 7
    bits, z = np.empty((2, N), np.uint32), np.empty((2, N), np.float32)
    row(KEY, step, n, N, bits, z)
    ref = np.empty((N, 2))
    fill_normal_pairs(KEY, (step * N + n) * N, ref)
    np.testing.assert_array_equal(z.T.astype(np.float64), ref)

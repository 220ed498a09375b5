"""Counter-based random numbers: a draw is a pure function of (key, counter).

A 64-bit key names one stream of one realization (derived on the host by
:func:`membrane_nb.rng.stream_key`); the counter names the draw within it.
``hash64`` applies two rounds of the SplitMix64 finaliser, so there is no state
to carry between threads, steps or restarts: thread count, chunking and
check-pointing cannot change a single bit.

All integer arithmetic is uint64 and wraps modulo 2**64 in compiled code; when
the JIT is disabled the wrappers run these functions inside
``kernel_errstate()`` so NumPy scalars wrap the same way without warnings.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import jit

_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_S32 = np.uint64(32)
_LOW32 = np.uint64(0xFFFFFFFF)
_ONE = np.uint64(1)
_TWO_M53 = 2.0**-53
_TWO_M32 = 2.0**-32
_TWO_PI = 2.0 * math.pi


@jit(inline="always")
def mix64(z):
    """SplitMix64 finaliser: a bijection of uint64 with full avalanche."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@jit(inline="always")
def hash64(key, counter):
    """64 random bits for draw ``counter`` of stream ``key`` (both uint64)."""
    return mix64(key ^ mix64((counter + _ONE) * _GAMMA))


@jit(inline="always")
def uniform(key, counter):
    """A float64 uniform on [0, 1) with 53 random bits."""
    return np.float64(hash64(key, counter) >> _S11) * _TWO_M53


@jit(inline="always")
def normal_pair(key, counter):
    """Two independent standard normals from one 64-bit hash (Box-Muller).

    The radius uses the upper 32 bits as u1 in (0, 1], the angle the lower
    32 bits, so ``|z| <= sqrt(64 ln 2) = 6.66``: the tails are cut at
    6.66 standard deviations (probability 2.5e-10 per pair of a Gaussian).
    """
    bits = hash64(key, counter)
    u1 = np.float64((bits >> _S32) + _ONE) * _TWO_M32
    u2 = np.float64(bits & _LOW32) * _TWO_M32
    r = math.sqrt(-2.0 * math.log(u1))
    t = _TWO_PI * u2
    return r * math.cos(t), r * math.sin(t)


@jit
def fill_uniform(key, counter0, out):
    """out[i] = uniform(key, counter0 + i) for a 1-D float64 array ``out``."""
    c0 = np.uint64(counter0)
    for i in range(out.shape[0]):
        out[i] = uniform(key, c0 + np.uint64(i))


@jit
def fill_normal_pairs(key, counter0, out):
    """out[i, 0], out[i, 1] = normal_pair(key, counter0 + i); out is (n, 2) float64."""
    c0 = np.uint64(counter0)
    for i in range(out.shape[0]):
        z0, z1 = normal_pair(key, c0 + np.uint64(i))
        out[i, 0] = z0
        out[i, 1] = z1

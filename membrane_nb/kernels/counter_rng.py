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

import numpy as np

from ._jit import bits_float, float_bits, jit

_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_S32 = np.uint64(32)
_LOW32 = np.uint64(0xFFFFFFFF)
_LOW30 = np.uint64(0x3FFFFFFF)
_ZERO = np.uint64(0)
_ONE = np.uint64(1)
_TWO_M30 = 2.0**-30
_I52 = np.int64(52)
_I1023 = np.int64(1023)
_MANTISSA = np.int64(0x000FFFFFFFFFFFFF)
_EXP_ONE = np.int64(0x3FF0000000000000)
_TWO_M53 = 2.0**-53
_TWO_M32 = 2.0**-32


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


# Branch-free polynomial log and sin/cos for Box-Muller, so that the noise loop
# vectorises (libm's log/sin/cos do not). Every operation is an IEEE float64
# operation in a fixed order (no fastmath), so the bits are the same compiled or
# as Python. Accuracy: a few 1e-16 relative (tests/test_rng.py compares with
# NumPy's log, cos and sin).
_LN2 = 0.6931471805599453
_SQRT2 = 1.4142135623730951
_PI_4 = 0.7853981633974483
_RSQRT2 = 0.7071067811865476


@jit(inline="always")
def log_count(j):
    """ln(j) for an integer-valued float64 1 <= j <= 2**32, branch-free.

    Splits j = 2^e x with x in [1, 2) from its IEEE bits (exact), folds x
    into [1/sqrt(2), sqrt(2)), then ln x = 2 atanh(s), s = (x - 1)/(x + 1),
    |s| < 0.172, by its odd series to s^21.
    """
    bits = float_bits(j)
    e = np.float64((bits >> _I52) - _I1023)
    x = bits_float((bits & _MANTISSA) | _EXP_ONE)
    if x > _SQRT2:
        x = x * 0.5
        e = e + 1.0
    s = (x - 1.0) / (x + 1.0)
    z = s * s
    p = 1.0 / 21.0
    p = p * z + 1.0 / 19.0
    p = p * z + 1.0 / 17.0
    p = p * z + 1.0 / 15.0
    p = p * z + 1.0 / 13.0
    p = p * z + 1.0 / 11.0
    p = p * z + 1.0 / 9.0
    p = p * z + 1.0 / 7.0
    p = p * z + 1.0 / 5.0
    p = p * z + 1.0 / 3.0
    p = p * z + 1.0
    return e * _LN2 + 2.0 * s * p


@jit(inline="always")
def sincos_quarter(psi):
    """(sin psi, cos psi) for |psi| <= pi/4 by Taylor polynomials (to psi^17, psi^18)."""
    z = psi * psi
    s = -1.0 / 355687428096000.0  # -1/17!
    s = s * z + 1.0 / 1307674368000.0
    s = s * z - 1.0 / 6227020800.0
    s = s * z + 1.0 / 39916800.0
    s = s * z - 1.0 / 362880.0
    s = s * z + 1.0 / 5040.0
    s = s * z - 1.0 / 120.0
    s = s * z + 1.0 / 6.0
    s = psi - psi * z * s
    c = 1.0 / 6402373705728000.0  # 1/18!
    c = c * z - 1.0 / 20922789888000.0
    c = c * z + 1.0 / 87178291200.0
    c = c * z - 1.0 / 479001600.0
    c = c * z + 1.0 / 3628800.0
    c = c * z - 1.0 / 40320.0
    c = c * z + 1.0 / 720.0
    c = c * z - 1.0 / 24.0
    c = c * z + 0.5
    c = 1.0 - z * c
    return s, c


@jit(inline="always")
def cos_sin_turn(k):
    """(cos, sin) of the angle 2 pi k / 2**32 for an integer 0 <= k < 2**32, branch-free.

    The top two bits pick the quadrant (bit 30: rotate by pi/2, bit 31: by
    pi), the lower 30 bits the angle phi in [0, pi/2) within it, evaluated
    around pi/4.
    """
    swap = (k >> _S30) & _ONE  # quadrants 1 and 3
    flip = k >> _S31  # quadrants 2 and 3
    f = np.float64(k & _LOW30) * _TWO_M30
    s, c = sincos_quarter((f - 0.5) * _PI_4 * 2.0)
    sp = (s + c) * _RSQRT2  # sin(phi), phi = pi/4 + psi
    cp = (c - s) * _RSQRT2  # cos(phi)
    sign = 1.0 - 2.0 * np.float64(flip)
    cs = cp
    sn = sp
    if swap != _ZERO:
        cs = -sp
        sn = cp
    return sign * cs, sign * sn


@jit(inline="always")
def normal_pair(key, counter):
    """Two independent standard normals from one 64-bit hash (Box-Muller).

    The radius uses the upper 32 bits as u1 = (k + 1) 2^-32 in (0, 1], the
    angle the lower 32 bits, so ``|z| <= sqrt(64 ln 2) = 6.66``: the tails are
    cut at 6.66 standard deviations (probability 2.5e-10 per pair of a
    Gaussian). log, cos and sin are the branch-free polynomials above.
    """
    bits = hash64(key, counter)
    j = np.float64((bits >> _S32) + _ONE)
    r = np.sqrt(-2.0 * (log_count(j) - 32.0 * _LN2))
    c, s = cos_sin_turn(bits & _LOW32)
    return r * c, r * s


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

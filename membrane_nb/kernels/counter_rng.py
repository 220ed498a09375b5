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

from ._jit import bits_float32, float32_bits, helper, jit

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


@helper
def mix64(z):
    """SplitMix64 finaliser: a bijection of uint64 with full avalanche."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@helper
def hash64(key, counter):
    """64 random bits for draw ``counter`` of stream ``key`` (both uint64)."""
    return mix64(key ^ mix64((counter + _ONE) * _GAMMA))


@helper
def hash_halves(key, counter):
    """``hash64(key, counter)`` as two uint32: (upper 32 bits, lower 32 bits)."""
    bits = hash64(key, counter)
    return np.uint32(bits >> _S32), np.uint32(bits & _LOW32)


@jit
def uniform(key, counter):
    """A float64 uniform on [0, 1) with 53 random bits."""
    return np.float64(hash64(key, counter) >> _S11) * _TWO_M53


# float32 Box-Muller: log, sin and cos as branch-free float32 polynomials
# (Cephes logf / sinf / cosf coefficients, about 1 ulp of float32 each). Every
# constant is a float32 so that compiled code and NumPy scalars round alike.
_F = np.float32
_F1 = _F(1.0)
_F2 = _F(2.0)
_FH = _F(0.5)
_FM2 = _F(-2.0)
_F_SQRT2 = _F(1.4142135)
_F_LN2 = _F(0.6931471805599453)
_F_PI_2 = _F(1.5707963267948966)
_F_RSQRT2 = _F(0.7071067811865476)
_F_TWO_M30 = _F(2.0**-30)
_F_TWO_M32 = _F(2.0**-32)
_L = tuple(
    _F(c)
    for c in (
        7.0376836292e-2,
        -1.1514610310e-1,
        1.1676998740e-1,
        -1.2420140846e-1,
        1.4249322787e-1,
        -1.6668057665e-1,
        2.0000714765e-1,
        -2.4999993993e-1,
        3.3333331174e-1,
    )
)
_L0, _L1, _L2, _L3, _L4, _L5, _L6, _L7, _L8 = _L
_S1, _S2, _S3 = _F(-1.9515295891e-4), _F(8.3321608736e-3), _F(-1.6666654611e-1)
_C1, _C2, _C3 = _F(2.443315711809948e-5), _F(-1.388731625493765e-3), _F(4.166664568298827e-2)
_F_TWO_16 = _F(65536.0)
_I0 = np.int32(0)
_I1 = np.int32(1)
_I16 = np.int32(16)
_I30 = np.int32(30)
_U31 = np.uint32(31)
_LOW16_I = np.int32(0xFFFF)
_LOW30_I = np.int32(0x3FFFFFFF)
_I23 = np.int32(23)
_I127 = np.int32(127)
_MANT32 = np.int32(0x007FFFFF)
_EXP_ONE32 = np.int32(0x3F800000)


@helper
def _f32(i):
    """float32 of an integer known to fit in int32, converted from int32.

    Numba widens int32 arithmetic to int64; converting that to float32 has no
    AVX2 instruction and breaks the vector loop into scalar conversions, so
    the value is narrowed to int32 first (same value, same rounding).
    """
    return _F(np.int32(i))


@helper
def log32(x):
    """ln x for a normal positive float32, branch-free (about 1 ulp).

    x = 2^e y from the IEEE bits, y folded into [1/sqrt(2), sqrt(2)), then
    ln(1 + t), t = y - 1, by a degree-9 polynomial.
    """
    b = float32_bits(x)
    e = np.int32((b >> _I23) - _I127)
    y = bits_float32(np.int32((b & _MANT32) | _EXP_ONE32))
    if y > _F_SQRT2:
        y = y * _FH
        e = np.int32(e + _I1)
    t = y - _F1
    z = t * t
    p = _L0 * t + _L1
    p = p * t + _L2
    p = p * t + _L3
    p = p * t + _L4
    p = p * t + _L5
    p = p * t + _L6
    p = p * t + _L7
    p = p * t + _L8
    return _f32(e) * _F_LN2 + (t + (p * t * z - _FH * z))


@helper
def cos_sin_turn32(k):
    """(cos, sin) in float32 of the angle 2 pi k / 2**32 for a uint32 ``k``, branch-free.

    The top two bits pick the quadrant, the lower 30 bits the angle phi in
    [0, pi/2) within it, evaluated as pi/4 + psi with |psi| <= pi/4. Every
    integer is converted to float32 from an int32 (``_f32``).
    """
    kk = np.int32(np.uint32(k))  # the same 32 bits
    swap = (kk >> _I30) & _I1
    flip = np.int32(np.uint32(k) >> _U31)
    psi = (_f32(kk & _LOW30_I) * _F_TWO_M30 - _FH) * _F_PI_2
    z = psi * psi
    s = ((_S1 * z + _S2) * z + _S3) * z * psi + psi
    c = ((_C1 * z + _C2) * z + _C3) * z * z - _FH * z + _F1
    sp = (s + c) * _F_RSQRT2  # sin(phi)
    cp = (c - s) * _F_RSQRT2  # cos(phi)
    sign = _F1 - _F2 * _f32(flip)
    cs = cp
    sn = sp
    if swap != _I0:
        cs = -sp
        sn = cp
    return sign * cs, sign * sn


@helper
def unit_open32(hi):
    """float32(hi + 1) 2^-32 in (0, 1] for a 32-bit integer ``hi``, without a 64-bit conversion.

    hi + 1 (up to 2^32) is rounded to float32 as a + b with a = (hi >> 16) 2^16
    and b = (hi & 0xFFFF) + 1, both exact in float32: one IEEE addition rounds
    the exact sum once, so the result is the direct conversion of hi + 1, bit
    for bit (checked for every hi by tests/test_known_answers.py). The direct
    conversion from a 64-bit integer has no AVX2 instruction and cost 14 % of
    the transform.
    """
    h = np.int32(np.uint32(hi))  # the same 32 bits
    a = _f32((h >> _I16) & _LOW16_I) * _F_TWO_16
    b = _f32((h & _LOW16_I) + _I1)
    return (a + b) * _F_TWO_M32


@helper
def normal_from_bits(hi, lo):
    """Two standard normals (float32) by Box-Muller from two integers in [0, 2^32).

    u1 = (hi + 1) 2^-32 in (0, 1] sets the radius, lo the angle 2 pi lo / 2^32.
    All arithmetic is 32-bit, so a loop over this function vectorises with
    twice as many lanes as one that also hashes (64-bit lanes).
    """
    r = np.sqrt(_FM2 * log32(unit_open32(hi)))
    c, s = cos_sin_turn32(lo)
    return r * c, r * s


@jit
def normal_pair(key, counter):
    """Two independent standard normals (float32 values) from one 64-bit hash (Box-Muller).

    The radius uses the upper 32 bits of ``hash64(key, counter)``, the angle
    the lower 32 bits (:func:`normal_from_bits`), so ``|z| <= sqrt(64 ln 2) =
    6.66``: the tails are cut at 6.66 standard deviations (probability 2.5e-10
    per pair of a Gaussian). The transform is float32 (relative error about
    1e-7 per deviate, far below any statistical resolution) and the same for
    float32 and float64 runs, so both see the same noise. Kernels split the
    hash and the transform into two loops (``kernels.step.row_noise``); the
    bits are the same.
    """
    hi, lo = hash_halves(key, counter)
    return normal_from_bits(hi, lo)


@jit
def fill_uniform(key, counter0, out):
    """out[i] = uniform(key, counter0 + i) for a 1-D float64 array ``out``."""
    c0 = np.uint64(counter0)
    for i in range(out.shape[0]):
        out[i] = uniform(key, c0 + np.uint64(i))

"""Known-answer vectors for the random streams: keys, hashes, uniforms, normals, the tail and the zeros.

Every random number of a run is a pure function of (seed, stream, realization, counter), so a
changed constant (a SplitMix64 multiplier, the golden-ratio increment, a shift, the seed salt,
a stream number), a changed counter layout (``counter + 1``, which 32-bit half sets the radius)
or a changed float mapping (53 bits, ``(hi + 1) 2^-32``) would silently give a different, still
perfectly random-looking, model. The statistical tests of tests/test_rng.py cannot see that;
these can. Each value is pinned twice:

* as a literal (hex integers, ``float.hex`` strings) that the package must reproduce bit for bit;
* by a slow pure-Python reimplementation of the documented algorithm below (Python ints masked
  to 64 bits, ``math`` in double precision, ``struct`` for the float32 rounding), written from
  docs/architecture.md ("Random streams") and the docstrings, importing nothing of the package.
  Its two increments are derived here from their definitions (floor(2^64 / phi) and
  round(frac(sqrt 2) 2^64)); the SplitMix64 multipliers are the published ones (Steele, Lea and
  Flood 2014; Vigna's splitmix64.c), checked against that generator's published first outputs.

Keys, hashes and uniforms are exact in the reference, so reference == literal == package. The
normals use float32 polynomial log, sin and cos, so the reference agrees with them only to a
float32 error bound (derived at ``_normal_tolerance``); their literals are still bitwise, since
the transform is deterministic (no fastmath, same bits compiled or not).
"""

import math
import struct

import numpy as np
import pytest

from membrane_nb.kernels._jit import jit, jit_disabled, kernel_errstate
from membrane_nb.kernels.counter_rng import fill_uniform, hash64, normal_from_bits
from membrane_nb.rng import Stream, stream_key

from .helpers import fill_normal_pairs

# ----------------------------------------------------------------------------------------------
# Pure-Python reference
# ----------------------------------------------------------------------------------------------

_MASK = (1 << 64) - 1
# Weyl increment of SplitMix64: the odd integer floor(2^64 / phi) = floor(2^63 (sqrt 5 - 1)).
_REF_GAMMA = (math.isqrt(5 << 128) - (1 << 64)) >> 1
# seed salt: frac(sqrt 2) 2^64 rounded to nearest (SHA-512's first IV word, which floors, is ...908).
_REF_SALT = (math.isqrt(2 << 256) - (1 << 128) + (1 << 63)) >> 64
# SplitMix64 finaliser (Stafford's "Mix13" variant): shifts 30, 27, 31 and these multipliers.
_REF_M1 = 0xBF58476D1CE4E5B9
_REF_M2 = 0x94D049BB133111EB


def _ref_mix64(z):
    z &= _MASK
    z = ((z ^ (z >> 30)) * _REF_M1) & _MASK
    z = ((z ^ (z >> 27)) * _REF_M2) & _MASK
    return z ^ (z >> 31)


def _ref_stream_key(seed, stream, realization):
    """Salted seed, mixed; xor the stream's multiple of gamma, mixed; add (r + 1) gamma, mixed."""
    k = _ref_mix64(seed ^ _REF_SALT)
    k = _ref_mix64(k ^ (stream * _REF_GAMMA))
    return _ref_mix64(k + (realization + 1) * _REF_GAMMA)


def _ref_hash64(key, counter):
    """Two finaliser rounds: the counter's Weyl point (counter + 1) gamma, xor the key, again."""
    return _ref_mix64(key ^ _ref_mix64((counter + 1) * _REF_GAMMA))


def _ref_uniform(key, counter):
    """The upper 53 bits of the hash over 2^53 (exact in double precision)."""
    return (_ref_hash64(key, counter) >> 11) * 2.0**-53


def _ref_float32(x):
    """x rounded to the nearest float32 (ties to even), as a Python float."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def _ref_normal_from_bits(hi, lo):
    """Box-Muller in double precision: u1 = float32(hi + 1) 2^-32 (that rounding is part of the
    construction, so it is reproduced), radius sqrt(-2 ln u1), angle 2 pi lo / 2^32."""
    u1 = _ref_float32(float(hi + 1)) * 2.0**-32
    r = math.sqrt(-2.0 * math.log(u1))
    angle = 2.0 * math.pi * lo / 2.0**32
    return r * math.cos(angle), r * math.sin(angle), r


def _ref_normal_pair(key, counter):
    """The radius from the upper 32 bits of the hash, the angle from the lower 32 bits."""
    bits = _ref_hash64(key, counter)
    return _ref_normal_from_bits(bits >> 32, bits & 0xFFFFFFFF)


def _normal_tolerance(r):
    """Bound on |z_float32 - z_exact| for radius r, from the float32 error of each step.

    u1 is exact (integer to float32 is reproduced, times 2^-32 is exact). log32 is within
    4 2^-23 |ln u1| + 2^-24 (tests/test_rng.py), so r = sqrt(-2 ln u1) is within a relative
    2 2^-23 + 2^-25 / |ln u1| = 2^-22 + 2^-24 / r^2, plus 2^-24 for the rounding of sqrt. cos and
    sin are within 3 2^-24 each, and the product r cos rounds by 2^-24 |z| <= 2^-24 r. In all
    |dz| <= r (4 + 1 + 3 + 1) 2^-24 + 2^-24 / r; one more 2^-24 r covers the products of errors.
    """
    return 10 * 2.0**-24 * r + 2.0**-24 / r


# ----------------------------------------------------------------------------------------------
# Entry points into the package's per-element helpers (compiled without a Python wrapper)
# ----------------------------------------------------------------------------------------------


@jit(cache=False)
def _hashes(key, counters, out):
    for i in range(counters.shape[0]):
        out[i] = hash64(key, counters[i])


@jit(cache=False)
def _normals_from_bits(hi, lo, out):
    for i in range(hi.shape[0]):
        out[i, 0], out[i, 1] = normal_from_bits(hi[i], lo[i])


def package_hashes(key, counters):
    out = np.empty(len(counters), np.uint64)
    with kernel_errstate():
        _hashes(np.uint64(key), np.array(counters, np.uint64), out)
    return [int(h) for h in out]


def package_normals_from_bits(hi, lo):
    """(len, 2) float32 normal_from_bits(hi[i], lo[i]) as Python floats."""
    out = np.empty((len(hi), 2), np.float32)
    with kernel_errstate():
        _normals_from_bits(np.array(hi, np.uint32), np.array(lo, np.uint32), out)
    return [(float(a), float(b)) for a, b in out]


KEY = 0x5BA846ABCFEC2BA9  # stream_key(2012, Stream.NOISE, 0), the key of tests/test_rng.py
R_MAX = float.fromhex("0x1.aa4498p+2")  # the float32 radius at hi = 0: sqrt(64 ln 2) = 6.66043689


# ----------------------------------------------------------------------------------------------
# Tests
# ----------------------------------------------------------------------------------------------


def test_reference_constants_are_the_published_ones():
    assert _REF_GAMMA == 0x9E3779B97F4A7C15
    assert _REF_SALT == 0x6A09E667F3BCC909
    # the first outputs of splitmix64 seeded with 0 (Vigna's splitmix64.c): mix64(i gamma)
    assert _ref_mix64(_REF_GAMMA) == 0xE220A8397B1DCDAF
    assert _ref_mix64(2 * _REF_GAMMA) == 0x6E789E6AA1B965F4
    assert [int(s) for s in Stream] == [1, 2, 3, 4]


@pytest.mark.parametrize(
    "seed, stream, realization, key",
    [
        (2012, Stream.NOISE, 0, 0x5BA846ABCFEC2BA9),
        (2012, Stream.KAPPA, 0, 0x543719383412A5DD),
        (0, Stream.SHIFT, 3, 0xE380B608F029E028),
        (2**40, Stream.INIT, 7, 0xCAB92C009067EBB1),
    ],
    ids=["noise", "kappa", "shift", "init"],
)
def test_stream_key_known_answers(seed, stream, realization, key):
    assert stream_key(seed, stream, realization) == key
    assert _ref_stream_key(seed, int(stream), realization) == key


def test_hash_known_answers():
    # counter 2^64 - 1 wraps (counter + 1) gamma to 0 = mix64(0): the hash is then mix64(key)
    counters = [0, 1, 2, 3, 2**40 + 7, 2**64 - 1]
    expected = [
        0xFEC78BA814793A6C,
        0x6D952AA0D47C8E39,
        0x44E93EC2FB25B2C2,
        0xDFCCDA2A689FD23F,
        0x4B97FF0212F14CF0,
        _ref_mix64(KEY),
    ]
    assert package_hashes(KEY, counters) == expected
    assert [_ref_hash64(KEY, c) for c in counters] == expected
    assert _ref_mix64(KEY) == 0xFF665EDFF1925BA5


def test_uniform_known_answers():
    expected = [float.fromhex(h) for h in ("0x1.fd8f175028f27p-1", "0x1.b654aa8351f22p-2")]
    expected += [float.fromhex(h) for h in ("0x1.13a4fb0bec96cp-2", "0x1.bf99b454d13fap-1")]
    u = np.empty(4)
    with kernel_errstate():
        fill_uniform(np.uint64(KEY), 0, u)
    assert [float(x) for x in u] == expected
    assert [_ref_uniform(KEY, c) for c in range(4)] == expected
    # a uniform is the hash's upper 53 bits: the first one, from the first hash above
    assert expected[0] == (0xFEC78BA814793A6C >> 11) / 2.0**53


def test_normal_known_answers():
    expected = [
        ("0x1.5ef22p-4", "0x1.81b93p-5"),
        ("0x1.416984p-1", "-0x1.24364cp+0"),
        ("0x1.9bce98p+0", "-0x1.8a3fe2p-3"),
        ("-0x1.bdef9cp-2", "0x1.202e42p-2"),
    ]
    expected = [(float.fromhex(a), float.fromhex(b)) for a, b in expected]
    z = np.empty((4, 2))
    with kernel_errstate():
        fill_normal_pairs(np.uint64(KEY), 0, z)
    assert [(float(a), float(b)) for a, b in z] == expected  # bitwise
    for c, (z0, z1) in enumerate(expected):
        assert _ref_float32(z0) == z0 and _ref_float32(z1) == z1  # float32 values
        r0, r1, r = _ref_normal_pair(KEY, c)
        tol = _normal_tolerance(r)
        assert abs(z0 - r0) <= tol and abs(z1 - r1) <= tol, (c, z0 - r0, z1 - r1, tol)


def test_tail_radius_is_sqrt_64_ln_2_at_the_smallest_u():
    """u1 = (hi + 1) 2^-32 is smallest, 2^-32, at hi = 0: |z| = sqrt(-2 ln 2^-32) = sqrt(64 ln 2)."""
    exact = math.sqrt(64 * math.log(2))
    # log32(2^-32) = float32(-32 * float32(ln 2)) and a float32 sqrt: relative error <= 2^-23
    assert abs(R_MAX - exact) <= 2.0**-23 * exact
    # the four quadrant angles put the whole radius on one axis, cos and sin exactly +-1 and +-0
    z = package_normals_from_bits([0, 0, 0, 0], [0, 2**30, 2**31, 3 * 2**30])
    assert z == [(R_MAX, 0.0), (-0.0, R_MAX), (-R_MAX, -0.0), (0.0, -R_MAX)]
    # nothing is larger: at 45 degrees both components are R_MAX / sqrt(2) (to float32 rounding)
    ((a, b),) = package_normals_from_bits([0], [2**29])
    assert a == b and abs(a - exact / math.sqrt(2)) <= _normal_tolerance(exact)
    # the next pattern, hi = 1, has u1 = 2^-31: radius sqrt(62 ln 2), so the "+ 1" and 2^-32 are pinned
    ((a, _),) = package_normals_from_bits([1], [0])
    assert abs(a - math.sqrt(62 * math.log(2))) <= _normal_tolerance(exact)
    assert a < R_MAX


def test_zeros_of_the_construction():
    # radius 0: float32(hi + 1) rounds up to 2^32 (so u1 = 1, ln u1 = 0 exactly) for every
    # hi >= 2^32 - 129 (2^32 - 128 is a tie and rounds to the even 2^32); one below, it does not
    top = 2**32 - 129
    assert _ref_float32(float(top + 1)) == 2.0**32 and _ref_float32(float(top)) == 2.0**32 - 256
    for hi in (2**32 - 1, 2**32 - 100, top):
        for lo in (0, 12345, 2**31 + 1):
            ((a, b),) = package_normals_from_bits([hi], [lo])
            assert a == 0.0 and b == 0.0, (hi, lo)
    ((a, b),) = package_normals_from_bits([top - 1], [0])
    r0, _, r = _ref_normal_from_bits(top - 1, 0)
    assert 3e-4 < a == pytest.approx(r0, abs=_normal_tolerance(r)) and b == 0.0
    # angle 0: sin is exactly 0 and cos exactly 1 for any radius
    for hi in (0, 7, 2**31, 2**32 - 1000):
        ((a, b),) = package_normals_from_bits([hi], [0])
        assert b == 0.0 and a > 0
        assert a == pytest.approx(_ref_normal_from_bits(hi, 0)[0], abs=_normal_tolerance(a))


@pytest.mark.skipif(jit_disabled(), reason="2^32 iterations need the JIT")
def test_the_radius_uniform_is_the_correctly_rounded_float32_of_hi_plus_one_for_every_hi():
    """``unit_open32`` builds float32(hi + 1) from two exact halves; compare it with the direct
    (correctly rounded) conversion of the 64-bit integer hi + 1 for all 2^32 values of hi."""
    import numba

    from membrane_nb.kernels.counter_rng import unit_open32

    @numba.njit
    def mismatches():
        bad = 0
        for x in range(2**32):
            direct = np.float32(np.uint64(x) + np.uint64(1)) * np.float32(2.0**-32)
            if unit_open32(np.uint32(x)) != direct:
                bad += 1
        return bad

    assert mismatches() == 0

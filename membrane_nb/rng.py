"""Random stream identities and host-side key derivation.

Every random number in a run is ``f(key, counter)`` (see
``membrane_nb.kernels.counter_rng``) with

    key = stream_key(seed, stream, realization)

and a counter that names the draw within the stream:

=========  ===========================================  =========================
stream     counter                                      used for
=========  ===========================================  =========================
KAPPA      bond index b = (n * 2 + family) * N + m       uniform -> stiffness
SHIFT      2 * cell + component                          uniform -> epsilon shift
INIT       2 * cell + component                          uniform -> delta kick
NOISE      step * N**2 + cell                            one pair of normals (x, y)
=========  ===========================================  =========================

Because the disorder is drawn as uniforms and only then mapped onto a
parameter range, realization r sees the same underlying numbers at every
parameter value of a sweep (common random numbers). A stream that a scene does
not need (homogeneous stiffness, epsilon = 0, delta = 0, sigma = 0) is never
drawn from, and skipping it changes no other stream.
"""

from __future__ import annotations

import enum

import numpy as np

_MASK = (1 << 64) - 1
_GAMMA = 0x9E3779B97F4A7C15


class Stream(enum.IntEnum):
    """Identifiers of the independent random streams."""

    KAPPA = 1
    SHIFT = 2
    INIT = 3
    NOISE = 4


def _mix64(z: int) -> int:
    z &= _MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
    return z ^ (z >> 31)


def stream_key(seed: int, stream: Stream, realization: int) -> int:
    """64-bit key of one stream of one realization (a Python int < 2**64)."""
    seed, realization = int(seed), int(realization)
    if seed < 0 or realization < 0:
        raise ValueError("seed and realization must be non-negative integers")
    k = _mix64(seed ^ 0x6A09E667F3BCC909)
    k = _mix64(k ^ ((int(stream) * _GAMMA) & _MASK))
    return _mix64(k + ((realization + 1) * _GAMMA))


def stream_keys(seed: int, stream: Stream, realizations) -> np.ndarray:
    """Keys for several global realization indices, as a uint64 array."""
    return np.array([stream_key(seed, stream, int(r)) for r in realizations], dtype=np.uint64)

"""One place for the JIT flags of every kernel.

All kernels are compiled with ``error_model="numpy"`` (a division by zero gives
inf/NaN instead of a Python exception check, which lets loops vectorise) and
without ``fastmath``: results must be bitwise identical with the JIT on or off
and on any number of threads, and fastmath would reorder floating point
operations. ``cache=True`` keeps compiled code on disk between processes.
"""

from __future__ import annotations

import contextlib

import numba
import numpy as np
from numba.extending import overload

FLAGS = {"cache": True, "error_model": "numpy", "fastmath": False, "nogil": True}


def jit(func=None, **extra):
    """`numba.njit` with the project's flags (serial kernels)."""
    opts = {**FLAGS, **extra}
    if func is None:
        return lambda f: numba.njit(**opts)(f)
    return numba.njit(**opts)(func)


def pjit(func):
    """`numba.njit` with the project's flags and ``parallel=True``."""
    return numba.njit(parallel=True, **FLAGS)(func)


prange = numba.prange


def jit_disabled() -> bool:
    """True when ``NUMBA_DISABLE_JIT=1`` makes every kernel run as Python."""
    return bool(numba.config.DISABLE_JIT)


@contextlib.contextmanager
def kernel_errstate():
    """Let uint64 hash arithmetic wrap silently when kernels run as Python.

    Compiled kernels wrap modulo 2**64 by construction; NumPy scalars warn on
    the same wrap. Under ``NUMBA_DISABLE_JIT=1`` the wrappers call kernels
    inside this context so that both modes compute the same bits.
    """
    with np.errstate(over="ignore"):
        yield


def pick(x, i):
    """``x[i]`` for an array, ``x`` itself for a scalar.

    Kernels index per-bond parameters (stiffness, rest length) through this
    function; passing a scalar instead of an array compiles a specialised
    kernel for the homogeneous case with no memory traffic for that parameter.
    """
    if isinstance(x, np.ndarray):
        return x[i]
    return x


@overload(pick, inline="always")
def _pick_overload(x, i):
    if isinstance(x, numba.types.Array):
        return lambda x, i: x[i]
    return lambda x, i: x

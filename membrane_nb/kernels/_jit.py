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
from numba.extending import intrinsic, overload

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


def float_bits(x):
    """The IEEE-754 bits of a float64 as int64 (a reinterpretation, no conversion)."""
    return np.float64(x).view(np.int64)


def bits_float(i):
    """The float64 whose IEEE-754 bits are the int64 ``i``."""
    return np.int64(i).view(np.float64)


@intrinsic
def _bitcast_f64_i64(typingctx, x):
    if x != numba.types.float64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], context.get_value_type(numba.types.int64))

    return numba.types.int64(x), codegen


@intrinsic
def _bitcast_i64_f64(typingctx, i):
    if i != numba.types.int64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], context.get_value_type(numba.types.float64))

    return numba.types.float64(i), codegen


@overload(float_bits, inline="always")
def _float_bits_overload(x):
    if x == numba.types.float64:
        return lambda x: _bitcast_f64_i64(x)
    return None


@overload(bits_float, inline="always")
def _bits_float_overload(i):
    if i == numba.types.int64:
        return lambda i: _bitcast_i64_f64(i)
    return None

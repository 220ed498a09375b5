"""One place for the JIT flags of every kernel.

All kernels are compiled with ``error_model="numpy"`` (a division by zero gives
inf/NaN instead of a Python exception check, which lets loops vectorise) and
without ``fastmath``: results must be bitwise identical with the JIT on or off
and on any number of threads, and fastmath would reorder floating point
operations. ``cache=True`` keeps compiled code on disk between processes.
``nogil=True`` lets ``membrane_nb.threads`` run kernels on several threads.

Inlining: the per-element helpers (the force law, the hash, the Box-Muller
transform, ``pick3``, ``scaled``) are ordinary compiled functions, which LLVM
inlines into the loops that call them; only the row-level helpers that hold
those loops use ``inline="always"``. Inlining at numba's level copies and
re-types the callee at every call site, and doing it for the small helpers
too cost about a second of cold compilation per kernel with no measurable
speed-up (docs/performance.md, "Compilation").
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


def helper(func):
    """`jit` for a function that only other kernels call: no Python entry point is compiled.

    Skipping the CPython and C wrappers saves about 0.05 s of code generation per function and
    signature on a cold start; calling such a function from Python raises. With the JIT
    disabled it is the plain Python function, like every kernel.
    """
    return jit(func, no_cpython_wrapper=True, no_cfunc_wrapper=True)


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


@overload(pick)
def _pick_overload(x, i):
    if isinstance(x, numba.types.Array):
        return lambda x, i: x[i]
    return lambda x, i: x


def pick3(x, i, j, k):
    """``x[i, j, k]`` for an array, ``x`` itself for a scalar (see :func:`pick`).

    Kernels index element-wise through ``pick3`` rather than taking
    row views with ``pick``: every view inside a loop costs an atomic
    reference-count increment and decrement (measured: 20 % of a float64 and
    40 % of a float32 bond loop over one row pair).
    """
    if isinstance(x, np.ndarray):
        return x[i, j, k]
    return x


@overload(pick3)
def _pick3_overload(x, i, j, k):
    if isinstance(x, numba.types.Array):
        return lambda x, i, j, k: x[i, j, k]
    return lambda x, i, j, k: x


def scaled(amp, z, i, m):
    """``amp * z[i, m]`` for an array ``z``; ``z`` itself for a scalar ``z`` (a row without noise)."""
    if isinstance(z, np.ndarray):
        return amp * z[i, m]
    return z


@overload(scaled)
def _scaled_overload(amp, z, i, m):
    if isinstance(z, numba.types.Array):
        return lambda amp, z, i, m: amp * z[i, m]
    return lambda amp, z, i, m: z


def float32_bits(x):
    """The IEEE-754 bits of a float32 as int32 (a reinterpretation, no conversion)."""
    return np.float32(x).view(np.int32)


def bits_float32(i):
    """The float32 whose IEEE-754 bits are the int32 ``i``."""
    return np.int32(i).view(np.float32)


def _bitcast(src, dst):
    """An intrinsic that reinterprets the bits of a ``src`` scalar as a ``dst`` scalar (same width)."""

    @intrinsic
    def bitcast(typingctx, x):
        if x != src:
            return None

        def codegen(context, builder, signature, args):
            return builder.bitcast(args[0], context.get_value_type(dst))

        return dst(x), codegen

    return bitcast


_bitcast_f32_i32 = _bitcast(numba.types.float32, numba.types.int32)
_bitcast_i32_f32 = _bitcast(numba.types.int32, numba.types.float32)


@overload(float32_bits, inline="always")
def _float32_bits_overload(x):
    if x == numba.types.float32:
        return lambda x: _bitcast_f32_i32(x)
    return None


@overload(bits_float32, inline="always")
def _bits_float32_overload(i):
    if i == numba.types.int32:
        return lambda i: _bitcast_i32_f32(i)
    return None

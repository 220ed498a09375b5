"""CUDA kernels over (realization, cell): every thread gathers the forces of its cell's four bonds.

Thread ``i`` of a launch owns cell (n, m) of realization r of the block on the device,
``i = (r N + n) N + m``, so neighbouring threads read neighbouring columns (coalesced loads).
A cell evaluates its own two bonds to row n + 1 and the two bonds of row n - 1 that end on it.
Each bond is evaluated with the operands and the operation order of the CPU bond loop
(:func:`membrane_nb.kernels.bonds.pair_forces` evaluates a bond once, from its upper end, and
the lower end receives the opposite force), and a cell's forces are summed in the CPU's order
(:func:`membrane_nb.kernels.bonds._cell_force`). Every bond is therefore evaluated twice per
force evaluation here and once on the CPU; the choice between that and one evaluation per bond
through shared memory was not measured (no GPU was at hand, docs/performance.md).

No thread writes what another thread of the launch reads: the new displacements go to a second
array. There are no atomics, and the result does not depend on the order in which blocks run.
One launch advances one step; a realization whose ``status`` was set at an earlier step is
copied unchanged.

The random numbers are the CPU engine's: :func:`_retarget` compiles the pure functions of
:mod:`membrane_nb.kernels.counter_rng` (and the force law :func:`~membrane_nb.kernels.bonds.spring`)
from their Python source as device functions, with ``np.sqrt`` replaced by ``math.sqrt`` (both
correctly rounded), the float32 bit casts by libdevice's and ``max`` by one with the CPU's NaN
rule (:func:`_max_as_on_the_cpu`). Under numba-cuda's simulator
(``NUMBA_ENABLE_CUDASIM=1``) the same source runs as Python with NumPy scalars.

Nothing here knows of scenes, states or datasets: :mod:`membrane_nb.cuda.backend` calls these
kernels with arrays and scalars.
"""

from __future__ import annotations

import contextlib
import functools
import math
import threading
import types
import warnings

import numpy as np
from numba import config, cuda

from ..kernels import bonds, counter_rng

SIMULATOR = bool(config.ENABLE_CUDASIM)
THREADS_PER_BLOCK = 256

# the functions of counter_rng that the noise needs, each after the ones it calls
RNG_FUNCTIONS = (
    "mix64",
    "hash64",
    "hash_halves",
    "_f32",
    "log32",
    "cos_sin_turn32",
    "unit_open32",
    "normal_from_bits",
)


def _numpy_on_device() -> types.ModuleType:
    """A stand-in for ``np`` in device code: NumPy's scalar types, and ``math.sqrt`` for ``np.sqrt``."""
    mod = types.ModuleType("numpy_on_device")
    attributes = {name: getattr(np, name) for name in ("uint64", "uint32", "int64", "int32", "float64", "float32")}
    attributes["sqrt"] = math.sqrt
    for name, value in attributes.items():
        setattr(mod, name, value)
    return mod


def _max_as_on_the_cpu(a, b):
    """``max(a, b)`` as numba's CPU target and Python compute it: a NaN first argument is the result.

    numba-cuda lowers ``max`` of two floats to libdevice's ``fmax``, which returns the other
    argument when one is NaN; the force law's ``max(d^2, tiny)`` would then turn a NaN bond length
    into a finite one where the CPU gives NaN.
    """
    return a if not (a < b) else b


def _quiet(func):
    """``func`` with uint64 wrap-around warnings off (simulated threads start with NumPy's defaults)."""

    def quiet(*args):
        with np.errstate(over="ignore"):
            return func(*args)

    quiet.__name__ = func.__name__
    return quiet


def _retarget(module, names, compile_, replace):
    """Compile the Python source of ``module``'s functions ``names`` anew with ``compile_``.

    Every copy sees the module's globals, with ``replace`` on top and the functions already
    compiled in place of their CPU versions, so a device ``hash64`` calls the device ``mix64``.
    """
    g = dict(vars(module))
    g.update(replace)
    out = {}
    for name in names:
        f = getattr(module, name)
        py = getattr(f, "py_func", f)
        copy = types.FunctionType(py.__code__, g, py.__name__, py.__defaults__, py.__closure__)
        out[name] = g[name] = compile_(copy)
    return out


if SIMULATOR:
    _device = _quiet
    _kernel = cuda.jit
    _REPLACE: dict = {}
else:  # pragma: no cover - needs a CUDA device or its toolkit
    _device = cuda.jit(device=True)
    # no link-time optimisation: nvJitLink would generate the code again, with its own default of
    # contracting multiply-adds, after NVVM compiled it without (see without_fma)
    _kernel = functools.partial(cuda.jit, lto=False)
    _REPLACE = {
        "np": _numpy_on_device(),
        "float32_bits": cuda.libdevice.float_as_int,
        "bits_float32": cuda.libdevice.int_as_float,
        "max": _device(_max_as_on_the_cpu),
    }

_rng = _retarget(counter_rng, RNG_FUNCTIONS, _device, _REPLACE)
hash_halves = _rng["hash_halves"]
normal_from_bits = _rng["normal_from_bits"]
spring = _retarget(bonds, ("spring",), _device, _REPLACE)["spring"]


def _make_at(is_array: bool):
    """A device function ``at(x, r, n, w, m)``: ``x[r, n, w, m]`` for a per-bond array, else ``x``."""
    if is_array:

        def at(x, r, n, w, m):
            return x[r, n, w, m]

    else:

        def at(x, r, n, w, m):
            return x

    return _device(at)


def _make_force(kap_at, rest_at):
    """The device function ``cell_force``, for per-bond or uniform stiffness and rest length."""

    def bond_a(u, kap, rest, r, n, m, N, h, tiny):
        # bond a of cell (n, m), n < N - 1: to column m - 1 (even n, wrapping at 0) or m (odd n)
        j = n + 1
        t = m
        if n % 2 == 0:
            t = m - 1 if m > 0 else N - 1
        return spring(
            kap_at(kap, r, n, 0, m),
            rest_at(rest, r, n, 0, m),
            h + u[r, 0, j, t] - u[r, 0, n, m],
            u[r, 1, j, t] - u[r, 1, n, m] - h,
            tiny,
        )

    def bond_b(u, kap, rest, r, n, m, N, h, tiny):
        # bond b of cell (n, m), n < N - 1: to column m (even n) or m + 1 (odd n, wrapping at N - 1)
        j = n + 1
        t = m
        if n % 2 == 1:
            t = m + 1 if m < N - 1 else 0
        return spring(
            kap_at(kap, r, n, 1, m),
            rest_at(rest, r, n, 1, m),
            h + u[r, 0, j, t] - u[r, 0, n, m],
            h + u[r, 1, j, t] - u[r, 1, n, m],
            tiny,
        )

    bond_a = _device(bond_a)
    bond_b = _device(bond_b)

    def cell_force(u, kap, rest, r, n, m, N, drive_n, h, tiny):
        """Total force (x, y) on cell (n, m): drive + own bonds a, b - the two bonds of row n - 1 ending here."""
        zero = h - h
        ax = zero
        ay = zero
        bx = zero
        by = zero
        if n < N - 1:
            ax, ay = bond_a(u, kap, rest, r, n, m, N, h, tiny)
            bx, by = bond_b(u, kap, rest, r, n, m, N, h, tiny)
        px = zero
        py = zero
        qx = zero
        qy = zero
        if n > 0:
            if n % 2 == 1:  # the pair above is even: a of (n - 1, m + 1), b of (n - 1, m)
                ma = m + 1 if m < N - 1 else 0
                mb = m
            else:  # odd pair above: a of (n - 1, m), b of (n - 1, m - 1)
                ma = m
                mb = m - 1 if m > 0 else N - 1
            px, py = bond_a(u, kap, rest, r, n - 1, ma, N, h, tiny)
            qx, qy = bond_b(u, kap, rest, r, n - 1, mb, N, h, tiny)
        return drive_n + ax + bx - px - qx, zero + ay + by - py - qy

    return _device(cell_force)


def _noise(key, step, n, m, N):
    """The two standard normals (float32) of cell (n, m) at ``step``: the CPU's ``row_noise``."""
    counter = np.uint64(step) * np.uint64(N * N) + np.uint64(n * N) + np.uint64(m)
    hi, lo = hash_halves(key, counter)
    return normal_from_bits(hi, lo)


_noise = _device(_noise)


def _thread_cell(u):
    """(r, n, m) of this thread's cell of the block ``u`` (R, 2, N, N); r = -1 beyond its R N^2 cells."""
    N = u.shape[3]
    i = cuda.grid(1)
    if i >= u.shape[0] * N * N:
        return -1, 0, 0
    r = i // (N * N)
    c = i - r * (N * N)
    n = c // N
    return r, n, c - n * N


def _stopped(status, r, step):
    """Realization r diverged at an earlier step (a write at this step does not stop the others)."""
    s = status[r]
    return s >= 0 and s < step


def _copy_cell(u, out, r, n, m):
    """out[r, :, n, m] = u[r, :, n, m]: a cell that does not move at this step."""
    out[r, 0, n, m] = u[r, 0, n, m]
    out[r, 1, n, m] = u[r, 1, n, m]


def _increment(key, amp_n, step, n, m, N, n_noise, zero):
    """The noise displacement (x, y) of cell (n, m) at ``step``: amp_n Z, or ``zero`` on a row without noise."""
    if n < n_noise:
        z0, z1 = _noise(key, step, n, m, N)
        return amp_n * z0, amp_n * z1
    return zero, zero


def _store_checked(out, r, n, m, x, y, limit, status, step):
    """out[r, :, n, m] = (x, y); a value that is non-finite or beyond ``limit`` sets ``status[r] = step``."""
    out[r, 0, n, m] = x
    out[r, 1, n, m] = y
    if not (abs(x) < limit) or not (abs(y) < limit):
        status[r] = step


_thread_cell = _device(_thread_cell)
_stopped = _device(_stopped)
_copy_cell = _device(_copy_cell)
_increment = _device(_increment)
_store_checked = _device(_store_checked)


def _make_kernels(kap_array: bool, rest_array: bool) -> types.SimpleNamespace:
    """The step and force kernels for one kind of stiffness and rest length (per bond or uniform)."""
    cell_force = _make_force(_make_at(kap_array), _make_at(rest_array))

    def euler(u, out, kap, rest, drive, amp, n_noise, n_mobile, keys, step, dt_c0, h, tiny, limit, status):
        """One Euler-Maruyama step of every realization of the block: u -> out."""
        r, n, m = _thread_cell(u)
        if r < 0:
            return
        if _stopped(status, r, step) or n >= n_mobile:
            _copy_cell(u, out, r, n, m)
            return
        N = u.shape[3]
        fx, fy = cell_force(u, kap, rest, r, n, m, N, drive[n], h, tiny)
        wx, wy = _increment(keys[r], amp[n], step, n, m, N, n_noise, dt_c0 - dt_c0)
        x = u[r, 0, n, m] + dt_c0 * fx + wx
        y = u[r, 1, n, m] + dt_c0 * fy + wy
        _store_checked(out, r, n, m, x, y, limit, status, step)

    def heun_predict(u, ustar, kap, rest, drive, amp, n_noise, n_mobile, keys, step, dt_c0, h, tiny, status):
        """The stochastic Heun predictor: ustar = u + dt/c0 F(u) + W."""
        r, n, m = _thread_cell(u)
        if r < 0 or _stopped(status, r, step):
            return
        if n >= n_mobile:
            _copy_cell(u, ustar, r, n, m)
            return
        N = u.shape[3]
        fx, fy = cell_force(u, kap, rest, r, n, m, N, drive[n], h, tiny)
        wx, wy = _increment(keys[r], amp[n], step, n, m, N, n_noise, dt_c0 - dt_c0)
        ustar[r, 0, n, m] = u[r, 0, n, m] + dt_c0 * fx + wx
        ustar[r, 1, n, m] = u[r, 1, n, m] + dt_c0 * fy + wy

    def heun_correct(u, ustar, out, kap, rest, drive, amp, n_noise, n_mobile, keys, step, half, h, tiny, limit, status):
        """The corrector: out = u + dt/(2 c0) (F(u) + F(u*)) + W, with F(u) and W computed again (same bits)."""
        r, n, m = _thread_cell(u)
        if r < 0:
            return
        if _stopped(status, r, step) or n >= n_mobile:
            _copy_cell(u, out, r, n, m)
            return
        N = u.shape[3]
        fx, fy = cell_force(u, kap, rest, r, n, m, N, drive[n], h, tiny)
        gx, gy = cell_force(ustar, kap, rest, r, n, m, N, drive[n], h, tiny)
        wx, wy = _increment(keys[r], amp[n], step, n, m, N, n_noise, half - half)
        x = u[r, 0, n, m] + half * (fx + gx) + wx
        y = u[r, 1, n, m] + half * (fy + gy) + wy
        _store_checked(out, r, n, m, x, y, limit, status, step)

    def forces(u, kap, rest, h, tiny, out):
        """out = the net spring force on every cell (no drive)."""
        r, n, m = _thread_cell(u)
        if r < 0:
            return
        fx, fy = cell_force(u, kap, rest, r, n, m, u.shape[3], h - h, h, tiny)
        out[r, 0, n, m] = fx
        out[r, 1, n, m] = fy

    return types.SimpleNamespace(
        euler=_kernel(euler),
        heun_predict=_kernel(heun_predict),
        heun_correct=_kernel(heun_correct),
        forces=_kernel(forces),
    )


_KERNELS: dict[tuple[bool, bool], types.SimpleNamespace] = {}


def kernels(kap_array: bool, rest_array: bool) -> types.SimpleNamespace:
    """The kernels ``euler``, ``heun_predict``, ``heun_correct`` and ``forces`` for one kind of bond data.

    Parameters
    ----------
    kap_array, rest_array : bool
        Whether the stiffness and the rest length are per-bond (R, N - 1, 2, N) arrays or one
        scalar for every bond: a uniform value compiles kernels that read no array for it.
    """
    key = (bool(kap_array), bool(rest_array))
    if key not in _KERNELS:
        _KERNELS[key] = _make_kernels(*key)
    return _KERNELS[key]


_nvvm_lock = threading.Lock()


@contextlib.contextmanager
def without_fma():
    """Compile without contracting a multiply and an add into one fused multiply-add.

    NVVM contracts by default (``-fma=1``), and numba-cuda exposes the switch only through
    ``fastmath``, which also flushes subnormals and approximates division and square roots. A
    contraction rounds once where the CPU rounds twice, so the float32 Box-Muller transform would
    give other normals than the CPU engine. Within this context every NVVM compilation gets
    ``-fma=0``; the PTX then has ``mul.rn`` and ``add.rn``, which ptxas never fuses either. The
    kernels are compiled without link-time optimisation, whose linker would contract again.
    ``tests/cuda_ptx.py`` checks the PTX of every kernel. One thread at a time holds the patch.
    """
    from numba.cuda.cudadrv import nvvm

    with _nvvm_lock:
        original = nvvm.compile_ir

        def compile_ir(llvmir, **options):
            if not options.get("fastmath"):
                options["fma"] = False
            return original(llvmir, **options)

        nvvm.compile_ir = compile_ir
        try:
            yield
        finally:
            nvvm.compile_ir = original


def compile_for(kernel, *args) -> None:
    """Compile ``kernel`` for the types of ``args`` (without FMA), so that a launch only runs it."""
    if SIMULATOR:
        return  # the simulator runs the Python source
    with without_fma():  # pragma: no cover - needs a CUDA device
        kernel.compile(tuple(kernel.typeof_pyval(a) for a in args))


_configured: dict = {}


def launch(kernel, cells: int, *args) -> None:
    """Run ``kernel`` with one thread per cell of the block (``cells`` = R N^2).

    The launch configuration is made once per kernel and grid. numba-cuda warns there about
    grids of fewer than 128 blocks: a small scene (N = 32, one realization: 4 blocks) is such a
    grid by design, and the warning is not shown.
    """
    blocks = (cells + THREADS_PER_BLOCK - 1) // THREADS_PER_BLOCK
    if SIMULATOR:  # its kernel[...] sets the grid on the kernel itself: nothing to keep
        kernel[blocks, THREADS_PER_BLOCK](*args)
        return
    key = (id(kernel), blocks)  # pragma: no cover - needs a CUDA device
    configured = _configured.get(key)
    if configured is None:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Grid size .* under-utilization")
            configured = _configured[key] = kernel[blocks, THREADS_PER_BLOCK]
    with without_fma():  # a kernel compiled by compile_for is only run
        configured(*args)

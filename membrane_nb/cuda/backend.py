"""A state's arrays on a CUDA device: upload, the step loop, forces, and copies back.

:func:`attach` gives a :class:`~membrane_nb.state.State` a :class:`DeviceState`;
:mod:`membrane_nb.dynamics` then advances the state here instead of on the CPU and asks for the
spring forces here, and :func:`membrane_nb.dynamics.sync` copies the displacements back before
anything on the host reads them. The state stays on the device between observation times: the
observer's stops are the only copies of ``u`` (and the forces the observables read are computed
on the device and copied, not recomputed on the host).

Realizations are processed in blocks that fit the device's free memory. When all of them fit
(the usual case) the block stays resident; otherwise every call to :meth:`DeviceState.advance`
uploads, advances and downloads each block in turn, and the host copy is always current.
"""

from __future__ import annotations

import time

import numpy as np

from ..integrators import INTEGRATORS
from ..params import SceneError
from ..threads import _signals_after

# fraction of the device's free memory a run may take (the rest is left to the CUDA context,
# the compiled kernels and other processes)
MEMORY_FRACTION = 0.8
# a chunk of membrane_nb.dynamics.advance on the device: about CHUNK_BOND_UPDATES bond updates, at
# most MAX_CHUNK_STEPS steps (one launch each), so that progress and Ctrl-C are answered after a
# bounded number of launches also for small lattices
CHUNK_BOND_UPDATES = 5e9
MAX_CHUNK_STEPS = 1000


def _cuda():
    """numba.cuda, with a usable device; otherwise a one-line SceneError naming what is missing."""
    try:
        from numba import cuda
    except ImportError:  # pragma: no cover - numba without its CUDA target
        cuda = None
    if cuda is None or not hasattr(cuda, "is_available"):  # pragma: no cover
        raise SceneError("run.backend: cuda needs numba-cuda: pip install 'membrane_nb[cuda]'")
    try:
        import numba_cuda  # noqa: F401  (numba's own, deprecated CUDA target is not supported)
    except ImportError:
        raise SceneError("run.backend: cuda needs numba-cuda: pip install 'membrane_nb[cuda]'") from None
    from . import kernels

    if not kernels.SIMULATOR:  # pragma: no cover - the CUDA toolkit's compiler
        from numba.cuda.cudadrv import nvvm

        if not nvvm.is_available():
            raise SceneError(
                "run.backend: cuda needs NVIDIA's compiler (NVVM, libdevice): pip install 'membrane_nb[cuda]'"
            )
    if not cuda.is_available():
        raise SceneError(
            "run.backend: cuda found no usable CUDA device (numba-cuda is installed; check the NVIDIA driver "
            "with nvidia-smi, or set NUMBA_ENABLE_CUDASIM=1 for the simulator); use run.backend: cpu"
        )
    return cuda


def device_name() -> str:
    """The name of the current CUDA device ("CUDA simulator" under ``NUMBA_ENABLE_CUDASIM=1``)."""
    from . import kernels

    if kernels.SIMULATOR:
        return "CUDA simulator (numba-cuda)"
    name = _cuda().get_current_device().name  # pragma: no cover - needs a CUDA device
    return name.decode() if isinstance(name, bytes) else str(name)  # pragma: no cover


def bytes_per_realization(state) -> int:
    """Device memory one realization needs [bytes]: its displacement buffers and its bond arrays."""
    per_bond = sum(x[0].nbytes for x in (state.kappa, state.rest) if isinstance(x, np.ndarray))
    return _buffers(state) * state.u[0].nbytes + per_bond + 8 + 8  # + status, key


def _buffers(state) -> int:
    """Displacement buffers per realization: the integrator's ``device_buffers`` (u, the new u; u* for Heun)."""
    return INTEGRATORS[state.scene.run.integrator].device_buffers


class DeviceState:
    """The device copy of a state, in blocks of realizations.

    Parameters
    ----------
    state : State
    block : int, optional
        Most realizations per block (default: as many as fit in ``MEMORY_FRACTION`` of the free
        device memory).

    Attributes
    ----------
    name : str
        The device's name.
    blocks : list of (int, int)
        The realization ranges r0 .. r1 - 1 processed together.
    resident : bool
        One block holds every realization and stays on the device between calls.
    """

    def __init__(self, state, block: int | None = None) -> None:
        from . import kernels

        cuda = _cuda()
        self._cuda = cuda
        self.name = device_name()
        R = len(state.realizations)
        need = bytes_per_realization(state)
        try:
            free = cuda.current_context().get_memory_info()[0]
        except NotImplementedError:  # pragma: no cover - an external memory manager (RMM) may not say
            free = float("inf")
        fit = int(min(free * MEMORY_FRACTION // need, R)) if np.isfinite(free) else R
        if fit < 1:
            raise SceneError(
                f"run.backend: one realization of N = {state.scene.model.N} needs {need / 2**30:.3g} GiB "
                f"of device memory, {self.name} has {free / 2**30:.3g} GiB free; reduce model.N or use run.backend: cpu"
            )
        size = min(fit, R) if block is None else max(1, min(block, fit, R))
        self.blocks = [(r0, min(r0 + size, R)) for r0 in range(0, R, size)]
        self.resident = len(self.blocks) == 1
        self.chunk_bond_updates = CHUNK_BOND_UPDATES
        self._k = kernels.kernels(isinstance(state.kappa, np.ndarray), isinstance(state.rest, np.ndarray))
        self._launch = kernels.launch
        self._compile_for = kernels.compile_for
        self._integrator = INTEGRATORS[state.scene.run.integrator]
        self._kernels = {name: getattr(self._k, name) for name in self._integrator.device_kernels}
        self.max_chunk_steps = MAX_CHUNK_STEPS
        self._arrays: dict | None = None  # one block's device arrays, allocated once
        self._view: dict | None = None  # the resident block's views of them
        self._current = 0  # which displacement buffer holds u
        self._on_device = False  # the resident block's u is the state's current u
        self._host_stale = False  # the host's u is older than the device's
        self._warm: set[str] = set()

    # -- moving data -------------------------------------------------------------------------

    def _allocate(self, state) -> dict:
        """Device arrays for one block of the largest size, allocated once and refilled per block."""
        cuda = self._cuda
        c = state.const
        n = self.blocks[0][1] - self.blocks[0][0]
        shape = (n, *state.u.shape[1:])
        buffers = _buffers(state)

        def bond(x):
            return cuda.device_array((n, *x.shape[1:]), x.dtype) if isinstance(x, np.ndarray) else x

        return {
            "u": [cuda.device_array(shape, state.u.dtype) for _ in range(buffers)],
            "kappa": bond(state.kappa),
            "rest": bond(state.rest),
            "drive": cuda.to_device(c.drive),
            "amp": cuda.to_device(c.amp),
            "keys": cuda.device_array(n, state.keys.dtype),
            "status": cuda.device_array(n, state.status.dtype),
        }

    def _block_arrays(self, state, r0: int, r1: int) -> dict:
        """The device arrays of block r0 .. r1 - 1 (views of the allocated ones), uploaded if needed."""
        if self._arrays is None:
            self._arrays = self._allocate(state)
        if self.resident and self._on_device and self._view is not None:
            return self._view
        a, n = self._arrays, r1 - r0

        def part(x):
            return x[:n] if n < x.shape[0] else x

        view = dict(a, u=[part(b) for b in a["u"]], keys=part(a["keys"]), status=part(a["status"]))
        for name in ("kappa", "rest"):
            x = getattr(state, name)
            if isinstance(x, np.ndarray):
                view[name] = part(a[name])
                view[name].copy_to_device(np.ascontiguousarray(x[r0:r1]))
        self._current = 0
        view["u"][0].copy_to_device(state.u[r0:r1])
        view["keys"].copy_to_device(state.keys[r0:r1])
        view["status"].copy_to_device(state.status[r0:r1])
        if self.resident:
            self._view = view
            self._on_device = True
        return view

    def pull(self, state) -> None:
        """Copy the displacements back to the host when the device's are newer.

        ``state.status`` is always current: every :meth:`advance` copies it back for the
        divergence check.
        """
        if self._host_stale:
            assert self._view is not None  # stale only after a resident block's advance, which set the view
            r0, r1 = self.blocks[0]
            self._view["u"][self._current].copy_to_host(state.u[r0:r1])
            self._host_stale = False

    def host_changed(self) -> None:
        """The host's state was written (a check-point or a stored state loaded): upload it again."""
        self._on_device = False
        self._host_stale = False

    # -- kernels -----------------------------------------------------------------------------

    def _compile(self, name: str, args: tuple, clock) -> None:
        """Compile kernel ``name`` for the types of ``args`` once; the time counts as compilation."""
        if name in self._warm:
            return
        t0 = time.perf_counter()
        self._compile_for(getattr(self._k, name), *args)
        self._warm.add(name)
        if clock is not None:
            clock.compile_seconds += time.perf_counter() - t0

    def advance(self, state, nsteps: int, clock=None) -> float:
        """Advance every realization by ``nsteps`` steps from ``state.step``; returns the stepping seconds.

        Sets ``state.status`` as the CPU kernels do; the caller advances ``state.step``. One
        launch per step (two for Heun); a realization that diverged stops at that step. SIGINT,
        SIGTERM and SIGHUP take effect after the call, as on the CPU: the displacement buffers
        rotate within it.
        """
        seconds = 0.0
        with _signals_after():
            for r0, r1 in self.blocks:
                seconds += self._advance_block(state, r0, r1, nsteps, clock)
        return seconds

    def _advance_block(self, state, r0: int, r1: int, nsteps: int, clock) -> float:
        c = state.const
        launch = self._launch
        a = self._block_arrays(state, r0, r1)
        cells = (r1 - r0) * state.u[0, 0].size
        u, kap, rest, status = a["u"], a["kappa"], a["rest"], a["status"]
        common = (a["drive"], a["amp"], c.n_noise, c.n_mobile, a["keys"])
        assert self._integrator.device_step is not None  # params refuses the others with run.backend: cuda
        one_step = self._integrator.device_step(c, kap, rest, common, status)
        kernel = self._kernels
        cur = self._current
        t0 = None
        for s in range(nsteps):
            nxt, launches = one_step(u, cur, state.step + s)  # the buffers rotate (integrators.py)
            if t0 is None:
                for name, args in launches:
                    self._compile(name, args, clock)
                t0 = time.perf_counter()
            for name, args in launches:
                launch(kernel[name], cells, *args)
            cur = nxt
        # the status copy waits for the last launch, so the time includes all the stepping
        status.copy_to_host(state.status[r0:r1])
        seconds = 0.0 if t0 is None else time.perf_counter() - t0
        if self.resident:
            self._current = cur
            self._host_stale = True
        else:
            u[cur].copy_to_host(state.u[r0:r1])
        return seconds

    def spring_forces(self, state, clock=None) -> np.ndarray:
        """(R, 2, N, N) net spring force [f0] of the current state, computed on the device and copied."""
        out = np.empty_like(state.u)
        c = state.const
        for r0, r1 in self.blocks:
            a = self._block_arrays(state, r0, r1)
            cells = (r1 - r0) * state.u[0, 0].size
            cur = self._current
            spare = a["u"][(cur + 1) % len(a["u"])]  # a displacement buffer not in use between steps
            args = (a["u"][cur], a["kappa"], a["rest"], c.h, c.tiny, spare)
            self._compile("forces", args, clock)
            self._launch(self._k.forces, cells, *args)
            spare.copy_to_host(out[r0:r1])
        return out


def attach(state, block: int | None = None) -> DeviceState:
    """Give ``state`` a device copy (``state.device``); raises a one-line SceneError without a device."""
    state.device = DeviceState(state, block)
    return state.device

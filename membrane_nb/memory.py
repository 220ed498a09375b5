"""How much memory a run needs, estimated before anything is allocated.

A scene whose state, per-bond arrays, scratch and recorded observables do not
fit in the memory this process can use is refused with the estimate and what
is available (a one-line :class:`MemoryLimitError`), instead of a
``MemoryError`` half-way through the disorder draws or a run killed by the
system. The estimate follows the engine's allocations (``model.draw_disorder``,
``state.init_state``, ``kernels.step``, ``io.to_dataset``); the recorded
observables come from the observable registry (each variable's dims and dtype,
:func:`membrane_nb.observables.record_bytes`), so a new observable is counted
without a change here. Tests compare the estimate with the peak that
``tracemalloc`` measures.
"""

from __future__ import annotations

import os
from pathlib import Path

from . import observables as obs
from .integrators import INTEGRATORS
from .params import Scene, SceneError

GIB = 2.0**30


class MemoryLimitError(SceneError):
    """A scene that needs more memory than is available."""


def estimate(scene: Scene) -> dict[str, float]:
    """Bytes a run of ``scene`` allocates at its peak, by part.

    Returns
    -------
    dict of str to float
        ``state`` (initial and current displacements), ``bonds`` (lattice
        tables, per-bond stiffness and rest lengths, equilibrium shifts and the
        temporaries of their computation), ``scratch`` (per-thread kernel
        buffers and the force and velocity fields of one observation),
        ``records`` (every variable of the enabled observables as the dataset
        holds it, plus the per-time arrays of the time-dependent ones, still
        alive when they are stacked) and ``total``, the peak: state and the
        lasting per-bond arrays plus the largest of the parts that do not live
        at the same time (the draw's temporaries; the run's scratch with the
        timed observables recorded so far; the records at the end).
    """
    m, r, o = scene.model, scene.run, scene.observe
    N, R = m.N, r.realizations
    C, B = N * N, 2 * N * (N - 1)
    isz = 4 if r.precision == "float32" else 8
    f64 = 8
    state = R * 2 * C * f64 + (R * 2 * C * isz if isz != f64 else 0)
    bonds = 6 * B * f64 + 3 * C * f64  # lattice tables
    setup = 0  # temporaries of the disorder draw, freed before the run
    if not m.homogeneous:
        bonds += R * B * f64 + (R * B * isz if isz != f64 else 0)
    if m.epsilon > 0:
        bonds += R * 2 * C * f64 + R * B * f64 + (R * B * isz if isz != f64 else 0)  # shifts, rest lengths
        setup = 3 * R * B * f64  # rest_lengths(): difference vectors and their squares
    threads = max(1, os.cpu_count() or 1)
    per_thread = INTEGRATORS[r.integrator].scratch * 2 * C * isz + 20 * N * isz
    # one observation: spring forces, their float64 copy, the drift velocity, positions
    scratch = threads * per_thread + R * 2 * C * (isz + 3 * f64)
    if o.velocity == "piv":
        scratch += 2 * R * 2 * C * f64  # start states waiting for their end step
    held = obs.record_bytes(scene)  # per enabled observable, its variables as the dataset holds them
    # during the run: the timed observables, one array per observation time (constants once)
    rec = sum(b for key, b in held.items() if obs.OBSERVABLES[key].timed)
    # at the end: the dataset's arrays, and the per-time arrays of each time-dependent variable
    # that np.stack copied into them (untimed observables are computed from the final state)
    records = sum(held.values()) + sum(obs.record_bytes(scene, timed_only=True).values())
    # the peak: what lives throughout, plus the larger of the draw's temporaries and the run's
    peak = state + bonds + max(setup, scratch + rec, records)

    def big(x) -> float:  # Python ints of any size: beyond 1e300 bytes is infinitely too much anyway
        return float(min(x, 10**300))

    parts = {"state": big(state), "bonds": big(bonds + setup), "scratch": big(scratch), "records": big(records)}
    parts["total"] = big(peak)
    return parts


def available() -> float:
    """Bytes this process can still allocate: MemAvailable, capped by a cgroup limit if one is set."""
    avail = float("inf")
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                avail = float(line.split()[1]) * 1024
                break
    except (OSError, ValueError, IndexError):
        pass
    for limit, usage in (
        ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
        ("/sys/fs/cgroup/memory/memory.limit_in_bytes", "/sys/fs/cgroup/memory/memory.usage_in_bytes"),
    ):
        try:
            lim = Path(limit).read_text().strip()
            if lim != "max" and float(lim) < 2**60:
                avail = min(avail, float(lim) - float(Path(usage).read_text().strip()))
            break
        except (OSError, ValueError):
            continue
    if avail == float("inf"):
        try:
            avail = float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError, AttributeError):
            pass
    return avail


def _size(b: float) -> str:
    return f"{b / GIB:.3g} GiB" if b >= 0.1 * GIB else f"{b / 2**20:.3g} MiB"


def check(scene: Scene, *, fraction: float = 0.9) -> dict[str, float]:
    """Raise :class:`MemoryLimitError` when ``scene`` needs more than ``fraction`` of the available memory.

    Returns
    -------
    dict
        The estimate of :func:`estimate`.
    """
    need = estimate(scene)
    have = available()
    if need["total"] > fraction * have:
        m, r = scene.model, scene.run
        biggest = max(("state", "bonds", "scratch", "records"), key=need.__getitem__)
        raise MemoryLimitError(
            f"model.N = {m.N}, run.realizations = {r.realizations}: the run needs about {_size(need['total'])} "
            f"({biggest} {_size(need[biggest])}) but {_size(have)} is available; reduce model.N, "
            "run.realizations or the observation times"
        )
    return need

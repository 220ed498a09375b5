"""Throughput measurements: bond-updates per second of the step kernels, and a NumPy baseline.

bond-updates/s = bonds x steps x realizations / wall seconds, compilation excluded (a warm-up call
first, then the median of three timed calls of at least ``seconds / 4`` each). The NumPy baseline
is the vectorised one-realization script a user would write (``np.bincount`` scatter), measured in
the same run. ``membrane-nb bench`` runs :func:`quick_suite` and :func:`paths_suite`;
``benchmarks/throughput.py`` runs the full suite and writes ``docs/performance_table.md``;
``benchmarks/asv_bench`` exposes the same measurements to airspeed velocity.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

import numba
import numpy as np

from .dynamics import advance
from .kernels.probes import sqrt_divide
from .lattice import Lattice
from .model import draw_disorder
from .scene import load_scene
from .state import init_state
from .threads import PARALLELISM


def bench_scene(
    N=128,
    R=1,
    precision="float64",
    drive="ldm",
    sigma=0.2,
    integrator="euler",
    dt=0.05,
    kappa=(0.25, 0.75),
    epsilon=0.0,
    backend="cpu",
):
    """The reference workload (N = 128, LDM, kappa in [0.25, 0.75], sigma = 0.2, dt = 0.05) with one knob changed."""
    return load_scene(
        {
            "model": {
                "N": N,
                "drive": drive,
                "kappa": list(kappa),
                "sigma": sigma,
                "xi": 5.0,
                "delta": 0.025,
                "epsilon": epsilon,
            },
            "run": {
                "t_end": 1e6 * dt,
                "dt": dt,
                "realizations": R,
                "precision": precision,
                "integrator": integrator,
                "backend": backend,
            },
        }
    )


def kernel_rate(scene, threads: int, seconds: float = 1.0) -> float:
    """Median bond-updates per second of :func:`membrane_nb.dynamics.advance` on ``threads`` threads.

    With ``run.backend: cuda`` the state is advanced on the GPU (``threads`` is then unused).
    """
    numba.set_num_threads(threads)
    state = init_state(scene)
    if scene.run.backend == "cuda":
        from .cuda.backend import attach

        attach(state)
    advance(state, 2)  # compile / warm up
    bonds = state.lattice.n_bonds * scene.run.realizations
    steps = 4
    while True:
        t0 = time.perf_counter()
        advance(state, steps)
        if time.perf_counter() - t0 > seconds / 4:
            break
        steps *= 4
    reps = []
    for _ in range(3):
        t0 = time.perf_counter()
        advance(state, steps)
        reps.append(time.perf_counter() - t0)
    return bonds * steps / float(np.median(reps))


def numpy_rate(N: int = 128, precision: str = "float64", seconds: float = 0.5, epsilon: float = 0.0) -> float:
    """Bond-updates per second of a vectorised NumPy Euler-Maruyama step (one realization, LDM).

    The same force law as the kernels, F = kappa (|d| - l0) d / |d|, with the bench scene's own
    stiffness and rest lengths (per bond when ``epsilon`` > 0).
    """
    dtype = np.dtype(precision)
    scene = bench_scene(N=N, precision=precision, epsilon=epsilon)
    disorder = draw_disorder(scene.model, scene.run.seed, np.arange(1))
    lat = Lattice(N)
    i, j = lat.bond_cell.T
    st = lat.bond_stencil.astype(dtype)
    rng = np.random.default_rng(0)
    k = np.asarray(disorder.kappa, dtype).reshape(-1)
    l0 = np.broadcast_to(np.asarray(disorder.rest, dtype).reshape(-1), k.shape)
    u = np.zeros((N * N, 2), dtype)
    drive = np.zeros(N * N, dtype)
    drive[:N] = -1
    dt_c0 = dtype.type(0.05 / 10)
    amp = dtype.type(np.sqrt(2 * 0.2 * 0.05) / 10)

    def step():
        d = st + u[j] - u[i]
        L = np.sqrt((d * d).sum(axis=1))
        f = (k * (L - l0) / L)[:, None] * d
        fx = np.bincount(i, f[:, 0], N * N) - np.bincount(j, f[:, 0], N * N) + drive
        fy = np.bincount(i, f[:, 1], N * N) - np.bincount(j, f[:, 1], N * N)
        u[:, 0] += (dt_c0 * fx).astype(dtype)
        u[:, 1] += (dt_c0 * fy).astype(dtype)
        u[:N] += amp * rng.standard_normal((N, 2)).astype(dtype)

    step()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        step()
        n += 1
    return lat.n_bonds * n / (time.perf_counter() - t0)


def ieee_bound(precision: str = "float64", n: int = 128, reps: int = 20_000, repeat: int = 5) -> float:
    """Nanoseconds per element of a loop of ``1 / sqrt(x)`` in ``precision`` (best of ``repeat``).

    One IEEE square root and one division, the two operations a bond update cannot avoid;
    1e9 / this is the bond-updates/s that the divider alone allows one core.
    """
    d = np.dtype(precision)
    x = (1.0 + 0.1 * np.random.default_rng(0).standard_normal(n)).astype(d)
    y = np.empty(n, d)
    one = d.type(1)
    sqrt_divide(x, y, one, 1)
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        sqrt_divide(x, y, one, reps)
        best = min(best, time.perf_counter() - t0)
    return best / (reps * n) * 1e9


@dataclass(frozen=True)
class KernelPath:
    """A kernel path measured as a ratio to LDM Euler (N = 128) in the same precision and run.

    ``target`` is (float64, float32); ``upper`` means the ratio must stay at or below it.
    """

    name: str
    label: str
    case: dict
    target: tuple[float, float]
    upper: bool = False


# The paths of issue 16 (docs/performance.md, "Every path against LDM Euler"): 1 thread, R = 2,
# N = 128 unless the path changes it; the reference is LDM Euler of the same precision.
PATH_R = 2
PATHS = (
    KernelPath("epsilon", "bond-length disorder, epsilon = 0.3", {"epsilon": 0.3}, (0.90, 0.90)),
    KernelPath("pm", "PM (noise on every cell)", {"drive": "pm"}, (0.70, 0.55)),
    KernelPath("heun", "Heun, per step", {"integrator": "heun"}, (0.50, 0.50)),
    KernelPath("n32", "N = 32 (per bond)", {"N": 32}, (0.85, 0.85)),
    KernelPath("n512", "N = 512 (per bond)", {"N": 512}, (1 / 0.85, 1 / 0.85), upper=True),
)
FLOAT32_TARGET = 3.5  # float32 / float64 LDM


def _met(ratio: float, target: float, upper: bool) -> bool:
    return ratio <= target if upper else ratio >= target


def paths_suite(seconds: float = 0.8) -> dict:
    """Every path of :data:`PATHS` as a ratio to LDM Euler, both precisions, in one run.

    For each precision the reference (LDM Euler, N = 128, R = 2, 1 thread) is measured before
    and after its paths, and each ratio is taken against the mean of the two (the spread is
    reported as ``reference_drift``). Also measured in the same run: the NumPy baseline of each
    precision and the IEEE square-root-plus-divide bound (:func:`ieee_bound`).

    Returns
    -------
    dict
        ``rows`` (one per path: ``rate`` and ``ratio`` per precision, ``target``, ``met``),
        ``reference`` (bond-updates/s per precision), ``reference_drift``, ``float32_over_float64``,
        ``numpy_baseline``, ``ieee_ns_per_bond`` and ``ieee_bound`` per precision.
    """
    precisions = ("float64", "float32")
    reference: dict[str, float] = {}
    drift: dict[str, float] = {}
    rates: dict[str, dict[str, float]] = {p.name: {} for p in PATHS}
    for prec in precisions:
        before = kernel_rate(bench_scene(R=PATH_R, precision=prec), 1, seconds)
        for p in PATHS:
            rates[p.name][prec] = kernel_rate(bench_scene(R=PATH_R, precision=prec, **p.case), 1, seconds)
        after = kernel_rate(bench_scene(R=PATH_R, precision=prec), 1, seconds)
        reference[prec] = (before + after) / 2
        drift[prec] = abs(after - before) / reference[prec]
    rows = []
    for p in PATHS:
        ratio = {prec: rates[p.name][prec] / reference[prec] for prec in precisions}
        target = dict(zip(precisions, p.target, strict=True))
        rows.append(
            {
                "path": p.name,
                "label": p.label,
                "rate": rates[p.name],
                "ratio": ratio,
                "target": target,
                "upper": p.upper,
                "met": {prec: _met(ratio[prec], target[prec], p.upper) for prec in precisions},
            }
        )
    ns = {prec: ieee_bound(prec) for prec in precisions}
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    return {
        "conditions": f"1 thread, R = {PATH_R}, N = 128 unless the path changes it; LDM, Euler, "
        "kappa in [0.25, 0.75], sigma = 0.2, dt = 0.05",
        "rows": rows,
        "reference": reference,
        "reference_drift": drift,
        "float32_over_float64": reference["float32"] / reference["float64"],
        "numpy_baseline": {prec: numpy_rate(128, prec, seconds=seconds / 2) for prec in precisions},
        "ieee_ns_per_bond": ns,
        "ieee_bound": {prec: 1e9 / v for prec, v in ns.items()},
    }


def paths_table(result: dict) -> str:
    """The markdown table of :func:`paths_suite`: ratios, targets, absolute rates, bound and baseline."""

    def target(t, upper):
        return f"<= {t:.2f}" if upper else f">= {t:.2f}"

    def cell(r, prec):
        mark = "" if r["met"][prec] else " (missed)"
        return f"{r['ratio'][prec]:.2f}{mark}"

    lines = [
        "| path | float64 | float32 | target float64 / float32 | float64 bond-updates/s | float32 bond-updates/s |",
        "|---|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        t64, t32 = (target(r["target"][p], r["upper"]) for p in ("float64", "float32"))
        tgt = t64 if t64 == t32 else f"{t64} / {t32}"
        lines.append(
            f"| {r['label']} | {cell(r, 'float64')} | {cell(r, 'float32')} | {tgt} | "
            f"{r['rate']['float64']:.3g} | {r['rate']['float32']:.3g} |"
        )
    f = result["float32_over_float64"]
    ref, base, drift = result["reference"], result["numpy_baseline"], result["reference_drift"]
    lines.append(
        f"| float32 / float64 LDM | {f:.2f}{'' if f >= FLOAT32_TARGET else ' (missed)'} | | "
        f">= {FLOAT32_TARGET:.1f} | | |"
    )
    lines.append(f"| LDM Euler, N = 128 (the reference) | 1 | 1 | | {ref['float64']:.3g} | {ref['float32']:.3g} |")
    lines.append(f"| NumPy baseline (one realization) | | | | {base['float64']:.3g} | {base['float32']:.3g} |")
    ns, bound = result["ieee_ns_per_bond"], result["ieee_bound"]
    lines.append(
        f"| IEEE sqrt + divide bound (one core) | {ref['float64'] / bound['float64']:.0%} of it | "
        f"{ref['float32'] / bound['float32']:.0%} of it | | {bound['float64']:.3g} | {bound['float32']:.3g} |"
    )
    lines += [
        "",
        f"Conditions: {result['conditions']}. The reference moved by {drift['float64']:.0%} (float64) and "
        f"{drift['float32']:.0%} (float32) between its measurements before and after the paths. The bound "
        f"is a loop of 1 / sqrt(x): {ns['float64']:.2f} ns (float64) and {ns['float32']:.2f} ns (float32) per "
        f"element, a float32 / float64 ratio of {ns['float64'] / ns['float32']:.2f} for the divider alone.",
    ]
    return "\n".join(lines)


def machine() -> dict:
    """The conditions a throughput number needs: CPU, threads, numba and numpy versions.

    Threads are ``membrane_nb.threads``' pool over serial ``nogil`` kernels, as many as
    ``numba.get_num_threads()``; no kernel runs on numba's threading layer.
    """
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "threads": numba.config.NUMBA_NUM_THREADS,
        "numba": numba.__version__,
        "parallelism": PARALLELISM,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


def run_cases(cases, seconds: float = 1.0, baseline: bool = True) -> list[dict]:
    """Measure each case (a dict of :func:`bench_scene` arguments plus ``threads``)."""
    ncores = numba.config.NUMBA_NUM_THREADS
    rows, base = [], {}
    for case in cases:
        case = dict(case)
        threads = min(case.pop("threads", 1), ncores)
        sc = bench_scene(**case)
        rate = kernel_rate(sc, threads, seconds)
        row = {
            **{k: v for k, v in case.items()},
            "threads": threads,
            "bond_updates_per_s": rate,
            "per_core": rate / threads,
        }
        if baseline:
            key = (sc.model.N, sc.run.precision)
            if key not in base:
                base[key] = numpy_rate(*key, seconds=seconds / 2)
            row["numpy_baseline"] = base[key]
        rows.append(row)
    numba.set_num_threads(ncores)
    return rows


def quick_suite() -> list[dict]:
    """Under a minute: the reference workload in both precisions, both drives, 1 and all threads."""
    n = numba.config.NUMBA_NUM_THREADS
    cases = [
        dict(precision=p, drive=d, R=t, threads=t)
        for p in ("float64", "float32")
        for d in ("ldm", "pm")
        for t in sorted({1, n})
    ]
    return run_cases(cases, seconds=0.6)


def compile_cost() -> dict:
    """Seconds of the first ``advance`` call in a fresh process: cold (empty cache) and from the cache."""
    code = (
        "import time, numba; t0 = time.perf_counter(); import membrane_nb.bench as b; "
        "s = b.init_state(b.bench_scene(N=16)); b.advance(s, 1); print(time.perf_counter() - t0)"
    )
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for label in ("cold", "cached"):
            p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
            out[label] = float(p.stdout.strip().splitlines()[-1])
    return out


def table(rows: list[dict]) -> str:
    """A markdown table of measured rows."""
    cols = [
        "N",
        "R",
        "precision",
        "threads",
        "drive",
        "sigma",
        "kappa",
        "epsilon",
        "integrator",
        "bond_updates_per_s",
        "per_core",
        "numpy_baseline",
    ]
    defaults = {
        "N": 128,
        "R": 1,
        "precision": "float64",
        "drive": "ldm",
        "sigma": 0.2,
        "integrator": "euler",
        "kappa": (0.25, 0.75),
        "epsilon": 0.0,
    }
    head = "| " + " | ".join(c.replace("_", " ") for c in cols) + " |"
    lines = [head, "|" + "---|" * len(cols)]
    for r in rows:
        cells = []
        for c in cols:
            v = r.get(c, defaults.get(c, ""))
            if c == "kappa":
                cells.append(f"{v[0]:g}" if v[0] == v[1] else f"{v[0]:g}-{v[1]:g}")
            elif isinstance(v, float):
                cells.append(f"{v:g}" if c in ("sigma", "epsilon") else f"{v:.3g}")
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_json(path, rows, extra=None) -> None:
    """Write the rows and the machine description to ``path`` (atomically)."""
    from .files import atomic_write

    with atomic_write(path) as tmp, open(tmp, "w") as fh:
        json.dump({"machine": machine(), "rows": rows, **(extra or {})}, fh, indent=1)  # extra may set machine


def memory_ratio(R: int = 64, N: int = 128, integrator: str = "euler") -> dict:
    """Peak resident memory of building and stepping an ensemble, against its state arrays (fresh process).

    Measured (Linux) from the resident memory after everything is imported and compiled to the
    peak resident memory (VmHWM, reset just before) over building the ensemble and 20 steps, so it
    includes the disorder draw and the kernels' scratch.

    State arrays: displacements u (R, 2, N, N) and per-bond stiffness (R, N-1, 2, N), float64.
    """
    code = f"""
import numpy as np, membrane_nb.bench as b
def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1]) * 1024
warm = b.init_state(b.bench_scene(N=8, R=2, integrator={integrator!r}))
b.advance(warm, 2)  # import and compile everything first
del warm
base = status("VmRSS")
open("/proc/self/clear_refs", "w").write("5")  # reset the peak (VmHWM) to the current RSS
e = b.init_state(b.bench_scene(N={N}, R={R}, integrator={integrator!r}))
state = e.u.nbytes + (e.kappa.nbytes if isinstance(e.kappa, np.ndarray) else 0)
b.advance(e, 20)
print(state, base, status("VmHWM"))
"""
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    state, base, peak = (float(x) for x in p.stdout.split())
    return {
        "R": R,
        "N": N,
        "integrator": integrator,
        "state_bytes": state,
        "rss_before": base,
        "rss_peak": peak,
        "added": peak - base,
        "peak_over_state": (peak - base) / state,
    }

"""Throughput of the CUDA backend against N and R, beside the CPU engine on this host's cores.

    python benchmarks/gpu.py                 # N = 32 .. 1024 at R = 64, R = 1 .. 1024 at N = 128
    python benchmarks/gpu.py --quick         # N = 128, R = 1, 64, 256 only
    python benchmarks/gpu.py --json out.json

Every row is the reference workload of ``membrane_nb.bench.bench_scene`` (LDM, kappa in
[0.25, 0.75] per bond, sigma = 0.2, dt = 0.05, Euler) in float32 and float64, measured with
``bench.kernel_rate`` (compilation excluded, the median of three timed calls). The CPU engine runs
the same scene on all of the host's cores (``NUMBA_NUM_THREADS``) at N = 128, R = 64.

Next to each GPU rate the script prints the memory traffic it implies, per step: u read and
written once (2 N^2 values each) and the per-bond stiffness read once (both ends of a bond read
it, the second time from the caches), as a fraction of the device's peak bandwidth (memory
clock x bus width x 2, from the device's attributes). It is a lower bound of the traffic
(neighbours' displacements are assumed to come from the caches), so a low fraction says the
kernel is not bandwidth-bound; the seconds per step at R = 1 show the floor set by one kernel
launch per step.

Needs a CUDA device and ``membrane_nb[cuda]``; it refuses to run under the simulator, whose
timings say nothing about a GPU.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np
from numba import config

from membrane_nb import bench
from membrane_nb.lattice import Lattice

TARGETS = {"float32": 5e10, "float64": 1.5e10}  # bond-updates/s at N = 128, R >= 64 on an H100-class device
MAX_CELLS = 2**28  # largest R N^2 measured (about 4 GiB of float64 displacement buffers)


def peak_bandwidth() -> tuple[str, float]:
    """(device name, peak memory bandwidth [bytes/s]) from the device's attributes."""
    from numba import cuda

    dev = cuda.get_current_device()
    name = dev.name.decode() if isinstance(dev.name, bytes) else str(dev.name)
    clock_khz = dev.MEMORY_CLOCK_RATE
    bus_bits = dev.GLOBAL_MEMORY_BUS_WIDTH
    return name, 2.0 * clock_khz * 1e3 * bus_bits / 8


def bytes_per_bond_update(N: int, precision: str) -> float:
    """Least memory traffic of one Euler step per bond update [bytes]: u in and out, kappa per bond."""
    item = np.dtype(precision).itemsize
    bonds = Lattice(N, 1.0).n_bonds
    return (2 * 2 * N * N + bonds) * item / bonds


def measure(N: int, R: int, precision: str, backend: str, seconds: float) -> float:
    threads = config.NUMBA_NUM_THREADS
    return bench.kernel_rate(bench.bench_scene(N=N, R=R, precision=precision, backend=backend), threads, seconds)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 128 and R = 1, 64, 256 only")
    ap.add_argument("--seconds", type=float, default=1.0, help="timing budget per case [s]")
    ap.add_argument("--json", help="write the rows to this file")
    args = ap.parse_args(argv)
    if config.ENABLE_CUDASIM:
        print(
            "gpu.py: NUMBA_ENABLE_CUDASIM=1 runs the simulator, whose timings mean nothing; unset it", file=sys.stderr
        )
        return 2
    from membrane_nb.cuda.backend import _cuda
    from membrane_nb.params import SceneError

    try:
        _cuda()
    except SceneError as exc:
        print(f"gpu.py: {exc}", file=sys.stderr)
        return 2
    name, peak = peak_bandwidth()
    if args.quick:
        cases = [(128, R) for R in (1, 64, 256)]
    else:
        cases = [(N, 64) for N in (32, 64, 128, 256, 512, 1024)] + [(128, R) for R in (1, 4, 16, 256, 1024)]
    cases = [(N, R) for N, R in cases if R * N * N <= MAX_CELLS]
    print(f"device: {name}, peak memory bandwidth {peak / 1e9:.0f} GB/s; host: {bench.machine()['cpu']}")
    print(f"{'precision':9s} {'N':>5s} {'R':>5s} {'GPU bu/s':>10s} {'s/step':>9s} {'GB/s':>7s} {'of peak':>7s}")
    rows = []
    for precision in ("float32", "float64"):
        for N, R in cases:
            rate = measure(N, R, precision, "cuda", args.seconds)
            bonds = Lattice(N, 1.0).n_bonds * R
            traffic = rate * bytes_per_bond_update(N, precision)
            rows.append(
                {"precision": precision, "N": N, "R": R, "backend": "cuda", "bond_updates_per_second": rate}
                | {"seconds_per_step": bonds / rate, "bytes_per_second": traffic, "fraction_of_peak": traffic / peak}
            )
            print(
                f"{precision:9s} {N:5d} {R:5d} {rate:10.3g} {bonds / rate:9.2e} {traffic / 1e9:7.0f} "
                f"{traffic / peak:7.1%}"
            )
        cpu = measure(128, 64, precision, "cpu", args.seconds)
        rows.append({"precision": precision, "N": 128, "R": 64, "backend": "cpu", "bond_updates_per_second": cpu})
        at_ref = [
            r["bond_updates_per_second"]
            for r in rows
            if r["backend"] == "cuda" and r["precision"] == precision and r["N"] == 128 and r["R"] >= 64
        ]
        best = max(at_ref)
        print(
            f"{precision}: CPU engine {cpu:.3g} bu/s on {config.NUMBA_NUM_THREADS} threads (N = 128, R = 64); "
            f"GPU at N = 128, R >= 64: {best:.3g} = {best / cpu:.0f}x; target {TARGETS[precision]:.1e}"
            f" {'met' if best >= TARGETS[precision] else 'missed'}"
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                {"device": name, "peak_bytes_per_second": peak, "host": bench.machine(), "rows": rows}, fh, indent=1
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""What a check-point costs: seconds per save, file size, and the share of a run at the default interval.

For each lattice size (N = 128 and 512 by default, R = 64 realizations, float64 and float32)
it builds the state of a figure-like scene (random stiffness, noise, the order parameter every
10 t0 and two snapshots recorded so far), times ``checkpoint.save`` (best and median of
``--repeat`` saves into the output folder) and ``checkpoint.load``, measures the kernel's time
per step on the same state, and prints the share of wall time that saving at the default
interval (``checkpoint.DEFAULT_EVERY``) takes. Then it runs one N = 128 scene with and without
check-points every ``--every`` seconds, side by side, to show that the smaller pieces of work
a check-pointed run advances in cost nothing measurable.

    python benchmarks/checkpoint_cost.py [--sizes 128 512] [--repeat 3] [--every 2] [--dir DIR]

The folder (default: a temporary folder in the current directory) should be on the disk where
runs write their outputs: the save is mostly the write of the state.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from membrane_nb import checkpoint
from membrane_nb.dynamics import Clock, advance
from membrane_nb.engine import Ensemble
from membrane_nb.restart import execute
from membrane_nb.scene import load_scene


def scene(N: int, precision: str, t_end: float = 200.0):
    return load_scene(
        {
            "model": {"N": N, "kappa": [0.25, 0.75], "sigma": 0.01},
            "run": {"t_end": t_end, "dt": 0.05, "realizations": 64, "precision": precision},
            "observe": {"order_parameter": {"every": 10.0}, "snapshot": {"times": [50.0, 100.0]}},
        }
    )


def cost(N: int, precision: str, folder: Path, repeat: int) -> dict:
    sc = scene(N, precision)
    ens = Ensemble(sc)
    clock = Clock()
    advance(ens.state, 2, clock)  # compile or load the kernel
    steps = max(2, int(2e9 / (ens.lattice.n_bonds * 64)))  # about 2e9 bond updates
    t0 = time.perf_counter()
    advance(ens.state, steps, clock)
    per_step = (time.perf_counter() - t0) / steps
    # records as a run has them half way: order parameter up to t = 100, both snapshots
    ens.observer.observe(ens.state, ["snapshot"])
    ens.observer.observe(ens.state, ["snapshot"])
    for _ in range(10):
        ens.observer.observe(ens.state, ["order_parameter"])
    path = folder / f"N{N}-{precision}.npz"
    saves = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        checkpoint.save(path, ens.state, ens.observer)
        saves.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    Ensemble(sc).load_checkpoint(path)
    load = time.perf_counter() - t0
    size = path.stat().st_size
    path.unlink()
    return {
        "N": N,
        "precision": precision,
        "size_MB": size / 1e6,
        "state_MB": ens.u.nbytes / 1e6,
        "save_best_s": min(saves),
        "save_median_s": statistics.median(saves),
        "load_s": load,
        "step_s": per_step,
        "share": statistics.median(saves) / checkpoint.DEFAULT_EVERY,
    }


def overhead(folder: Path, every: float) -> tuple[float, float, int]:
    """Wall time of one N = 128 run without and with check-points every ``every`` s."""
    sc = scene(128, "float64", t_end=100.0)
    execute(scene(128, "float64", t_end=1.0))  # warm
    t0 = time.perf_counter()
    execute(sc)
    plain = time.perf_counter() - t0
    t0 = time.perf_counter()
    r = execute(sc, checkpoint=folder / "run.ckpt", checkpoint_every=every)
    with_ckpt = time.perf_counter() - t0
    (folder / "run.ckpt").unlink(missing_ok=True)
    return plain, with_ckpt, int(r.stats["checkpoint_saves"])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[128, 512])
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--every", type=float, default=2.0)
    p.add_argument("--dir", type=Path, default=None)
    args = p.parse_args()
    with tempfile.TemporaryDirectory(dir=args.dir or Path.cwd()) as tmp:
        folder = Path(tmp)
        print(
            f"# check-point cost, R = 64, into {args.dir or Path.cwd()}; "
            f"default interval {checkpoint.DEFAULT_EVERY:g} s"
        )
        print("| N | precision | file MB (state MB) | save s (best, median) | load s | step s | share of run |")
        print("|---|---|---|---|---|---|---|")
        for N in args.sizes:
            for precision in ("float64", "float32"):
                c = cost(N, precision, folder, args.repeat)
                print(
                    f"| {N} | {precision} | {c['size_MB']:.0f} ({c['state_MB']:.0f}) | "
                    f"{c['save_best_s']:.3f}, {c['save_median_s']:.3f} | {c['load_s']:.3f} | "
                    f"{c['step_s']:.4f} | {100 * c['share']:.2f} % |"
                )
        plain, with_ckpt, saves = overhead(folder, args.every)
        print(
            f"# N = 128, R = 64, t_end = 100: {plain:.2f} s without check-points, {with_ckpt:.2f} s with "
            f"{saves} (every {args.every:g} s): ratio {with_ckpt / plain:.3f}"
        )


if __name__ == "__main__":
    main()

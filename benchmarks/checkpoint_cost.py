"""What a check-point costs: seconds per save, file size, and the share of a run at the default interval.

For each lattice size (N = 128 and 512 by default, R = 64 realizations, float64 and float32)
it builds the state of a figure-like scene (random stiffness, noise, the order parameter every
10 t0 and two snapshots recorded so far), times ``checkpoint.save`` (best and median of
``--repeat`` saves into the output folder) and a resumption (building the ensemble, which
draws the disorder again, and ``checkpoint.load``), measures the kernel's time
per step on the same state, and prints the share of wall time that one save every 300 s
(``checkpoint.DEFAULT_EVERY``) would take and the default interval that follows from it (300 s,
or 100 times the save). Records are the order parameter only, or with two snapshots (every
cell's position and velocity). Then it runs one N = 128 scene plainly, in the pieces a
check-pointed run advances in but without saves, and with saves every ``--every`` seconds,
side by side.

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


def cost(N: int, precision: str, folder: Path, repeat: int, snapshots: bool) -> dict:
    sc = scene(N, precision)
    ens = Ensemble(sc)
    clock = Clock()
    advance(ens.state, 2, clock)  # compile or load the kernel
    steps = max(2, int(2e9 / (ens.lattice.n_bonds * 64)))  # about 2e9 bond updates
    t0 = time.perf_counter()
    advance(ens.state, steps, clock)
    per_step = (time.perf_counter() - t0) / steps
    # records as a run has them half way: the order parameter up to t = 100 and, with
    # ``snapshots``, two snapshots (positions and velocities of every cell, float64)
    if snapshots:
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
        "interval": max(checkpoint.DEFAULT_EVERY, statistics.median(saves) / checkpoint.MAX_SHARE),
    }


def overhead(folder: Path, every: float) -> dict[str, float]:
    """Wall time of one N = 128 run: plain, in check-point-sized pieces without saves, with saves."""
    sc = scene(128, "float64", t_end=100.0)
    advance(Ensemble(sc).state, 2)  # compile or load the kernel
    out = {"plain": [], "pieces": [], "saves": []}
    ckpt = folder / "run.ckpt"
    for _ in range(2):  # alternate, so that a drifting clock affects all three alike
        for kind in out:
            t0 = time.perf_counter()
            if kind == "plain":
                execute(sc)
            else:
                r = execute(sc, checkpoint=ckpt, checkpoint_every=1e9 if kind == "pieces" else every)
                n = int(r.stats["checkpoint_saves"])
            out[kind].append(time.perf_counter() - t0)
            ckpt.unlink(missing_ok=True)
    res = {k: min(v) for k, v in out.items()}
    res["n_saves"] = n
    return res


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
        print(
            "| N | precision | records | file MB (state MB) | save s (best, median) | resume s | s per step "
            "| save / 300 s | default interval s |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        for N in args.sizes:
            for precision in ("float64", "float32"):
                for snapshots in (False, True):
                    c = cost(N, precision, folder, args.repeat, snapshots)
                    print(
                        f"| {N} | {precision} | {'order parameter + 2 snapshots' if snapshots else 'order parameter'} "
                        f"| {c['size_MB']:.0f} ({c['state_MB']:.0f}) | "
                        f"{c['save_best_s']:.3f}, {c['save_median_s']:.3f} | {c['load_s']:.3f} | "
                        f"{c['step_s']:.4f} | {100 * c['share']:.2f} % | {c['interval']:.0f} |"
                    )
        o = overhead(folder, args.every)
        print(
            f"# N = 128, R = 64, t_end = 100 (best of 2): {o['plain']:.2f} s plain, {o['pieces']:.2f} s in "
            f"check-point-sized pieces without saves (ratio {o['pieces'] / o['plain']:.3f}), {o['saves']:.2f} s "
            f"with {o['n_saves']} saves every {args.every:g} s (ratio {o['saves'] / o['plain']:.3f})"
        )


if __name__ == "__main__":
    main()

"""Command line: ``membrane-nb run | scenes``. argparse only; the work is done elsewhere."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, like every other input error
        self.exit(2, f"{self.prog}: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="membrane-nb", description="Heterogeneous elastic membrane model of collective cell migration.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="run a scene and write one netCDF file")
    r.add_argument("scene", nargs="?", default="demo", help="built-in scene name or YAML path (default: demo)")
    r.add_argument("-o", "--output", help="netCDF file to write (default: SCENE.nc)")
    r.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scene key, e.g. --set run.dt=0.05 (repeatable)",
    )
    r.add_argument("--force", action="store_true", help="overwrite an existing output file")
    r.add_argument("--progress", action="store_true", help="show a progress bar")
    sub.add_parser("scenes", help="list the built-in scenes")
    f = sub.add_parser("figures", help="draw the paper's panels that a run dataset supports (PNG)")
    f.add_argument("result", help="netCDF file written by membrane-nb run")
    f.add_argument("-o", "--output", default="figures", help="folder for the PNG files (default: figures)")
    b = sub.add_parser("bench", help="measure kernel throughput (under a minute) and print the table")
    b.add_argument("--json", help="also write the results to this JSON file")
    w = sub.add_parser("sweep", help="run a parameter sweep into one labelled dataset (resumable)")
    w.add_argument("sweep", help="sweep YAML file")
    w.add_argument("-o", "--output", help="folder for the point files and sweep.nc (default: the sweep's name)")
    ex = w.add_mutually_exclusive_group()
    ex.add_argument("--workers", type=int, help="run on a local dask cluster of this many worker processes")
    ex.add_argument("--scheduler", help="address of an existing dask scheduler")
    w.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _run(args) -> int:
    from .api import run
    from .io import check_writable, write_netcdf
    from .scene import load_scene, parse_assignment
    from .stats import summary_lines

    overrides = dict(parse_assignment(s) for s in args.sets)
    scene = load_scene(args.scene, overrides)
    out = Path(args.output) if args.output else Path(f"{scene.name}.nc")
    check_writable(out, force=args.force)
    ds = run(args.scene, overrides, progress=args.progress)
    write_netcdf(ds, out, force=args.force)
    for line in summary_lines(ds):
        print(line)
    print(f"wrote {out}")
    return 0


def _sweep(args) -> int:
    from .sweep import load_sweep, run_sweep

    cfg = load_sweep(args.sweep)
    out = Path(args.output) if args.output else Path(cfg.name)
    t0 = time.perf_counter()
    path = run_sweep(cfg, out, workers=args.workers, scheduler=args.scheduler, progress=not args.no_progress)
    n = 1
    for s in cfg.shape:
        n *= s
    print(f"sweep {cfg.name}: {n} points ({' x '.join(str(s) for s in cfg.shape)}) in {time.perf_counter() - t0:.1f} s")
    print(f"wrote {path}")
    return 0


def _bench(args) -> int:
    from .bench import machine, quick_suite, table, write_json

    rows = quick_suite()
    m = machine()
    print(f"# {m['cpu']}, {m['threads']} threads; numba {m['numba']} ({m['parallelism']}); numpy {m['numpy']}")
    print("# N = 128, random kappa in [0.25, 0.75], dt = 0.05, one realization per thread; bond-updates/s")
    print(table(rows))
    if args.json:
        write_json(args.json, rows)
        print(f"wrote {args.json}")
    return 0


def _figures(args) -> int:
    from .figures import draw

    if not Path(args.result).is_file():
        raise FileNotFoundError(f"{args.result}: no such file")
    for p in draw(args.result, args.output):
        print(f"wrote {p}")
    return 0


def _scenes() -> int:
    from .scene import builtin_names, describe

    names = builtin_names()
    width = max(len(n) for n in names)
    for n in names:
        print(f"{n:<{width}}  {describe(n)}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``membrane-nb`` and ``python -m membrane_nb``; returns the exit status."""
    from .engine import DivergenceError
    from .params import SceneError

    args = _parser().parse_args(argv)
    try:
        if args.command == "run":
            return _run(args)
        if args.command == "sweep":
            return _sweep(args)
        if args.command == "bench":
            return _bench(args)
        if args.command == "figures":
            return _figures(args)
        return _scenes()
    except SceneError as exc:
        where = getattr(args, "scene", None)
        if args.command == "sweep":
            where = None  # sweep errors name their file themselves
        print(f"membrane-nb: error: {where}: {exc}" if where else f"membrane-nb: error: {exc}", file=sys.stderr)
        return 2
    except (FileExistsError, FileNotFoundError, PermissionError, IsADirectoryError) as exc:
        print(f"membrane-nb: error: {exc}", file=sys.stderr)
        return 2
    except DivergenceError as exc:
        print(f"membrane-nb: error: {exc}; nothing was written", file=sys.stderr)
        return 3
    except OSError as exc:  # e.g. a full disk while writing: the atomic write left no partial file
        print(f"membrane-nb: error: cannot write output: {exc.strerror or exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("membrane-nb: interrupted; nothing was written", file=sys.stderr)
        return 130

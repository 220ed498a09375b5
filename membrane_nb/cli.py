"""Command line: ``membrane-nb run | sweep | figures | movie | convert | scenes | bench``; argparse only.

Exit statuses (docs/scenes.md): 0 done; 1 an output could not be written
(nothing partial is left); 2 bad input or an output that is refused before
anything runs; 3 a realization diverged; 128 + the signal number when
interrupted by Ctrl-C (130), SIGHUP (129) or SIGTERM (143). Every error is one
line on standard error, never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
import time
from pathlib import Path

EXIT_WRITE, EXIT_INPUT, EXIT_DIVERGED = 1, 2, 3


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, handled like Ctrl-C: the run stops and partial files are removed."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _handler(signum, frame):
    from .files import interrupt_or_defer

    # during a file write the interruption waits for the write to end (files.atomic_write)
    interrupt_or_defer(KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum))


@contextlib.contextmanager
def _signals_as_interrupts(restore: bool):
    """Turn SIGINT, SIGTERM and SIGHUP into interruptions while the block runs (main thread only).

    ``restore`` puts the previous handlers back afterwards (for ``main`` called from Python);
    the command line instead ignores these signals once the command has finished, so that the
    interpreter's shutdown is not cut short by a kill that comes after the work is done.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    from .files import SIGNALS

    old = {s: signal.signal(s, _handler) for s in SIGNALS}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h if restore else signal.SIG_IGN)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, like every other input error
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="membrane-nb", description="Heterogeneous elastic membrane model of collective cell migration.")
    from . import __version__

    p.add_argument("--version", action="version", version=f"membrane-nb {__version__}")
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
    _add_progress(r)
    _add_checkpoint_every(
        r,
        "write OUTPUT.checkpoint every SECONDS of wall time (without a value: 300, longer if a save "
        "takes over 1%% of that) and on SIGTERM, SIGHUP or Ctrl-C; the same command resumes from it",
    )
    r.add_argument("--fresh", action="store_true", help="discard OUTPUT.checkpoint and start from t = 0")
    r.add_argument(
        "--continue-from",
        metavar="RUN.nc",
        help="continue a run recorded with observe.final_state: true to this scene's later run.t_end",
    )
    sub.add_parser("scenes", help="list the built-in scenes")
    f = sub.add_parser(
        "figures", help="draw what a run (the paper's panels) or a sweep (statistics against its grid) holds (PNG)"
    )
    f.add_argument("result", help="a run's netCDF file, or a sweep's sweep.nc or sweep.zarr")
    f.add_argument("-o", "--output", default="figures", help="folder for the PNG files (default: figures)")
    f.add_argument(
        "--select",
        action="append",
        default=[],
        metavar="DIM=VALUE",
        help="sweeps: fix a dimension at one value, e.g. --select xi=5, --select kappa=1 (its index), "
        "--select t_traction=50 (default: every grid value, the last observation time; repeatable)",
    )
    f.add_argument(
        "--rows",
        type=_rows,
        action="append",
        metavar="N[,N...]",
        help="sweeps: the rows of the row-velocity figure (default: 0, N/8 and N/4; repeatable)",
    )
    m = sub.add_parser("movie", help="a movie of the sheet over a run's snapshot times (GIF or MP4)")
    m.add_argument("result", help="a run's netCDF file with observe.snapshot at two or more times")
    m.add_argument("-o", "--output", required=True, help="NAME.gif (Pillow) or NAME.mp4 (ffmpeg)")
    m.add_argument(
        "--color",
        default="speed",
        help="cell colour: speed, phi (-V_X/|V|), vx, vy, traction_x, traction_y (default: speed)",
    )
    m.add_argument("--realization", type=int, default=0, help="which realization (default: 0)")
    m.add_argument(
        "--max-frames", type=int, default=200, help="at most this many frames (2-2000), evenly spaced (default: 200)"
    )
    m.add_argument("--width", type=int, default=720, help="frame width in pixels, 320-1920 (default: 720)")
    m.add_argument("--fps", type=float, default=10.0, help="frames per second (default: 10)")
    m.add_argument("--no-arrows", action="store_true", help="no velocity arrows")
    _add_progress(m, "frames")
    m.add_argument("--force", action="store_true", help="overwrite an existing output file")
    c = sub.add_parser(
        "convert", help="a run file, a sweep.nc, a sweep's tree or a sweep.zarr in physical or model units (netCDF)"
    )
    c.add_argument("input", help="a run's netCDF file, a sweep's sweep.nc or sweep.zarr")
    c.add_argument("-o", "--output", required=True, help="netCDF file to write")
    c.add_argument(
        "--units",
        required=True,
        choices=("physical", "model"),
        help="physical: um, h, um/h, Pa, N/m, N s/m, N^2 s (a0 = 20 um, t0 = 36 s, f0 = 2e-6 N); "
        "model: back from a physical copy",
    )
    c.add_argument("--force", action="store_true", help="overwrite an existing output file")
    b = sub.add_parser("bench", help="kernel throughput, and each path against LDM Euler (about a minute)")
    b.add_argument("--json", help="also write the results to this JSON file")
    w = sub.add_parser("sweep", help="run a parameter sweep into one labelled dataset (resumable)")
    w.add_argument("sweep", help="sweep YAML file")
    w.add_argument("-o", "--output", help="folder for the point files and sweep.nc (default: the sweep's name)")
    ex = w.add_mutually_exclusive_group()
    ex.add_argument("--workers", type=int, help="run on a local dask cluster of this many worker processes")
    ex.add_argument("--scheduler", help="address of an existing dask scheduler")
    w.add_argument("--force", action="store_true", help="replace a sweep.nc of a different sweep in the folder")
    w.add_argument(
        "--format",
        choices=("netcdf", "zarr"),
        default="netcdf",
        help="netcdf (default): point files combined into DIR/sweep.nc; zarr: every point written into "
        "DIR/sweep.zarr by the process that ran it (pip install 'membrane_nb[zarr]')",
    )
    w.add_argument(
        "--zarr-format",
        type=int,
        choices=(2, 3),
        help="with --format zarr: the store's Zarr format, 2 (read by zarr-python 2 and 3, xarray, GDAL, "
        "netCDF-C) or 3 (zarr-python 3, xarray); default: an existing store's, else 2",
    )
    _add_progress(w, "points")
    _add_checkpoint_every(
        w,
        "check-point every running point into the folder every SECONDS (without a value: as for run); "
        "a rerun continues from them",
    )
    return p


def _add_progress(p: argparse.ArgumentParser, over: str = "steps") -> None:
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help=f"a progress bar over {over} on standard error, or none (default: a bar when standard error "
        "is a terminal)",
    )


def _add_checkpoint_every(p: argparse.ArgumentParser, help: str) -> None:
    """``--checkpoint-every [SECONDS]`` of ``run`` and ``sweep``: seconds > 0, or ``auto`` without a value."""
    p.add_argument("--checkpoint-every", type=_seconds, nargs="?", const="auto", metavar="SECONDS", help=help)


def _progress(args) -> bool:
    """``--progress`` / ``--no-progress``, or, given neither, whether standard error is a terminal."""
    if args.progress is not None:
        return args.progress
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def _rows(text: str) -> list[int]:
    """``--rows 0,5,10``: whole numbers >= 0."""
    try:
        rows = [int(x) for x in text.split(",")]
    except ValueError:
        rows = [-1]
    if not rows or min(rows) < 0:
        raise argparse.ArgumentTypeError(f"must be row numbers >= 0 separated by commas, got {text!r}")
    return rows


def _seconds(text: str) -> float | str:
    """``--checkpoint-every``: a number of seconds > 0, or ``auto``."""
    if text == "auto":
        return text
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a number of seconds > 0 or auto, got {text!r}")
    return value


def _run(args) -> int:
    from .files import check_output_file, claim_output, completed_since, completed_writes, note_on

    scene, out, inputs = _run_inputs(args)
    check_output_file(out, force=True, inputs=inputs, what="-o")  # the path and its folder, before the claim
    mark = completed_writes()
    try:
        with claim_output(out):  # from here to the rename, no other process writes this output
            return _run_claimed(args, scene, out, inputs)
    except BaseException as exc:  # an interruption after the output is whole, also while the claim is released
        if not getattr(exc, "kept_note", None) and not getattr(exc, "written", None) and completed_since(mark, out):
            note_on(exc, "written", str(out))
        raise


def _run_inputs(args):
    from .scene import load_scene, parse_assignment, resolve_source

    overrides = dict(parse_assignment(s) for s in args.sets)
    source = resolve_source(args.scene)
    scene = load_scene(args.scene, overrides)
    out = args.output if args.output is not None else f"{scene.name}.nc"
    return scene, out, [p for p in (source, args.continue_from) if p]


def _run_claimed(args, scene, out: str, inputs: list) -> int:
    from .checkpoint import CheckpointError
    from .files import check_output_file
    from .io import to_dataset, write_netcdf
    from .params import SceneError
    from .progress import bar
    from .restart import Plan, checkpoint_path, discard, execute
    from .scene import require_observables
    from .stats import summary_lines

    ckpt = checkpoint_path(out)
    if ckpt.exists() and Path(out).is_file() and not args.force and _holds_scene(out, scene):
        discard(ckpt)  # left by a run of this scene killed after its output was complete
    check_output_file(out, force=args.force, inputs=inputs, what="-o")
    if args.continue_from is not None and Path(args.continue_from).is_dir():
        raise SceneError(f"--continue-from {args.continue_from}: is a folder; give a run's netCDF file")
    if args.continue_from is not None and not Path(args.continue_from).is_file():
        if Path(args.continue_from).exists():
            raise SceneError(f"--continue-from {args.continue_from}: is not a regular file; give a run's netCDF file")
        raise FileNotFoundError(f"--continue-from {args.continue_from}: no such file")
    require_observables(scene)
    if args.fresh:
        discard(ckpt)

    def write(result):  # with check-points, inside the run's signal handling (restart.execute)
        ds = to_dataset(result)
        path = write_netcdf(ds, out, force=args.force)
        discard(ckpt)
        return ds, path

    with bar(scene.name, enabled=_progress(args)) as report:
        try:
            plan = Plan(
                checkpoint=ckpt,
                checkpoint_every=args.checkpoint_every,
                continue_from=args.continue_from,
                progress=report,
                say=print,
                finish=write,
                finished_note=f"{out} had been written completely before",
            )
            ds, path = execute(scene, plan)
        except CheckpointError as exc:
            raise SceneError(f"{exc}; pass --fresh to discard it and start from t = 0") from None
    for line in summary_lines(ds):
        print(line)
    print(f"wrote {path}")
    return 0


def _holds_scene(path, scene) -> bool:
    """True when the run file ``path`` was written by a run of ``scene``."""
    import xarray as xr

    try:
        with xr.open_dataset(path, engine="netcdf4") as ds:
            return ds.attrs.get("scene_yaml") == scene.text
    except (OSError, ValueError, RuntimeError):
        return False


def _sweep(args) -> int:
    from .files import check_output_file, check_output_folder
    from .sweep import load_sweep, run_sweep
    from .sweep.driver import SWEEP_FILE

    cfg = load_sweep(args.sweep)
    out = args.output if args.output is not None else cfg.name
    inputs = [args.sweep, *cfg.inputs]
    check_output_folder(out, inputs=inputs, what="-o")
    if Path(out).is_dir():  # its sweep.nc is replaced at the end: never when it is an input
        check_output_file(Path(out) / SWEEP_FILE, force=True, inputs=inputs, what="-o", example=SWEEP_FILE)
    t0 = time.perf_counter()
    path = run_sweep(
        cfg,
        out,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=_progress(args),
        force=args.force,
        checkpoint_every=args.checkpoint_every,
        fmt=args.format,
        zarr_format=args.zarr_format,
    )
    n = 1
    for s in cfg.shape:
        n *= s
    print(f"sweep {cfg.name}: {n} points ({' x '.join(str(s) for s in cfg.shape)}) in {time.perf_counter() - t0:.1f} s")
    print(f"wrote {path}")
    return 0


def _bench(args) -> int:
    from .files import check_output_file, claim_output

    if args.json is not None:
        check_output_file(args.json, force=True, what="--json")
        with claim_output(args.json, what="--json"):
            return _bench_claimed(args)
    return _bench_claimed(args)


def _bench_claimed(args) -> int:
    from .bench import machine, paths_suite, paths_table, quick_suite, table, write_json

    m = machine()
    print(f"# {m['cpu']}, {m['threads']} threads; numba {m['numba']} ({m['parallelism']}); numpy {m['numpy']}")
    print("# N = 128, random kappa in [0.25, 0.75], dt = 0.05, one realization per thread; bond-updates/s")
    rows = quick_suite()
    print(table(rows), flush=True)
    print("\n# every path as a ratio to LDM Euler of the same precision, measured in this run")
    paths = paths_suite()
    print(paths_table(paths))
    if args.json:
        write_json(args.json, rows, {"paths": paths})
        print(f"wrote {args.json}")
    return 0


def _convert(args) -> int:
    from .convert import check_output, convert_file
    from .files import claim_output

    check_output(args.output, args.input, force=True)  # the path and its folder, before the claim
    with claim_output(args.output):  # from here to the rename, no other process writes this output
        path, kind = convert_file(args.input, args.output, args.units, force=args.force)
    print(f"wrote {path} ({kind}, {args.units} units)")
    return 0


def _figures(args) -> int:
    from .figures import draw

    notes: list[str] = []
    rows = None if args.rows is None else [r for group in args.rows for r in group]
    for p in draw(args.result, args.output, select=args.select, rows=rows, notes=notes):
        print(f"wrote {p}")
    for note in notes:
        print(f"not drawn: {note}")
    return 0


def _movie(args) -> int:
    from .figures.movie import movie

    path, frames = movie(
        args.result,
        args.output,
        quantity=args.color,
        realization=args.realization,
        max_frames=args.max_frames,
        width=args.width,
        fps=args.fps,
        arrows=not args.no_arrows,
        progress=_progress(args),
        force=args.force,
    )
    print(f"wrote {path} ({frames} frames)")
    return 0


def _scenes() -> int:
    from .scene import builtin_names, describe

    names = builtin_names()
    width = max(len(n) for n in names)
    for n in names:
        print(f"{n:<{width}}  {describe(n)}")
    return 0


def _one_line(text: str) -> str:
    """``text`` with every non-printable character (a newline, U+0085, U+2028 in a key name) escaped."""
    return "".join(c if c.isprintable() else ascii(c)[1:-1] for c in text)


def _error(message: str) -> None:
    print(f"membrane-nb: error: {_one_line(message)}", file=sys.stderr)


def _kept(exc: BaseException) -> str:
    """What an interrupted or failed command kept: a sweep's points, or an output already in place."""
    sweep_note, kept_note = getattr(exc, "sweep_note", None), getattr(exc, "kept_note", None)
    if kept_note and kept_note.startswith("check-point") and not sweep_note:
        kept_note += "; run the same command again to resume"
    notes = [n for n in (sweep_note, kept_note) if n]
    if notes:
        return "; " + "; ".join(notes)
    written = getattr(exc, "written", None)
    return f"; {written} had been written completely before" if written else "; nothing was written"


class _PipeSafe:
    """Standard output that a closed pipe (``membrane-nb run ... | head``) does not turn into an error.

    Once the reader has gone, what is printed goes nowhere (the descriptor is pointed at the null
    device, so that the interpreter's own flush at exit does not fail either); the command goes
    on, and its exit status says how the work ended.
    """

    def __init__(self, stream) -> None:
        self._stream = stream

    def _gone(self) -> None:
        with contextlib.suppress(OSError, ValueError):
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, self._stream.fileno())
            os.close(null)

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            self._gone()
            return len(text)

    def flush(self) -> None:
        try:
            self._stream.flush()
        except BrokenPipeError:
            self._gone()

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``membrane-nb`` and ``python -m membrane_nb``; returns the exit status."""
    if argv is None and not isinstance(sys.stdout, _PipeSafe) and sys.stdout is not None:
        sys.stdout = _PipeSafe(sys.stdout)
    args = _parser().parse_args(argv)
    commands = {
        "run": _run,
        "sweep": _sweep,
        "bench": _bench,
        "figures": _figures,
        "movie": _movie,
        "convert": _convert,
    }
    try:
        with _signals_as_interrupts(restore=argv is not None):
            from .engine import DivergenceError
            from .files import OutputPathError, WriteError
            from .params import SceneError

            try:
                if args.command in commands:
                    return commands[args.command](args)
                return _scenes()
            except SceneError as exc:
                _error(f"{exc.where}: {exc}" if exc.where else str(exc))
                return EXIT_INPUT
            except OutputPathError as exc:
                _error(str(exc))
                return EXIT_INPUT
            except DivergenceError as exc:
                _error(f"{exc}{_kept(exc)}")
                return EXIT_DIVERGED
            except WriteError as exc:
                _error(f"cannot write output {exc.filename}: {exc.strerror}")
                return EXIT_WRITE
            except (FileExistsError, FileNotFoundError, PermissionError, IsADirectoryError, NotADirectoryError) as exc:
                _error(str(exc) if not exc.strerror else f"{exc.filename or ''}: {exc.strerror}".lstrip(": "))
                return EXIT_INPUT
            except OSError as exc:  # e.g. a full disk while writing: the atomic write left no partial file
                _error(f"cannot write output: {exc.strerror or exc}")
                return EXIT_WRITE
            except MemoryError:
                _error("out of memory; reduce model.N, run.realizations or the observation times")
                return EXIT_INPUT
    except KeyboardInterrupt as exc:
        signum = exc.signum if isinstance(exc, Terminated) else signal.SIGINT
        what = "interrupted" if signum == signal.SIGINT else f"terminated by {signal.Signals(signum).name}"
        print(f"membrane-nb: {what}{_kept(exc)}", file=sys.stderr)
        status = 128 + int(signum)
        if argv is None:
            # the command line: exit with the status now. CPython kills itself with the signal at exit
            # when the interruption passed through some C-level evaluation, even once caught here (seen
            # on a cold start: killed by SIGINT, status -2, after this message); files are clean by now
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(status)
        return status

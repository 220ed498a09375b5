"""Pictures of what a dataset holds: ``membrane-nb figures`` (PNG) and ``membrane-nb movie`` (GIF, MP4).

matplotlib is an optional dependency (``pip install membrane_nb[plot]``).

- :mod:`.runs`: the paper's panels of one run (``RUN.nc``);
- :mod:`.sweeps`: statistics against the grid of a sweep (``sweep.nc``, ``sweep.zarr``, and the
  finite-size figure of a sweep over ``N``);
- :mod:`.movie`: the sheet over a run's snapshot times;
- :mod:`.common`: labels from units and long names, ``--select``, writing PNGs.

The values drawn come from :mod:`membrane_nb.stats`, the functions a notebook uses.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import xarray as xr

from ..files import check_output_folder, claim_output
from ..params import SceneError
from .common import parse_selection, plt_, save_all


def open_input(path: Path) -> tuple[str, xr.Dataset | xr.DataTree]:
    """Open what ``membrane-nb figures`` is given: ``("run" | "sweep" | "tree", dataset)``.

    A dataset in physical units (written from :func:`~membrane_nb.units.to_physical`) is
    converted back to model units (:func:`~membrane_nb.units.to_model`), so that figures and
    movies read every file the same way. Anything else is a one-line :class:`SceneError` that
    says what would do.
    """
    from ..io import load_file
    from ..sweep import open_sweep
    from ..sweep.zarrstore import is_zarr
    from ..units import to_model

    if path.is_dir() and not is_zarr(path):
        inside = [n for n in ("sweep.nc", "sweep.zarr") if (path / n).exists()]
        hint = f"; give {path / inside[0]}" if inside else "; give a run's netCDF file or a sweep's sweep.nc"
        raise SceneError(f"{path}: is a folder{hint}")
    if not path.exists():
        raise SceneError(f"{path}: no such file")
    try:
        ds = open_sweep(path) if is_zarr(path) else load_file(path)
    except (OSError, ValueError, RuntimeError, KeyError) as exc:
        what = "Zarr" if is_zarr(path) else "netCDF"
        raise SceneError(f"{path}: cannot be read as {what} ({str(exc).splitlines()[0][:80]})") from None
    ds = to_model(ds)  # a copy written from units.to_physical is drawn in model units, as any other
    attrs = ds.attrs
    if isinstance(ds, xr.DataTree):  # open_sweep's answer for a sweep over N
        return "tree", ds
    if "sweep_groups" in attrs:  # the same tree in netCDF, opened as a run: open_sweep opens the groups
        ds.close()
        return "tree", to_model(open_sweep(path))
    if "sweep_name" in attrs:
        return "sweep", ds
    if "scene_yaml" not in attrs:
        raise SceneError(
            f"{path}: was not written by membrane-nb run or sweep (no scene_yaml attribute); nothing to draw"
        )
    if "point_key" in ds.variables and ds["point_key"].ndim:  # a sweep's point file: its grid dims have length 1
        ds = ds.squeeze(list(ds["point_key"].dims), drop=False)
    return "run", ds


def draw(
    path: str | Path,
    out_dir: str | Path,
    select: list[str] | None = None,
    rows: list[int] | None = None,
    notes: list[str] | None = None,
) -> list[Path]:
    """Draw every figure the dataset at ``path`` supports into ``out_dir``; returns the PNG paths.

    Parameters
    ----------
    path : str or Path
        A run's netCDF file (the paper's panels), a sweep's ``sweep.nc`` or ``sweep.zarr``
        (statistics against the grid), or the tree ``sweep.nc`` of a sweep over ``N`` (the
        finite-size figure, and the root's statistics against N).
    out_dir : str or Path
        Folder for the PNG files, created when there is something to write.
    select : list of str, optional
        ``DIM=VALUE`` items that fix sweep dimensions (``xi=5``, ``kappa=1``, ``t_traction=50``).
    rows : list of int, optional
        The rows of the row-velocity figure of a sweep (default: 0, N/8 and N/4).
    notes : list, optional
        Gets a line for each figure that the data cannot give (a Phi(t) fit with one time).

    Raises
    ------
    SceneError
        ``path`` is not a dataset of this package, holds nothing to draw (the message says which
        observable each figure needs), or ``select`` / ``rows`` name what is not there. Nothing
        is created then, not even ``out_dir``.
    FileExistsError
        ``out_dir`` is ``path`` itself or an existing file.
    OutputBusyError
        Another process is drawing into ``out_dir`` (:func:`~membrane_nb.files.claim_output`).
    """
    check_output_folder(out_dir, inputs=[path], what="-o")  # before Path(): Path("") would be "."
    out_dir = Path(out_dir)
    created = _make_folders(out_dir)
    try:
        # one process at a time draws into a folder: the lock is inside it (the same file however the
        # folder is spelled, and no file beside it, whose parent may not be writable)
        with claim_output(out_dir, lock=out_dir.resolve() / FOLDER_LOCK):
            _remove_partials(out_dir)  # of PNGs whose write was killed: none is being written now
            try:
                return _draw(Path(path), out_dir, select, rows, notes)
            finally:
                _remove_partials(out_dir)
    finally:
        for folder in reversed(created):  # what this call created and left empty goes again
            with contextlib.suppress(OSError):
                folder.rmdir()


FOLDER_LOCK = ".membrane-nb-figures.lock"


def _remove_partials(out_dir: Path) -> None:
    for tmp in out_dir.glob(".*.png.????????.part"):
        with contextlib.suppress(OSError):
            tmp.unlink()


def _make_folders(out_dir: Path) -> list[Path]:
    """Create ``out_dir`` and its missing parents; the folders created, outermost first."""
    missing = []
    folder = out_dir.absolute()
    while not folder.exists():
        missing.append(folder)
        folder = folder.parent
    out_dir.mkdir(parents=True, exist_ok=True)
    return list(reversed(missing))


def _draw(path: Path, out_dir: Path, select, rows, notes) -> list[Path]:
    selection = parse_selection(select)
    kind, data = open_input(path)
    if kind == "run" and (selection or rows):
        raise SceneError(f"{path}: --select and --rows apply to sweeps; this is one run")
    try:
        if kind == "run":
            from .runs import figures as run_figures

            figs, stem = _described(run_figures, data, path), path.stem
        elif kind == "sweep":
            from .sweeps import figures as sweep_figures

            figs, stem = _described(sweep_figures, data, path, selection, rows, notes), data.attrs["sweep_name"]
        else:
            from .sweeps import NEEDS, figures, finite_size, needs_message

            root = data.to_dataset()
            plt = plt_()
            figs = _described(finite_size, root, path, plt, selection)
            try:
                if any(var in root for var, _ in NEEDS.values()):
                    figs.update(_described(figures, root, path, selection, rows, notes))
            except BaseException:
                for fig in figs.values():
                    plt.close(fig)
                raise
            if not figs:
                raise SceneError(
                    f"{path}: the root of this tree over N holds nothing to draw: the finite-size figure needs "
                    f"order_parameter (observe.order_parameter); {needs_message()}"
                )
            stem = root.attrs["sweep_name"]
    finally:
        data.close()
    if kind != "run":  # each name carries the --select and --rows choices that apply to its figure
        from .sweeps import file_name

        figs = {file_name(name, selection, rows): fig for name, fig in figs.items()}
    return save_all(figs, out_dir, stem, plt_())


def _described(fn, data, path: Path, *args):
    """``fn(data, *args)``, with the input's name in front of a :class:`SceneError`."""
    try:
        return fn(data, *args)
    except SceneError as exc:
        raise SceneError(f"{path}: {exc}") from None

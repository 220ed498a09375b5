"""``membrane-nb convert``: a file of the package in the other units (docs/model.md, "Converting a file").

``convert_file(IN, OUT, "physical")`` writes a copy of a run file, a sweep's ``sweep.nc``, a
sweep's tree (a sweep over N: groups ``N8``, ``N12``, ..., every group converted, the tree kept)
or a ``sweep.zarr`` in physical units (:func:`membrane_nb.units.to_physical`);
``"model"`` converts such a copy back (:func:`membrane_nb.units.to_model`). The output is always
one netCDF file, written atomically (a Zarr store's copy is a netCDF ``sweep.nc``-like file: a
copy in another Zarr store would double the storage of what is usually the largest output, and
every reader of the package opens the netCDF file). A file that is already in the asked units,
or that the package did not write, is refused in one line: a copy would be the input again.
"""

from __future__ import annotations

from datetime import datetime, timezone
from pathlib import Path

import xarray as xr

from .files import OutputPathError, atomic_write, check_output_file
from .io import load_file, to_netcdf, write_netcdf
from .params import SceneError
from .units import MODEL, PHYSICAL, to_model, to_physical, units_system

UNITS = (PHYSICAL, MODEL)


def read_result(path: str | Path) -> tuple[str, xr.Dataset | xr.DataTree]:
    """Read what ``convert`` is given into memory: ``("run" | "sweep" | "tree", data)``, the file closed.

    Raises
    ------
    SceneError
        ``path`` is missing, a folder that is not a Zarr store, unreadable, or not written by
        ``membrane-nb run`` or ``sweep``; one line that says so.
    """
    from .sweep import open_sweep
    from .sweep.zarrstore import is_zarr

    path = Path(path)
    if not path.exists():
        raise SceneError(f"{path}: no such file")
    zarr = is_zarr(path)
    if path.is_dir() and not zarr:
        inside = [n for n in ("sweep.nc", "sweep.zarr") if (path / n).exists()]
        hint = f"; give {path / inside[0]}" if inside else "; give a run's netCDF file, a sweep.nc or a sweep.zarr"
        raise SceneError(f"{path}: is a folder{hint}")
    try:
        if zarr:
            data = _loaded(open_sweep(path))
        else:
            data = load_file(path)
            if "sweep_groups" in data.attrs:  # a sweep over N: every group, as a tree
                data = _loaded(open_sweep(path))
    except (OSError, ValueError, RuntimeError, KeyError, TypeError) as exc:
        what = "Zarr" if zarr else "netCDF"
        lines = str(exc).splitlines() or [type(exc).__name__]
        raise SceneError(f"{path}: cannot be read as {what} ({lines[0][:80]})") from None
    if zarr:
        data = _netcdf_ready(data)
    if isinstance(data, xr.DataTree):
        return "tree", data
    if "sweep_name" in data.attrs:
        return "sweep", data
    if "scene_yaml" not in data.attrs:
        raise SceneError(
            f"{path}: was not written by membrane-nb run or sweep (no scene_yaml or sweep_name attribute); "
            "nothing to convert"
        )
    return "run", data


def _loaded(data: xr.Dataset | xr.DataTree) -> xr.Dataset | xr.DataTree:
    """``data`` read into memory and its files closed."""
    try:
        return data.load()
    finally:
        data.close()


def _netcdf_ready(data: xr.Dataset | xr.DataTree) -> xr.Dataset | xr.DataTree:
    """A Zarr store's data as ``sweep.nc`` holds them: strings as Python strings, no Zarr encodings, no marks.

    The store's completion marks (``point_done``) describe the store, not the results: ``open_sweep``
    leaves them out of a dataset, and they are left out of each group of a tree here too.
    """
    from .sweep.combine import as_netcdf_strings
    from .sweep.zarrstore import DONE

    def fix(ds: xr.Dataset) -> xr.Dataset:
        return as_netcdf_strings(ds.drop_vars(DONE, errors="ignore").drop_encoding(), kinds="TU")

    if isinstance(data, xr.DataTree):
        return data.map_over_datasets(fix)
    return fix(data)


def _history(ds: xr.Dataset, line: str) -> xr.Dataset:
    """``ds`` with ``line`` appended to its ``history`` attribute (CF: one line per processing step)."""
    ds = ds.copy()
    old = ds.attrs.get("history")
    ds.attrs["history"] = f"{old}\n{line}" if old else line
    return ds


def convert(data: xr.Dataset | xr.DataTree, units: str, what: str = "input") -> xr.Dataset | xr.DataTree:
    """``data`` (a run or sweep dataset, or a sweep's tree) in ``units`` (``"physical"`` or ``"model"``).

    Raises
    ------
    SceneError
        ``units`` is not one of ``UNITS``, or ``data`` is in ``units`` already (nothing to
        convert: the copy would be the input); a physical variable whose ``units`` are not what
        :func:`~membrane_nb.units.to_physical` writes (:class:`~membrane_nb.units.UnitsError`).

    Examples
    --------
    >>> import membrane_nb
    >>> ds = membrane_nb.run("demo", N=8, realizations=2)
    >>> phys = convert(ds, "physical")
    >>> phys.row_velocity.attrs["units"], phys.attrs["units_system"]
    ('um/h', 'physical')
    >>> convert(phys, "model").row_velocity.attrs["model_units"]
    'a0/t0'
    """
    if units not in UNITS:
        raise SceneError(f"--units {units}: must be physical or model")
    have = units_system(data)
    if have == units:
        other = MODEL if units == PHYSICAL else PHYSICAL
        raise SceneError(
            f"{what}: is already in {units} units; nothing to convert (--units {other} converts it the other way)"
        )
    out = to_physical(data) if units == PHYSICAL else to_model(data)
    from . import __version__

    stamp = datetime.now(timezone.utc).isoformat(timespec="seconds")
    line = f"{stamp} membrane_nb {__version__}: converted to {units} units (membrane-nb convert)"
    if isinstance(out, xr.DataTree):
        return out.map_over_datasets(lambda ds: _history(ds, line))
    return _history(out, line)


def write_tree(tree: xr.DataTree, path: str | Path, *, force: bool = True) -> Path:
    """Write a sweep's tree as ``sweep.nc`` stores it: one netCDF group per node, each with its coordinates.

    Each group holds the coordinates of its dims that it shares with the root too (as the combine
    writes them), so that a group read alone (``xr.open_dataset(path, group="N8")``) is complete.
    Atomic, like :func:`~membrane_nb.io.write_netcdf`.
    """
    path = check_output_file(path, force=force)
    with atomic_write(path) as tmp:
        # the deepest groups first and the root last, as the combine writes them: each group then
        # has dims of its own rather than its parent's
        nodes = sorted(tree.subtree, key=lambda node: -node.level)
        for k, node in enumerate(nodes):
            own = set(node.to_dataset(inherit=False).dims)
            ds = node.to_dataset(inherit=True)
            ds = ds.drop_vars([c for c in ds.coords if not set(ds[c].dims) <= own])  # the root's N: not a group's
            group = None if node.is_root else node.path.lstrip("/")
            to_netcdf(ds, tmp, mode="w" if k == 0 else "a", group=group)
    return path


def check_output(out: str | Path, path: str | Path, *, force: bool = False) -> Path:
    """Check ``-o OUT`` before anything is read: a netCDF file name that is not the input (``check_output_file``).

    Raises
    ------
    OutputPathError
        ``out`` ends in ``.zarr``: the output is one netCDF file, which readers would open as Zarr by that name.
    """
    if Path(out).suffix == ".zarr":
        raise OutputPathError(
            f"-o {out}: convert writes one netCDF file, not a Zarr store; give a name such as {Path(out).stem}.nc"
        )
    return check_output_file(out, force=force, inputs=[path], what="-o", example="sweep_physical.nc")


def convert_file(path: str | Path, out: str | Path, units: str, *, force: bool = False) -> tuple[Path, str]:
    """Convert the file ``path`` into ``units`` and write it to ``out``; returns ``(out, kind)``.

    ``kind`` is ``"run"``, ``"sweep"`` or ``"tree"`` (``read_result``). The caller holds the
    output (``membrane_nb.files.claim_output``) while this runs, as ``membrane-nb convert``
    does.

    Raises
    ------
    SceneError
        Bad input (``read_result``, :func:`convert`); nothing is written.
    FileExistsError
        ``out`` exists and ``force`` is false, or is the input.
    """
    path = Path(path)
    check_output(out, path, force=force)
    kind, data = read_result(path)
    result = convert(data, units, what=str(path))
    if isinstance(result, xr.DataTree):
        return write_tree(result, out, force=force), kind
    return write_netcdf(result, out, force=force), kind

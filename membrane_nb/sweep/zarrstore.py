"""A sweep written into one Zarr store, ``DIR/sweep.zarr``, a point at a time, by whoever ran it.

Layout (``--format zarr``): the same dataset (or tree of ``N`` groups) as
``sweep.nc``, with one more variable per group, ``point_done`` (int8 over the
grid dims, 1 once the point's region is complete). Every variable over the grid
dims is chunked so that a point is one chunk: concurrent writers (dask workers,
two sweeps into one folder) write disjoint chunks and never the same one.

- The template of a group (every variable at its full shape, data unwritten,
  ``to_zarr(compute=False)``) is created from the first point of the group that
  finishes, under a lock in ``DIR/.locks``, before any region of the group is
  written; a marker file ``DIR/.locks/template-<group>.done`` says it is whole.
- Each point is written into its region, then marked done. The template is
  written with xarray (``to_zarr``), so the store is what xarray reads; the
  regions are written with zarr's own API, array by array (xarray's
  ``to_zarr(region=...)`` costs about 0.1 s per point in checks and metadata
  reads; the values and their encoding are the same). A point counts as done only when ``point_done`` says so: a process
  killed during the region write leaves the point to be rerun.
- At the end the driver writes the tree's root (the variables collected over
  ``N``) and consolidates the metadata, so ``xr.open_zarr`` reads one file to open.

Zarr format 2 (the default, ``--zarr-format 2``) or 3. The driver creates the store's root
group in the chosen format before any point runs; every writer (a dask worker too) then writes in
the store's format. The two differ in their strings only: format 3 has variable-length strings;
format 2 has fixed-width UTF-8 bytes with the attribute ``_Encoding = "utf-8"``, which xarray decodes
back to ``str`` (the dtype ``sweep.nc`` gives) and netCDF-C (4.9.1 and later) reads as strings (it
reads no variable-length or ``<U`` string array). The width of a per-point string that is not known
before the points run (``integrator``, ``dt_auto``) is :data:`STR_BYTES`.

Needs the optional extra ``membrane_nb[zarr]`` (zarr and dask).
"""

from __future__ import annotations

import asyncio
import contextlib
import shutil
import threading
import warnings
from pathlib import Path
from typing import Literal, cast

import numpy as np
import xarray as xr

from ..files import file_lock
from ..io import narrows_to_int32
from ..units import UnitsError, require_model_units
from .grid import points
from .layout import LABELS, LOCK_DIR, STATIC, group_coords, group_dims, group_of, groups, region

STORE = "sweep.zarr"
DONE = "point_done"
ZARR_FORMATS = (2, 3)
# the format the widest set of readers opens (docs/sweeps.md: zarr-python 2, GDAL 3.6 and netCDF-C
# read format 2 only)
DEFAULT_ZARR_FORMAT = 2
# format 2: the width, in UTF-8 bytes, of a per-point string whose values are not known before the
# points run (integrator, dt_auto: a line of about 230 characters); longer is refused, never cut
STR_BYTES = 512
_DONE_ATTRS = {"units": "1", "long_name": "1 when the grid point's region is complete (resume marks)"}


def require_zarr() -> None:
    """Raise a one-line error when the optional extra is missing."""
    from ..params import SceneError

    for module in ("zarr", "dask.array"):
        try:
            __import__(module)
        except ImportError:
            raise SceneError(f"--format zarr: needs {module.split('.')[0]} (pip install 'membrane_nb[zarr]')") from None


@contextlib.contextmanager
def _quiet():
    """zarr 3 warns that consolidated metadata is not in the v3 spec yet; xarray reads it."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Consolidated metadata", category=UserWarning)
        yield


def _marker(out_dir: Path, group: str) -> Path:
    return out_dir / LOCK_DIR / f"template-{group or 'root'}.done"


def _cell(cfg, point):
    """The point's index in its group's ``point_done`` (``...`` for a group without grid dims)."""
    return tuple(s.start for s in region(cfg, point).values()) or ...


def _vlen_strings(ds: xr.Dataset) -> xr.Dataset:
    """Labels as variable-length strings: zarr 3 has no specified fixed-width string type."""
    ds = ds.assign_coords({n: c.astype(object) for n, c in ds.coords.items() if c.dtype.kind in "US"})
    return ds.assign({n: v.astype(object) for n, v in ds.data_vars.items() if v.dtype.kind in "US"})


def _utf8(values) -> np.ndarray:
    """Strings (str, object or bytes) as UTF-8 bytes (``numpy.bytes_``, as wide as the longest)."""
    a = np.asarray(values)
    if a.dtype.kind == "S":
        return a
    return np.char.encode(a.astype(str), "utf-8")


def _fixed_strings(ds: xr.Dataset, widths: dict[str, int] | None = None) -> xr.Dataset:
    """Labels as fixed-width UTF-8 bytes marked ``_Encoding`` (Zarr format 2: what netCDF-C reads).

    ``widths`` gives a variable's width in bytes; by default it is its longest value's (at least 1).
    """
    widths = widths or {}

    def fixed(name, v):
        data = _utf8(v.values)
        width = max(widths.get(name, 0), data.dtype.itemsize, 1)
        return xr.Variable(v.dims, data.astype(f"S{width}"), {**v.attrs, "_Encoding": "utf-8"})

    ds = ds.assign_coords({n: fixed(n, c) for n, c in ds.coords.items() if c.dtype.kind in "OUST"})
    return ds.assign({n: fixed(n, v) for n, v in ds.data_vars.items() if v.dtype.kind in "OUST"})


def _strings(ds: xr.Dataset, zarr_format: int, widths: dict[str, int] | None = None) -> xr.Dataset:
    return _fixed_strings(ds, widths) if zarr_format == 2 else _vlen_strings(ds)


def _narrowed(variables) -> dict[str, dict]:
    """The encoding that stores a 64-bit integer variable as ``int32`` when it fits, as ``sweep.nc`` does."""
    return {str(n): {"dtype": "int32"} for n, v in variables.items() if narrows_to_int32(v)}


def _codecs(ds: xr.Dataset, zarr_format: int) -> dict[str, dict]:
    """Format 2: zstd, format 3's default codec (zarr-python's default for format 2 is Blosc)."""
    if zarr_format != 2:
        return {}
    import numcodecs

    return {str(n): {"compressors": [numcodecs.Zstd(level=0)]} for n in ds.variables}


def is_sweep_store(path: Path) -> bool:
    return store_format(path) is not None


def is_zarr(path: Path) -> bool:
    """True for what readers take as a Zarr store: a ``.zarr`` name, or a folder with Zarr's metadata."""
    return path.suffix == ".zarr" or is_sweep_store(path)


def store_format(path: Path) -> int | None:
    """The Zarr format of the store at ``path`` (2 or 3), or None when it is not a Zarr store."""
    if (path / "zarr.json").is_file():
        return 3
    if (path / ".zgroup").is_file():
        return 2
    return None


def _format_of(store: Path) -> int:
    """The format to write ``store`` in: its own, or the default for a store not created yet."""
    return store_format(store) or DEFAULT_ZARR_FORMAT


def _group_path(store: Path, group: str) -> Path:
    return store / group if group else store


def _template(cfg, group, point_ds: xr.Dataset, zarr_format: int) -> tuple[xr.Dataset, dict]:
    """The group's dataset at full shape: dask arrays (not written) for the large variables."""
    import dask.array as da

    from .combine import sweep_attrs

    coords = group_coords(cfg, group)
    gdims = group_dims(cfg)
    shape = tuple(coords.sizes[d] for d in gdims)
    data_vars, encoding, widths = {}, {}, {}
    for name, var in _per_point(point_ds):
        if name in STATIC:
            data_vars[name] = var.variable
            continue
        own = var.shape[len(gdims) :]
        chunks = (1,) * len(gdims) + own
        if var.dtype.kind in "OUS":
            data = np.full(shape + own, "", dtype=object)
            if name == "point_key":  # every point's is known: as wide as the longest
                widths[name] = max(len(p.key.encode()) for p in points(cfg))
            else:
                widths[name] = max(STR_BYTES, 2 * _utf8(var.values).dtype.itemsize)
        elif var.dtype.kind in "biu" and all(d in gdims for d in var.dims):
            data = np.zeros(shape + own, dtype=var.dtype)
        elif all(d in gdims for d in var.dims):
            data = np.full(shape + own, np.nan, dtype=var.dtype)
        else:
            data = da.zeros(shape + own, chunks=chunks, dtype=var.dtype)
        data_vars[name] = xr.Variable(var.dims, data, dict(var.attrs))
        encoding[name] = {"chunks": chunks}
    data_vars[DONE] = xr.Variable(gdims, np.zeros(shape, dtype=np.int8), _DONE_ATTRS)
    encoding[DONE] = {"chunks": (1,) * len(gdims)}
    run_coords = {n: c for n, c in point_ds.coords.items() if not set(c.dims) & set(gdims)}
    labels = {n: data_vars.pop(n) for n in LABELS if n in data_vars}
    ds = _strings(xr.Dataset(data_vars, coords={**run_coords, **coords.coords, **labels}), zarr_format, widths)
    for name, codec in _codecs(ds, zarr_format).items():
        encoding.setdefault(name, {}).update(codec)
    known = {**point_ds.variables, **coords.variables}  # the template's values: the first point's, the grid's
    for name, e in _narrowed({n: known[n] for n in ds.variables if n in known}).items():
        encoding.setdefault(name, {}).update(e)
    ds.attrs.update(sweep_attrs(cfg, point_ds.attrs, group.name, into=STORE))
    ds.attrs.update(group.values)
    ds.attrs["sweep_points_sha256"] = fingerprint(cfg)
    return ds, encoding


def write_point(cfg, point, point_ds: xr.Dataset, store: Path, out_dir: Path) -> None:
    """Write one point's dataset into its region of ``store`` and mark it done (template first if needed)."""
    group = group_of(cfg, point)
    # the shape keys' dims are the group's; a dataset read from a point file keeps no netCDF encoding
    # (squeezed, not dropped: the labels over the grid dims would go with drop=True)
    keys = list(group.values)
    point_ds = point_ds.squeeze(keys).drop_vars(keys).drop_encoding()
    marker = _marker(out_dir, group.name)
    if not marker.exists():
        _create_template(cfg, group, point_ds, store, out_dir, marker)
    target = _writable(store, group.name, marker)
    gdims = set(group_coords(cfg, group).dims)
    for name, c in point_ds.coords.items():  # as the netCDF combine checks: the same coordinates everywhere
        if name not in LABELS and not set(c.dims) & gdims and not _equal(c.values, target.coordinate(str(name))):
            raise ValueError(f"{point.label}: coordinate {name} differs from the store's")
    where = region(cfg, point)
    puts = []
    for name, var in _per_point(point_ds):
        if name in STATIC:
            continue
        arr = target.arrays[name]
        index = tuple(where.get(d, slice(None)) for d in var.dims) or ...  # a 0-d variable: ...
        if arr.dtype.kind == "S":  # format 2: fixed-width UTF-8
            values = _utf8(var.values)
            if values.dtype.itemsize > arr.dtype.itemsize:
                from ..params import SceneError

                raise SceneError(
                    f"{point.label}: {name} is {values.dtype.itemsize} bytes in UTF-8, more than the "
                    f"{arr.dtype.itemsize} of the store's {name} (Zarr format 2); use --zarr-format 3"
                )
            values = np.require(values.astype(arr.dtype), requirements="C")
        elif var.dtype.kind in "US":
            values = var.values.astype(object)
        else:
            values = np.require(var.values, requirements="C")
            if arr.dtype.kind == "i" and values.dtype.itemsize > arr.dtype.itemsize:  # stored as int32
                info = np.iinfo(arr.dtype)
                if values.size and not (info.min <= values.min() and values.max() <= info.max):
                    raise ValueError(f"{point.label}: {name} has a value beyond the store's {arr.dtype}")
                values = values.astype(arr.dtype)
        puts.append((arr, index, values))
    done = (target.arrays[DONE], _cell(cfg, point), np.int8(1))
    try:
        asyncio.get_running_loop()
    except RuntimeError:  # no event loop in this thread: write the chunks together
        loop = _loop()
        loop.run_until_complete(_put_all(puts))
        loop.run_until_complete(_put_all([done]))  # last: the region is complete
        return
    for arr, index, value in [*puts, done]:  # inside a running loop (a notebook): one by one
        arr[index] = value


def _per_point(point_ds: xr.Dataset):
    """``(name, variable)`` of what a point writes into its region: its data variables and labels."""
    yield from point_ds.data_vars.items()
    yield from ((n, point_ds.coords[n]) for n in LABELS if n in point_ds.coords)


async def _put_all(puts) -> None:
    """Write chunks concurrently: zarr's cost is per chunk write, about half when they run together."""
    await asyncio.gather(*(arr.async_array.setitem(index, values) for arr, index, values in puts))


def _equal(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype.kind in "OUST" or b.dtype.kind in "OUST":
        return a.shape == b.shape and [_text(x) for x in a.ravel()] == [_text(x) for x in b.ravel()]
    return np.array_equal(a, b)


def _text(x) -> str:
    """A label as text: format 2 stores UTF-8 bytes."""
    return x.decode("utf-8") if isinstance(x, bytes) else str(x)


_LOOPS = threading.local()


def _loop() -> asyncio.AbstractEventLoop:
    """This thread's event loop for zarr's writes (one per thread, kept: a new one costs milliseconds)."""
    loop = getattr(_LOOPS, "loop", None)
    if loop is None or loop.is_closed():
        loop = _LOOPS.loop = asyncio.new_event_loop()
    return loop


class _Target:
    """A group of the store opened for writing: its arrays by name, its coordinates read once."""

    def __init__(self, group):
        self.arrays = dict(group.arrays())
        self._coords: dict[str, np.ndarray] = {}
        self._lock = threading.Lock()

    def coordinate(self, name: str) -> np.ndarray:
        with self._lock:
            if name not in self._coords:
                self._coords[name] = np.asarray(self.arrays[name][...])
            return self._coords[name]


# the groups opened for writing in this process, keyed by store, group and template marker (a
# template created again, by --force in another sweep, has a new marker and is opened again)
_WRITABLE: dict[tuple, _Target] = {}
_WRITABLE_LOCK = threading.Lock()


def _writable(store: Path, group: str, marker: Path) -> _Target:
    """Group ``group`` of ``store``, opened once per process and template (thread-safe)."""
    import zarr

    key = (str(store), group, marker.stat().st_mtime_ns)
    with _WRITABLE_LOCK:
        target = _WRITABLE.get(key)
        if target is None:
            stale = [k for k in _WRITABLE if k[:2] == key[:2]]
            for k in stale:
                del _WRITABLE[k]
            target = _WRITABLE[key] = _Target(zarr.open_group(_group_path(store, group), mode="r+"))
        return target


def _create_template(cfg, group, point_ds: xr.Dataset, store: Path, out_dir: Path, marker: Path) -> None:
    """Create the group's template unless another process did while this one waited for the lock."""
    with file_lock(out_dir / LOCK_DIR / f"template-{group.name or 'root'}.lock"):
        if marker.exists():
            return
        zarr_format = _format_of(store)
        ds, encoding = _template(cfg, group, point_ds, zarr_format)
        with _quiet():
            ds.to_zarr(
                store,
                group=group.name or None,
                mode="w",
                compute=False,
                encoding=encoding,
                consolidated=False,
                zarr_format=zarr_format,
            )
        marker.touch()


def is_done(cfg, point, store: Path, out_dir: Path) -> bool:
    """True when ``point``'s region in ``store`` is complete and marked done."""
    name = group_of(cfg, point).name
    marker = _marker(out_dir, name)
    if not marker.exists():
        return False
    try:
        marks = _writable(store, name, marker).arrays[DONE]
        return bool(np.asarray(marks[_cell(cfg, point)]))
    except (OSError, KeyError, ValueError, FileNotFoundError):
        return False


def done(cfg, store: Path, out_dir: Path) -> set[str]:
    """Keys of the points whose regions are complete in ``store`` (none when it has no template)."""
    import zarr

    keys: set[str] = set()
    for group in groups(cfg):
        if not _marker(out_dir, group.name).exists():
            continue
        try:
            g = zarr.open_group(_group_path(store, group.name), mode="r")
            node = g[DONE]
            if not isinstance(node, zarr.Array):
                raise KeyError(f"{DONE} is not an array")
            marks = np.asarray(node[...])
        except (OSError, KeyError, ValueError, FileNotFoundError):
            continue
        keys.update(p.key for p in group.points if marks[_cell(cfg, p)])
    return keys


def check_store(cfg, store: Path, out_dir: Path, force: bool, zarr_format: int | None = None) -> int:
    """Refuse a store that holds another sweep (without ``force``); with ``force``, replace it.

    A store is this sweep's when each group it has a template of has this sweep's grid
    coordinates, only this sweep's point keys, and this sweep's fingerprint (the hash of all its
    point keys, which hash the points' resolved scenes).

    ``zarr_format`` is the format asked for; None: the existing store's, else
    :data:`DEFAULT_ZARR_FORMAT`. A store of the other format is refused without ``force`` (its
    points are kept), and replaced with it; one that holds no point yet is replaced.

    Returns the format to write the store in.
    """
    asked = zarr_format
    if not store.exists():
        for g in groups(cfg):  # left by a store removed by hand: its templates are gone with it
            _marker(out_dir, g.name).unlink(missing_ok=True)
        return asked or DEFAULT_ZARR_FORMAT
    if not (store.is_dir() and (is_sweep_store(store) or not any(store.iterdir()))):
        raise FileExistsError(f"{store}: exists and is not a Zarr store; remove it or use another folder")
    has = store_format(store)
    if asked is not None and has is not None and has != asked:
        if force or not any(_marker(out_dir, g.name).exists() for g in groups(cfg)):
            _remove(cfg, store, out_dir)
            return asked
        raise FileExistsError(_other_format(store, has, asked))
    zarr_format = has or asked or DEFAULT_ZARR_FORMAT
    gs = groups(cfg)
    keys = {p.key for g in gs for p in g.points}
    same = True
    for g in gs:
        if not _marker(out_dir, g.name).exists():
            continue
        try:
            with xr.open_zarr(store, group=g.name or None, consolidated=False) as ds:
                # a physical-units copy written over the store is not this sweep's, whatever its points say
                require_model_units(ds, str(store), "a sweep's store stays in model units (convert a copy instead)")
                want = group_coords(cfg, g)
                for c in want.coords:
                    same = same and c in ds.coords and np.array_equal(ds[c].values, want[c].values)
                stored = {str(k) for k in np.asarray(ds["point_key"].values).ravel() if str(k)}
                same = same and stored <= keys and ds.attrs.get("sweep_points_sha256") == fingerprint(cfg)
        except UnitsError:
            raise
        except (OSError, KeyError, ValueError, FileNotFoundError):
            same = False
    if same:
        return zarr_format
    if not force:
        raise FileExistsError(f"{store}: holds a different sweep (other grid points); pass --force to replace it")
    _remove(cfg, store, out_dir)
    return asked or DEFAULT_ZARR_FORMAT


def _other_format(store: Path, has: int, asked: int) -> str:
    return (
        f"{store}: is Zarr format {has}, not {asked}; rerun with --zarr-format {has} (or without "
        f"--zarr-format) to resume it, or pass --force to replace it"
    )


def _remove(cfg, store: Path, out_dir: Path) -> None:
    shutil.rmtree(store)
    for g in groups(cfg):
        _marker(out_dir, g.name).unlink(missing_ok=True)


def create_store(store: Path, out_dir: Path, zarr_format: int) -> None:
    """Create the store's root group in ``zarr_format`` unless it exists (in it: else refused).

    Run by the driver before any point, so that every writer writes the store in its format.
    """
    import zarr

    with file_lock(out_dir / LOCK_DIR / "store.lock"):
        has = store_format(store)
        if has is None:
            zarr.open_group(str(store), mode="a", zarr_format=cast(Literal[2, 3], zarr_format))
        elif has != zarr_format:  # another sweep created it meanwhile
            raise FileExistsError(_other_format(store, has, zarr_format))


def fingerprint(cfg) -> str:
    """SHA-256 of the sweep's sorted point keys: the same for the same points, whatever the file says."""
    import hashlib

    keys = sorted(p.key for g in groups(cfg) for p in g.points)
    return hashlib.sha256(" ".join(keys).encode()).hexdigest()


def finish(cfg, store: Path) -> Path:
    """Write the tree's root (variables collected over ``N``) and consolidate the store's metadata."""
    import zarr

    from .combine import collected

    gs = groups(cfg)
    zarr_format = _format_of(store)
    with _quiet():
        if gs[0].name:
            parts = [xr.open_zarr(store, group=g.name, consolidated=False).drop_vars(DONE) for g in gs]
            try:  # only what the root keeps is read
                root = collected(parts, cfg, [g.name for g in gs], into=STORE).drop_encoding().load()
            finally:
                for ds in parts:
                    ds.close()
            encoding = _codecs(root, zarr_format)
            for name, e in _narrowed(root.variables).items():
                encoding.setdefault(name, {}).update(e)
            root = _strings(root, zarr_format)
            root.to_zarr(store, mode="a", consolidated=False, zarr_format=zarr_format, encoding=encoding)
        zarr.consolidate_metadata(str(store))
    return store

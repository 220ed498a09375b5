"""``--zarr-format 2|3``: a format-2 store (the default) that other readers open, read back by
zarr-python's v2 reader, xarray, netCDF-C (netCDF4-python's and, where installed, ``ncdump``), with
the values of the ``sweep.nc`` of the same sweep bit for bit."""

import json
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

from membrane_nb.sweep import load_sweep, run_sweep
from membrane_nb.sweep import zarrstore as zs
from membrane_nb.sweep.grid import points
from tests.test_sweep import _write
from tests.test_sweep_scale import FINITE, _same, tiny  # noqa: F401 - tiny: the module's fixture

zarr = pytest.importorskip("zarr")

GRID = ("xi", "sigma", "kappa", "epsilon")


@pytest.fixture(scope="module")
def store2(tiny):  # noqa: F811
    """The TINY sweep as a store of the default format: (config, folder of sweep.nc's, store)."""
    cfg, tmp = tiny
    return cfg, tmp, run_sweep(cfg, tmp / "z2", progress=False, fmt="zarr")


def _bits(a) -> bytes:
    """An array's bytes: equal bits, NaN payloads included."""
    return np.ascontiguousarray(a).tobytes()


def _nc_variables(path):
    """``sweep.nc``'s variables as xarray reads them (strings decoded, char dims gone)."""
    with xr.open_dataset(path) as ds:
        return {name: v.load() for name, v in ds.variables.items()}


def _equal_values(name, got, want) -> None:
    """Strings equal as text; numbers bit for bit (integers: int64 in Zarr, int32 in netCDF)."""
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape, name
    if want.dtype.kind in "OUS":
        text = [x.decode() if isinstance(x, bytes) else str(x) for x in got.ravel()]
        assert text == [str(x) for x in want.ravel()], name
    elif want.dtype.kind in "iu":
        assert got.dtype.kind in "iu" and np.array_equal(got, want), name
    else:
        assert got.dtype == want.dtype and _bits(got) == _bits(want), name


def test_format_2_is_the_default_and_reads_as_sweep_nc_bit_for_bit_with_its_dtypes(store2):
    cfg, tmp, path = store2
    assert zs.DEFAULT_ZARR_FORMAT == 2
    assert zs.store_format(path) == 2 and (path / ".zmetadata").is_file()  # consolidated: one file to open
    with xr.open_zarr(path) as z, xr.open_dataset(tmp / "nc" / "sweep.nc") as n:
        for name, var in z.data_vars.items():
            assert var.chunks is not None, name  # lazy, with dask chunks
            grid = [d for d in var.dims if d in GRID]
            assert all(c == 1 for c in var.encoding["chunks"][: len(grid)]), name  # a point is a chunk
        z, n = z.load(), n.load()
        _same(z, n)
        assert set(z.attrs) == set(n.attrs) | {"sweep_points_sha256"}
        assert z.attrs["sweep_points_sha256"] == zs.fingerprint(cfg)
        for name, want in n.variables.items():
            got = z[name]
            # the same dtype kind as sweep.nc's, strings included (str objects, not bytes)
            assert got.dtype.kind == want.dtype.kind, (name, got.dtype, want.dtype)
            if name.startswith("timing_"):
                continue
            _equal_values(name, got.values, want.values)
        assert str(z.point_key.values[0, 0, 0, 0]) == points(cfg)[0].key


def test_a_selection_reads_only_its_chunks(store2):
    cfg, tmp, path = store2
    spoilt = tmp / "z2-spoilt"
    shutil.copytree(path.parent, spoilt)
    tr = spoilt / "sweep.zarr" / "traction"
    chunks = [c for c in tr.iterdir() if not c.name.startswith(".")]  # format 2: "i.j.k...", "." between
    assert len(chunks) == 16
    for c in chunks:
        if c.name.split(".")[0] != "1":  # not xi = 5
            c.write_bytes(b"not a zarr chunk")
    with xr.open_zarr(spoilt / "sweep.zarr") as z, xr.open_dataset(tmp / "nc" / "sweep.nc") as n:
        assert float(z.sel(xi=5.0).traction.mean()) == float(n.sel(xi=5.0).traction.mean())
        with pytest.raises(Exception):  # noqa: B017 - the codec's error, whatever its type: the chunk was read
            float(z.sel(xi=2.0).traction.mean())


def test_zarr_pythons_v2_reader_gives_every_variable_with_its_dims_and_values(store2):
    cfg, tmp, path = store2
    g = zarr.open_group(str(path), mode="r", zarr_format=2)
    want = _nc_variables(tmp / "nc" / "sweep.nc")
    assert set(g.array_keys()) == set(want) | {zs.DONE}
    for name, v in want.items():
        arr = g[name]
        assert arr.metadata.zarr_format == 2
        assert tuple(arr.attrs["_ARRAY_DIMENSIONS"]) == v.dims, name
        if v.dtype.kind == "O":  # fixed-width UTF-8, marked for xarray and netCDF-C
            assert arr.dtype.kind == "S" and arr.attrs["_Encoding"] == "utf-8", name
        if not name.startswith("timing_"):
            _equal_values(name, arr[...], v.values)
    assert np.asarray(g[zs.DONE][...]).all()


def _netcdf4_reads_zarr() -> str | None:
    """Why netCDF4-python's netCDF-C cannot read a Zarr store here, or None when it can."""
    try:
        import netCDF4
    except ImportError:
        return "netCDF4 is not installed"
    version = netCDF4.__netcdf4libversion__
    m = re.match(r"(\d+)\.(\d+)\.(\d+)", version)
    return None if m and tuple(int(x) for x in m.groups()) >= (4, 9, 1) else f"netCDF-C {version}"


def _url(path) -> str:
    """netCDF-C's URL of a pure Zarr store on the file system (a mode ending in zarr hangs 4.9.0)."""
    return f"file://{path.resolve()}#mode=zarr,file"


def test_netcdf_c_reads_every_variable_with_its_dims_and_values(store2):
    why = _netcdf4_reads_zarr()
    if why:
        pytest.skip(f"no netCDF-C with Zarr strings in netCDF4-python: {why}")
    import netCDF4

    cfg, tmp, path = store2
    want = _nc_variables(tmp / "nc" / "sweep.nc")
    with netCDF4.Dataset(_url(path)) as ds:
        assert ds.data_model == "NETCDF4"
        assert set(ds.variables) == set(want) | {zs.DONE}
        for name, v in want.items():
            got = ds.variables[name]
            assert got.dimensions == v.dims, name
            if v.dtype.kind == "O":
                assert got.dtype is str, name  # NC_STRING
            got.set_auto_mask(False)
            if not name.startswith("timing_"):
                _equal_values(name, got[...], v.values)
        assert ds.getncattr("sweep_points_sha256") == zs.fingerprint(cfg)


def _ncdump() -> tuple[str, tuple[int, ...]] | None:
    """``ncdump``'s path and its netCDF-C version, or None when it is not installed."""
    exe = shutil.which("ncdump")
    if exe is None:
        return None
    usage = subprocess.run([exe], capture_output=True, text=True, timeout=60)
    m = re.search(r"netcdf library version (\d+)\.(\d+)\.(\d+)", usage.stdout + usage.stderr)
    return exe, tuple(int(x) for x in m.groups()) if m else (0, 0, 0)


def _header(exe: str, path) -> dict[str, dict[str, tuple[str, tuple[str, ...]]]]:
    """``ncdump -h`` of a store: each group's variables as ``name: (type, dims)``."""
    p = subprocess.run([exe, "-h", _url(path)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, (p.returncode, p.stderr[-2000:])
    out: dict = {}
    stack = ["/"]
    types = "byte|char|short|int|int64|float|double|ubyte|ushort|uint|uint64|string"
    decl = re.compile(rf"^\s+({types}) (\w+)(?:\((.*)\))? ;$")
    for line in p.stdout.splitlines():
        if m := re.match(r"^\s*group: (\w+) \{$", line):
            stack.append(f"{stack[-1].rstrip('/')}/{m.group(1)}")
        elif re.match(r"^\s*\} // group \w+$", line):
            stack.pop()
        elif m := decl.match(line):
            dims = tuple(d.strip() for d in m.group(3).split(",")) if m.group(3) else ()
            out.setdefault(stack[-1], {})[m.group(2)] = (m.group(1), dims)
    return out


def _without_strings(path, copy):
    """A copy of a store without its string arrays (and its consolidated metadata, which lists them)."""
    shutil.copytree(path, copy)
    (copy / ".zmetadata").unlink()
    for meta in list(copy.rglob(".zarray")):
        if json.loads(meta.read_text())["dtype"][1] in "OSU":
            shutil.rmtree(meta.parent)
    return copy


NCDUMP = _ncdump()
NEEDS_NCDUMP = pytest.mark.skipif(NCDUMP is None, reason="ncdump is not installed (Debian: apt-get install netcdf-bin)")


@NEEDS_NCDUMP
def test_ncdump_lists_every_variable_with_its_dims(store2):
    exe, version = NCDUMP
    if version < (4, 9, 1):
        pytest.skip(
            f"ncdump is netCDF-C {'.'.join(map(str, version))}, which has no Zarr string type (added in "
            "4.9.1, Unidata/netcdf-c#2492) and crashes on the store's string variables; the next test "
            "reads the rest with it"
        )
    cfg, tmp, path = store2
    want = _nc_variables(tmp / "nc" / "sweep.nc")
    got = _header(exe, path)["/"]
    assert set(got) == set(want) | {zs.DONE}
    for name, v in want.items():
        assert got[name][1] == v.dims, name
        if v.dtype.kind == "O":
            assert got[name][0] == "string", name


@NEEDS_NCDUMP
def test_ncdump_lists_every_numeric_variable_with_its_dims_even_netcdf_c_4_9_0(store2, tmp_path):
    """Debian 12's ncdump (4.9.0) reads no Zarr string: everything else of the store, it reads."""
    exe, _ = NCDUMP
    cfg, tmp, path = store2
    want = _nc_variables(tmp / "nc" / "sweep.nc")
    strings = [n for n, v in want.items() if v.dtype.kind == "O"]
    assert {"point_key", "integrator", "component"} <= set(strings)
    got = _header(exe, _without_strings(path, tmp_path / "sweep.zarr"))["/"]
    assert set(got) == set(want) - set(strings) | {zs.DONE}
    for name in got:
        if name != zs.DONE:
            assert got[name][1] == want[name].dims, name
    assert got[zs.DONE] == ("byte", GRID)


def test_a_tree_in_format_2_has_its_groups_for_netcdf_c_and_xarray(tmp_path):
    cfg = load_sweep(_write(tmp_path, FINITE, "finite.yaml"))
    nc = xr.open_datatree(run_sweep(cfg, tmp_path / "nc", progress=False))
    path = run_sweep(cfg, tmp_path / "z", progress=False, fmt="zarr")
    assert zs.store_format(path) == 2 and zs.store_format(path / "N6") == 2  # the groups too
    z = xr.open_datatree(path, engine="zarr")
    for g in ("/", "/N6", "/N8"):
        a, b = z[g].to_dataset(inherit=False).load(), nc[g].to_dataset(inherit=False).load()
        _same(a, b)
        for name, v in b.variables.items():
            assert a[name].dtype.kind == v.dtype.kind, (g, name, a[name].dtype, v.dtype)
    if _netcdf4_reads_zarr() is None:
        import netCDF4

        with netCDF4.Dataset(_url(path)) as ds:
            assert set(ds.groups) == {"N6", "N8"}
            for g in ("N6", "N8"):
                want = nc[g].to_dataset(inherit=False)
                for name, v in want.variables.items():
                    assert ds[g].variables[name].dimensions == v.dims, (g, name)
                np.testing.assert_array_equal(ds[g]["order_parameter"][...], want.order_parameter.values)
            assert "order_parameter" in ds.variables  # the root, over N
    if NCDUMP is not None:  # netCDF-C 4.9.0 reads no Zarr string: then a copy without them
        full = NCDUMP[1] >= (4, 9, 1)
        header = _header(NCDUMP[0], path if full else _without_strings(path, tmp_path / "copy.zarr"))
        assert set(header) == {"/", "/N6", "/N8"}
        for g in ("/N6", "/N8"):
            want = nc[g].to_dataset(inherit=False)
            for name, v in want.variables.items():
                if full or v.dtype.kind != "O":
                    assert header[g][name][1] == v.dims, (g, name)
        assert header["/"]["order_parameter"][1][:2] == ("xi", "N")


def test_format_3_on_request_and_a_rerun_keeps_or_refuses_the_other_format(tiny, tmp_path, capsys):  # noqa: F811
    from membrane_nb.cli import main

    cfg, tmp = tiny
    sweep = _write(tmp_path)
    out = tmp_path / "o"
    cmd = ["sweep", str(sweep), "-o", str(out), "--format", "zarr", "--no-progress"]
    assert main([*cmd, "--zarr-format", "3"]) == 0
    store = out / zs.STORE
    assert zs.store_format(store) == 3
    capsys.readouterr()
    # asked for the other format: refused in one line, the store untouched
    mtime = (store / "zarr.json").stat().st_mtime_ns
    assert main([*cmd, "--zarr-format", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is Zarr format 3, not 2" in err[0] and "--force" in err[0], err
    assert zs.store_format(store) == 3 and (store / "zarr.json").stat().st_mtime_ns == mtime
    # without --zarr-format: the store's own format, resumed (nothing to run)
    assert main(cmd) == 0
    assert zs.store_format(store) == 3
    with xr.open_zarr(store) as z, xr.open_dataset(tmp / "nc" / "sweep.nc") as n:
        _same(z.load(), n.load())
    # --force: replaced by a store of the format asked for
    assert main([*cmd, "--zarr-format", "2", "--force"]) == 0
    assert zs.store_format(store) == 2 and not (store / "zarr.json").exists()
    with xr.open_zarr(store) as z, xr.open_dataset(tmp / "nc" / "sweep.nc") as n:
        _same(z.load(), n.load())
    capsys.readouterr()
    # --zarr-format is for --format zarr only; 4 is no format
    assert main(["sweep", str(sweep), "-o", str(tmp_path / "n"), "--zarr-format", "2", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["membrane-nb: error: --zarr-format: only with --format zarr"], err
    assert not (tmp_path / "n").exists()
    with pytest.raises(SystemExit) as exc:
        main([*cmd, "--zarr-format", "4"])
    assert exc.value.code == 2
    assert "--zarr-format" in capsys.readouterr().err


def test_a_per_point_string_longer_than_its_width_is_refused_not_cut(tiny, tmp_path):  # noqa: F811
    from membrane_nb.params import SceneError

    cfg, tmp = tiny
    out = tmp_path / "o"
    (out / ".locks").mkdir(parents=True)
    store = out / zs.STORE
    zs.create_store(store, out, 2)
    first, second = points(cfg)[:2]
    with xr.open_dataset(tmp / "nc" / first.filename) as ds:
        zs.write_point(cfg, first, ds.load(), store, out)  # the template, then the point
    g = zarr.open_group(str(store), mode="r")
    assert g["integrator"].dtype == np.dtype(f"S{zs.STR_BYTES}")
    assert g["point_key"].dtype == np.dtype(f"S{len(first.key)}")
    with xr.open_dataset(tmp / "nc" / second.filename) as ds:
        long = ds.load().assign(integrator=ds.integrator.copy(data=np.full(ds.integrator.shape, "é" * 300)))
    with pytest.raises(SceneError, match=r"integrator is 600 bytes in UTF-8, more than the 512"):
        zs.write_point(cfg, second, long, store, out)
    assert not zs.is_done(cfg, second, store, out)
    with xr.open_dataset(tmp / "nc" / second.filename) as ds:
        zs.write_point(cfg, second, ds.load(), store, out)
    assert zs.is_done(cfg, second, store, out)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))

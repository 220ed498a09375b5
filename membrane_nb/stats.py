"""Summary statistics of run and sweep datasets, for notebooks, the command line and the figures.

Error bars over realizations are jackknife standard errors: the statistic is computed again with
each realization left out, and SE = sqrt((R - 1) / R * sum_i (theta_i - mean theta)^2). For a mean
this is the usual standard error of the realization means; for a standard deviation, a kurtosis or
a fitted exponent it is the spread the realizations themselves give, with no model of the noise.

Every function here computes in model units: a dataset written from
:func:`membrane_nb.units.to_physical` is converted back first (:func:`membrane_nb.units.to_model`),
so that the results are the same, with the same ``model_units``, whichever copy is given.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import xarray as xr

from .units import convert, to_model

if TYPE_CHECKING:
    import pandas as pd

R_DIM = "realization"


def jackknife_error(full: xr.DataArray, left_out: xr.DataArray, dim: str = "jackknife") -> xr.DataArray:
    """Jackknife standard error from the leave-one-out estimates ``left_out`` (along ``dim``).

    Parameters
    ----------
    full : xarray.DataArray
        The statistic of the whole sample (only its attributes and coordinates are used).
    left_out : xarray.DataArray
        The statistic with each of the R realizations left out in turn, along ``dim``.

    Returns
    -------
    xarray.DataArray
        sqrt((R - 1) / R * sum (theta_i - mean theta)^2); NaN when R < 2.

    Examples
    --------
    For a mean, the jackknife error is the standard error of the mean (here 1/sqrt(3)):

    >>> import xarray as xr
    >>> x = xr.DataArray([1.0, 2.0, 3.0], dims="jackknife")
    >>> loo = (x.sum() - x) / 2  # the mean with each value left out
    >>> round(float(jackknife_error(x.mean(), loo)), 6)
    0.57735
    """
    n = left_out.sizes[dim]
    if n < 2:
        return xr.full_like(full, np.nan, dtype=np.float64)
    dev = left_out - left_out.mean(dim, skipna=False)  # a failed leave-one-out fit makes the error NaN, not 0
    return xr.ufuncs.sqrt((n - 1) / n * (dev**2).sum(dim, skipna=False))


def mean_sem(da: xr.DataArray, dim: str = "realization") -> xr.Dataset:
    """Mean and standard error of the mean over ``dim``.

    Returns
    -------
    xarray.Dataset
        ``mean`` and ``sem`` over the other dims (``sem`` is NaN for a single sample).

    Examples
    --------
    The sample standard deviation of 1, 2, 3 is 1, so the standard error is 1/sqrt(3):

    >>> import xarray as xr
    >>> out = mean_sem(xr.DataArray([1.0, 2.0, 3.0], dims="realization"))
    >>> float(out["mean"]), round(float(out["sem"]), 6)
    (2.0, 0.57735)
    """
    n = da.sizes[dim]
    mean = da.mean(dim)
    sem = da.std(dim, ddof=1) / np.sqrt(n) if n > 1 else xr.full_like(mean, np.nan)
    return xr.Dataset({"mean": mean, "sem": sem})


def power_law_fit(t: np.ndarray, y: np.ndarray) -> dict[str, float]:
    """Fit y = A t^b on t > 0, y > 0 (least squares in log-log), and y = s t^(1/2) through the origin.

    Parameters
    ----------
    t, y : (T,) array
        Times [t0] and values; points with t <= 0 or y <= 0 are left out.

    Returns
    -------
    dict
        ``exponent`` b, ``prefactor`` A, ``sqrt_slope`` s (least squares of y against t^(1/2))
        and the number of ``points`` used; NaN where fewer than two points remain.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.array([0.0, 1.0, 4.0, 9.0])  # t = 0 is left out of the log-log fit
    >>> fit = power_law_fit(t, 3.0 * np.sqrt(t))
    >>> round(fit["exponent"], 12), round(fit["prefactor"], 12), round(fit["sqrt_slope"], 12), fit["points"]
    (0.5, 3.0, 3.0, 3)
    """
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    ok = (t > 0) & (y > 0) & np.isfinite(y)
    out = {"exponent": np.nan, "prefactor": np.nan, "sqrt_slope": np.nan, "points": int(ok.sum())}
    if ok.sum() >= 2:
        b, loga = np.polyfit(np.log(t[ok]), np.log(y[ok]), 1)
        out["exponent"] = float(b)
        out["prefactor"] = float(np.exp(loga))
        s = np.sqrt(t[ok])
        out["sqrt_slope"] = float((s * y[ok]).sum() / (s * s).sum())
    return out


def traction_moments(
    ds: xr.Dataset, over: tuple[str, ...] = ("realization", "column"), errors: bool = False
) -> xr.Dataset:
    """Mean, standard deviation and excess kurtosis of the traction per layer and component.

    Parameters
    ----------
    ds : xarray.Dataset
        With ``traction`` (any leading sweep dims, then realization, t_traction, layer, column,
        component).
    over : tuple of str
        The dims pooled into each sample.
    errors : bool
        Also return ``mean_error``, ``std_error`` and ``excess_kurtosis_error``: jackknife
        standard errors over realizations (``realization`` must be in ``over``; see the module
        docstring).

    Returns
    -------
    xarray.Dataset
        ``mean`` [f0], ``std`` [f0] (population) and ``excess_kurtosis`` [1] = m4 / m2^2 - 3
        (0 for a Gaussian), over the remaining dims.

    Examples
    --------
    >>> import membrane_nb
    >>> ds = membrane_nb.run("demo", {"observe.traction": {"layers": [2, 3], "times": [500]}}, N=8, realizations=2)
    >>> m = traction_moments(ds)
    >>> m.excess_kurtosis.dims, m["std"].attrs["model_units"]  # CF units "1": values in model units
    (('t_traction', 'layer', 'component'), 'f0')
    """
    ds = to_model(ds)  # a physical-units copy is read back in model units
    t = ds["traction"]
    mean = t.mean(over)
    d = t - mean
    m2 = (d**2).mean(over)
    m4 = (d**4).mean(over)
    units = {k: t.attrs[k] for k in ("units", "model_units") if k in t.attrs} or {"units": "f0"}
    attrs = {
        "mean": dict(units, long_name="mean traction"),
        "std": dict(units, long_name="traction std"),
        "excess_kurtosis": {"units": "1", "long_name": "excess kurtosis"},
    }
    out = xr.Dataset(
        {
            # drop_attrs: arithmetic keeps the traction's attributes, its units included
            "mean": mean.drop_attrs(deep=False).assign_attrs(attrs["mean"]),
            "std": xr.ufuncs.sqrt(m2).drop_attrs(deep=False).assign_attrs(attrs["std"]),
            "excess_kurtosis": (m4 / m2**2 - 3.0).drop_attrs(deep=False).assign_attrs(attrs["excess_kurtosis"]),
        }
    )
    if errors:
        if R_DIM not in over:
            raise ValueError(f"traction_moments(errors=True) needs {R_DIM!r} in over, got {over}")
        rest = tuple(x for x in over if x != R_DIM)
        # power sums of the deviations from the pooled mean, per realization; leaving realization i
        # out subtracts its sums (deviations from the pooled mean keep the sums free of cancellation)
        sums = [(d**k).sum(rest) for k in range(1, 5)]
        count = np.prod([t.sizes[x] for x in rest]) if rest else 1
        n_out = (t.sizes[R_DIM] - 1) * count
        e1, e2, e3, e4 = ((s.sum(R_DIM) - s) / n_out for s in sums)
        c2 = e2 - e1**2
        c4 = e4 - 4 * e1 * e3 + 6 * e1**2 * e2 - 3 * e1**4
        loo = {"mean": mean + e1, "std": xr.ufuncs.sqrt(c2), "excess_kurtosis": c4 / c2**2 - 3.0}
        for name, theta in loo.items():
            err = jackknife_error(out[name], theta.rename({R_DIM: "jackknife"})).drop_attrs(deep=False)
            out[f"{name}_error"] = err.assign_attrs(
                attrs[name], long_name=f"jackknife standard error of the {attrs[name]['long_name']}"
            )
    return out


def fit_order_parameter(ds: xr.Dataset, errors: bool = False) -> xr.Dataset:
    """Power-law fit of the realization-mean Phi(t) at every sweep point.

    Parameters
    ----------
    ds : xarray.Dataset
        A run or sweep dataset with ``order_parameter``.
    errors : bool
        Also return ``exponent_error``, ``prefactor_error`` and ``sqrt_slope_error``: jackknife
        standard errors over realizations (each fit repeated on the mean of the other R - 1).

    Returns
    -------
    xarray.Dataset
        ``exponent`` b and ``prefactor`` A of Phi = A t^b, and ``sqrt_slope`` s of
        Phi = s t^(1/2), over the dims other than realization and time (see
        :func:`power_law_fit`).

    Examples
    --------
    >>> import membrane_nb
    >>> ds = membrane_nb.run("demo", N=8, realizations=2)
    >>> fit = fit_order_parameter(ds)
    >>> sorted(fit.data_vars), fit.exponent.attrs["long_name"]
    (['exponent', 'prefactor', 'sqrt_slope'], 'b in Phi = A t^b')
    """
    ds = to_model(ds)  # a physical-units copy is read back in model units
    tdim = "t_order_parameter"
    Phi = ds["order_parameter"]
    t = Phi[tdim].values
    names = ("exponent", "prefactor", "sqrt_slope")
    attrs = {
        "exponent": {"units": "1", "long_name": "b in Phi = A t^b"},
        "prefactor": {"units": "t0^-b", "long_name": "A in Phi = A t^b"},
        "sqrt_slope": {"units": "t0^-1/2", "long_name": "s in Phi = s t^(1/2)"},
    }

    def one(y):
        f = power_law_fit(t, y)
        return np.array([f[n] for n in names])

    def fits(mean):
        return xr.apply_ufunc(one, mean, input_core_dims=[[tdim]], output_core_dims=[["fit"]], vectorize=True)

    res = fits(Phi.mean(R_DIM))
    out = xr.Dataset({n: res.isel(fit=i, drop=True).assign_attrs(attrs[n]) for i, n in enumerate(names)})
    if errors:
        R = Phi.sizes[R_DIM]
        loo = fits(((Phi.sum(R_DIM) - Phi) / (R - 1)).rename({R_DIM: "jackknife"})) if R > 1 else None
        for i, n in enumerate(names):
            err = jackknife_error(out[n], loo.isel(fit=i, drop=True)) if loo is not None else out[n] * np.nan
            out[f"{n}_error"] = err.assign_attrs(attrs[n], long_name=f"jackknife standard error of {n}")
    return out


def cvv_zero_crossing(ds: xr.Dataset) -> xr.DataArray:
    """First lag at which the velocity correlation C_vv falls to zero, per direction and time.

    The crossing is interpolated linearly between the last lag with C > 0 and the first with
    C <= 0. ``velocity_correlation`` is already averaged over realizations (docs/model.md), so
    there is no error bar.

    Parameters
    ----------
    ds : xarray.Dataset
        With ``velocity_correlation`` (any sweep dims, t_velocity_correlation, direction, lag).

    Returns
    -------
    xarray.DataArray
        The crossing lag [cells along Y, bonds along a diagonal] over the dims other than
        ``lag``; NaN where C stays positive up to the largest lag.

    Examples
    --------
    C = 1, 0.5, -0.5 crosses zero half way between lags 1 and 2:

    >>> import xarray as xr
    >>> c = xr.DataArray([1.0, 0.5, -0.5], dims="lag", coords={"lag": [0, 1, 2]})
    >>> float(cvv_zero_crossing(xr.Dataset({"velocity_correlation": c})))
    1.5
    """
    ds = to_model(ds)  # a physical-units copy is read back in model units
    c = ds["velocity_correlation"]
    lag = c["lag"].values.astype(np.float64)

    def one(y):
        below = np.flatnonzero(y <= 0)
        if below.size == 0 or below[0] == 0:
            return np.nan if below.size == 0 else lag[0]
        k = below[0]
        return lag[k - 1] + (lag[k] - lag[k - 1]) * y[k - 1] / (y[k - 1] - y[k])

    out = xr.apply_ufunc(one, c, input_core_dims=[["lag"]], vectorize=True, output_dtypes=[np.float64])
    return out.assign_attrs(
        units="1", long_name="first zero crossing of C_vv (lag: cells along Y, bonds along a diagonal)"
    )


def proportional_fit(x: np.ndarray, y: np.ndarray, err: np.ndarray | None = None) -> tuple[float, float]:
    """Least-squares slope c of y = c x through the origin, and its standard error.

    Parameters
    ----------
    x, y : (K,) array
        Abscissae and values; non-finite points are left out.
    err : (K,) array, optional
        Standard errors of ``y``: a weighted fit (weights 1/err^2) whose error is
        1/sqrt(sum x^2/err^2), scaled up by sqrt(chi^2 / (K - 1)) when the points scatter more
        than their errors say (errors from a few realizations are themselves uncertain).
        Without them the error comes from the residuals.

    Returns
    -------
    (float, float)
        c and its standard error (NaN with fewer than two points).

    Examples
    --------
    >>> proportional_fit([1.0, 2.0, 4.0], [3.0, 6.0, 12.0])
    (3.0, 0.0)
    """
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    ok = np.isfinite(x) & np.isfinite(y)
    if err is not None:
        err = np.asarray(err, dtype=np.float64)
        ok &= np.isfinite(err) & (err > 0)
    if ok.sum() < 2:
        return np.nan, np.nan
    x, y = x[ok], y[ok]
    if err is not None:
        w = 1.0 / err[ok] ** 2
        c = float((w * x * y).sum() / (w * x * x).sum())
        chi2_dof = float((w * (y - c * x) ** 2).sum()) / (x.size - 1)
        return c, float(np.sqrt(max(1.0, chi2_dof) / (w * x * x).sum()))
    c = float((x * y).sum() / (x * x).sum())
    resid = y - c * x
    return c, float(np.sqrt((resid**2).sum() / (x.size - 1) / (x * x).sum()))


CELL_QUANTITIES = {
    "speed": ("a0/t0", "cell speed |V|"),
    "phi": ("1", "cell order -V_X / |V|"),
    "vx": ("a0/t0", "cell velocity V_X"),
    "vy": ("a0/t0", "cell velocity V_Y"),
    "traction_x": ("f0", "cell traction T_X = F_ave,X - c0 V_X"),
    "traction_y": ("f0", "cell traction T_Y = -c0 V_Y"),
}


def cell_quantity(ds: xr.Dataset, name: str) -> xr.DataArray:
    """One value per cell from a snapshot's velocities (``observe.snapshot``).

    Parameters
    ----------
    ds : xarray.Dataset
        A run dataset with ``velocity`` (realization, t_snapshot, cell, component).
    name : str
        One of ``CELL_QUANTITIES``: ``speed`` (``|V|``), ``phi`` = ``-V_X / |V|`` (0 for a cell at
        rest, the cell's share of the order parameter), ``vx``, ``vy``, or ``traction_x``,
        ``traction_y``: T = F_ave - c0 V, the traction by force balance (exact for the drift
        velocity, the default ``velocity: drift``; refused for PIV velocities, which include noise).

    Returns
    -------
    xarray.DataArray
        (realization, t_snapshot, cell), with ``units``, ``model_units`` and ``long_name``.

    Examples
    --------
    >>> import numpy as np, xarray as xr
    >>> v = xr.DataArray(np.array([[[[-3.0, 4.0]]]]), dims=("realization", "t_snapshot", "cell", "component"))
    >>> ds = xr.Dataset({"velocity": v.assign_coords(component=["x", "y"])})
    >>> cell_quantity(ds, "speed").item(), cell_quantity(ds, "phi").item()
    (5.0, 0.6)
    """
    if name not in CELL_QUANTITIES:
        raise ValueError(f"cell quantity must be one of {', '.join(CELL_QUANTITIES)}, got {name!r}")
    ds = to_model(ds)  # a physical-units copy is read back in model units
    v = ds["velocity"]
    vx, vy = v.sel(component="x", drop=True), v.sel(component="y", drop=True)
    speed = xr.ufuncs.hypot(vx, vy)
    if name == "speed":
        out = speed
    elif name == "phi":
        out = xr.where(speed > 0, -vx / speed.where(speed > 0, 1.0), 0.0)
    elif name in ("vx", "vy"):
        out = vx if name == "vx" else vy
    else:
        if not str(ds.attrs.get("velocity_definition", "drift")).startswith("drift"):
            raise ValueError(
                f"cell quantity {name} needs the drift velocity (observe.velocity: drift); this run has "
                f"{ds.attrs['velocity_definition'].split(':')[0]} velocities, which include the noise"
            )
        from .drives import row_force
        from .scene import stored_scene

        m = stored_scene(ds.attrs["scene_yaml"]).model
        row = np.arange(ds.sizes["cell"]) // m.N
        force_x = xr.DataArray(row_force(m)[row], dims="cell")  # the engine's F_ave, from the drive's entry
        out = force_x - m.c0 * vx if name == "traction_x" else -m.c0 * vy
    units, long_name = CELL_QUANTITIES[name]
    attrs = {"units": "1"} if units == "1" else {"units": "1", "model_units": units}  # as the observables
    return out.transpose(R_DIM, ..., "cell").drop_attrs(deep=False).assign_attrs(**attrs, long_name=long_name)


def summary_lines(ds: xr.Dataset) -> list[str]:
    """A few human-readable lines about a run dataset (physical units in brackets, see ``units``)."""
    ds = to_model(ds)  # a physical-units copy is read back in model units
    if "point_key" in ds.variables and ds["point_key"].ndim:  # a sweep's point file: its grid dims have length 1
        ds = ds.squeeze(list(ds["point_key"].dims), drop=False)
    lines = []
    R = ds.sizes.get("realization", 0)
    plural = "" if R == 1 else "s"
    lines.append(
        f"scene {ds.attrs.get('scene_name', '?')}: {R} realization{plural}, drive {ds.attrs.get('drive', '?')}"
    )
    if "order_parameter" in ds:
        Phi = ds["order_parameter"].mean("realization")
        fit = power_law_fit(Phi[Phi.dims[0]].values, Phi.values)
        lines.append(
            f"Phi(t) ~ A t^b: b = {fit['exponent']:.3f}, A = {fit['prefactor']:.4g}; "
            f"Phi = s t^(1/2) with s = {fit['sqrt_slope']:.4g} per t0^(1/2); Phi(t_end) = {float(Phi[-1]):.4f}"
        )
    if "row_velocity" in ds:
        v = -ds["row_velocity"].mean("realization")
        deep = min(10, v.sizes["row"] - 1)
        for t in v[v.dims[0]].values:
            row = v.sel({v.dims[0]: t})
            edge, unit = convert(float(row[0]), "a0/t0")
            lines.append(
                f"-<V_X> at t = {t:g}: row 0 {float(row[0]):.4g} ({edge:.3g} {unit}), row {deep} {float(row[deep]):.4g}"
            )
    if "traction" in ds:
        tr = ds["traction"]
        for layer in tr.layer.values:
            x = tr.sel(layer=layer)
            mean_x = float(x.sel(component="x").mean())
            lines.append(
                f"traction layer {layer}: <T_X> = {mean_x:.3g} ({convert(mean_x, 'f0', traction=True)[0]:.3g} Pa), "
                f"std T_X = {float(x.sel(component='x').std()):.3g}, std T_Y = {float(x.sel(component='y').std()):.3g}"
            )
    if "velocity_correlation" in ds:
        c = ds["velocity_correlation"]
        for t in c[c.dims[0]].values:
            cy = c.sel({c.dims[0]: t})
            lines.append(
                f"C_vv at t = {t:g}: y lag1 {float(cy.sel(direction='y')[1]):.3f}, "
                f"diag_p lag1 {float(cy.sel(direction='diag_p')[1]):.3f}"
            )
    if "stats_bond_updates_per_second" in ds.attrs:
        compile_s = ds.attrs.get("stats_compile_seconds")
        lines.append(
            f"kernel throughput {ds.attrs['stats_bond_updates_per_second']:.3g} bond-updates/s "
            f"({ds.attrs['stats_kernel_seconds']:.2f} s stepping"
            + (f", {compile_s:.2f} s compiling or loading kernels" if compile_s is not None else "")
            + f"), wall {ds.attrs['stats_wall_seconds']:.2f} s"
        )
    return lines


# what tidy tabulates for each observable: its statistics and how they are computed
TIDY = {
    "order_parameter": "mean and standard error over realizations of Phi(t) and phi_n(t)",
    "row_velocity": "mean and standard error over realizations of <V_X>_n(t)",
    "traction": "mean, std and excess kurtosis over realizations and columns, with jackknife errors",
    "velocity_correlation": "C_vv(k), pooled over realizations in the run (no error)",
    "fit": "the power-law fit of Phi(t) (exponent, prefactor, sqrt_slope), with jackknife errors",
}


def tidy(data: xr.Dataset | xr.DataTree, observable: str) -> pd.DataFrame:
    """The statistics of one observable as a long table: one row per number.

    For plotting with pandas or seaborn: one row per (grid point, time, row/layer/..., statistic),
    with the number in ``value`` and its standard error in ``error``.

    Parameters
    ----------
    data : xarray.Dataset or xarray.DataTree
        A run or sweep dataset (a point file, ``sweep.nc``, a Zarr store opened with xarray, a
        physical-units copy), or a finite-size tree (every group that has the observable; the
        table gets a column ``N``).
    observable : str
        One of ``stats.TIDY``: ``order_parameter``, ``row_velocity``, ``traction``,
        ``velocity_correlation``, or ``fit`` (:func:`fit_order_parameter`).

    Returns
    -------
    pandas.DataFrame
        Columns: the grid coordinates (``xi``, ``kappa_min``, ..., the per-point labels such as
        ``point_key``), the observable's own coordinates (its time as ``t``, then ``row``,
        ``layer``, ``component``, ``direction``, ``lag``, where it has them; empty where a
        variable lacks them), ``variable``, ``statistic`` (``mean``, ``std``,
        ``excess_kurtosis``, ``value``, ...), ``value``, ``error`` (NaN where there is none),
        ``realizations`` (the realizations that gave the number, NaN counted out) and
        ``model_units`` (``""`` for a pure number). In model units whatever the input's units.

    Examples
    --------
    >>> import membrane_nb
    >>> ds = membrane_nb.run("demo", N=8, realizations=3)
    >>> table = tidy(ds, "order_parameter")
    >>> list(table.columns)
    ['t', 'row', 'variable', 'statistic', 'value', 'error', 'realizations', 'model_units']
    >>> table[table.variable == "order_parameter"].shape[0] == ds.sizes["t_order_parameter"]
    True
    """
    import pandas as pd

    if observable not in TIDY:
        raise ValueError(f"tidy: observable must be one of {', '.join(TIDY)}, got {observable!r}")
    if isinstance(data, xr.DataTree):
        frames = []
        # the groups (the root repeats what they hold, over N), or the root of a tree without groups
        for node in [n for n in data.subtree if n is not data] or [data]:
            ds = node.to_dataset()  # with the coordinates the groups inherit from the root (the grid's)
            if _tidy_source(observable) in ds:
                part = _tidy_dataset(ds, observable)
                for key in ("N",):  # a group of a tree over a shape key: its value as a column
                    if key in ds.attrs:
                        part.insert(0, key, ds.attrs[key])
                frames.append(part)
        if not frames:
            raise ValueError(f"tidy: no group of the tree has {_tidy_source(observable)}")
        return pd.concat(frames, ignore_index=True)
    if _tidy_source(observable) not in data:
        raise ValueError(f"tidy: the dataset has no {_tidy_source(observable)} (observe.{_tidy_source(observable)})")
    return _tidy_dataset(data, observable)


def _tidy_source(observable: str) -> str:
    return "order_parameter" if observable == "fit" else observable


def _tidy_dataset(ds: xr.Dataset, observable: str) -> pd.DataFrame:
    import pandas as pd

    ds = to_model(ds)
    # every statistic as (variable, statistic, value, error, realizations)
    parts: list[tuple[str, str, xr.DataArray, xr.DataArray | None, xr.DataArray | None]] = []
    if observable in ("order_parameter", "row_velocity"):
        names = ("order_parameter", "row_order_parameter") if observable == "order_parameter" else (observable,)
        for name in names:
            if name not in ds:
                continue
            da = ds[name]
            n = da.count(R_DIM)
            sem = da.std(R_DIM, ddof=1) / np.sqrt(n.where(n > 1))
            parts.append((name, "mean", da.mean(R_DIM), sem, n))
    elif observable == "traction":
        m = traction_moments(ds, errors=ds.sizes[R_DIM] > 1)
        n = ds["traction"].isel(column=0, drop=True).count(R_DIM)
        for stat in ("mean", "std", "excess_kurtosis"):
            parts.append(("traction", stat, m[stat], m.get(f"{stat}_error"), n))
    elif observable == "velocity_correlation":
        parts.append(("velocity_correlation", "value", ds["velocity_correlation"], None, None))
    else:  # fit
        fit = fit_order_parameter(ds, errors=ds.sizes[R_DIM] > 1)
        n = ds["order_parameter"].isel(t_order_parameter=0, drop=True).count(R_DIM)
        for stat in ("exponent", "prefactor", "sqrt_slope"):
            parts.append(("order_parameter", stat, fit[stat], fit.get(f"{stat}_error"), n))
    time = f"t_{_tidy_source(observable)}"
    frames = []
    for variable, statistic, value, error, count in parts:
        table = xr.Dataset(
            {
                "value": value.drop_attrs(deep=False),
                "error": (xr.full_like(value, np.nan) if error is None else error).drop_attrs(deep=False),
                "realizations": (xr.full_like(value, np.nan) if count is None else count.astype(np.float64)),
            }
        )
        scalar = not table.dims  # a run's fit: one row
        table = table.expand_dims("_one") if scalar else table
        # rows in the order of the variable's dims (grid axes first), whatever order the dataset has them in
        frame = table.to_dataframe(dim_order=["_one"] if scalar else list(value.dims)).reset_index()
        frame = frame.drop(columns=["_one"]) if scalar else frame
        frame.insert(len(frame.columns) - 3, "variable", variable)
        frame.insert(len(frame.columns) - 3, "statistic", statistic)
        units = ds[variable].attrs.get("model_units", "") if statistic != "excess_kurtosis" else ""
        if observable == "fit":
            units = {"exponent": "", "prefactor": "t0^-b", "sqrt_slope": "t0^-1/2"}[statistic]
        frame["model_units"] = units
        frames.append(frame.rename(columns={time: "t"}))
    out = pd.concat(frames, ignore_index=True)
    # the columns in order: grid coordinates and labels, the observable's own, then the numbers
    numbers = ["variable", "statistic", "value", "error", "realizations", "model_units"]
    own = [c for c in ("t", "row", "layer", "column", "component", "direction", "lag") if c in out.columns]
    grid = [c for c in out.columns if c not in numbers and c not in own]
    return out[grid + own + numbers]

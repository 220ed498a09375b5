"""Summary statistics of run datasets, for notebooks and the command line."""

from __future__ import annotations

import numpy as np
import xarray as xr

from .units import convert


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


def traction_moments(ds: xr.Dataset, over: tuple[str, ...] = ("realization", "column")) -> xr.Dataset:
    """Mean, standard deviation and excess kurtosis of the traction per layer and component.

    Parameters
    ----------
    ds : xarray.Dataset
        With ``traction`` (any leading sweep dims, then realization, t_traction, layer, column,
        component).
    over : tuple of str
        The dims pooled into each sample.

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
    t = ds["traction"]
    mean = t.mean(over)
    d = t - mean
    m2 = (d**2).mean(over)
    m4 = (d**4).mean(over)
    units = {k: t.attrs[k] for k in ("units", "model_units") if k in t.attrs} or {"units": "f0"}
    out = xr.Dataset(
        {
            "mean": mean.assign_attrs(**units, long_name="mean traction"),
            "std": np.sqrt(m2).assign_attrs(**units, long_name="traction std"),
            "excess_kurtosis": (m4 / m2**2 - 3.0).assign_attrs(units="1", long_name="excess kurtosis"),
        }
    )
    return out


def fit_order_parameter(ds: xr.Dataset) -> xr.Dataset:
    """Power-law fit of the realization-mean Phi(t) at every sweep point.

    Parameters
    ----------
    ds : xarray.Dataset
        A run or sweep dataset with ``order_parameter``.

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
    Phi = ds["order_parameter"].mean("realization")
    tdim = "t_order_parameter"
    t = Phi[tdim].values

    def one(y):
        f = power_law_fit(t, y)
        return np.array([f["exponent"], f["prefactor"], f["sqrt_slope"]])

    res = xr.apply_ufunc(one, Phi, input_core_dims=[[tdim]], output_core_dims=[["fit"]], vectorize=True)
    return xr.Dataset(
        {
            "exponent": res.isel(fit=0).assign_attrs(units="1", long_name="b in Phi = A t^b"),
            "prefactor": res.isel(fit=1).assign_attrs(units="t0^-b", long_name="A in Phi = A t^b"),
            "sqrt_slope": res.isel(fit=2).assign_attrs(units="t0^-1/2", long_name="s in Phi = s t^(1/2)"),
        }
    )


def summary_lines(ds: xr.Dataset) -> list[str]:
    """A few human-readable lines about a run dataset (physical units in brackets, see ``units``)."""
    lines = []
    R = ds.sizes.get("realization", 0)
    lines.append(f"scene {ds.attrs.get('scene_name', '?')}: {R} realizations, drive {ds.attrs.get('drive', '?')}")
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

"""Summary statistics of run datasets, for notebooks and the command line."""

from __future__ import annotations

import numpy as np
import xarray as xr


def mean_sem(da: xr.DataArray, dim: str = "realization") -> xr.Dataset:
    """Mean and standard error of the mean over ``dim``.

    Returns
    -------
    xarray.Dataset with ``mean`` and ``sem`` (sem is NaN for a single sample).
    """
    n = da.sizes[dim]
    mean = da.mean(dim)
    sem = da.std(dim, ddof=1) / np.sqrt(n) if n > 1 else xr.full_like(mean, np.nan)
    return xr.Dataset({"mean": mean, "sem": sem})


def power_law_fit(t: np.ndarray, y: np.ndarray) -> dict[str, float]:
    """Fit y = A t^b on t > 0, y > 0 (least squares in log-log), and y = s t^(1/2) through the origin.

    Returns
    -------
    dict with ``exponent`` b, ``prefactor`` A, ``sqrt_slope`` s (least
    squares of y against t^(1/2)), ``points`` used.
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


def summary_lines(ds: xr.Dataset) -> list[str]:
    """A few human-readable lines about a run dataset."""
    lines = []
    R = ds.sizes.get("realization", 0)
    lines.append(f"scene {ds.attrs.get('scene_name', '?')}: {R} realizations, drive {ds.attrs.get('drive', '?')}")
    if "Phi" in ds:
        Phi = ds["Phi"].mean("realization")
        fit = power_law_fit(Phi[Phi.dims[0]].values, Phi.values)
        lines.append(
            f"Phi(t) ~ A t^b: b = {fit['exponent']:.3f}, A = {fit['prefactor']:.4g}; "
            f"Phi = s t^(1/2) with s = {fit['sqrt_slope']:.4g} per t0^(1/2); Phi(t_end) = {float(Phi[-1]):.4f}"
        )
    if "vx_row" in ds:
        v = -ds["vx_row"].mean("realization")
        for t in v[v.dims[0]].values:
            row = v.sel({v.dims[0]: t})
            lines.append(
                f"-<V_X> at t = {t:g}: row 0 {float(row[0]):.4g}, row 10 {float(row[min(10, row.size - 1)]):.4g}"
            )
    if "traction" in ds:
        tr = ds["traction"]
        for layer in tr.layer.values:
            x = tr.sel(layer=layer)
            lines.append(
                f"traction layer {layer}: <T_X> = {float(x.sel(component='x').mean()):.3g}, "
                f"std T_X = {float(x.sel(component='x').std()):.3g}, std T_Y = {float(x.sel(component='y').std()):.3g}"
            )
    if "cvv" in ds:
        c = ds["cvv"]
        for t in c[c.dims[0]].values:
            cy = c.sel({c.dims[0]: t})
            lines.append(
                f"C_vv at t = {t:g}: y lag1 {float(cy.sel(direction='y')[1]):.3f}, "
                f"diag_p lag1 {float(cy.sel(direction='diag_p')[1]):.3f}"
            )
    if "stats_bond_updates_per_second" in ds.attrs:
        lines.append(
            f"kernel throughput {ds.attrs['stats_bond_updates_per_second']:.3g} bond-updates/s, "
            f"wall {ds.attrs['stats_wall_seconds']:.2f} s"
        )
    return lines

"""What every picture shares: matplotlib on demand, labels from a variable's attributes, writing PNGs.

No statistics here: the values drawn come from :mod:`membrane_nb.stats`.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import xarray as xr

from ..files import atomic_write
from ..params import SceneError

# PNG resolution of every figure
DPI = 110


def plt_():
    """matplotlib's pyplot on the Agg backend, or a one-line :class:`SceneError` without the extra."""
    try:
        import matplotlib
    except ImportError:  # pragma: no cover - exercised only without the extra
        raise SceneError("membrane-nb figures needs matplotlib: pip install 'membrane_nb[plot]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def unit_of(attrs: Mapping) -> str:
    """The unit to print for a variable: its model unit, else its CF unit unless dimensionless."""
    unit = attrs.get("model_units") or attrs.get("units") or ""
    return "" if unit == "1" else str(unit)


def label(da: xr.DataArray, prefix: str = "", width: int = 44) -> str:
    """An axis label from a variable's ``long_name`` and units: ``long name [unit]``, wrapped.

    Examples
    --------
    >>> import xarray as xr
    >>> label(xr.DataArray(0.0, attrs={"long_name": "traction std", "units": "1", "model_units": "f0"}), "T_X: ")
    'T_X: traction std [f0]'
    """
    name = da.attrs.get("long_name", da.name or "")
    unit = unit_of(da.attrs)
    text = f"{prefix}{name}" + (f" [{unit}]" if unit else "")
    return textwrap.fill(text, width)


def at_time(t, coord: xr.DataArray | None = None) -> str:
    """``t = 500 t0``: an observation time with the unit of its coordinate ``coord`` (default t0).

    Examples
    --------
    >>> import xarray as xr
    >>> at_time(500.0), at_time(1.5, xr.DataArray([1.5], attrs={"units": "h"}))
    ('t = 500 t0', 't = 1.5 h')
    """
    unit = unit_of(coord.attrs) if coord is not None else "t0"
    return f"t = {fmt(t)} {unit or 't0'}"


def save_all(figs: dict, out_dir: Path, stem: str, plt) -> list[Path]:
    """Write each figure of ``figs`` (name -> Figure) as ``out_dir/STEM_NAME.png``; returns the paths.

    ``out_dir`` is created only now, when there is something to write, and removed again if it
    was created here and nothing could be written into it.
    """
    created = not out_dir.exists()
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    try:
        for name, fig in figs.items():
            path = out_dir / f"{stem}_{name}.png"
            if fig.get_layout_engine() is None:
                fig.tight_layout()
            with atomic_write(path) as tmp:
                fig.savefig(tmp, dpi=DPI, format="png")
            plt.close(fig)
            written.append(path)
    except BaseException:
        for fig in figs.values():
            plt.close(fig)
        if created and not any(out_dir.iterdir()):
            out_dir.rmdir()
        raise
    return written


def parse_selection(items: list[str] | None) -> dict[str, str]:
    """``["xi=5", "layer=4"]`` -> ``{"xi": "5", "layer": "4"}``; a malformed item is a one-line error."""
    out: dict[str, str] = {}
    for item in items or []:
        dim, sep, value = item.partition("=")
        dim, value = dim.strip(), value.strip()
        if not sep or not dim or not value:
            raise SceneError(f"--select {item!r}: expected DIM=VALUE, for example --select xi=5")
        if dim in out:
            raise SceneError(f"--select {dim}: given twice")
        out[dim] = value
    return out


def select(ds: xr.Dataset, selection: Mapping[str, str], allowed) -> xr.Dataset:
    """``ds`` at the labels of ``selection`` (one value per dim: the dim is dropped).

    Only the dims in ``allowed`` that ``ds`` has may be selected. A numeric label matches a
    coordinate value within a relative 1e-9; a ``kappa`` axis is selected by its index (the
    values of kappa_min and kappa_max are listed in the error).
    """
    dims = [d for d in allowed if d in ds.dims and d in ds.coords]
    for dim, text in selection.items():
        if dim not in dims:
            raise SceneError(f"--select {dim}: not a dimension that can be selected here (allowed: {', '.join(dims)})")
        values = ds[dim].values
        if values.dtype.kind in "iuf":
            try:
                wanted = float(text)
            except ValueError:
                wanted = None
            hit: np.ndarray | list[int] = (
                np.flatnonzero(np.isclose(values.astype(np.float64), wanted, rtol=1e-9, atol=0))
                if wanted is not None
                else []
            )
        else:
            hit = np.flatnonzero(values.astype(str) == text)
        if len(hit) != 1:
            more = "; repeat --select for each dimension" if "," in text else ""
            raise SceneError(f"--select {dim}={text}: no such value (allowed: {value_list(ds, dim)}){more}")
        ds = ds.isel({dim: int(hit[0])})
    return ds


def fmt(v) -> str:
    """A coordinate value as a user would type it: ``5`` for 5.0, strings as they are."""
    return f"{v:g}" if isinstance(v, (int, float, np.integer, np.floating)) else str(v)


def value_list(ds: xr.Dataset, dim: str) -> str:
    """The values of a dimension as a user would type them (a kappa axis: index and range)."""
    if dim == "kappa" and "kappa_min" in ds.coords:
        return ", ".join(
            f"{i} ([{lo:g}, {hi:g}])"
            for i, lo, hi in zip(ds[dim].values, ds["kappa_min"].values, ds["kappa_max"].values, strict=True)
        )
    return ", ".join(fmt(v) for v in ds[dim].values)


def tick_labels(ds: xr.Dataset, dim: str) -> list[str]:
    """One label per value of a grid dimension (a kappa axis: ``[kappa_min, kappa_max]``)."""
    if dim == "kappa" and "kappa_min" in ds.coords:
        return [f"[{lo:g}, {hi:g}]" for lo, hi in zip(ds["kappa_min"].values, ds["kappa_max"].values, strict=True)]
    return [fmt(v) for v in ds[dim].values]


def grid_label(ds: xr.Dataset, dim: str) -> str:
    """The axis label of a grid dimension from its coordinate's long name and units."""
    if dim == "kappa" and "kappa_min" in ds.coords:
        unit = unit_of(ds["kappa_min"].attrs)
        return "stiffness range [kappa_min, kappa_max]" + (f" [{unit}]" if unit else "")
    return f"{dim}: " + label(ds[dim])


def fixed_note(ds, dims: list[str]) -> str:
    """``xi = 5, sigma = 0.2`` for the grid dims that are scalar coordinates of ``ds`` (one value here)."""
    parts = []
    for d in dims:
        if d not in ds.coords or ds[d].ndim:
            continue
        if d == "kappa" and "kappa_min" in ds.coords:
            parts.append(f"kappa in [{ds['kappa_min'].item():g}, {ds['kappa_max'].item():g}]")
        else:
            parts.append(f"{d} = {fmt(ds[d].item())}")
    return ", ".join(parts)

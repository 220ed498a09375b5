"""Figures of a sweep: summary statistics against its grid (``membrane-nb figures sweep.nc``).

One grid dimension that varies: each statistic against it, with jackknife error bars over
realizations. Two or more: heat maps over the last two, one panel per value of the others (at
most :data:`MAX_PANELS`; ``--select`` fixes dimensions). Every value drawn is the output of a
:mod:`membrane_nb.stats` function, at the last observation time unless ``--select t_...=``
chooses another:

- ``traction``: mean, std and excess kurtosis per layer and component (``traction_moments``);
- ``order_parameter``: b and A of Phi = A t^b and s of Phi = s t^(1/2) (``fit_order_parameter``);
- ``velocity_correlation``: the first zero crossing per direction (``cvv_zero_crossing``; the
  observable is a realization average, so no error bars);
- ``row_velocity``: <V_X> of chosen rows (``mean_sem``).

A sweep over ``N`` (a tree) adds the finite-size figure: s and b against 1/N with the fit s = c/N.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import xarray as xr

from ..params import SceneError
from ..stats import cvv_zero_crossing, fit_order_parameter, mean_sem, proportional_fit, traction_moments
from .common import at_time, fixed_note, fmt, grid_label, label, plt_, select, tick_labels

# the most panels one figure of heat maps gets; beyond, --select must fix dimensions
MAX_PANELS = 16
# the most lines (combinations of the other grid dims) in the finite-size figure
MAX_LINES = 8

NEEDS = {
    "traction statistics": ("traction", "observe.traction"),
    "the Phi(t) fit": ("order_parameter", "observe.order_parameter"),
    "the C_vv zero crossing": ("velocity_correlation", "observe.velocity_correlation"),
    "row velocities": ("row_velocity", "observe.row_velocity"),
}
FIT_NAMES = ("exponent", "prefactor", "sqrt_slope")
# what --select may fix besides the grid dims (Phi's time dim is the fit's own axis)
SELECTABLE = ("t_traction", "t_row_velocity", "t_velocity_correlation", "layer", "component", "direction")
# the figures (by the start of their names) each of SELECTABLE applies to; a grid dim applies to all
APPLIES = {
    "traction": ("t_traction", "layer", "component"),
    "Phi_": (),
    "cvv_zero": ("t_velocity_correlation", "direction"),
    "row_velocity": ("t_row_velocity",),
    "finite_size": (),
}


class Skip(Exception):
    """A figure kind that has its variable but cannot be drawn from it (the message says why)."""


def needs_message() -> str:
    return "; ".join(f"{what} need {var} ({key})" for what, (var, key) in NEEDS.items())


def _last_time(da, tdim: str):
    """``da`` at the last value of its time dim ``tdim`` (unless --select chose one), and that time."""
    if tdim in da.dims:
        da = da.isel({tdim: -1})
    return da, (float(da[tdim]) if tdim in da.coords and da[tdim].ndim == 0 else None)


def _restore(data, dims: tuple[str, ...]):
    """``data`` with each of ``dims`` that --select made a scalar coordinate a dim of length 1 again."""
    scalar = [d for d in dims if d in data.coords and d not in data.dims]
    return data.expand_dims(scalar) if scalar else data


def _at(t) -> str:
    return f" at {at_time(t)}" if t is not None else ""


class Plan:
    """The grid of a sweep dataset once ``--select`` is applied: which dims vary and how they are drawn."""

    def __init__(self, ds: xr.Dataset, selection: dict[str, str]):
        grid = ds.attrs.get("grid_dims", "").split()
        ds = select(ds, selection, allowed=[*grid, *SELECTABLE])
        ones = {d: 0 for d in grid if d in ds.dims and ds.sizes[d] == 1}
        self.ds = ds.isel(ones)
        self.grid = grid
        self.varying = [d for d in grid if d in self.ds.dims]
        if not self.varying:
            key = self.ds["point_key"].item() if "point_key" in self.ds else "<key>"
            raise SceneError(
                "--select leaves a single grid point: nothing to draw against (membrane-nb figures draws its "
                f"point file point-{key}.nc, beside the sweep file, as a run)"
            )
        self.fixed = fixed_note(self.ds, grid)
        self.R = self.ds.sizes.get("realization", 0)
        self.heat: tuple[str, str] | None  # with two or more varying dims
        if len(self.varying) == 1:
            self.x, self.heat, self.extra = self.varying[0], None, []
        else:
            self.x = None
            self.heat = (self.varying[-2], self.varying[-1])  # (rows of the map, columns of the map)
            self.extra = self.varying[:-2]

    def note(self, errors: bool = True) -> str:
        parts = [self.fixed] if self.fixed else []
        if errors and self.x:
            parts.append(
                f"error bars: jackknife over {self.R} realizations" if self.R > 1 else "one realization: no error bars"
            )
        return "; ".join(p for p in parts if p)

    def check_panels(self, name: str, values: xr.DataArray, per_panel: list[str]) -> None:
        dims = [*self.extra, *per_panel]
        n = math.prod(values.sizes[d] for d in dims)
        if n > MAX_PANELS:
            sizes = " x ".join(f"{d} {values.sizes[d]}" for d in dims)
            first = dims[0]
            raise SceneError(
                f"{name}: {n} heat-map panels ({sizes}) exceed {MAX_PANELS}; fix some with --select, "
                f"for example --select {first}={tick_value(values, first)}"
            )


def file_name(name: str, selection: dict[str, str], rows: list[int] | None = None) -> str:
    """What follows the sweep's name in the file name of figure ``name``: the choices that apply to it.

    Each ``--select`` item that changes the figure, as ``DIMVALUE`` in the order given: a grid
    dim for every figure, the others (:data:`SELECTABLE`) only for the figures :data:`APPLIES`
    names; then ``rows0-5-10`` (``--rows``) for the row-velocity figure with a panel per row (a heat
    map per row is named by its row already). Figures of different choices never share a name.

    Examples
    --------
    >>> sel = {"xi": "5", "t_row_velocity": "300", "layer": "4"}
    >>> file_name("traction_std_x_t50", sel), file_name("row_velocity_t300", sel, rows=[10, 0, 5, 0])
    ('xi5_layer4_traction_std_x_t50', 'xi5_t_row_velocity300_rows0-5-10_row_velocity_t300')
    >>> file_name("row_velocity_row0_t300", sel, rows=[0, 5]), file_name("Phi_fit", {})
    ('xi5_t_row_velocity300_row_velocity_row0_t300', 'Phi_fit')
    """
    applies = next((dims for start, dims in APPLIES.items() if name.startswith(start)), SELECTABLE)
    tags = [f"{dim}{value}" for dim, value in selection.items() if dim not in SELECTABLE or dim in applies]
    if rows and name.startswith("row_velocity") and not name.startswith("row_velocity_row"):
        tags.append("rows" + "-".join(str(r) for r in sorted(set(rows))))
    return "_".join([*tags, name])


def tick_value(da, dim: str) -> str:
    """The first value of ``dim`` as ``--select`` takes it (a kappa axis: its index, 0)."""
    return fmt(da[dim].values[0])


# -- drawing primitives -------------------------------------------------------------------------------


def _x_positions(plan: Plan, da) -> np.ndarray:
    values = da[plan.x].values
    return np.arange(values.size) if plan.x == "kappa" or values.dtype.kind not in "iuf" else values


def _lines(plan: Plan, ax, da, err, **kw):
    """One line of ``da`` against the grid dim, with error bars ``err`` (None: without)."""
    x = _x_positions(plan, da)
    ax.errorbar(x, da.values, yerr=None if err is None else err.values, marker="o", ms=4, capsize=3, **kw)
    if plan.x == "kappa" or da[plan.x].values.dtype.kind not in "iuf":
        ax.set_xticks(x, tick_labels(da, plan.x), fontsize=7)
    ax.set_xlabel(grid_label(plan.ds, plan.x), fontsize=8)


def _heatmaps(plan: Plan, plt, values, errors, per_panel: list[str], cbar_label: str, title: str):
    """Heat maps of ``values`` over the two map dims, one panel per value of the other dims."""
    assert plan.heat is not None  # heat maps only where two or more grid dims vary
    ydim, xdim = plan.heat
    dims = [*plan.extra, *per_panel]
    vals = values.transpose(*dims, ydim, xdim)
    errs = errors.transpose(*dims, ydim, xdim) if errors is not None else None
    combos = list(itertools.product(*(range(vals.sizes[d]) for d in dims)))
    ncols = min(len(combos), 4)
    nrows = math.ceil(len(combos) / ncols)
    ny, nx = vals.sizes[ydim], vals.sizes[xdim]
    fig, axes = plt.subplots(
        nrows, ncols, figsize=(max(6.0, 1.2 + 2.9 * ncols), 1.0 + 2.5 * nrows), squeeze=False, layout="constrained"
    )
    finite = vals.values[np.isfinite(vals.values)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if lo < 0 < hi:
        m = max(-lo, hi)
        cmap, vmin, vmax = "RdBu_r", -m, m
    else:
        cmap, vmin, vmax = "viridis", lo, hi if hi > lo else lo + 1e-300
    dark_ends = cmap == "RdBu_r"  # a diverging map is dark at both ends, viridis only at the low end
    mesh = None
    for k, (ax, combo) in enumerate(zip(axes.flat, combos, strict=False)):
        where = dict(zip(dims, combo, strict=True))
        v = vals.isel(where)
        mesh = ax.pcolormesh(
            np.arange(nx + 1) - 0.5, np.arange(ny + 1) - 0.5, v.values, cmap=cmap, vmin=vmin, vmax=vmax
        )
        ax.set_xticks(range(nx), tick_labels(vals, xdim), fontsize=7)
        ax.set_yticks(range(ny), tick_labels(vals, ydim), fontsize=7)
        if k // ncols == nrows - 1 or k + ncols >= len(combos):  # the lowest panel of its column
            ax.set_xlabel(grid_label(plan.ds, xdim), fontsize=7)
        if k % ncols == 0:
            ax.set_ylabel(grid_label(plan.ds, ydim), fontsize=7)
        if dims:
            ax.set_title(fixed_note(v, dims) or ", ".join(f"{d} {v[d].item()}" for d in dims), fontsize=7)
        if nx * ny <= 36:
            e = errs.isel(where).values if errs is not None else None
            for (j, i), value in np.ndenumerate(v.values):
                if not np.isfinite(value):
                    continue
                text = f"{value:.3g}" + (f"\n±{e[j, i]:.2g}" if e is not None and np.isfinite(e[j, i]) else "")
                shade = (value - vmin) / (vmax - vmin) if vmax > vmin else 0.5
                light = 0.25 < shade < 0.75 if dark_ends else shade > 0.5
                ax.text(i, j, text, ha="center", va="center", fontsize=6, color="k" if light else "w")
    for ax in list(axes.flat)[len(combos) :]:
        ax.set_visible(False)
    fig.colorbar(mesh, ax=axes, label=cbar_label, shrink=0.9)
    fig.suptitle(title, fontsize=8)
    return fig


def _title(what: str, plan: Plan, errors_drawn: bool) -> str:
    note = plan.note(errors_drawn)
    return what + (f"\n({note})" if note else "")


# -- one figure kind per observable ---------------------------------------------------------------------


def traction(plan: Plan, plt) -> dict:
    m, t = _last_time(traction_moments(plan.ds, errors=True), "t_traction")
    m = _restore(m, ("layer", "component"))
    stats = ("mean", "std", "excess_kurtosis")
    layers, comps = m["layer"].values, m["component"].values
    tag = f"_t{t:g}" if t is not None else ""
    if plan.x is not None:
        fig, axes = plt.subplots(
            len(comps), 3, figsize=(11, 2.9 * len(comps) + 0.6), squeeze=False, layout="constrained"
        )
        for ci, comp in enumerate(comps):
            for si, stat in enumerate(stats):
                ax = axes[ci, si]
                for layer in layers:
                    at = {"layer": layer, "component": comp}
                    _lines(plan, ax, m[stat].sel(at), m[f"{stat}_error"].sel(at), label=f"layer {layer}")
                ax.set_ylabel(label(m[stat], f"T_{str(comp).upper()}: ", width=34), fontsize=8)
        axes[0, 0].legend(fontsize=7)
        fig.suptitle(_title(f"traction{_at(t)}", plan, True), fontsize=9)
        return {f"traction{tag}": fig}
    out = {}
    plan.check_panels("traction", m["mean"].isel(component=0), ["layer"])
    for stat in stats:
        for comp in comps:
            v, e = m[stat].sel(component=comp), m[f"{stat}_error"].sel(component=comp)
            cbar = label(m[stat], f"T_{str(comp).upper()}: ")
            title = _title(f"{cbar.splitlines()[0]}{_at(t)} (±: jackknife over {plan.R} realizations)", plan, False)
            out[f"traction_{stat}_{comp}{tag}"] = _heatmaps(plan, plt, v, e, ["layer"], cbar, title)
    return out


def order_parameter(plan: Plan, plt) -> dict:
    f = fit_order_parameter(plan.ds, errors=True)
    if not np.isfinite(f["exponent"].values).any():
        raise Skip(
            "the Phi(t) fit needs order_parameter at two or more times t > 0 with Phi > 0 "
            "(observe.order_parameter.every or times)"
        )
    if plan.x is not None:
        fig, axes = plt.subplots(1, 3, figsize=(11, 3.4), squeeze=False, layout="constrained")
        for ax, name in zip(axes[0], FIT_NAMES, strict=True):
            _lines(plan, ax, f[name], f[f"{name}_error"])
            ax.set_ylabel(label(f[name], width=34), fontsize=8)
        fig.suptitle(_title("fits of the realization-mean Phi(t)", plan, True), fontsize=9)
        return {"Phi_fit": fig}
    plan.check_panels("Phi fit", f["exponent"], [])
    out = {}
    for name in FIT_NAMES:
        title = _title(f"{f[name].attrs['long_name']} (±: jackknife over {plan.R} realizations)", plan, False)
        out[f"Phi_{name}"] = _heatmaps(plan, plt, f[name], f[f"{name}_error"], [], label(f[name]), title)
    return out


def velocity_correlation(plan: Plan, plt) -> dict:
    z, t = _last_time(cvv_zero_crossing(plan.ds), "t_velocity_correlation")
    z = _restore(z, ("direction",))
    tag = f"_t{t:g}" if t is not None else ""
    max_lag = int(plan.ds["lag"].values.max())
    if not np.isfinite(z.values).any():
        raise Skip(f"the C_vv zero crossing: C_vv stays above zero up to the largest lag ({max_lag}) everywhere")
    what = f"C_vv zero crossing{_at(t)} (C_vv is averaged over realizations in the run: no error bars)"
    if not np.isfinite(z.values).all():
        what += f"\nmissing: no crossing up to lag {max_lag}"
    if plan.x is not None:
        fig, ax = plt.subplots(figsize=(5.5, 3.8), layout="constrained")
        for d in z["direction"].values:
            _lines(plan, ax, z.sel(direction=d), None, label=str(d))
        ax.set_ylabel(label(z), fontsize=8)
        ax.legend(fontsize=7, title="direction", title_fontsize=7)
        fig.suptitle(_title(what, plan, False), fontsize=8)
        return {f"cvv_zero{tag}": fig}
    plan.check_panels("C_vv zero crossing", z, ["direction"])
    return {f"cvv_zero{tag}": _heatmaps(plan, plt, z, None, ["direction"], label(z), _title(what, plan, False))}


def default_rows(n_rows: int) -> list[int]:
    """Rows 0, N/8 and N/4: the edge and two depths inside the front's reach."""
    return sorted({0, n_rows // 8, n_rows // 4})


def row_velocity(plan: Plan, plt, rows: list[int] | None) -> dict:
    all_rows = plan.ds["row"].values
    rows = default_rows(all_rows.size) if rows is None else sorted(set(rows))
    missing = [r for r in rows if r not in all_rows]
    if missing:
        raise SceneError(f"--rows {missing[0]}: no such row (rows {all_rows.min()}..{all_rows.max()})")
    v = plan.ds["row_velocity"]
    ms, t = _last_time(mean_sem(v.sel(row=rows)), "t_row_velocity")
    tag = f"_t{t:g}" if t is not None else ""
    if plan.x is not None:  # a panel per row: the velocity falls by orders of magnitude from the edge inwards
        fig, axes = plt.subplots(
            1, len(rows), figsize=(max(5.5, 3.6 * len(rows)), 3.6), squeeze=False, layout="constrained"
        )
        for ax, r in zip(axes[0], rows, strict=True):
            _lines(plan, ax, ms["mean"].sel(row=r), ms["sem"].sel(row=r))
            ax.set_title(f"row {r}", fontsize=8)
        axes[0, 0].set_ylabel(label(v), fontsize=8)
        what = f"row velocity{_at(t)} (error bars: standard error over {plan.R} realizations)"
        fig.suptitle(_title(what, plan, False), fontsize=8)
        return {f"row_velocity{tag}": fig}
    mean = ms["mean"].assign_attrs(v.attrs)
    plan.check_panels("row velocity", mean.isel(row=0), [])
    out = {}
    for r in rows:  # a figure per row: the velocity falls by orders of magnitude from the edge inwards
        title = _title(f"{v.attrs.get('long_name', 'row velocity')}, row {r}{_at(t)} (±: standard error)", plan, False)
        m, e = mean.sel(row=r), ms["sem"].sel(row=r)
        out[f"row_velocity_row{r}{tag}"] = _heatmaps(plan, plt, m, e, [], label(v), title)
    return out


def finite_size(root: xr.Dataset, plt, selection: dict[str, str]) -> dict:
    """s and b of Phi(t) against 1/N, with the weighted fit s = c / N, from the root of an N tree."""
    grid = root.attrs.get("grid_dims", "").split()
    ds = select(root, {k: v for k, v in selection.items() if k in grid}, allowed=grid)
    if "N" not in ds.dims or ds.sizes["N"] < 2 or "order_parameter" not in ds:
        return {}
    f = fit_order_parameter(ds, errors=True)
    others = [str(d) for d in f["sqrt_slope"].dims if d != "N"]
    combos = list(itertools.product(*(range(f.sizes[d]) for d in others)))
    if len(combos) > MAX_LINES:
        raise SceneError(
            f"finite-size figure: {len(combos)} lines (one per value of {', '.join(others)}) exceed {MAX_LINES}; "
            f"fix some with --select, for example --select {others[0]}={tick_value(f, others[0])}"
        )
    inv = 1.0 / ds["N"].values.astype(np.float64)
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), layout="constrained")
    for combo in combos:
        at = dict(zip(others, combo, strict=True))
        tag = fixed_note(f.isel(at), others)
        s, se = f["sqrt_slope"].isel(at), f["sqrt_slope_error"].isel(at)
        bar = axes[0].errorbar(inv, s.values, yerr=se.values, fmt="o", ms=4, capsize=3, label=tag or "fit at each N")
        c, ce = proportional_fit(inv, s.values, se.values)
        if np.isfinite(c):
            x = np.linspace(0, 1.1 * inv.max(), 50)
            fit = f"s = ({c:.4f} ± {ce:.4f}) / N" + (f", {tag}" if tag else "")
            axes[0].plot(x, c * x, "-", lw=1, color=bar[0].get_color(), label=fit)
        for ax, name in zip(axes[1:], ("prefactor", "exponent"), strict=True):
            y, e = f[name].isel(at), f[f"{name}_error"].isel(at)
            ax.errorbar(inv, y.values, yerr=e.values, fmt="o", ms=4, capsize=3, label=tag or None)
    for ax, name in zip(axes, ("sqrt_slope", "prefactor", "exponent"), strict=True):
        ax.set_ylabel(label(f[name]), fontsize=8)
    axes[2].axhline(0.5, color="gray", lw=0.5, ls=":")
    for ax in axes:
        ax.set_xlabel("1 / N (N: " + label(ds["N"]) + ")", fontsize=8)
        ax.set_xlim(left=0)
    axes[0].set_ylim(bottom=0)
    axes[0].legend(fontsize=7)
    R = ds.sizes.get("realization", 0)
    fig.suptitle(f"finite size: fits of Phi(t) at each N (error bars: jackknife over {R} realizations)", fontsize=9)
    return {"finite_size": fig}


def figures(
    ds: xr.Dataset, selection: dict[str, str], rows: list[int] | None = None, notes: list[str] | None = None
) -> dict:
    """Every figure the sweep dataset ``ds`` supports, as ``{name: matplotlib Figure}``.

    A figure kind whose variable is there but cannot be drawn (a Phi fit of one time) adds its
    reason to ``notes``; when no figure is left, the reasons are the error.

    Nothing is written here: an error on the way closes the figures drawn so far.
    """
    if not any(var in ds for var, _ in NEEDS.values()):
        raise SceneError(f"holds nothing a sweep figure can draw: {needs_message()}")
    plan = Plan(ds, selection)
    plt = plt_()
    kinds = [
        ("traction", traction),
        ("order_parameter", order_parameter),
        ("velocity_correlation", velocity_correlation),
        ("row_velocity", lambda p, plt: row_velocity(p, plt, rows)),
    ]
    out: dict = {}
    skipped = []
    try:
        for var, draw in kinds:
            if var in plan.ds:
                try:
                    out.update(draw(plan, plt))
                except Skip as why:
                    skipped.append(str(why))
    except BaseException:
        for fig in out.values():
            plt.close(fig)
        raise
    if rows is not None and "row_velocity" not in plan.ds:
        skipped.append(
            "--rows: row velocities of a sweep over N are in its groups N<n>, not collected over N"
            if "sweep_groups" in ds.attrs
            else "--rows: this sweep has no row_velocity (observe.row_velocity)"
        )
    if "traction_mean" in plan.ds and "traction" not in plan.ds:
        skipped.append(
            "traction statistics of a sweep over N: the root holds traction_mean, traction_std and "
            "traction_excess_kurtosis without their realizations (no error bars); the traction is in the groups N<n>"
        )
    if not out:
        raise SceneError("; ".join(skipped))
    if notes is not None:
        notes.extend(skipped)
    return out

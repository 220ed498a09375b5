"""The paper's panels from one run dataset (``membrane-nb figures RUN.nc``).

Each panel is drawn only when its variables are in the dataset:

- 2a ``row_velocity``: -<V_X> against row, with the drive's continuum curve (Eq. 4 for LDM, Eq. 3 for PM;
  ``Drive.theory``) and the exact discrete chain;
- 2b ``row_order_parameter``: the phi_n kymograph over row and time;
- 2c ``order_parameter``: Phi(t) with t^(1/2) and t fits;
- 3/4 ``traction``: P(T_X), P(T_Y) on a log scale per layer, with Gaussian fits;
- 5 ``velocity_correlation``: C_vv against lag along Y and both diagonals, with the velocity field of an 8 x 8
  bulk region from ``velocity`` when a snapshot was taken.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from ..drives import get as get_drive
from ..drives import row_force
from ..params import SceneError
from ..scene import stored_scene
from ..theory import chain_velocity, continuum_velocity
from .common import at_time, plt_, unit_of


def _scene(ds):
    return stored_scene(ds.attrs["scene_yaml"])  # bounded, with room for a stored scene


def fig2a(ds, plt):
    sc = _scene(ds)
    m = sc.model
    kappa0 = 0.5 * (m.kappa_min + m.kappa_max)
    v = -ds["row_velocity"].mean("realization")
    times = ds["t_row_velocity"]
    n = ds["row"].values
    drive = get_drive(m.drive)
    force = row_force(m)[n]
    fig, ax = plt.subplots(figsize=(5, 3.6))
    for i, t in enumerate(v["t_row_velocity"].values):
        if t <= 0:
            continue
        line = ax.semilogy(n, v.isel(t_row_velocity=i), "o", ms=3, label=f"engine, {at_time(t, times)}")[0]
        if drive.theory is not None:
            ax.semilogy(
                n,
                -continuum_velocity(m.drive, n, t, m.F0, m.c0, kappa0, m.xi),
                "-",
                color=line.get_color(),
                lw=1,
                label=f"{drive.equation}, {at_time(t, times)}",
            )
        ax.semilogy(
            n, -chain_velocity(m.N, kappa0, m.c0, force, t), ":", color=line.get_color(), lw=1.5, label="exact chain"
        )
    ax.set_ylim(1e-6, 3 * float(v.max()))
    ax.set_xlabel("row n")
    ax.set_ylabel(f"-<V_X> [{unit_of(ds['row_velocity'].attrs) or 'a0/t0'}]")
    ax.set_title(f"Fig. 2a, {m.drive.upper()} (kappa0 = {kappa0:g} in the 1-D curves)", fontsize=9)
    ax.legend(fontsize=6)
    return {"fig2a_row_velocity": fig}


def fig2bc(ds, plt):
    out = {}
    phi = ds["row_order_parameter"].mean("realization")
    t = phi["t_order_parameter"].values
    fig, ax = plt.subplots(figsize=(5, 3.6))
    im = ax.pcolormesh(phi["row"].values, t, phi.values, shading="auto", cmap="viridis")
    fig.colorbar(im, ax=ax, label="phi_n")
    ax.set_xlabel("row n")
    ax.set_ylabel("t [t0]")
    ax.set_title("Fig. 2b, local order parameter", fontsize=9)
    out["fig2b_phi_kymograph"] = fig
    Phi = ds["order_parameter"].mean("realization").values
    fig, ax = plt.subplots(figsize=(5, 3.6))
    ax.plot(t, Phi, "o", ms=3, label="engine")
    ok = t > 0
    s = float((np.sqrt(t[ok]) * Phi[ok]).sum() / t[ok].sum())
    b = float((t[ok] * Phi[ok]).sum() / (t[ok] ** 2).sum())
    ax.plot(t, s * np.sqrt(t), "-", label=f"{s:.4f} t^(1/2)")
    ax.plot(t, b * t, "--", label=f"{b:.2e} t")
    late = t >= 50
    if late.sum() >= 2:
        slope, offset = np.polyfit(t[late], Phi[late], 1)
        ax.plot(t[late], offset + slope * t[late], ":", label=f"{offset:.3f} + {slope:.2e} t (t >= 50)")
    ax.set_xlabel("t [t0]")
    ax.set_ylabel("Phi")
    ax.set_title("Fig. 2c, global order parameter", fontsize=9)
    ax.legend(fontsize=7)
    out["fig2c_Phi"] = fig
    return out


def fig34(ds, plt):
    out = {}
    tr = ds["traction"]
    # the values are drawn in thousandths of the traction's unit, the density in their inverse
    unit = f"1e-3 {unit_of(tr.attrs) or 'f0'}"
    for it, t in enumerate(tr["t_traction"].values):
        fig, axes = plt.subplots(1, 2, figsize=(8, 3.4))
        for ax, comp in zip(axes, ("x", "y"), strict=True):
            for layer in tr["layer"].values:
                x = tr.isel(t_traction=it).sel(layer=layer, component=comp).values.ravel() * 1e3
                hist, edges = np.histogram(x, bins=40, density=True)
                mid = 0.5 * (edges[1:] + edges[:-1])
                keep = hist > 0
                line = ax.semilogy(mid[keep], hist[keep], "o", ms=3, label=f"layer {layer}")[0]
                mu, sd = x.mean(), x.std()
                g = np.exp(-((mid - mu) ** 2) / (2 * sd**2)) / (sd * np.sqrt(2 * np.pi))
                ax.semilogy(mid, g, "-", color=line.get_color(), lw=1, label=f"Gaussian, layer {layer}")
            ax.set_xlabel(f"T_{comp.upper()} [{unit}]")
            ax.set_ylabel(f"probability density [({unit})^-1]")
            ax.legend(fontsize=6)
        fig.suptitle(f"Figs. 3/4, traction distributions at {at_time(t, tr['t_traction'])}", fontsize=9)
        fig.tight_layout()
        out[f"fig34_traction_t{t:g}"] = fig
    return out


def fig5(ds, plt):
    c = ds["velocity_correlation"]
    fig, ax = plt.subplots(figsize=(7, 3.8))
    styles = {"y": "-o", "diag_p": "-s", "diag_m": "-^"}
    for it, t in enumerate(c["t_velocity_correlation"].values):
        for d in c["direction"].values:
            ax.plot(
                c["lag"],
                c.isel(t_velocity_correlation=it).sel(direction=d),
                styles[str(d)],
                ms=3,
                label=f"{d}, {at_time(t, c['t_velocity_correlation'])}",
            )
    ax.axhline(0, color="gray", lw=0.5)
    ax.set_xlabel("lag (cells along Y, bonds along a diagonal)")
    ax.set_ylabel("C_vv")
    ax.set_title("Fig. 5, velocity correlation", fontsize=9)
    ax.legend(fontsize=6, loc="center left", bbox_to_anchor=(1.0, 0.5))
    if "velocity" in ds:
        N = ds.sizes["row"] if "row" in ds.sizes else int(np.sqrt(ds.sizes["cell"]))
        lo = (
            int(ds.attrs.get("velocity_correlation_note", "rows 40..").split()[1].split("..")[0])
            if "velocity_correlation_note" in ds.attrs
            else 40
        )
        n = min(8, N)  # a window of n x n cells inside the lattice, however small it is
        lo = max(0, min(lo, N - n))
        rows = np.arange(lo, lo + n)
        first_col = max(0, min(N // 2 - n // 2, N - n))
        cols = np.arange(first_col, first_col + n)
        cells = (rows[:, None] * N + cols[None, :]).ravel()
        pos = ds["position"].isel(realization=0, t_snapshot=-1).values[cells]
        vel = ds["velocity"].isel(realization=0, t_snapshot=-1).values[cells]
        inset = ax.inset_axes([0.58, 0.52, 0.4, 0.45])
        inset.quiver(pos[:, 1], pos[:, 0], vel[:, 1], vel[:, 0], angles="xy")
        inset.set_xticks([])
        inset.set_yticks([])
        inset.set_title(f"{n} x {n} bulk velocities (Y across, X down)", fontsize=5)
    return {"fig5_cvv": fig}


# panel -> the variable it needs, and the scene key that records it
PANELS = {
    "2a": ("row_velocity", "observe.row_velocity"),
    "2b/2c": ("row_order_parameter", "observe.order_parameter"),
    "3/4": ("traction", "observe.traction"),
    "5": ("velocity_correlation", "observe.velocity_correlation"),
}


def figures(ds: xr.Dataset) -> dict:
    """Every panel the run dataset ``ds`` supports, as ``{name: matplotlib Figure}``."""
    if not any(var in ds for var, _ in PANELS.values()):
        needs = "; ".join(f"Fig. {k} needs {var} ({key})" for k, (var, key) in PANELS.items())
        raise SceneError(f"holds nothing a panel can draw: {needs}")
    plt = plt_()
    figs = {}
    if "row_velocity" in ds:
        figs.update(fig2a(ds, plt))
    if "row_order_parameter" in ds:
        figs.update(fig2bc(ds, plt))
    if "traction" in ds:
        figs.update(fig34(ds, plt))
    if "velocity_correlation" in ds:
        figs.update(fig5(ds, plt))
    return figs

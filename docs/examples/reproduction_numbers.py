# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # The paper's numbers
#
# The engine's numbers for docs/reproduction.md, from the run files of the figure scenes that
# `make reproduce` writes into `out/`:
#
#     .venv/bin/python docs/examples/reproduction_numbers.py out
#
# Jupytext percent format: open it as a notebook, or run it as plain Python. The folder of run files
# is the script's argument, or else `MEMBRANE_NB_RUNS` names it (in a notebook too; default `out`).
# Uncertainties are standard errors over realizations.

# %%
import os
import sys
from pathlib import Path

import numpy as np
import xarray as xr
import yaml

from membrane_nb.scene import load_scene
from membrane_nb.stats import power_law_fit, traction_moments
from membrane_nb.theory import continuum_velocity


def in_notebook() -> bool:
    """Whether this runs in a Jupyter kernel (no command line) rather than as a script."""
    ipython = sys.modules.get("IPython")
    shell = ipython.get_ipython() if ipython else None
    return shell is not None and "IPKernelApp" in shell.config


# a kernel's sys.argv is its own command line (-f CONNECTION_FILE): only a script reads an argument
args = [] if in_notebook() else sys.argv[1:]
out = Path(args[0] if args else os.environ.get("MEMBRANE_NB_RUNS", "out"))


def sem(x, axis=0):
    return x.std(axis=axis, ddof=1) / np.sqrt(x.shape[axis])


# %% [markdown]
# Fig. 2: Phi(t) fitted as s t^(1/2), as A t^b and as c t, for the leader driven (LDM) and the
# participatory (PM) model; the boundary velocity against the continuum solution (Eq. 4, Eq. 3).

# %%
for name in ("fig2-ldm", "fig2-pm"):
    ds = xr.open_dataset(out / f"{name}.nc")
    m = load_scene(yaml.safe_load(ds.attrs["scene_yaml"])).model
    R = ds.sizes["realization"]
    Phi = ds["order_parameter"].values  # (R, T)
    t = ds["t_order_parameter"].values
    fits = [power_law_fit(t, Phi[r]) for r in range(R)]
    b = np.array([f["exponent"] for f in fits])
    s = np.array([f["sqrt_slope"] for f in fits])
    ok = t > 0
    lin = np.array([(t[ok] * Phi[r, ok]).sum() / (t[ok] ** 2).sum() for r in range(R)])
    mean = Phi.mean(axis=0)
    resid_sqrt = np.abs(mean[ok] - s.mean() * np.sqrt(t[ok])).max()
    resid_lin = np.abs(mean[ok] - lin.mean() * t[ok]).max()
    print(
        f"{name}: Phi = s t^1/2: s = {s.mean():.4f} +- {sem(s):.4f}; free exponent b = {b.mean():.3f} +- {sem(b):.3f};"
        f" Phi = c t: c = {lin.mean():.3e}; max |residual| sqrt fit {resid_sqrt:.3f}, linear fit {resid_lin:.3f};"
        f" Phi(10) = {mean[np.searchsorted(t, 10.0)]:.3f}, Phi({t[-1]:g}) = {mean[-1]:.3f}"
    )
    late = t >= 50
    slope, offset = np.polyfit(t[late], mean[late], 1)
    resid_aff = np.abs(mean[late] - (offset + slope * t[late])).max()
    print(f"  Phi = a + b t for t >= 50: a = {offset:.4f}, b = {slope:.3e}, max |residual| {resid_aff:.4f}")
    v = -ds["row_velocity"].values  # (R, T, N)
    eq_name = "3" if m.drive == "pm" else "4"
    for i, tt in enumerate(ds["t_row_velocity"].values):
        eq = -continuum_velocity(m.drive, np.array([0]), tt, m.F0, m.c0, 0.5 * (m.kappa_min + m.kappa_max), m.xi)[0]
        print(
            f"  t = {tt:g}: boundary -V_X = {v[:, i, 0].mean():.4g} +- {sem(v[:, i, 0]):.2g} (Eq. {eq_name}"
            f" at x = 1/2: {eq:.4g}, ratio {v[:, i, 0].mean() / eq:.3f}); row 10: {v[:, i, 10].mean():.3g}"
        )

# %% [markdown]
# Figs. 3 and 4: the traction statistics of each observed layer at the last traction time, pooled
# over realizations and columns, for constant and random stiffness and for bond-length disorder.

# %%
for name in ("fig3-homogeneous", "fig3-heterogeneous", "fig4-eps015", "fig4-eps045"):
    ds = xr.open_dataset(out / f"{name}.nc")
    mom = traction_moments(ds).isel(t_traction=-1)
    for layer in ds["layer"].values:
        mx = mom.sel(layer=layer, component="x")
        my = mom.sel(layer=layer, component="y")
        # standard error of the excess kurtosis of n Gaussian samples: sqrt(24 / n)
        n = ds.sizes["realization"] * ds.sizes["column"]
        print(
            f"{name} layer {layer}: T_X mean {float(mx['mean']):.3e}, std {float(mx['std']):.3e}, "
            f"excess kurtosis {float(mx['excess_kurtosis']):.2f}; T_Y std {float(my['std']):.3e}, "
            f"excess kurtosis {float(my['excess_kurtosis']):.2f} (Gaussian: 0 +- {np.sqrt(24 / n):.2f})"
        )

# %% [markdown]
# Fig. 5: the velocity correlations of the pre-strained sheet along Y and along the bond diagonals.

# %%
ds = xr.open_dataset(out / "fig5-swirls.nc")
for i, tt in enumerate(ds["t_velocity_correlation"].values):
    c = ds["velocity_correlation"].isel(t_velocity_correlation=i)
    y = c.sel(direction="y").values
    d = 0.5 * (c.sel(direction="diag_p").values + c.sel(direction="diag_m").values)
    first_neg = int(np.argmax(d < 0)) if (d < 0).any() else -1
    print(
        f"fig5 t = {tt:g}: C_vv along Y lag 1..3 = {np.round(y[1:4], 3).tolist()}, max |C_y| beyond lag 1 = "
        f"{np.abs(y[2:]).max():.3f}; along the diagonals: first sign change at lag {first_neg}, minimum "
        f"{d.min():.3f} at lag {int(d.argmin())}"
    )

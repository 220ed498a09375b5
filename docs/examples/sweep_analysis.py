# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Reading a sweep in a notebook
#
# Run a sweep first, for example the small one shipped with the package:
#
#     .venv/bin/membrane-nb sweep sweeps/tiny.yaml -o tiny
#
# This script is in jupytext percent format: open it as a notebook, or run it
# as plain Python. `MEMBRANE_NB_SWEEP` names the dataset, `MEMBRANE_NB_FIGURES`
# the folder for the figures.

# %%
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import xarray as xr  # noqa: E402

from membrane_nb.stats import fit_Phi, mean_sem, traction_moments  # noqa: E402

path = Path(os.environ.get("MEMBRANE_NB_SWEEP", "tiny/sweep.nc"))
figures = Path(os.environ.get("MEMBRANE_NB_FIGURES", "."))
ds = xr.open_dataset(path)
print(ds)

# %% [markdown]
# The grid axes come first. `kappa` ranges are the dimension `kappa_range`, labelled
# by the coordinates `kappa_min` and `kappa_max`; select by label with `.sel`.

# %%
print({d: ds.sizes[d] for d in ds.attrs["grid_dims"].split()})
hetero = ds.where(ds.kappa_max > ds.kappa_min, drop=True)
point = ds.sel(xi=ds.xi[0], sigma=ds.sigma[-1], epsilon=ds.epsilon[0]).isel(kappa_range=-1)
print("kappa range of the selected point:", float(point.kappa_min), float(point.kappa_max))

# %% [markdown]
# Phi(t): mean and standard error over realizations, and the power-law fit at every point.

# %%
Phi = mean_sem(point["Phi"])
fig, ax = plt.subplots(figsize=(4, 3))
t = point["t_order_parameter"]
ax.errorbar(t, Phi["mean"], yerr=Phi["sem"], marker="o", ms=3)
ax.set_xlabel("t [t0]")
ax.set_ylabel("Phi")
fig.tight_layout()
fig.savefig(figures / "sweep_Phi.png", dpi=100)
fits = fit_Phi(ds)
print(fits["exponent"])

# %% [markdown]
# Traction statistics per layer against the stiffness range.

# %%
if "traction" in ds:
    m = traction_moments(ds)
    kurt = m["excess_kurtosis"].sel(component="x").isel(t_traction=-1)
    fig, ax = plt.subplots(figsize=(4, 3))
    for i in range(ds.sizes["kappa_range"]):
        label = f"kappa {float(ds.kappa_min[i]):g}-{float(ds.kappa_max[i]):g}"
        ax.plot(
            ds.epsilon,
            kurt.isel(kappa_range=i, layer=-1).mean([d for d in ("xi", "sigma") if d in kurt.dims]),
            marker="s",
            label=label,
        )
    ax.set_xlabel("epsilon [a0]")
    ax.set_ylabel("excess kurtosis of T_X")
    ax.legend()
    fig.tight_layout()
    fig.savefig(figures / "sweep_traction_kurtosis.png", dpi=100)
ds.close()

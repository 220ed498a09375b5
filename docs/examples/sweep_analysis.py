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
# # Reading a sweep in a notebook
#
# Run a sweep first, for example the small one shipped with the package:
#
#     .venv/bin/membrane-nb sweep sweeps/tiny.yaml -o tiny
#
# This script is in jupytext percent format: open it as a notebook, or run it as plain Python.
# `MEMBRANE_NB_SWEEP` names the dataset (default `tiny/sweep.nc`). In a notebook the figures show
# inline; as a script they are saved as PNG files in the current folder. `MEMBRANE_NB_FIGURES`
# names another folder for the files, and makes a notebook save them too.

# %%
import os
import sys
from pathlib import Path

import matplotlib.pyplot as plt
import xarray as xr

from membrane_nb.stats import fit_order_parameter, mean_sem, traction_moments


def in_notebook() -> bool:
    """Whether this runs in a Jupyter kernel (figures show inline) rather than as a script."""
    ipython = sys.modules.get("IPython")
    shell = ipython.get_ipython() if ipython else None
    return shell is not None and "IPKernelApp" in shell.config


NOTEBOOK = in_notebook()
path = Path(os.environ.get("MEMBRANE_NB_SWEEP", "tiny/sweep.nc"))
folder = os.environ.get("MEMBRANE_NB_FIGURES") or (None if NOTEBOOK else ".")
figures = Path(folder) if folder else None


def show(fig, name: str) -> None:
    """Show ``fig`` inline in a notebook; save it as ``figures/name`` where there is a folder for the files."""
    if figures is not None:
        figures.mkdir(parents=True, exist_ok=True)
        fig.savefig(figures / name, dpi=100)
        print(f"wrote {figures / name}")
    if NOTEBOOK:
        plt.show()
    else:
        plt.close(fig)


ds = xr.open_dataset(path)
print(ds)

# %% [markdown]
# The grid axes come first; `ds.attrs["grid_dims"]` names them in order. A `kappa` grid is the
# dimension `kappa`, labelled by the coordinates `kappa_min` and `kappa_max`; the other
# grid keys keep their names. Select by label with `.sel`, by position with `.isel`.

# %%
grid = ds.attrs["grid_dims"].split()
print("grid:", {d: ds.sizes[d] for d in grid})
if "kappa" in grid:
    hetero = ds.where(ds.kappa_max > ds.kappa_min, drop=True)
    print("heterogeneous stiffness ranges:", hetero.sizes.get("kappa", 0), "of", ds.sizes["kappa"])

# One point of the grid: the widest stiffness range and the largest sigma, the first value of any other axis.
last = ("kappa", "sigma")
point = ds.isel({d: -1 if d in last else 0 for d in grid})
print("selected point:", {d: point[d].item() for d in grid if d != "kappa"})
if "kappa_min" in point.coords:
    print("kappa range of the selected point:", float(point.kappa_min), float(point.kappa_max))

# %% [markdown]
# Phi(t): mean and standard error over realizations, and the power-law fit at every point.

# %%
if "order_parameter" in ds:
    Phi = mean_sem(point["order_parameter"])
    fig, ax = plt.subplots(figsize=(4, 3))
    t = point["t_order_parameter"]
    ax.errorbar(t, Phi["mean"], yerr=Phi["sem"], marker="o", ms=3)
    ax.set_xlabel("t [t0]")
    ax.set_ylabel("Phi")
    fig.tight_layout()
    show(fig, "sweep_Phi.png")
    fits = fit_order_parameter(ds)
    print(fits["exponent"])
else:
    print("no Phi in this sweep (observe.order_parameter is off): skipping the Phi(t) plot")

# %% [markdown]
# Traction statistics of the last layer against one grid axis (epsilon where the grid has it),
# one line per stiffness range, averaged over the other grid axes.

# %%
x_dim = "epsilon" if "epsilon" in grid else next((d for d in grid if d != "kappa"), None)
if x_dim is None and "kappa" in grid:
    x_dim = "kappa"
if "traction" not in ds:
    print("no traction in this sweep (observe.traction is off): skipping the traction plot")
elif x_dim is None:
    print("the sweep has no grid axis to plot the traction against: skipping the traction plot")
else:
    m = traction_moments(ds)
    kurt = m["excess_kurtosis"].sel(component="x").isel(t_traction=-1, layer=-1)
    line_dim = "kappa" if "kappa" in grid and x_dim != "kappa" else None
    kurt = kurt.mean([d for d in grid if d not in (x_dim, line_dim)])
    if x_dim == "kappa":
        x, xlabel = ds.kappa_max - ds.kappa_min, "kappa_max - kappa_min"
    else:
        x, xlabel = ds[x_dim], f"{x_dim} [{ds[x_dim].attrs.get('model_units', ds[x_dim].attrs.get('units', '1'))}]"
    fig, ax = plt.subplots(figsize=(4, 3))
    if line_dim is None:
        ax.plot(x, kurt, marker="s")
    else:
        for i in range(ds.sizes[line_dim]):
            label = f"kappa {float(ds.kappa_min[i]):g}-{float(ds.kappa_max[i]):g}"
            ax.plot(x, kurt.isel({line_dim: i}), marker="s", label=label)
        ax.legend()
    ax.set_xlabel(xlabel)
    ax.set_ylabel(f"excess kurtosis of T_X, layer {int(kurt.layer)}")
    fig.tight_layout()
    show(fig, "sweep_traction_kurtosis.png")
ds.close()

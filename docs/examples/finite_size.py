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
# # Finite-size scaling: the slope of Phi(t) against 1/N
#
# A sweep with `N` in its grid writes a tree: one group per N (`N32`, `N64`, ...), each an ordinary
# sweep dataset over the other grid keys, and a root that collects over a dim `N` what has the same
# shape at every N: Phi(t), the traction moments, the velocity correlations, dt and the timings.
#
#     .venv/bin/membrane-nb sweep sweeps/finite-size.yaml -o finite-size
#     .venv/bin/python docs/examples/finite_size.py finite-size/sweep.nc
#
# The LDM order parameter grows as Phi = s t^(1/2). Phi is the mean of phi_n over all N rows and the
# rows beyond the front hardly move, so s should scale as 1/N (docs/reproduction.md). This script
# fits s at every N and plots it against 1/N. Jupytext percent format: open it as a notebook, or run
# it as plain Python. The sweep is the script's argument, or else `MEMBRANE_NB_FINITE_SIZE` names it
# (in a notebook too; default `finite-size/sweep.nc`). In a notebook the figure shows inline; as a
# script it is saved as `finite_size.png` in the current folder. `MEMBRANE_NB_FIGURES` names another
# folder for the file, and makes a notebook save it too.

# %%
import os
import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import xarray as xr

from membrane_nb.stats import fit_order_parameter


def in_notebook() -> bool:
    """Whether this runs in a Jupyter kernel (figures show inline, no command line) rather than as a script."""
    ipython = sys.modules.get("IPython")
    shell = ipython.get_ipython() if ipython else None
    return shell is not None and "IPKernelApp" in shell.config


NOTEBOOK = in_notebook()
# a kernel's sys.argv is its own command line (-f CONNECTION_FILE): only a script reads an argument
args = [] if NOTEBOOK else sys.argv[1:]
path = Path(args[0] if args else os.environ.get("MEMBRANE_NB_FINITE_SIZE", "finite-size/sweep.nc"))
folder = os.environ.get("MEMBRANE_NB_FIGURES") or (None if NOTEBOOK else ".")
figures = Path(folder) if folder else None
tree = xr.open_datatree(path)  # a Zarr store: xr.open_datatree(path, engine="zarr")
print(tree)

# %% [markdown]
# The root holds Phi(t) over N; `tree["N64"]` is the whole dataset at N = 64 (row profiles, traction
# per column, ...), with N as its attribute.

# %%
root = tree.to_dataset()
Phi = root["order_parameter"]  # (N, [other grid keys], realization, t_order_parameter)
fit = fit_order_parameter(root)  # s of Phi = s t^(1/2) for the realization mean, at every N
s = fit["sqrt_slope"]
extra = [d for d in s.dims if d != "N"]
if extra:  # other grid keys: take their first value for the plot
    s = s.isel(dict.fromkeys(extra, 0))
N = s["N"].values.astype(float)
slope = s.values
# s = c / N through the origin (least squares in 1/N), and the product s N, constant if s ~ 1/N
c = float((slope / N).sum() / (1 / N**2).sum())
print(f"{'N':>5} {'s':>10} {'s * N':>8}")
for n, v in zip(N, slope, strict=True):
    print(f"{n:5.0f} {v:10.5f} {v * n:8.3f}")
print(f"s = c / N with c = {c:.3f} (least squares through the origin)")

# %%
fig, ax = plt.subplots(figsize=(4.5, 3.5))
ax.plot(1 / N, slope, "o", label="fit of Phi = s t^(1/2) at each N")
x = np.linspace(0, 1.1 / N.min(), 50)
ax.plot(x, c * x, "-", label=f"s = {c:.2f} / N")
ax.set_xlabel("1 / N")
ax.set_ylabel("s  [t0^-1/2]")
ax.set_xlim(left=0)
ax.set_ylim(bottom=0)
ax.legend(frameon=False, fontsize=8)
fig.tight_layout()
if figures is not None:
    figures.mkdir(parents=True, exist_ok=True)
    fig.savefig(figures / "finite_size.png", dpi=120)
    print(f"wrote {figures / 'finite_size.png'}")
if NOTEBOOK:
    plt.show()
else:
    plt.close(fig)

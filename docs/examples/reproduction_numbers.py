"""The engine's numbers for docs/reproduction.md, from the datasets that `make reproduce` writes.

python docs/examples/reproduction_numbers.py [OUT_DIR]   (default: out)
"""

import sys
from pathlib import Path

import numpy as np
import xarray as xr
import yaml

from membrane_nb.scene import load_scene
from membrane_nb.stats import power_law_fit, traction_moments
from membrane_nb.theory import continuum_velocity

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out")


def sem(x, axis=0):
    return x.std(axis=axis, ddof=1) / np.sqrt(x.shape[axis])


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
        f" Phi(10) = {mean[np.searchsorted(t, 10.0)]:.3f}, Phi(1000) = {mean[-1]:.3f}"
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

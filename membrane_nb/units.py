"""Physical units from the paper's section "Numerical Estimates".

a0 = 20 um (cell spacing), t0 = 36 s (so t = 100 is one hour), f0 = 2e-6 N. A traction is a force
per cell, reported as a stress over the cell area a0^2 (1e-3 f0 is 5 Pa). Model units in the
datasets are strings built from ``a0``, ``t0`` and ``f0`` (see ``observables.VARIABLES``).
"""

from __future__ import annotations

import xarray as xr

A0_UM = 20.0  # um
T0_S = 36.0  # s
F0_N = 2e-6  # N

# model unit -> (factor, physical unit); tractions ("f0" on a traction variable) become Pa
CONVERSIONS: dict[str, tuple[float, str]] = {
    "a0": (A0_UM, "um"),
    "t0": (T0_S / 3600.0, "h"),
    "f0": (F0_N, "N"),
    "a0/t0": (A0_UM / (T0_S / 3600.0), "um/h"),
    "f0/a0": (F0_N / (A0_UM * 1e-6), "N/m"),
    "f0 t0/a0": (F0_N * T0_S / (A0_UM * 1e-6), "N s/m"),
}
TRACTION_PA = F0_N / (A0_UM * 1e-6) ** 2  # f0 over a0^2 in Pa (5000)


def convert(value: float, units: str, *, traction: bool = False) -> tuple[float, str]:
    """Convert one number from model units; ``traction`` reads f0 as a stress over a0^2.

    Examples
    --------
    >>> convert(1e-3, "f0", traction=True)
    (5.0, 'Pa')
    >>> convert(10.0, "f0 t0/a0")  # the paper's c0 = 10
    (36.0, 'N s/m')
    """
    if traction and units == "f0":
        return value * TRACTION_PA, "Pa"
    if units not in CONVERSIONS:
        raise ValueError(f"no physical unit for model unit {units!r} (known: {', '.join(CONVERSIONS)})")
    factor, phys = CONVERSIONS[units]
    return value * factor, phys


def to_physical(ds: xr.Dataset) -> xr.Dataset:
    """A copy of a run or sweep dataset in physical units, with updated ``units`` attributes.

    Variables and coordinates in a0, t0, f0, a0/t0, f0/a0 and f0 t0/a0 are converted; tractions
    become Pa over a0^2; dimensionless ones ("1") are left alone. The attribute
    ``physical_units`` records the conversion.
    """
    out = ds.copy()
    for name in list(out.variables):
        var = out[name]
        units = var.attrs.get("units")
        if units in (None, "1", "") or name in ("bond_cell",):
            continue
        traction = name == "traction"
        if not traction and units not in CONVERSIONS:
            continue
        factor, phys = convert(1.0, units, traction=traction)
        attrs = {**var.attrs, "units": phys, "model_units": units}
        if name in out.coords:
            out = out.assign_coords({name: (var.dims, var.values * factor, attrs)})
        else:
            out[name] = (var.dims, var.values * factor, attrs)
    out.attrs["physical_units"] = (
        f"a0 = {A0_UM:g} um, t0 = {T0_S:g} s, f0 = {F0_N:g} N; traction over a0^2 (1 f0 = {TRACTION_PA:g} Pa)"
    )
    return out

"""Physical units from the paper's section "Numerical Estimates".

a0 = 20 um (cell spacing), t0 = 36 s (so t = 100 is one hour), f0 = 2e-6 N. A traction is a force
per cell, reported as a stress over the cell area a0^2 (1e-3 f0 is 5 Pa).

A dataset of the package holds pure numbers in model units: a quantity in model units has the CF
attribute ``units = "1"`` and ``model_units`` naming its scale ("a0", "a0/t0", ..., see
``observables.MODEL_UNITS``), because UDUNITS reads "a0" and "t0" as dimensionless and cannot read
"f0" (docs/model.md). :func:`to_physical` turns such a dataset into one in physical units whose
``units`` are UDUNITS strings (um, h, um/h, N, Pa, N/m, N s/m, N^2 s), so that CF tools read
them correctly. Files written before the ``model_units`` attribute (model units in ``units``)
are converted too.

One rule for every reader of the package: a dataset says which units it is in (the global
attribute ``units_system``, ``"model"`` or ``"physical"``; :func:`units_system` also recognises
physical files written before that attribute), and each reader either converts a physical
dataset back with :func:`to_model` (figures, movies, :mod:`membrane_nb.stats`) or refuses it in
one line naming ``to_physical`` (:func:`require_model_units`: ``--continue-from``, check-points,
a sweep's point files), where a round trip that is not bit for bit would break a guarantee.
"""

from __future__ import annotations

from typing import overload

import xarray as xr

from .params import SceneError

A0_UM = 20.0  # um
T0_S = 36.0  # s
F0_N = 2e-6  # N

# model unit -> (factor, physical unit as a UDUNITS string); tractions ("f0" on a traction variable) become Pa
CONVERSIONS: dict[str, tuple[float, str]] = {
    "a0": (A0_UM, "um"),
    "t0": (T0_S / 3600.0, "h"),
    "f0": (F0_N, "N"),
    "a0/t0": (A0_UM / (T0_S / 3600.0), "um/h"),
    "f0/a0": (F0_N / (A0_UM * 1e-6), "N/m"),
    "f0 t0/a0": (F0_N * T0_S / (A0_UM * 1e-6), "N s/m"),
    "f0^2 t0": (F0_N**2 * T0_S, "N^2 s"),
}
TRACTION_PA = F0_N / (A0_UM * 1e-6) ** 2  # f0 over a0^2 in Pa (5000)

UNITS_SYSTEM = "units_system"  # global attribute: "model" or "physical"
MODEL, PHYSICAL = "model", "physical"
ROUND_TRIP = "units_round_trip"  # global attribute of what to_model converted back: not the run's bits


class UnitsError(SceneError):
    """A dataset in physical units given to a reader that needs model units (one line, exit status 2)."""


def convert(value: float, units: str, *, traction: bool = False) -> tuple[float, str]:
    """Convert one number from model units; ``traction`` reads f0 as a stress over a0^2.

    Examples
    --------
    1 f0 over a0^2 is 2e-6 N / (20 um)^2 = 5000 Pa, and 1 f0 t0/a0 is 2e-6 N x 36 s / 20 um = 3.6 N s/m:

    >>> convert(1e-3, "f0", traction=True)
    (5.0..., 'Pa')
    >>> convert(10.0, "f0 t0/a0")  # the paper's c0 = 10
    (36.0..., 'N s/m')
    """
    if traction and units == "f0":
        return value * TRACTION_PA, "Pa"
    if units not in CONVERSIONS:
        raise ValueError(f"no physical unit for model unit {units!r} (known: {', '.join(CONVERSIONS)})")
    factor, phys = CONVERSIONS[units]
    return value * factor, phys


def model_units(attrs: dict) -> str | None:
    """The model unit a variable's values are in, from its attributes; None if dimensionless or physical.

    ``units = "1"`` with ``model_units`` (files of this version), or a model unit in ``units``
    itself (older files). A variable already converted by :func:`to_physical` has a physical
    ``units`` and gives None.

    Examples
    --------
    >>> model_units({"units": "1", "model_units": "a0/t0"}), model_units({"units": "um/h"}), model_units({"units": "1"})
    ('a0/t0', None, None)
    """
    units = attrs.get("units")
    if units == "1":
        return attrs.get("model_units")
    if units in CONVERSIONS:
        return units
    return None


def is_traction(name: str) -> bool:
    """True for a traction variable (``traction``) or a traction statistic (``traction_mean``, ``traction_std``).

    Their ``f0`` is a force per cell, which :func:`to_physical` reports as a stress over a0^2 (Pa),
    not as a force (N). Every other ``f0`` quantity (the drive ``F0``) is a force.

    Examples
    --------
    >>> is_traction("traction"), is_traction("traction_std"), is_traction("F0")
    (True, True, False)
    """
    return name == "traction" or name.startswith("traction_")


def _dataset_to_physical(ds: xr.Dataset) -> xr.Dataset:
    out = ds.copy()
    for name in list(out.variables):
        var = out[name]
        mu = model_units(var.attrs)
        if mu is None or name in ("bond_cell",):
            continue
        traction = is_traction(str(name))
        if not (traction and mu == "f0") and mu not in CONVERSIONS:
            continue
        factor, phys = convert(1.0, mu, traction=traction)
        attrs = {k: v for k, v in var.attrs.items() if k != "model_units"}
        attrs.update(units=phys, converted_from_model_units=mu)
        values = var.values * factor
        if name in out.coords:
            out = out.assign_coords({name: (var.dims, values, attrs)})
        else:
            out[name] = (var.dims, values, attrs)
        # the stored layout (chunks, fill value) is kept; a stored integer type is not: the values are floats now
        out[name].encoding = {k: v for k, v in var.encoding.items() if k != "dtype" or values.dtype == var.dtype}
    out.attrs[UNITS_SYSTEM] = PHYSICAL
    out.attrs["physical_units"] = (
        f"a0 = {A0_UM:g} um, t0 = {T0_S:g} s, f0 = {F0_N:g} N; traction over a0^2 (1 f0 = {TRACTION_PA:g} Pa)"
    )
    if "units_note" in out.attrs:
        out.attrs["units_note"] = (
            "values are in physical units (units holds UDUNITS strings), converted from model units by "
            "membrane_nb.units.to_physical; converted_from_model_units names each variable's model unit"
        )
    return out


@overload
def to_physical(data: xr.Dataset) -> xr.Dataset: ...
@overload
def to_physical(data: xr.DataTree) -> xr.DataTree: ...
def to_physical(data: xr.Dataset | xr.DataTree) -> xr.Dataset | xr.DataTree:
    """A copy of a run or sweep dataset (or a sweep's tree) in physical units, with UDUNITS ``units`` attributes.

    Variables and coordinates in a0, t0, f0, a0/t0, f0/a0, f0 t0/a0 and f0^2 t0 (their
    ``model_units``, see :func:`model_units`) are converted; tractions and their statistics
    (:func:`is_traction`) become Pa over a0^2; dimensionless ones are left alone. A converted
    variable loses ``model_units`` (its values are no longer in model units) and records it as
    ``converted_from_model_units``; the global attribute ``physical_units`` records the
    conversion. Converting twice changes nothing. A tree (``open_sweep`` of a sweep over N) is
    converted node by node, its structure kept. ``membrane-nb convert IN -o OUT --units
    physical`` does the same for a file.

    Examples
    --------
    A velocity of 1 a0/t0 is 20 um per 36 s, 2000 um/h:

    >>> import numpy as np, membrane_nb
    >>> ds = membrane_nb.run("demo", N=8, realizations=2)
    >>> phys = to_physical(ds)
    >>> phys.row_velocity.attrs["units"], phys.row_velocity.attrs["converted_from_model_units"]
    ('um/h', 'a0/t0')
    >>> bool(np.allclose(phys.row_velocity.values, 2000 * ds.row_velocity.values, rtol=1e-12, atol=0))
    True
    >>> phys.t_row_velocity.values.tolist(), phys.t_row_velocity.attrs["units"]  # t = 100 and 500 t0 of 36 s
    ([1.0, 5.0], 'h')
    """
    if isinstance(data, xr.DataTree):
        return data.map_over_datasets(_dataset_to_physical)
    return _dataset_to_physical(data)


def _nodes(data):
    """The datasets of ``data``: itself, or every node of a tree."""
    if isinstance(data, xr.DataTree):
        return [node.dataset for node in data.subtree]
    return [data]


def units_system(data: xr.Dataset | xr.DataTree) -> str:
    """``"physical"`` for a dataset (or tree) that went through :func:`to_physical`, else ``"model"``.

    Read from the global attribute ``units_system``; a file written before that attribute is
    physical when it has ``physical_units`` or a variable with ``converted_from_model_units``.

    Examples
    --------
    >>> import membrane_nb
    >>> ds = membrane_nb.run("demo", N=8, realizations=2)
    >>> units_system(ds), units_system(to_physical(ds))
    ('model', 'physical')
    """
    for ds in _nodes(data):
        if ds.attrs.get(UNITS_SYSTEM) == PHYSICAL or "physical_units" in ds.attrs:
            return PHYSICAL
        if any("converted_from_model_units" in v.attrs for v in ds.variables.values()):
            return PHYSICAL
    return MODEL


def require_model_units(data: xr.Dataset | xr.DataTree, what: str, hint: str = "") -> None:
    """Refuse a physical-units dataset in one line: ``WHAT: is in physical units ...``.

    Raises
    ------
    UnitsError
        ``data`` went through :func:`to_physical`; the message names it and ``hint``.
    """
    if units_system(data) == PHYSICAL:
        raise UnitsError(
            f"{what}: is in physical units (written from membrane_nb.units.to_physical), "
            f"which this reader does not take{'; ' + hint if hint else ''}"
        )


def _factor(name: str, mu: str, phys: str) -> float:
    """The factor :func:`to_physical` multiplied by to turn model unit ``mu`` into ``phys``."""
    if mu == "f0" and phys == "Pa":  # a traction or a traction statistic (is_traction)
        return TRACTION_PA
    factor, unit = convert(1.0, mu)
    if unit != phys:
        raise UnitsError(f"{name}: units {phys!r} are not what to_physical makes of {mu!r} ({unit!r})")
    return factor


def _dataset_to_model(ds: xr.Dataset) -> xr.Dataset:
    out = ds.copy()
    for name in list(out.variables):
        var = out[name]
        mu = var.attrs.get("converted_from_model_units")
        if mu is None:
            continue
        factor = _factor(str(name), mu, var.attrs.get("units", ""))
        attrs = {k: v for k, v in var.attrs.items() if k != "converted_from_model_units"}
        attrs.update(units="1", model_units=mu)
        values = var.values / factor
        if name in out.coords:
            out = out.assign_coords({name: (var.dims, values, attrs)})
        else:
            out[name] = (var.dims, values, attrs)
        out[name].encoding = var.encoding
    if out.attrs.get(UNITS_SYSTEM) == PHYSICAL or "physical_units" in out.attrs:
        from .observables import MODEL_UNITS_NOTE

        out.attrs.pop("physical_units", None)
        out.attrs[UNITS_SYSTEM] = MODEL
        out.attrs[ROUND_TRIP] = (
            "converted back from physical units by membrane_nb.units.to_model: values may differ from the "
            "run's in the last bit"
        )
        if "units_note" in out.attrs:
            out.attrs["units_note"] = MODEL_UNITS_NOTE
    return out


@overload
def to_model(data: xr.Dataset) -> xr.Dataset: ...
@overload
def to_model(data: xr.DataTree) -> xr.DataTree: ...
def to_model(data: xr.Dataset | xr.DataTree) -> xr.Dataset | xr.DataTree:
    """The inverse of :func:`to_physical`: a copy in model units (a model-units input is returned as is).

    Every variable with ``converted_from_model_units`` is divided by the factor that
    :func:`to_physical` multiplied it by, and gets back ``units = "1"`` and its ``model_units``.
    The round trip agrees with the original to the last bit or two (a product and a quotient
    are each rounded), which is why readers that promise bit-for-bit results refuse physical
    files instead (:func:`require_model_units`).

    Examples
    --------
    >>> import numpy as np, membrane_nb
    >>> ds = membrane_nb.run("demo", N=8, realizations=2)
    >>> back = to_model(to_physical(ds))
    >>> units_system(back), back.row_velocity.attrs["model_units"]
    ('model', 'a0/t0')
    >>> bool(np.allclose(back.row_velocity, ds.row_velocity, rtol=1e-15, atol=0))
    True
    """
    if units_system(data) == MODEL:
        return data
    if isinstance(data, xr.DataTree):
        return data.map_over_datasets(_dataset_to_model)
    return _dataset_to_model(data)

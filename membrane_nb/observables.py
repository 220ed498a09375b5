"""The observable registry: every recorded variable declared once.

Each :class:`Variable` has its dims, units and long name; each observable
(a scene key under ``observe:``) lists the variables it produces. ``io`` builds
datasets from this registry and the tests check datasets against it.

Units are those of the model: length a0, time t0, force f0 (see
``docs/model.md``); ``"1"`` marks a dimensionless quantity. UDUNITS, and so
every CF tool, reads "a0" and "t0" as dimensionless and cannot read "f0", so a
file never puts a model unit into ``units``: a quantity in model units is
written with ``units = "1"`` (its value is a pure number, the ratio to the
model scale) and ``model_units`` naming the scale (:func:`unit_attrs`). The
functions below are NumPy reductions evaluated at observation times only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from .params import OBSERVABLE_KEYS, CorrelationSpec, ObserveParams, OrderParameterSpec, Times, TractionSpec

# CF version of the files (io, sweep); cfchecker 4.1.0 checks up to CF-1.8 (tests/test_cf.py)
CONVENTIONS = "CF-1.8"
# model units a quantity may have ("1": dimensionless); membrane_nb.units converts each of them
MODEL_UNITS = ("1", "a0", "t0", "f0", "a0/t0", "f0/a0", "f0 t0/a0", "f0^2 t0")
# the paper's numerical estimates; membrane_nb.units holds the same numbers (a test checks)
MODEL_UNITS_SCALES = "a0 = 20 um (cell spacing), t0 = 36 s, f0 = 2e-06 N (numerical estimates of Bameta et al.)"
MODEL_UNITS_NOTE = (
    "values are in model units (length a0, time t0, force f0), so a quantity's value is a pure number "
    "and its CF units attribute is 1; its model_units attribute names the scale it is measured in "
    "(absent: dimensionless); scales in model_units_scales; membrane_nb.units.to_physical converts"
)


def unit_attrs(model_units: str) -> dict[str, str]:
    """The netCDF unit attributes of a quantity in ``model_units``.

    ``{"units": "1"}`` for a dimensionless quantity, else ``{"units": "1",
    "model_units": model_units}``: UDUNITS reads "a0" and "t0" as dimensionless
    and cannot read "f0", so the model scale cannot be the CF ``units``.

    Examples
    --------
    >>> unit_attrs("a0/t0")
    {'units': '1', 'model_units': 'a0/t0'}
    """
    if model_units not in MODEL_UNITS:
        raise ValueError(f"unknown model units {model_units!r} (known: {', '.join(MODEL_UNITS)})")
    return {"units": "1"} if model_units == "1" else {"units": "1", "model_units": model_units}


# Variable.dtype of a variable held in the run's precision (run.precision: float32 or float64)
RUN_PRECISION = "run.precision"


@dataclass(frozen=True)
class Variable:
    """One dataset variable: name, dims, model units, long name and the dtype of its array.

    ``dtype`` is a NumPy dtype name, or :data:`RUN_PRECISION` for an array in the run's
    precision; the memory estimate counts the variable's bytes from it (:func:`record_bytes`).
    """

    name: str
    dims: tuple[str, ...]
    model_units: str
    long_name: str
    dtype: str = "float64"

    def __post_init__(self) -> None:
        if not self.model_units:
            raise ValueError(f"variable {self.name} has no units")
        unit_attrs(self.model_units)  # a known model unit
        if self.dtype != RUN_PRECISION:
            np.dtype(self.dtype)  # a NumPy dtype

    @property
    def attrs(self) -> dict[str, str]:
        """Its netCDF attributes: ``units``, ``model_units`` (if not dimensionless), ``long_name``."""
        return {**unit_attrs(self.model_units), "long_name": self.long_name}


def time_dim(observable: str) -> str:
    """Name of the time coordinate of one observable group."""
    return f"t_{observable}"


# How a time coordinate says that it is one. CF has one kind of time coordinate, a reference time:
# ``axis = "T"`` or ``standard_name = "time"`` make a coordinate one (CF-1.8 section 4.4, and the
# checkers), and then its units must be "<time unit> since <datetime>", which xarray decodes into
# dates. Model time is a pure number of t0 with no date (units "1"), and a physical copy's is hours
# since the start of the run (units "h"), so neither may carry them (cfchecker: "(4.4) Invalid units
# and/or reference time"). ``cartesian_axis`` (the COARDS-era axis attribute) is not a CF attribute, so
# the CF checkers pass it by, and cf-xarray reads it as the T axis (ds[var].cf["T"]); see docs/model.md.
TIME_AXIS = {"cartesian_axis": "T"}


def time_attrs(observable: str) -> dict[str, str]:
    """The netCDF attributes of the time coordinate ``t_<observable>``.

    Examples
    --------
    >>> time_attrs("order_parameter")  # doctest: +NORMALIZE_WHITESPACE
    {'units': '1', 'model_units': 't0', 'long_name': 'observation time of order_parameter',
     'cartesian_axis': 'T'}
    """
    return {**unit_attrs("t0"), "long_name": f"observation time of {observable}", **TIME_AXIS}


_R = "realization"

# what an observable may ask of the state at an observation time (see Observable.needs)
NEEDS = ("forces", "velocity", "positions")


@dataclass(frozen=True)
class Observable:
    """One scene key under ``observe:``: what it records, what it needs and how it computes.

    Attributes
    ----------
    key : str
        The scene key (``observe.<key>``) and the name of its time coordinate ``t_<key>``.
    variables : tuple of Variable
        What it records; each variable's dims use the time dim ``t_<key>`` unless it is in
        ``constant``.
    needs : frozenset of str
        Which of :data:`NEEDS` ``compute`` reads from its sample: the engine evaluates only
        those (spring forces, velocities, positions), and PIV velocities save a start state
        only for observables that need velocities.
    compute : callable
        ``compute(sample, spec) -> {variable name: array}`` for one observation time.
        ``sample`` has ``state`` and the attributes in ``needs``; ``spec`` is the scene's
        entry (``scene.observe.<key>``).
    spec : type
        The dataclass of its scene entry (:class:`membrane_nb.params.Times` or a subclass,
        whose fields and their metadata are the entry's keys), or None for an observable
        switched on with ``true`` and computed once per run (``network``).
    doc, form : str
        Its meaning and the form of its scene entry, for docs/scenes.md.
    constant : tuple of str
        Variables that do not change with time (recorded once, no time dim).
    """

    key: str
    variables: tuple[Variable, ...]
    needs: frozenset[str]
    compute: Callable[[Any, Any], dict[str, np.ndarray]]
    spec: type | None
    doc: str
    form: str
    constant: tuple[str, ...] = ()

    @property
    def timed(self) -> bool:
        """Recorded at observation times (False: once per run, from the quenched set-up)."""
        return self.spec is not None

    def __post_init__(self) -> None:
        unknown = set(self.needs) - set(NEEDS)
        if unknown:
            raise ValueError(f"observable {self.key} needs {sorted(unknown)} (allowed: {', '.join(NEEDS)})")
        td = time_dim(self.key)
        for v in self.variables:
            with_time = td in v.dims
            if self.timed and with_time == (v.name in self.constant):
                raise ValueError(f"variable {v.name}: the time dim {td} must be in its dims unless it is constant")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.variables)


def _per_cell(a: np.ndarray) -> np.ndarray:
    """(R, 2, N, N) -> (R, N * N, 2) float64, cells in flat order n * N + m."""
    return a.reshape(a.shape[0], 2, -1).transpose(0, 2, 1).astype(np.float64, copy=False)


def _order_parameter(sample, spec) -> dict[str, np.ndarray]:
    phi, Phi = order_parameter(sample.velocity, spec.zero_below)
    return {"row_order_parameter": phi, "order_parameter": Phi}


def _velocity_correlation(sample, spec) -> dict[str, np.ndarray]:
    cvv, pairs = velocity_correlation(sample.velocity, spec.rows, spec.max_lag)
    return {"velocity_correlation": cvv, "velocity_correlation_pairs": pairs}


def _network(sample, spec) -> dict[str, np.ndarray]:
    """The quenched network of the sample's state (float64 whatever the run's precision)."""
    state = sample.state
    d, lat = state.disorder, state.lattice
    R, B = len(state.realizations), lat.n_bonds

    def per_bond(x) -> np.ndarray:
        a = np.asarray(x, dtype=np.float64)
        return a.reshape(R, B).copy() if a.ndim else np.full((R, B), float(a))

    pos0 = lat.reference_positions[None].repeat(R, axis=0)
    if d.shift is not None:
        pos0 = pos0 + d.shift
    return {
        "bond_cell": lat.bond_cell,
        "bond_stiffness": per_bond(d.kappa),
        "bond_rest_length": per_bond(d.rest),
        "position0": _per_cell(pos0),
    }


def _final_state(sample, spec) -> dict[str, np.ndarray]:
    """The state a later run continues from: u in the run's precision and the step (noise counter)."""
    state = sample.state
    u = state.u.reshape(state.u.shape[0], 2, -1).transpose(0, 2, 1).copy()
    return {"final_displacement": u, "final_step": np.int64(state.step)}


def _observable(key, needs, compute, spec, doc, form, *variables, **kw) -> Observable:
    return Observable(key, tuple(variables), frozenset(needs), compute, spec, doc, form, **kw)


def register(observable: Observable) -> Observable:
    """Add an observable to the registry (and its variables): the one step that adding one takes.

    The scene schema, the run's schedule, the dataset's dims, units and coordinates and the docs
    are all read from the registry. Returns ``observable``.
    """
    if observable.key in OBSERVABLES:
        raise ValueError(f"observable {observable.key} is already registered")
    if hasattr(ObserveParams, observable.key) or observable.key in {f.name for f in fields(ObserveParams)}:
        raise ValueError(f"observable key {observable.key} is taken by ObserveParams.{observable.key}")
    clash = [v.name for v in observable.variables if v.name in VARIABLES]
    if clash:
        raise ValueError(f"variable {clash[0]} is already recorded by another observable")
    OBSERVABLES[observable.key] = observable
    VARIABLES.update({v.name: v for v in observable.variables})
    OBSERVABLE_KEYS[observable.key] = "velocity" in observable.needs
    return observable


def unregister(key: str) -> None:
    """Remove a registered observable (for tests that register one of their own)."""
    o = OBSERVABLES.pop(key)
    OBSERVABLE_KEYS.pop(key, None)
    for v in o.variables:
        VARIABLES.pop(v.name, None)


_V = Variable
OBSERVABLES: dict[str, Observable] = {
    o.key: o
    for o in (
        _observable(
            "row_velocity",
            {"velocity"},
            lambda s, spec: {"row_velocity": row_velocity(s.velocity)},
            Times,
            "mean x velocity per row",
            "`{times: [...]}`",
            _V("row_velocity", (_R, time_dim("row_velocity"), "row"), "a0/t0", "mean x velocity of the row <V_X>_n"),
        ),
        _observable(
            "order_parameter",
            {"velocity"},
            _order_parameter,
            OrderParameterSpec,
            "local and global order parameter",
            "`{every: T}` or `{times: [...]}`, optional `zero_below: 1e-14`",
            _V(
                "row_order_parameter",
                (_R, time_dim("order_parameter"), "row"),
                "1",
                "local order parameter phi_n = -<V_X>_n / <|V|>_n",
            ),
            _V(
                "order_parameter",
                (_R, time_dim("order_parameter")),
                "1",
                "global order parameter Phi = mean over rows of phi_n",
            ),
        ),
        _observable(
            "traction",
            {"forces"},
            lambda s, spec: {"traction": traction(s.forces, spec.layers)},
            TractionSpec,
            "traction on layers",
            "`{layers: [...], times: [...]}`",
            _V(
                "traction",
                (_R, time_dim("traction"), "layer", "column", "component"),
                "f0",
                "traction T = -(net spring force) on the cells of a layer",
            ),
        ),
        _observable(
            "velocity_correlation",
            {"velocity"},
            _velocity_correlation,
            CorrelationSpec,
            "velocity correlations in a strip",
            "`{rows: [first, last], times: [...], max_lag: L}`",
            _V(
                "velocity_correlation",
                (time_dim("velocity_correlation"), "direction", "lag"),
                "1",
                "velocity correlation <v(0).v(lag)> / <v^2> over the strip and realizations",
            ),
            _V(
                "velocity_correlation_pairs",
                ("direction", "lag"),
                "1",
                "number of cell pairs per realization behind each velocity_correlation value",
                "int64",
            ),
            constant=("velocity_correlation_pairs",),
        ),
        _observable(
            "snapshot",
            {"positions", "velocity"},
            lambda s, spec: {"position": _per_cell(s.positions), "velocity": _per_cell(s.velocity)},
            Times,
            "every cell's position and velocity",
            "`{times: [...]}`",
            _V("position", (_R, time_dim("snapshot"), "cell", "component"), "a0", "cell position R"),
            _V("velocity", (_R, time_dim("snapshot"), "cell", "component"), "a0/t0", "cell velocity V"),
        ),
        _observable(
            "network",
            (),
            _network,
            None,
            "the quenched network (bonds, stiffness, rest lengths)",
            "`true`",
            _V("bond_cell", ("bond", "end"), "1", "flat cell index of each end of a bond", "int64"),
            _V("bond_stiffness", (_R, "bond"), "f0/a0", "bond stiffness kappa_ij"),
            _V("bond_rest_length", (_R, "bond"), "a0", "bond rest length a0_ij"),
            _V("position0", (_R, "cell", "component"), "a0", "equilibrium position (after the epsilon shift)"),
        ),
        _observable(
            "final_state",
            (),
            _final_state,
            None,
            "the state at t_end, which `--continue-from` continues",
            "`true`",
            _V(
                "final_displacement",
                (_R, "cell", "component"),
                "a0",
                "displacement u from the perfect lattice at t_end, in the run's precision",
                RUN_PRECISION,
            ),
            _V(
                "final_step",
                (),
                "1",
                "steps done at t_end: the counter of the random streams' next step",
                "int64",
            ),
        ),
    )
}

VARIABLES: dict[str, Variable] = {v.name: v for o in OBSERVABLES.values() for v in o.variables}
OBSERVABLE_KEYS.update({k: "velocity" in o.needs for k, o in OBSERVABLES.items()})


@dataclass(frozen=True)
class Coordinate:
    """An index or label coordinate of a dataset dim, declared once.

    ``values(scene)`` gives its values; ``extra`` adds further coordinates along the same dim,
    as ``(name, values, attrs)``. ``size(scene)`` is the dim's length without building its
    values (the memory estimate asks it of scenes far too large to allocate); None: the
    length of ``values(scene)``, for a dim whose length does not grow with N or realizations.
    """

    dim: str
    values: Callable[[Any], np.ndarray]
    attrs: dict[str, str]
    extra: tuple[tuple[str, Callable[[Any], np.ndarray], dict[str, str]], ...] = ()
    size: Callable[[Any], int] | None = None

    def length(self, scene) -> int:
        """The length of the dim in a dataset of ``scene``."""
        return int(self.size(scene)) if self.size is not None else len(self.values(scene))


def _lattice(scene):
    from .lattice import Lattice

    return Lattice(scene.model.N, scene.model.a0)


def _index(n) -> Callable[[Any], np.ndarray]:
    return lambda scene: np.arange(n(scene))


def _rows(sc) -> int:
    return sc.model.N


def _cells(sc) -> int:
    return sc.model.N**2


def _bonds(sc) -> int:
    return _lattice(sc).n_bonds


def _lags(sc) -> int:
    return sc.observe.velocity_correlation.max_lag + 1


# the directions of velocity_correlation, in the order of its direction dim
DIRECTIONS = ("y", "diag_p", "diag_m")

COORDINATES: dict[str, Coordinate] = {
    c.dim: c
    for c in (
        Coordinate(
            "realization",
            lambda sc: np.arange(sc.run.first_realization, sc.run.first_realization + sc.run.realizations),
            {"units": "1", "standard_name": "realization", "long_name": "global realization index"},
            size=lambda sc: sc.run.realizations,
        ),
        Coordinate(
            "row",
            _index(_rows),
            {"units": "1", "long_name": "row index n of the lattice, counted from the wound edge (n = 0)"},
            size=_rows,
        ),
        Coordinate(
            "layer",
            lambda sc: np.array(sc.observe.traction.layers),
            {"units": "1", "long_name": "row index n of a traction layer"},
        ),
        Coordinate("column", _index(_rows), {"units": "1", "long_name": "column index m within the row"}, size=_rows),
        Coordinate(
            "cell",
            _index(_cells),
            {"units": "1", "long_name": "cell index n * N + m (row n, column m)"},
            extra=(
                ("cell_row", lambda sc: _lattice(sc).cell_row, {"units": "1", "long_name": "row index n of the cell"}),
                (
                    "cell_column",
                    lambda sc: _lattice(sc).cell_column,
                    {"units": "1", "long_name": "column index m of the cell"},
                ),
            ),
            size=_cells,
        ),
        Coordinate(
            "bond",
            _index(_bonds),
            {"units": "1", "long_name": "bond index (n * 2 + family) * N + m (family 0: bond a, 1: bond b)"},
            size=_bonds,
        ),
        Coordinate(
            "lag",
            _index(_lags),
            {"units": "1", "long_name": "lag: a number of cells along Y or of bonds along a diagonal"},
            size=_lags,
        ),
        Coordinate(
            "component",
            lambda sc: np.array(["x", "y"]),
            {"long_name": "vector component: x (along X, away from the wound) or y (along Y)"},
        ),
        Coordinate(
            "direction",
            lambda sc: np.array(DIRECTIONS),
            {
                "long_name": "direction of the correlation: y (cells along Y), diag_p (b bonds, Y increasing) "
                "or diag_m (a bonds, Y decreasing)"
            },
        ),
        Coordinate(
            "end",
            lambda sc: np.array(["upper", "lower"]),
            {"long_name": "end of a bond: upper (the cell in row n) or lower (the cell in row n + 1)"},
        ),
    )
}


def dim_size(dim: str, scene) -> int:
    """The length of ``dim`` in a dataset of ``scene``: the observation times of ``t_<key>``, else its coordinate's."""
    if dim.startswith("t_") and dim[2:] in OBSERVABLES and dim == time_dim(dim[2:]):
        spec = scene.observe.spec(dim[2:])
        return len(spec.times) if spec else 0
    return COORDINATES[dim].length(scene)


def variable_bytes(variable: Variable, scene) -> int:
    """Bytes of ``variable``'s array in a dataset of ``scene``: the product of its dims' lengths times its itemsize."""
    dtype = scene.run.precision if variable.dtype == RUN_PRECISION else variable.dtype
    n = np.dtype(dtype).itemsize
    for d in variable.dims:
        n *= dim_size(d, scene)  # Python ints: exact for any size
    return n


def record_bytes(scene, *, timed_only: bool = False) -> dict[str, int]:
    """Bytes of every observable ``scene`` enables, as its dataset holds the observable's variables.

    Parameters
    ----------
    timed_only : bool
        Count only the variables with a time dim (those recorded as one array per observation
        time and stacked along it at the end); constant and untimed ones count 0.

    Returns
    -------
    dict of str to int
        Per enabled observable key, the sum of :func:`variable_bytes` over its variables.
    """
    out: dict[str, int] = {}
    for key, o in OBSERVABLES.items():
        if scene.observe.spec(key):
            td = time_dim(key)
            out[key] = sum(variable_bytes(v, scene) for v in o.variables if not timed_only or td in v.dims)
    return out


def row_velocity(v: np.ndarray) -> np.ndarray:
    """Mean V_X of every row.

    Parameters
    ----------
    v : (R, 2, N, N) float [a0/t0]

    Returns
    -------
    (R, N) float64 [a0/t0]
    """
    return v[:, 0].mean(axis=2, dtype=np.float64)


def order_parameter(v: np.ndarray, zero_below: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """phi_n = -<V_X>_n / <|V|>_n per row and Phi = mean_n phi_n.

    A row whose velocities are all zero has phi_n = 0.

    Parameters
    ----------
    v : (R, 2, N, N) float [a0/t0]
    zero_below : float, optional
        The paper's rule, read literally: cells with -V_X < zero_below get
        V = 0 before the averages. Off (None) by default, see docs/model.md.

    Returns
    -------
    phi : (R, N) float64
    Phi : (R,) float64
    """
    vx = v[:, 0].astype(np.float64)
    vy = v[:, 1].astype(np.float64)
    if zero_below is not None:
        keep = -vx >= zero_below
        vx = np.where(keep, vx, 0.0)
        vy = np.where(keep, vy, 0.0)
    num = -vx.mean(axis=2)
    den = np.hypot(vx, vy).mean(axis=2)
    phi = np.divide(num, den, out=np.zeros_like(num), where=den > 0)
    return phi, phi.mean(axis=1)


def traction(f_spring: np.ndarray, layers) -> np.ndarray:
    """T = -F_spring on the given layers.

    Parameters
    ----------
    f_spring : (R, 2, N, N) float [f0]
    layers : sequence of int

    Returns
    -------
    (R, layer, column, component) float64 [f0]
    """
    t = -f_spring[:, :, list(layers), :].astype(np.float64)
    return np.moveaxis(t, 1, 3)


def diagonal_columns(N: int, rows: np.ndarray, cols: np.ndarray, family: int) -> np.ndarray:
    """Column reached from (rows, cols) after one bond of ``family`` (0: a, 1: b) into the next row."""
    off = np.where(rows % 2 == 0, -1, 0)
    return (cols + off + family) % N


def velocity_correlation(v: np.ndarray, rows: tuple[int, int], max_lag: int) -> tuple[np.ndarray, np.ndarray]:
    """C_vv(lag) along Y and along both bond diagonals.

    C(k) = <v(c) . v(c + k)> / <v^2>, averaged over cells c of the strip of
    rows [first, last] (both included) and over realizations; ``c + k`` is k
    cells further along Y (periodic), or k bonds further along the b (diag_p,
    Y increasing) or a (diag_m, Y decreasing) diagonal, which must stay in the
    strip. Velocities are used as they are (no mean subtracted).

    Parameters
    ----------
    v : (R, 2, N, N) float [a0/t0]
    rows : (first, last)
    max_lag : int

    Returns
    -------
    cvv : (3, max_lag + 1) float64
    pairs : (3, max_lag + 1) int64, pairs per realization behind each value
    """
    lo, hi = rows
    N = v.shape[-1]
    strip = v[:, :, lo : hi + 1, :].astype(np.float64)  # (R, 2, S, N)
    S = hi - lo + 1
    v2 = (strip**2).sum(axis=1).mean()
    out = np.zeros((3, max_lag + 1))
    pairs = np.zeros((3, max_lag + 1), dtype=np.int64)
    for k in range(max_lag + 1):
        shifted = np.roll(strip, -k, axis=3)
        out[0, k] = (strip * shifted).sum(axis=1).mean()
        pairs[0, k] = S * N
    nrow = np.arange(lo, hi + 1)[:, None] * np.ones((1, N), dtype=np.int64)
    for d, family in ((1, 1), (2, 0)):
        col = np.broadcast_to(np.arange(N), (S, N)).copy()
        row = nrow.copy()
        for k in range(max_lag + 1):
            ok = row <= hi
            if not ok.any():
                break
            i0 = np.nonzero(ok)
            end = v[:, :, row[ok], col[ok]].astype(np.float64)  # (R, 2, P)
            start = strip[:, :, i0[0], i0[1]]
            out[d, k] = (start * end).sum(axis=1).mean()
            pairs[d, k] = ok.sum()
            col = np.where(ok, diagonal_columns(N, row, col, family), col)
            row = row + 1
    cvv = out / v2 if v2 > 0 else np.zeros_like(out)
    return cvv, pairs


def reference_markdown() -> str:
    """The observable reference (docs/observables.md), generated from this registry."""
    lines = [
        "# Observables",
        "",
        "Generated from `membrane_nb.observables` by `python -m membrane_nb.observables > docs/observables.md`.",
        "Values are in model units (length a0, time t0, force f0; `1` is dimensionless). In the netCDF files",
        'each of these variables has the CF attribute `units = "1"` (its values are pure numbers: UDUNITS',
        'reads "a0" and "t0" as dimensionless and cannot read "f0"), and one in model units also has',
        "`model_units` holding the entry of the column below, as have the time coordinates (`t0`); see",
        "docs/model.md.",
        "",
        "| scene key (observe:) | variable | dims | model units | meaning |",
        "|---|---|---|---|---|",
    ]
    for key, o in OBSERVABLES.items():
        for v in o.variables:
            dims = ", ".join(v.dims)
            lines.append(f"| `{key}` | `{v.name}` | {dims} | {v.model_units} | {table_text(v.long_name)} |")
    return "\n".join(lines) + "\n"


def table_text(text: str) -> str:
    """``text`` for a cell of a Markdown table: ``|`` would end the cell and ``**`` start bold text."""
    return text.replace("|", "\\|").replace("*", "\\*")


if __name__ == "__main__":
    print(reference_markdown(), end="")

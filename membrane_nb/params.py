"""Parameters of a run as frozen dataclasses, with units in the field metadata.

Checks that involve only one dataclass live in its ``__post_init__``; checks
that relate sections (observation times against ``t_end``, layers against
``N``, the time-step bound) live in :class:`Scene`. Every failure raises
:class:`SceneError` whose message starts with the dotted key it concerns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

DRIVES = ("ldm", "pm")
FAR_EDGES = ("free", "fixed")
INTEGRATORS = ("euler", "heun")
PRECISIONS = ("float64", "float32")
VELOCITIES = ("drift", "piv")


MAX_TIMES = 10**6  # observation times of one observable
MAX_N = 2**31 - 1  # lattice size; far beyond any machine's memory, but a bound the index types hold
MAX_MAGNITUDE = 1e100  # no parameter beyond this: larger ones overflow the float64 arithmetic


class SceneError(ValueError):
    """A scene (or sweep) that cannot be run; the message is one line naming the key.

    ``where`` is the scene's file or built-in name when the message does not
    already name it (the command line puts it in front).
    """

    def __init__(self, message: str, where: str | None = None) -> None:
        super().__init__(message)
        self.where = where


def short(value, limit: int = 60) -> str:
    """``repr(value)``, cut to about ``limit`` characters for an error message."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[: limit - 3]}... ({len(text)} characters)"


def _meta(units: str, doc: str) -> dict:
    return {"units": units, "doc": doc}


def _require(ok: bool, key: str, message: str) -> None:
    if not ok:
        raise SceneError(f"{key}: {message}")


@dataclass(frozen=True, kw_only=True)
class ModelParams:
    """The membrane: lattice, disorder, drive, noise and drag."""

    N: int = field(default=128, metadata=_meta("1", "rows, and cells per row"))
    a0: float = field(default=1.0, metadata=_meta("a0", "rest length of a bond on the perfect lattice"))
    c0: float = field(default=10.0, metadata=_meta("f0 t0/a0", "substrate drag coefficient"))
    F0: float = field(default=1.0, metadata=_meta("f0", "magnitude of the mean active force"))
    sigma: float = field(default=0.2, metadata=_meta("f0^2 t0", "noise strength: <eta eta> = 2 sigma A_n delta(t)"))
    xi: float = field(default=5.0, metadata=_meta("1", "decay length of the pm drive, in rows"))
    drive: str = field(default="ldm", metadata=_meta("", "ldm (row 0 only) or pm (all rows, exp(-n/xi))"))
    kappa: tuple[float, float] = field(
        default=(0.25, 0.75), metadata=_meta("f0/a0", "bond stiffness range [kappa_min, kappa_max], uniform")
    )
    epsilon: float = field(default=0.0, metadata=_meta("a0", "bond-length disorder: equilibrium shifts in [-eps, eps]"))
    delta: float = field(default=0.025, metadata=_meta("a0", "initial random displacement in [-delta, delta]"))
    far_edge: str = field(default="free", metadata=_meta("", "free or fixed (row N-1 clamped)"))

    def __post_init__(self) -> None:
        _require(
            isinstance(self.N, int) and 2 <= self.N <= MAX_N,
            "model.N",
            f"must be an integer in [2, 2**31 - 1], got {short(self.N)}",
        )
        for key in ("a0", "c0", "xi"):
            v = getattr(self, key)
            _require(math.isfinite(v) and v > 0, f"model.{key}", f"must be a finite number > 0, got {short(v)}")
        for key in ("F0", "sigma", "delta"):
            v = getattr(self, key)
            _require(math.isfinite(v) and v >= 0, f"model.{key}", f"must be a finite number >= 0, got {short(v)}")
        _require(self.drive in DRIVES, "model.drive", f"must be one of {', '.join(DRIVES)}, got {short(self.drive)}")
        _require(
            self.far_edge in FAR_EDGES,
            "model.far_edge",
            f"must be one of {', '.join(FAR_EDGES)}, got {short(self.far_edge)}",
        )
        kmin, kmax = self.kappa
        _require(
            math.isfinite(kmin) and math.isfinite(kmax) and 0 <= kmin <= kmax,
            "model.kappa",
            f"must be a number >= 0 or [kappa_min, kappa_max] with 0 <= kappa_min <= kappa_max, got {list(self.kappa)}",
        )
        _require(
            math.isfinite(self.epsilon) and 0 <= self.epsilon < 0.5 * self.a0,
            "model.epsilon",
            f"must satisfy 0 <= epsilon < a0/2 = {0.5 * self.a0:g}, got {short(self.epsilon)}",
        )

    @property
    def kappa_min(self) -> float:
        return self.kappa[0]

    @property
    def kappa_max(self) -> float:
        return self.kappa[1]

    @property
    def homogeneous(self) -> bool:
        """True when every bond has the same stiffness."""
        return self.kappa[0] == self.kappa[1]

    @property
    def dt_bound(self) -> float:
        """Largest time step accepted without an override, c0 / (4 kappa_max) [t0]."""
        return math.inf if self.kappa_max == 0 else self.c0 / (4.0 * self.kappa_max)


@dataclass(frozen=True, kw_only=True)
class RunParams:
    """How long, how finely and how many realizations."""

    t_end: float = field(default=1000.0, metadata=_meta("t0", "duration of the run"))
    dt: float = field(default=0.1, metadata=_meta("t0", "time step"))
    integrator: str = field(default="euler", metadata=_meta("", "euler (Euler-Maruyama) or heun (stochastic Heun)"))
    precision: str = field(default="float64", metadata=_meta("", "float64 or float32 state and kernels"))
    realizations: int = field(default=8, metadata=_meta("1", "number of disorder/noise realizations"))
    seed: int = field(default=2012, metadata=_meta("1", "seed of every random stream"))
    first_realization: int = field(
        default=0, metadata=_meta("1", "global index of the first realization (realization r is the same in any batch)")
    )
    allow_unstable_dt: bool = field(default=False, metadata=_meta("", "accept dt above c0/(4 kappa_max)"))

    def __post_init__(self) -> None:
        _require(
            math.isfinite(self.t_end) and self.t_end >= 0,
            "run.t_end",
            f"must be a number >= 0, got {short(self.t_end)}",
        )
        _require(math.isfinite(self.dt) and self.dt > 0, "run.dt", f"must be a number > 0, got {short(self.dt)}")
        _require(
            self.integrator in INTEGRATORS,
            "run.integrator",
            f"must be one of {', '.join(INTEGRATORS)}, got {short(self.integrator)}",
        )
        _require(
            self.precision in PRECISIONS,
            "run.precision",
            f"must be one of {', '.join(PRECISIONS)}, got {short(self.precision)}",
        )
        for key in ("realizations",):
            v = getattr(self, key)
            _require(isinstance(v, int) and v >= 1, f"run.{key}", f"must be an integer >= 1, got {short(v)}")
        for key in ("seed", "first_realization"):
            v = getattr(self, key)
            _require(
                isinstance(v, int) and 0 <= v < 2**63,
                f"run.{key}",
                f"must be an integer in [0, 2**63 - 1 = {2**63 - 1}], got {short(v)}",
            )
        last = self.first_realization + self.realizations - 1
        _require(
            last < 2**63,
            "run.realizations",
            f"first_realization + realizations - 1 = {last} exceeds the largest realization index 2**63 - 1",
        )
        steps = self.t_end / self.dt
        _require(
            steps < 2**53,
            "run.t_end",
            f"must be fewer than 2**53 steps of dt = {self.dt:g}, got t_end / dt = {steps:g}",
        )
        _require(
            abs(steps - round(steps)) < 1e-6,
            "run.t_end",
            f"must be a whole number of steps of dt = {self.dt:g}, got {self.t_end:g}",
        )

    @property
    def n_steps(self) -> int:
        return int(round(self.t_end / self.dt))

    def step_of(self, t: float, key: str) -> int:
        """Step index of time ``t``; a time that is not a whole number of steps is an error."""
        s = t / self.dt
        _require(abs(s - round(s)) < 1e-6, key, f"time {t:g} is not a whole number of steps of dt = {self.dt:g}")
        return int(round(s))


@dataclass(frozen=True)
class Times:
    """Observation times of one observable [t0]."""

    times: tuple[float, ...]


@dataclass(frozen=True)
class OrderParameterSpec(Times):
    zero_below: float | None = None  # the paper's "-V_X < 1e-14 set to zero" rule; off by default


@dataclass(frozen=True)
class TractionSpec(Times):
    layers: tuple[int, ...] = ()


@dataclass(frozen=True)
class CorrelationSpec(Times):
    rows: tuple[int, int] = (0, 0)
    max_lag: int = 0


@dataclass(frozen=True, kw_only=True)
class ObserveParams:
    """What to record. ``None`` means the observable is not computed at all."""

    row_velocity: Times | None = None
    order_parameter: OrderParameterSpec | None = None
    traction: TractionSpec | None = None
    velocity_correlation: CorrelationSpec | None = None
    snapshot: Times | None = None
    network: bool = False
    velocity: str = "drift"
    piv_interval: float = 1.0

    def __post_init__(self) -> None:
        _require(
            self.velocity in VELOCITIES,
            "observe.velocity",
            f"must be one of {', '.join(VELOCITIES)}, got {short(self.velocity)}",
        )
        _require(
            math.isfinite(self.piv_interval) and self.piv_interval > 0,
            "observe.piv_interval",
            f"must be a number > 0, got {short(self.piv_interval)}",
        )

    @property
    def records_nothing(self) -> bool:
        """True when no observable is requested (a run would record nothing)."""
        return not self.timed() and not self.network

    def timed(self) -> dict[str, Times]:
        """The requested observables that have observation times, by name."""
        return {f.name: getattr(self, f.name) for f in fields(self) if isinstance(getattr(self, f.name), Times)}


@dataclass(frozen=True)
class Scene:
    """A complete, validated description of one run.

    ``text`` is the YAML the scene was read from after overrides, stored in
    every dataset for provenance.
    """

    model: ModelParams
    run: RunParams
    observe: ObserveParams
    name: str = "scene"
    text: str = ""
    dt_auto: str = ""  # how run.dt: auto was resolved, if it was

    def __post_init__(self) -> None:
        m, r, o = self.model, self.run, self.observe
        if r.dt > m.dt_bound and not r.allow_unstable_dt:
            raise SceneError(
                f"run.dt: {r.dt:g} exceeds the stability bound c0/(4 kappa_max) = {m.dt_bound:g}; "
                "use a smaller dt or set run.allow_unstable_dt: true"
            )
        for name, spec in o.timed().items():
            key = f"observe.{name}.times"
            _require(len(spec.times) > 0, key, "must list at least one time")
            _require(
                len(spec.times) <= MAX_TIMES, key, f"lists {len(spec.times)} times; at most {MAX_TIMES} are allowed"
            )
            seen: dict[int, float] = {}
            for t in spec.times:
                _require(0 <= t <= r.t_end, key, f"time {t:g} is outside [0, t_end = {r.t_end:g}]")
                s = r.step_of(t, key)
                if s in seen:
                    raise SceneError(
                        f"{key}: time {t:g} is listed twice"
                        if seen[s] == t
                        else f"{key}: times {seen[s]:g} and {t:g} are the same step of dt = {r.dt:g}; "
                        "list each observation time once"
                    )
                seen[s] = t
                if o.velocity == "piv" and name != "traction":
                    _require(
                        t >= o.piv_interval - 1e-12,
                        key,
                        f"time {t:g} is earlier than observe.piv_interval = {o.piv_interval:g}",
                    )
        if o.velocity == "piv":
            r.step_of(o.piv_interval, "observe.piv_interval")
        if o.traction is not None:
            _require(len(o.traction.layers) > 0, "observe.traction.layers", "must list at least one layer")
            for i, n in enumerate(o.traction.layers):
                _require(0 <= n < m.N, "observe.traction.layers", f"layer {n} is outside [0, N = {m.N})")
                _require(n not in o.traction.layers[:i], "observe.traction.layers", f"layer {n} is listed twice")
        c = o.velocity_correlation
        if c is not None:
            lo, hi = c.rows
            _require(
                0 <= lo <= hi < m.N,
                "observe.velocity_correlation.rows",
                f"must be [first, last] with 0 <= first <= last < N = {m.N}, got {list(c.rows)}",
            )
            _require(
                0 <= c.max_lag < m.N,
                "observe.velocity_correlation.max_lag",
                f"must be an integer in [0, N = {m.N}), got {c.max_lag}",
            )

"""Parameters of a run as frozen dataclasses, with units in the field metadata.

Checks that involve only one dataclass live in its ``__post_init__``; checks
that relate sections (observation times against ``t_end``, layers against
``N``, the time-step bound) live in :class:`Scene`. Every failure raises
:class:`SceneError` whose message starts with the dotted key it concerns.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields

from .integrators import INTEGRATORS, on_device

FAR_EDGES = ("free", "fixed")
PRECISIONS = ("float64", "float32")
BACKENDS = ("cpu", "cuda")
VELOCITIES = ("drift", "piv")


MAX_TIMES = 10**6  # observation times of one observable
MAX_N = 2**31 - 1  # lattice size; far beyond any machine's memory, but a bound the index types hold
MAX_MAGNITUDE = 1e100  # no parameter beyond this: larger ones overflow the float64 arithmetic
# a scene or sweep file, or a --set value: its size, and the nodes (values, keys, lists, mappings) of its
# expanded YAML, an alias counting every node of what it repeats. The pure-Python YAML parser takes about
# 10 us and 300 bytes per node; 100 000 nodes parse in about 1 s and 40 MB. A real scene has some hundred
# nodes; a listed series of times is one node per time, so fewer than MAX_YAML_NODES times can be listed
# in a file (MAX_TIMES only through ``every``, or a list given from Python)
MAX_YAML_BYTES = 2**20
MAX_YAML_NODES = 100_000


class SceneError(ValueError):
    """A scene (or sweep) that cannot be run; the message is one line naming the key.

    ``where`` is the scene's file or built-in name when the message does not
    already name it (the command line puts it in front).
    """

    def __init__(self, message: str, where: str | None = None) -> None:
        super().__init__(message)
        self.where = where


class _Full(Exception):
    """The preview of :func:`short` has its characters."""


def _preview(value, out: list[str], room: list[int], inside: set[int]) -> None:
    """Append the pieces of ``repr(value)`` to ``out`` until ``room[0]`` characters are written.

    Containers are walked piece by piece, so that a list of 10^9 items (or a structure a YAML alias
    repeats) is never turned into one string; ``inside`` holds the containers being written, as
    ``repr`` writes ``[...]`` for a list inside itself.
    """

    def put(text: str) -> None:
        out.append(text)
        room[0] -= len(text)
        if room[0] <= 0:
            raise _Full

    if isinstance(value, (list, tuple, dict, set, frozenset)) and type(value).__repr__ in (
        list.__repr__,
        tuple.__repr__,
        dict.__repr__,
        set.__repr__,
        frozenset.__repr__,
    ):
        if id(value) in inside:
            put("{...}" if isinstance(value, dict) else "[...]")
            return
        if isinstance(value, (set, frozenset)) and not value:
            put(repr(value))
            return
        inside.add(id(value))
        opening, closing = {list: ("[", "]"), tuple: ("(", ")"), dict: ("{", "}")}.get(type(value), ("{", "}"))
        if isinstance(value, frozenset):
            opening, closing = "frozenset({", "})"
        put(opening)
        for i, item in enumerate(value.items() if isinstance(value, dict) else value):
            if i:
                put(", ")
            if isinstance(value, dict):
                _preview(item[0], out, room, inside)
                put(": ")
                item = item[1]
            _preview(item, out, room, inside)
        if isinstance(value, tuple) and len(value) == 1:
            put(",")
        put(closing)
        inside.discard(id(value))
    elif isinstance(value, str):
        put(repr(value[: room[0] + 1]) if len(value) > room[0] else repr(value))
    elif isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 1000:
        put(f"<an integer of about {int(value.bit_length() * math.log10(2)) + 1} digits>")
    else:
        put(repr(value))


def short(value, limit: int = 60) -> str:
    """``repr(value)``, cut to about ``limit`` characters for an error message.

    Only about ``limit`` characters of the repr are ever built (a value that YAML aliases repeat a
    billion times costs no more than a short one); a cut value says how long it is.
    """
    out: list[str] = []
    try:
        _preview(value, out, [limit + 1], set())
    except _Full:
        pass
    text = "".join(out)
    if len(text) <= limit:
        return text
    if isinstance(value, str):
        size = f" ({len(value)} characters)"
    elif isinstance(value, (list, tuple, dict, set, frozenset)):
        size = f" ({type(value).__name__} of {len(value)} items)"
    else:
        size = ""
    return f"{text[: limit - 3]}...{size}"


def did_you_mean(name: str, allowed) -> str:
    """``"; did you mean 'x'?"`` for the closest of ``allowed``, or ``""``: the hint of every unknown-key error."""
    close = difflib.get_close_matches(name[:100], [str(a) for a in allowed], n=1)
    return f"; did you mean '{close[0]}'?" if close else ""


def _meta(units: str, doc: str, kind: str = "", allowed: str = "") -> dict:
    """Field metadata: the scene key's units, meaning, value kind and allowed values.

    ``kind`` is how ``scene`` converts a YAML value ("int", "float", "str", "bool", "kappa",
    "dt", "times", "ints", "pair"); ``allowed`` is the docs' wording of the valid values. The
    scene schema and the key tables of docs/scenes.md are generated from these.
    """
    return {"units": units, "doc": doc, "kind": kind, "allowed": allowed}


class _DriveMeta(Mapping):
    """The metadata of ``model.drive`` (as :func:`_meta`'s), whose allowed values and meaning are
    read from the drive registry (:mod:`membrane_nb.drives`) when asked: a drive registered after
    import is listed by the scene docs and the sweep files like the built-in ones."""

    _keys = ("units", "doc", "kind", "allowed")

    def __getitem__(self, key: str) -> str:
        from .drives import DRIVES

        if key == "doc":
            return "; ".join(f"{name}: {d.doc}" for name, d in DRIVES.items())
        if key == "allowed":
            return ", ".join(DRIVES)
        return {"units": "", "kind": "str"}[key]

    def __iter__(self):
        return iter(self._keys)

    def __len__(self) -> int:
        return len(self._keys)


def _num(x: float) -> str:
    """``x`` for a message: as ``:g`` writes it when that reads back as ``x``, else every digit.

    Two times 1e-10 apart are then written apart (``1.0 and 1.0000000001``, not ``1 and 1``).
    """
    text = f"{x:g}"
    try:
        return text if float(text) == x else repr(float(x))
    except (TypeError, ValueError, OverflowError):
        return short(x)


def _require(ok: bool, key: str, message: str) -> None:
    if not ok:
        raise SceneError(f"{key}: {message}")


@dataclass(frozen=True, kw_only=True)
class ModelParams:
    """The membrane: lattice, disorder, drive, noise and drag."""

    N: int = field(default=128, metadata=_meta("1", "rows, and cells per row", "int", "integer >= 2"))
    a0: float = field(default=1.0, metadata=_meta("a0", "rest length of a bond on the perfect lattice", "float", "> 0"))
    c0: float = field(default=10.0, metadata=_meta("f0 t0/a0", "substrate drag coefficient", "float", "> 0"))
    F0: float = field(default=1.0, metadata=_meta("f0", "magnitude of the mean active force", "float", ">= 0"))
    sigma: float = field(
        default=0.2, metadata=_meta("f0^2 t0", "noise strength: <eta eta> = 2 sigma A_n delta(t)", "float", ">= 0")
    )
    xi: float = field(
        default=5.0, metadata=_meta("1", "decay length of the pm drive, in rows (ignored for ldm)", "float", "> 0")
    )
    drive: str = field(
        default="ldm",
        metadata=_DriveMeta(),
    )
    kappa: tuple[float, float] = field(
        default=(0.25, 0.75),
        metadata=_meta(
            "f0/a0",
            "stiffness, uniform on [min, max]; a number or equal bounds = homogeneous",
            "kappa",
            "number, or [min, max] with 0 <= min <= max",
        ),
    )
    epsilon: float = field(
        default=0.0,
        metadata=_meta(
            "a0", "equilibrium shifts uniform on [-epsilon, epsilon] per component", "float", "0 <= epsilon < a0/2"
        ),
    )
    delta: float = field(
        default=0.025,
        metadata=_meta("a0", "initial random displacement, uniform on [-delta, delta]", "float", ">= 0"),
    )
    far_edge: str = field(
        default="free",
        metadata=_meta("", "row N-1 free, or clamped at its initial position", "str", ", ".join(FAR_EDGES)),
    )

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
        from .drives import DRIVES  # here: the registry, with the drives registered since import

        _require(
            isinstance(self.drive, str) and self.drive in DRIVES,
            "model.drive",
            f"must be one of {', '.join(DRIVES)}, got {short(self.drive)}",
        )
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

    t_end: float = field(
        default=1000.0,
        metadata=_meta("t0", "duration", "float", ">= 0, a whole number of steps, fewer than 2**53 of them"),
    )
    dt: float | str = field(
        default=0.1,
        metadata=_meta(
            "t0",
            "time step; `auto` chooses dt and integrator (docs/speed_accuracy.md)",
            "dt",
            "> 0 and <= c0/(4 kappa_max), or `auto`",
        ),
    )
    tolerance: float = field(
        default=1e-2,
        metadata=_meta("1", "relative error allowed on the drift velocity", "float", "> 0, only with `dt: auto`"),
    )
    integrator: str = field(
        default="euler",
        metadata=_meta("", " or ".join(i.doc for i in INTEGRATORS.values()), "str", ", ".join(INTEGRATORS)),
    )
    precision: str = field(
        default="float64", metadata=_meta("", "precision of state and kernels", "str", ", ".join(PRECISIONS))
    )
    backend: str = field(
        default="cpu",
        metadata=_meta(
            "",
            "where the kernels run: the CPU engine, or an NVIDIA GPU (membrane_nb[cuda])",
            "str",
            ", ".join(BACKENDS),
        ),
    )
    realizations: int = field(default=8, metadata=_meta("1", "realizations advanced together", "int", ">= 1"))
    seed: int = field(default=2012, metadata=_meta("1", "seed of all random streams", "int", "integer >= 0"))
    first_realization: int = field(
        default=0,
        metadata=_meta("1", "global index of the first realization (the same in any batch)", "int", "integer >= 0"),
    )
    allow_unstable_dt: bool = field(
        default=False, metadata=_meta("", "accept dt above the bound c0/(4 kappa_max)", "bool", "true, false")
    )

    def __post_init__(self) -> None:
        _require(
            math.isfinite(self.t_end) and self.t_end >= 0,
            "run.t_end",
            f"must be a number >= 0, got {short(self.t_end)}",
        )
        _require(
            isinstance(self.integrator, str) and self.integrator in INTEGRATORS,
            "run.integrator",
            f"must be one of {', '.join(INTEGRATORS)}, got {short(self.integrator)}",
        )
        _require(
            self.precision in PRECISIONS,
            "run.precision",
            f"must be one of {', '.join(PRECISIONS)}, got {short(self.precision)}",
        )
        _require(
            self.backend in BACKENDS,
            "run.backend",
            f"must be one of {', '.join(BACKENDS)}, got {short(self.backend)}",
        )
        _require(
            self.backend != "cuda" or INTEGRATORS[self.integrator].on_device,
            "run.backend",
            f"cuda has no kernels for run.integrator: {self.integrator}; use run.backend: cpu, "
            f"or an integrator with device kernels ({', '.join(on_device())})",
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
            f"first_realization + realizations - 1 = {short(last)} exceeds the largest realization index 2**63 - 1",
        )
        _require(
            math.isfinite(self.tolerance) and self.tolerance > 0,
            "run.tolerance",
            f"must be a number > 0, got {short(self.tolerance)}",
        )
        if self.auto_dt:  # chosen later (membrane_nb.autodt); the checks below need a number
            return
        dt = self.dt
        if isinstance(dt, str):  # other than auto: load_scene refuses it, RunParams(dt=...) from Python may not
            raise SceneError(f"run.dt: must be a number > 0 or auto, got {short(dt)}")
        _require(math.isfinite(dt) and dt > 0, "run.dt", f"must be a number > 0, got {short(dt)}")
        steps = self.t_end / dt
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
    def auto_dt(self) -> bool:
        """True for ``dt: auto`` before the time step is chosen (such a scene cannot run)."""
        return self.dt == "auto"

    @property
    def dt_value(self) -> float:
        """``dt`` [t0] as a number; a ValueError for ``dt: auto`` before the time step is chosen."""
        dt = self.dt
        if isinstance(dt, str):
            raise ValueError("run.dt is auto: choose it first (membrane_nb.autodt.choose)")
        return dt

    @property
    def n_steps(self) -> int:
        return int(round(self.t_end / self.dt_value))

    def step_of(self, t: float, key: str) -> int:
        """Step index of time ``t``; a time that is not a whole number of steps is an error."""
        dt = self.dt_value
        s = t / dt
        _require(abs(s - round(s)) < 1e-6, key, f"time {_num(t)} is not a whole number of steps of dt = {_num(dt)}")
        return int(round(s))


# the scene key of every registered observable -> whether it needs velocities; filled by
# membrane_nb.observables.register (params knows no observable itself)
OBSERVABLE_KEYS: dict[str, bool] = {}

_TIMES = _meta("t0", "observation times", "times", "whole numbers of steps in [0, t_end]")


def _every(key: str, every: float, t_end: float, dt: float) -> tuple[float, ...]:
    """Observation times 0, every, 2 every, ... up to t_end, each rounded to a whole step of dt."""
    if not every > 0:
        raise SceneError(f"{key}: must be a number > 0, got {short(every)}")
    if every < dt:
        # times are rounded to whole steps: a shorter interval would only repeat them
        raise SceneError(f"{key}: must be at least run.dt = {dt:g}, got {short(every)}")
    n = int(math.floor(t_end / every + 1e-9))
    if n + 1 > MAX_TIMES:
        raise SceneError(
            f"{key}: gives {n + 1} observation times up to t_end = {t_end:g}; at most {MAX_TIMES} are allowed"
        )
    return tuple(round(k * every / dt) * dt for k in range(n + 1))


@dataclass(frozen=True)
class Times:
    """The scene entry of an observable recorded at observation times [t0].

    Subclasses add keys (fields with ``_meta``); ``build`` turns the converted entry into the
    spec and ``check`` relates it to the model once the whole scene is known.
    """

    times: tuple[float, ...] = field(default=(), metadata=_TIMES)

    @classmethod
    def build(cls, entry: dict, run: RunParams, key: str) -> Times:
        """The spec from its converted scene entry (``observe.<key>``)."""
        return cls(**entry)

    def check(self, model: ModelParams, key: str) -> None:
        """Checks against the model (``key`` is ``observe.<name>``); none for plain times."""


@dataclass(frozen=True)
class OrderParameterSpec(Times):
    every: float | None = field(
        default=None,
        metadata=_meta("t0", "observe at t = 0, every, 2 every, ... (instead of times)", "float", ">= run.dt"),
    )
    zero_below: float | None = field(
        default=None,
        metadata=_meta(
            "a0/t0", "the paper's rule: cells with -V_X below it get V = 0 (off by default)", "float", "a number"
        ),
    )

    @classmethod
    def build(cls, entry: dict, run: RunParams, key: str) -> OrderParameterSpec:
        if "every" in entry and "times" in entry:
            raise SceneError(f"{key}: give either every or times, not both")
        every = entry.get("every")
        if every is None:
            return cls(**entry)
        # with dt: auto the times are multiples of every until dt is chosen (autodt reads every)
        times = _every(f"{key}.every", every, run.t_end, every if run.auto_dt else run.dt_value)
        return cls(times=times, every=every, zero_below=entry.get("zero_below"))


@dataclass(frozen=True)
class TractionSpec(Times):
    layers: tuple[int, ...] = field(default=(), metadata=_meta("1", "rows to record", "ints", "rows in [0, N)"))

    def check(self, model: ModelParams, key: str) -> None:
        _require(len(self.layers) > 0, f"{key}.layers", "must list at least one layer")
        for i, n in enumerate(self.layers):
            _require(0 <= n < model.N, f"{key}.layers", f"layer {short(n)} is outside [0, N = {model.N})")
            _require(n not in self.layers[:i], f"{key}.layers", f"layer {short(n)} is listed twice")


@dataclass(frozen=True)
class CorrelationSpec(Times):
    rows: tuple[int, int] = field(
        default=(0, 0),
        metadata=_meta("1", "the strip of rows, both included", "pair", "[first, last], 0 <= first <= last < N"),
    )
    max_lag: int = field(default=0, metadata=_meta("1", "largest lag", "int", "integer in [0, N)"))

    @classmethod
    def build(cls, entry: dict, run: RunParams, key: str) -> CorrelationSpec:
        for k in ("rows", "max_lag"):
            if k not in entry:
                raise SceneError(f"{key}.{k}: required")
        return cls(**entry)

    def check(self, model: ModelParams, key: str) -> None:
        lo, hi = self.rows
        _require(
            0 <= lo <= hi < model.N,
            f"{key}.rows",
            f"must be [first, last] with 0 <= first <= last < N = {model.N}, got {short(list(self.rows))}",
        )
        _require(
            0 <= self.max_lag < model.N,
            f"{key}.max_lag",
            f"must be an integer in [0, N = {model.N}), got {short(self.max_lag)}",
        )


@dataclass(frozen=True, kw_only=True)
class ObserveParams:
    """What to record: the requested observables and how velocities are measured.

    ``requested`` pairs the scene key of each requested observable (see
    ``membrane_nb.observables.OBSERVABLES``) with its spec (a :class:`Times`) or with True
    for one without times (``network``, ``final_state``); a mapping given here is stored as such pairs, so that
    a scene stays hashable. An observable that is not requested is not computed at all;
    ``observe.<key>`` reads its spec, or None (False for ``network`` and ``final_state``).
    """

    requested: tuple[tuple[str, Times | bool], ...] = ()
    velocity: str = field(
        default="drift",
        metadata=_meta("", "which velocity the observables use", "str", ", ".join(VELOCITIES)),
    )
    piv_interval: float = field(
        default=1.0,
        metadata=_meta(
            "t0", "tau of the PIV velocity (R(t) - R(t - tau)) / tau", "float", "> 0, a whole number of steps"
        ),
    )

    def __post_init__(self) -> None:
        if isinstance(self.requested, Mapping):
            object.__setattr__(self, "requested", tuple(self.requested.items()))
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

    def __getattr__(self, name: str):
        # only a registered observable's key reads its spec (before membrane_nb.observables is
        # imported, as params alone is, there is no registry to check against: spec(name) then)
        if name.startswith("__") or (OBSERVABLE_KEYS and name not in OBSERVABLE_KEYS):
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        spec = dict(self.__dict__.get("requested", ())).get(name)
        return spec if spec is not None else (False if name in ("network", "final_state") else None)

    @property
    def names(self) -> tuple[str, ...]:
        """The scene keys of the requested observables, in the scene's order."""
        return tuple(k for k, _ in self.requested)

    def spec(self, name: str) -> Times | bool | None:
        """The requested spec of observable ``name`` (None if not requested)."""
        return dict(self.requested).get(name)

    @property
    def records_nothing(self) -> bool:
        """True when no observable is requested (a run would record nothing)."""
        return not self.requested

    def timed(self) -> dict[str, Times]:
        """The requested observables that have observation times, by name."""
        return {k: v for k, v in self.requested if isinstance(v, Times)}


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
    # the file or built-in scene it was read from ("" for a mapping): what the command line puts in
    # front of an error that concerns the whole scene; not part of the scene's identity
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        m, r, o = self.model, self.run, self.observe
        if not r.auto_dt and r.dt_value > m.dt_bound and not r.allow_unstable_dt:
            raise SceneError(
                f"run.dt: {r.dt:g} exceeds the stability bound c0/(4 kappa_max) = {m.dt_bound:g}; "
                "use a smaller dt or set run.allow_unstable_dt: true"
            )
        for name, spec in o.timed().items():
            # the key the user wrote: times, or every (whose times start at t = 0)
            every = getattr(spec, "every", None) is not None
            key = f"observe.{name}.every" if every else f"observe.{name}.times"
            _require(len(spec.times) > 0, key, "must list at least one time")
            _require(
                len(spec.times) <= MAX_TIMES, key, f"lists {len(spec.times)} times; at most {MAX_TIMES} are allowed"
            )
            seen: dict[int, float] = {}
            for t in spec.times:
                _require(0 <= t <= r.t_end, key, f"time {_num(t)} is outside [0, t_end = {_num(r.t_end)}]")
                if o.velocity == "piv" and OBSERVABLE_KEYS.get(name, True):  # it needs velocities
                    _require(
                        t >= o.piv_interval - 1e-12,
                        key,
                        f"time {_num(t)} is earlier than observe.piv_interval = {_num(o.piv_interval)}"
                        + (
                            " (every starts at t = 0; with velocity: piv list the times from piv_interval on)"
                            if every
                            else ""
                        ),
                    )
                if r.auto_dt:
                    continue
                s = r.step_of(t, key)
                if s in seen:
                    raise SceneError(
                        f"{key}: time {_num(t)} is listed twice"
                        if seen[s] == t
                        else f"{key}: times {_num(seen[s])} and {_num(t)} are the same step of dt = "
                        f"{_num(r.dt_value)}; list each observation time once"
                    )
                seen[s] = t
        if o.velocity == "piv" and not r.auto_dt:
            _require(
                r.step_of(o.piv_interval, "observe.piv_interval") >= 1,
                "observe.piv_interval",
                f"must be at least one step, run.dt = {r.dt:g}, got {o.piv_interval:g}",
            )
        for name, spec in o.timed().items():
            spec.check(m, f"observe.{name}")


def section_schema(cls) -> dict:
    """The scene keys of one dataclass: field name -> value kind, for the fields that are keys."""
    return {f.name: f.metadata["kind"] for f in fields(cls) if f.metadata.get("kind")}

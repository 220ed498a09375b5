"""Runs that outlive their process: resumed from a check-point, or continued to a later time.

:func:`execute` runs a scene the way ``membrane-nb run`` and :func:`membrane_nb.run` do: from a
check-point when one is present (announced on one line), writing check-points while it runs
when asked, or continuing a finished run's file to a later ``t_end``. Because the random
streams are pure functions of (seed, realization, step, cell), a resumed or continued run is,
bit for bit, the run that was never interrupted.

:func:`check_continuation` holds the rules for ``--continue-from``: the later scene equals the
earlier one in every model and run key except a later ``run.t_end``, and every observation it
asks for up to the earlier ``t_end`` is one that the earlier file holds (same spec, those times);
the earlier file must hold its final state (``observe.final_state: true``).
"""

from __future__ import annotations

import dataclasses
import numbers
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from . import observables as obs
from .checkpoint import CheckpointError, Periodic, stale_partials
from .dynamics import host_changed
from .engine import Ensemble
from .files import check_output_file
from .params import Scene, SceneError
from .result import RunResult
from .units import ROUND_TRIP, UnitsError, require_model_units

__all__ = [
    "CheckpointError",
    "Plan",
    "execute",
    "resume",
    "discard",
    "continue_from_file",
    "check_continuation",
    "checkpoint_path",
]


def checkpoint_path(output: str | Path) -> Path:
    """Where the check-point of the output file ``output`` lives: ``OUTPUT.checkpoint``."""
    return Path(f"{output}.checkpoint")


def _remove_stale_partials(path: Path) -> None:
    for tmp in stale_partials(path):
        tmp.unlink(missing_ok=True)


def discard(path: str | Path, tidy: bool = True) -> None:
    """Remove the check-point ``path`` and (``tidy``) the temporary files a killed write left beside it.

    ``tidy=False`` is for callers that remove those temporary files themselves, for a whole
    folder at once (a sweep: looking for them lists the folder, once per point otherwise).
    """
    path = Path(path)
    if tidy:
        _remove_stale_partials(path)
    path.unlink(missing_ok=True)


def resume(ens: Ensemble, path: str | Path, tidy: bool = True) -> bool:
    """Load the check-point ``path`` into ``ens`` if it exists; True if it did.

    Temporary files left by a write that was killed are removed first, unless ``tidy`` is false
    (see :func:`discard`); the check-point itself, renamed into place only when whole, is the
    previous one.

    Raises
    ------
    CheckpointError
        The file is truncated, foreign, or of another scene, version or state layout.
    """
    path = Path(path)
    if tidy:
        _remove_stale_partials(path)
    if not path.exists():
        return False
    ens.load_checkpoint(path)
    return True


def _stored_scene(ds, path: Path, flag: str = "--continue-from") -> Scene:
    from .scene import stored_scene

    text = ds.attrs.get("scene_yaml")
    if not text:
        raise SceneError(f"{flag} {path}: not a run file of membrane_nb (no scene_yaml attribute)")
    try:  # bounded: the file may come from anywhere
        return stored_scene(text, str(ds.attrs["scene_name"]) if "scene_name" in ds.attrs else None)
    except SceneError as exc:
        raise SceneError(f"{flag} {path}: its stored scene is not valid here ({exc})") from None


def _differences(a, b, prefix: str) -> list[str]:
    return [
        f"{prefix}.{f.name}"
        for f in dataclasses.fields(a)
        if getattr(a, f.name) != getattr(b, f.name) and f.name not in ("times", "every")
    ]


def _listed(times) -> str:
    return ", ".join(f"{t:g}" for t in times)


def check_continuation(first: Scene, later: Scene, where: str = "the earlier run") -> int:
    """Check that ``later`` continues ``first``; return the last step of ``first``.

    ``where`` names the earlier run in the messages (its file).

    Raises
    ------
    SceneError
        One line naming the key that differs, the observation the earlier run does not hold,
        or the PIV start state that would be needed before the earlier ``t_end``.
    """
    if later.run.t_end <= first.run.t_end:
        raise SceneError(
            f"run.t_end: must be later than the t_end = {first.run.t_end:g} of {where} to continue it, "
            f"got {later.run.t_end:g}"
        )
    if later.dt_auto or first.dt_auto:
        if later.run.dt != first.run.dt or later.run.integrator != first.run.integrator:
            raise SceneError(
                f"run.dt: auto chose dt = {later.run.dt:g} ({later.run.integrator}) here but {where} ran with "
                f"dt = {first.run.dt:g} ({first.run.integrator}); give run.dt and run.integrator explicitly"
            )
    keys = _differences(first.model, later.model, "model")
    keys += _differences(dataclasses.replace(first.run, t_end=later.run.t_end), later.run, "run")
    if keys:
        k = keys[0]
        section, name = k.split(".")
        old = getattr(getattr(first, section), name)
        new = getattr(getattr(later, section), name)
        raise SceneError(
            f"{k}: is {new!r} here but {old!r} in {where}; a continued run may change only run.t_end "
            "(and add later observations)"
        )
    end = first.run.n_steps
    r2, o1, o2 = later.run, first.observe, later.observe
    for name, spec in o2.timed().items():
        early = [t for t in spec.times if r2.step_of(t, f"observe.{name}.times") <= end]
        if not early:
            continue
        old = o1.spec(name)
        if not isinstance(old, type(spec)):
            raise SceneError(
                f"observe.{name}: asks for t = {early[0]:g}, within the run of {where} "
                f"(t_end = {first.run.t_end:g}), which does not record {name}"
            )
        diff = _differences(old, spec, f"observe.{name}")
        if diff:
            raise SceneError(
                f"{diff[0]}: differs from that of {where}, whose observations up to t = {first.run.t_end:g} are copied"
            )
        held = {first.run.step_of(t, "times") for t in old.times}
        missing = [t for t in early if r2.step_of(t, "times") not in held]
        if missing:
            raise SceneError(
                f"observe.{name}.times: t = {missing[0]:g} is within the run of {where} "
                f"(t_end = {first.run.t_end:g}) but not one of its observation times ({_listed(old.times)})"
            )
        piv1 = (o1.velocity, o1.piv_interval if o1.velocity == "piv" else None)
        piv2 = (o2.velocity, o2.piv_interval if o2.velocity == "piv" else None)
        if "velocity" in obs.OBSERVABLES[name].needs and piv1 != piv2:
            key = "observe.velocity" if o1.velocity != o2.velocity else "observe.piv_interval"
            raise SceneError(f"{key}: differs from that of {where}, whose {name} observations are copied")
    if o2.velocity == "piv":
        tau = r2.step_of(o2.piv_interval, "observe.piv_interval")
        for name, spec in o2.timed().items():
            if "velocity" not in obs.OBSERVABLES[name].needs:
                continue
            for t in spec.times:
                s = r2.step_of(t, "times")
                if s > end and s - tau < end:
                    raise SceneError(
                        f"observe.{name}.times: t = {t:g} needs the PIV start state at t = {(s - tau) * r2.dt:g}, "
                        f"before the t_end = {first.run.t_end:g} of {where}, which keeps only its final state; "
                        f"observe at t >= {first.run.t_end + o2.piv_interval:g}"
                    )
    return end


def continue_from_file(ens: Ensemble, path: str | Path, flag: str = "--continue-from") -> None:
    """Start ``ens`` from the final state of the run file ``path`` and copy its observations.

    The file must hold ``final_displacement`` and ``final_step`` (``observe.final_state: true``)
    and come from this package version, in model units (a file written from
    :func:`~membrane_nb.units.to_physical` is refused: its round trip back to model units is not
    bit for bit); ``ens.scene`` must pass :func:`check_continuation` against the scene the file
    stores. ``flag`` names the file's source in the messages: ``--continue-from`` on the command
    line, ``continue_from`` from Python.

    Raises
    ------
    SceneError
        The file cannot be continued by this scene (the message names the key or the reason).
    """
    from .io import open_run

    path = Path(path)
    try:
        ds = open_run(path)
    except SceneError as exc:
        raise SceneError(f"{flag} {exc}") from None
    except (OSError, ValueError, RuntimeError) as exc:
        raise SceneError(f"{flag} {path}: cannot be read as a run file ({exc})") from None
    hint = "continue from the model-units file the run wrote (a continuation is bit for bit)"
    require_model_units(ds, f"{flag} {path}", hint)
    if ROUND_TRIP in ds.attrs:
        raise UnitsError(f"{flag} {path}: was converted back from physical units (units.to_model); {hint}")
    version = ds.attrs.get("membrane_nb_version")
    if version != __version__:
        raise SceneError(
            f"{flag} {path}: written by membrane_nb {version}, this is {__version__}; "
            "a continuation is bit-for-bit only within one version"
        )
    if "final_displacement" not in ds or "final_step" not in ds:
        raise SceneError(f"{flag} {path}: holds no final state; run it with observe.final_state: true to continue it")
    first = _stored_scene(ds, path, flag)
    end = check_continuation(first, ens.scene, where=str(path))
    state, observer = ens.state, ens.observer
    u = ds["final_displacement"].values
    if u.dtype != state.u.dtype or u.shape != (state.u.shape[0], state.u[0, 0].size, 2):
        raise SceneError(f"{flag} {path}: its final state {u.dtype} {u.shape} does not match this run's")
    if int(ds["final_step"].values) != end:
        raise SceneError(f"{flag} {path}: its final state is at step {int(ds['final_step'])}, not {end}")
    state.u[...] = u.transpose(0, 2, 1).reshape(state.u.shape)
    state.step = end
    state.status[...] = -1
    host_changed(state)
    observer.records = defaultdict(list)
    observer.times = defaultdict(list)
    run = ens.scene.run
    # in step order, and at each step in the observer's order: the records (and so the dataset's
    # variables) come in the order in which a direct run makes them
    stored_times: dict[str, np.ndarray] = {}
    arrays: dict[str, tuple[np.ndarray, int]] = {}  # each variable's values and the axis of its time
    for s in sorted(k for k in observer.at if k <= end):
        for name in observer.at[s]:
            o = obs.OBSERVABLES[name]
            td = obs.time_dim(name)
            if td not in stored_times:
                stored_times[td] = ds[td].values
            i = _nearest(stored_times[td], s * run.dt_value)
            observer.times[name].append(s * run.dt_value)
            for var in o.names:
                if var not in arrays:
                    a = ds[var]
                    arrays[var] = (a.values, -1 if var in o.constant else a.get_axis_num(td))
                values, axis = arrays[var]
                # one time of the stored array, as a.isel({td: i}).values gives it (without xarray's cost per call)
                value = values if axis < 0 else values[(slice(None),) * axis + (i,)]
                if value.dtype.kind in "iu":  # stored as 32-bit in the file; recorded as int64
                    value = value.astype(np.int64)
                if var in o.constant:
                    observer.records[var] = [value]
                else:
                    observer.records[var].append(value)
    observer.observed = {s for s in observer.at if s <= end}


def _nearest(times: np.ndarray, t: float) -> int:
    """The index of the time in ``times`` (ascending) nearest to ``t``, the first of two as near.

    What ``argmin(|times - t|)`` gives, in O(log n): a run with 10^5 listed times is continued in
    seconds, not minutes.
    """
    j = int(np.searchsorted(times, t))
    near = [k for k in (j - 1, j) if 0 <= k < len(times)]
    return min(near, key=lambda k: abs(times[k] - t))


@dataclass(frozen=True)
class Plan:
    """How a run is carried out around the engine: check-points, continuation, output, notices.

    Attributes
    ----------
    checkpoint : path, optional
        The check-point file. If it exists the run resumes from it (``say`` is told); with
        ``checkpoint_every`` the run writes it every that many seconds of wall time and before
        SIGINT, SIGTERM or SIGHUP end the run. It is left in place: the caller removes it once
        the output is safely written (:func:`discard`).
    checkpoint_every : float or "auto", optional
        Seconds between check-points (> 0), or ``"auto"`` for the default interval
        (:class:`~membrane_nb.checkpoint.Periodic`: 300 s, longer if a save takes more than 1 %
        of that); needs ``checkpoint``. None: no check-points are written.
    continue_from : path, optional
        A finished run's file to continue (see :func:`continue_from_file`); ignored when a
        check-point is resumed from (it is later still).
    continue_flag : str
        How messages about ``continue_from`` name it (``--continue-from``, or ``continue_from``
        for a caller in Python).
    progress : callable, optional
        ``progress(step, end)``, from the resumed step on.
    say : callable, optional
        Receives the one-line notice of a resumption or a continuation.
    finish : callable, optional
        ``finish(result)`` builds and writes the output; with check-points it runs while signals
        are still held, so that one arriving after the last step waits for it (and, when
        ``finished_note`` is not given, for a check-point of the final state). Its return value
        is what :func:`execute` returns.
    finished_note : str, optional
        What an interruption that waited for ``finish`` says (e.g. that the output is whole).
    tidy : bool
        Remove the temporary files of a killed check-point write before resuming (see
        :func:`discard`).

    Raises
    ------
    SceneError
        ``checkpoint_every`` is not a number of seconds > 0 or ``"auto"``, or is given without
        ``checkpoint``.
    """

    checkpoint: str | Path | None = None
    checkpoint_every: float | str | None = None
    continue_from: str | Path | None = None
    continue_flag: str = "--continue-from"
    progress: Callable[[int, int], None] | None = None
    say: Callable[[str], None] | None = None
    finish: Callable[[RunResult], Any] | None = None
    finished_note: str | None = None
    tidy: bool = True

    def __post_init__(self) -> None:
        every = self.checkpoint_every
        if every is None:
            return
        if self.checkpoint is None:
            raise SceneError("checkpoint_every: needs a check-point file (checkpoint=PATH)")
        if isinstance(every, str) and every == "auto":
            return
        ok = isinstance(every, numbers.Real) and not isinstance(every, (bool, np.bool_))
        if isinstance(every, str) or not (ok and 0 < every < float("inf")):
            raise SceneError(f"checkpoint_every: must be a number of seconds > 0 or 'auto', got {every!r}")

    @property
    def interval(self) -> float | None:
        """The check-point interval in seconds; None for ``"auto"`` (or without check-points)."""
        every = self.checkpoint_every
        return None if every is None or isinstance(every, str) else float(every)


def execute(scene: Scene, plan: Plan | None = None) -> Any:
    """Run ``scene`` to its end: resumed, check-pointed or continued as ``plan`` says.

    Returns
    -------
    RunResult, or what ``plan.finish`` returned.

    Raises
    ------
    CheckpointError
        The check-point present cannot be resumed from; nothing was run.
    SceneError
        ``plan.continue_from`` cannot be continued by ``scene``.
    """
    plan = plan if plan is not None else Plan()
    ckpt = plan.checkpoint
    if plan.checkpoint_every is not None and ckpt is not None:
        check_output_file(ckpt, force=True, what="checkpoint", example="run.ckpt")
    ens = Ensemble(scene)
    if ckpt is not None and resume(ens, ckpt, tidy=plan.tidy):
        if plan.say is not None:
            plan.say(f"resuming from t = {ens.time:g} (step {ens.step} of {scene.run.n_steps}) with check-point {ckpt}")
    elif plan.continue_from is not None:
        continue_from_file(ens, plan.continue_from, plan.continue_flag)
        if plan.say is not None:
            plan.say(f"continuing {plan.continue_from} from t = {ens.time:g} to t_end = {scene.run.t_end:g}")
    finish = plan.finish if plan.finish is not None else (lambda result: result)
    if plan.checkpoint_every is None or ckpt is None:
        return finish(ens.run(progress=plan.progress))
    periodic = Periodic(ckpt, plan.interval)
    with periodic:  # signals are held until the output is written, not only while stepping
        value = finish(ens.run(progress=plan.progress, checkpoints=periodic))
        if plan.finished_note is not None:
            periodic.finished(plan.finished_note)
    return value

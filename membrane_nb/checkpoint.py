"""Check-points: a run's state and observations so far in one ``.npz`` file.

:func:`save` writes the displacements, step counter, status, the observer's records and the PIV
start states it is waiting on, atomically; :func:`load` restores them into a state and an
observer of the same scene, so that the run continues with the same random numbers (the noise
counter is the step) and the same records.

:class:`Periodic` decides when to save during a run: every ``every`` seconds of wall time (by
default every :data:`DEFAULT_EVERY` seconds, or longer when a save takes more than
:data:`MAX_SHARE` of that), and
before a SIGINT, SIGTERM or SIGHUP takes effect (the signal is held while the run finishes its
piece of work, the check-point is written, and then the signal has its usual effect).

A check-point names its format (:data:`FORMAT`), the package version and the state's layout
(dtype and shape of ``u``); :func:`load` refuses, with a one-line :class:`CheckpointError`, a
file that is not a check-point, is truncated, or was written for another scene, another version
or another layout. It never loads part of one.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from . import __version__
from .dynamics import host_changed, sync
from .files import SIGNALS, atomic_write, note_on
from .observer import Observer
from .state import State

# bump when the arrays a check-point holds change meaning
FORMAT = "membrane_nb-checkpoint-1"
# the default interval: DEFAULT_EVERY seconds of wall time, stretched so that saving takes at most
# MAX_SHARE of the run (docs/performance.md, "Check-points": a save of N = 512, R = 64 with two
# snapshots recorded takes 3 to 5 s, which alone would be 1-2 % of 300 s)
DEFAULT_EVERY = 300.0
MAX_SHARE = 0.01


# the arrays every check-point has (records, times and PIV start states depend on the scene)
_REQUIRED = ("format", "version", "u", "step", "status", "scene_text", "scene_name", "observed")


class CheckpointError(ValueError):
    """A file that cannot be resumed from; the message is one line naming the file and why."""


def save(path: str | Path, state: State, observer: Observer) -> None:
    """Write ``state`` and ``observer`` to ``path`` (``.npz``) through a temporary file."""
    sync(state)
    arrays: dict[str, Any] = {  # Any: to mypy, **arrays might also pass np.savez its allow_pickle (a bool)
        "format": np.array(FORMAT),
        "version": np.array(__version__),
        "u": state.u,
        "step": np.int64(state.step),
        "status": state.status,
        "scene_text": np.array(state.scene.text),
        "scene_name": np.array(state.scene.name),
    }
    for var, items in observer.records.items():
        arrays[f"rec:{var}"] = np.stack(items)
    for name, ts in observer.times.items():
        arrays[f"time:{name}"] = np.asarray(ts, dtype=np.float64)
    arrays["observed"] = np.array(sorted(observer.observed), dtype=np.int64)
    for s, u in observer.piv_saved.items():
        arrays[f"piv:{s}"] = u
    with atomic_write(Path(path)) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **arrays)


def _read(path: Path) -> dict[str, np.ndarray]:
    """Every array of a check-point file, read whole (so that nothing is applied from half a file)."""
    import zipfile
    import zlib

    with open(path, "rb") as fh:  # our own handle: np.load leaks its file on a truncated archive
        if fh.read(4) != b"PK\x03\x04":
            raise CheckpointError(f"{path}: not a readable check-point (not an .npz archive)")
        fh.seek(0)
        try:
            z = np.load(fh, allow_pickle=False)
            with z:
                return {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
            why = str(exc).splitlines()[0] if str(exc) else ""
            raise CheckpointError(f"{path}: not a readable check-point ({type(exc).__name__}: {why})") from None


def _same_scene(text: str, scene) -> bool:
    """True when the YAML ``text`` is ``scene``, also when written differently (``20`` or ``20.0``)."""
    if text == scene.text:
        return True
    import yaml

    from .params import SceneError
    from .scene import stored_scene

    try:
        other = stored_scene(text)
    except (SceneError, yaml.YAMLError, TypeError, ValueError):
        return False
    return (other.model, other.run, other.observe) == (scene.model, scene.run, scene.observe)


def _require(ok: bool, path: Path, why: str) -> None:
    if not ok:
        raise CheckpointError(f"{path}: {why}; not resumed from it")


def load(path: str | Path, state: State, observer: Observer) -> None:
    """Restore what :func:`save` wrote into ``state`` and ``observer`` (built from the same scene).

    Raises
    ------
    CheckpointError
        The file is not a whole check-point of this format, or belongs to another scene,
        package version or state layout; ``state`` and ``observer`` are then unchanged.
    """
    from .observables import VARIABLES

    path = Path(path)
    z = _read(path)
    _require("format" in z and str(z["format"]) == FORMAT, path, f"not a check-point of format {FORMAT}")
    missing = [k for k in _REQUIRED if k not in z]
    _require(not missing, path, f"incomplete check-point (no {', '.join(missing)})")
    _require(str(z["version"]) == __version__, path, f"written by membrane_nb {z['version']}, this is {__version__}")
    _require(_same_scene(str(z["scene_text"]), state.scene), path, "check-point belongs to a different scene")
    _require(
        z["u"].dtype == state.u.dtype and z["u"].shape == state.u.shape,
        path,
        f"state {z['u'].dtype} {z['u'].shape} does not match this run's {state.u.dtype} {state.u.shape}",
    )
    unknown = sorted(k[4:] for k in z if k.startswith("rec:") and k[4:] not in VARIABLES)
    _require(not unknown, path, f"records variables this version does not know ({', '.join(unknown)})")
    state.u[...] = z["u"]
    state.step = int(z["step"])
    state.status[...] = z["status"]
    host_changed(state)
    observer.records = defaultdict(list)
    observer.times = defaultdict(list)
    observer.observed = {int(s) for s in z["observed"]}
    observer.piv_saved = {}
    for key, value in z.items():
        if key.startswith("piv:"):
            observer.piv_saved[int(key[4:])] = value
        elif key.startswith("rec:"):
            observer.records[key[4:]] = list(value)
        elif key.startswith("time:"):
            observer.times[key[5:]] = [float(t) for t in value]


def stale_partials(path: str | Path) -> list[Path]:
    """Temporary files of ``path`` left by a process killed while writing it (see ``files.atomic_write``)."""
    from .files import partial_prefix

    path = Path(path)
    return sorted(path.parent.glob(f"{partial_prefix(path)}*.part"))


class Periodic:
    """Write a run's check-point every ``every`` seconds of wall time and before a signal acts.

    Use it as a context manager around the run and whatever writes its output, and call
    :meth:`poll` wherever the state and the observer are consistent (between two pieces of
    kernel work, after an observation). In the main thread, SIGINT, SIGTERM and SIGHUP are
    recorded instead of acting while the block runs (a signal that is ignored stays ignored).
    The next :meth:`poll` writes the check-point, puts the previous handlers back and raises the
    signal again, so that it has its usual effect (an interruption, or the end of the process)
    one piece of work later. A signal that arrives after the last :meth:`poll` (while the output
    is built and written) is delivered when the block ends: after a check-point of the final
    state, unless :meth:`finished` said that the output is complete. Entering it again inside
    the block is allowed and does nothing.

    A save that fails (a full disk) between signals is reported on standard error and the run
    goes on with the previous check-point in place; one forced by a signal that fails is said
    in the interruption's note.

    Parameters
    ----------
    path : str or Path
        The check-point file (``.npz``), written atomically: a kill during a write leaves the
        previous check-point in place.
    every : float, optional
        Seconds of wall time between check-points (> 0). Default: :data:`DEFAULT_EVERY`, or
        the last save's duration divided by :data:`MAX_SHARE` when that is longer, so that
        saving never takes more than 1 % of the run.

    Attributes
    ----------
    saves : int
        Check-points written so far.
    save_seconds : float
        Wall time spent writing them [s].
    """

    def __init__(self, path: str | Path, every: float | None = None) -> None:
        if every is not None and not every > 0:
            raise ValueError(f"check-point interval must be > 0 seconds, got {every}")
        self.path = Path(path)
        self.fixed = every is not None
        self.every = float(every) if every is not None else DEFAULT_EVERY
        self.saves = 0
        self.save_seconds = 0.0
        self._last = time.monotonic()
        self._seen: list[int] = []
        self._old: dict[int, Callable[[int, FrameType | None], Any] | int] = {}  # the handlers replaced
        self._depth = 0
        self._bound: tuple[State, Observer] | None = None
        self._done: str | None = None
        self._warned = False

    def __enter__(self) -> Periodic:
        self._depth += 1
        if self._depth == 1:
            self._last = time.monotonic()
            self._install()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self._depth -= 1
        if self._depth:
            return
        self._restore()
        if not self._seen:
            return
        if exc_type is not None:  # the block is ending with its own error: that is what the caller sees
            self._seen.clear()
            return
        note = self._done
        if note is None and self._bound is not None:
            note = self._save_for_signal(*self._bound)
        self._deliver(note)

    def _install(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return  # signals are delivered to the main thread only
        try:
            for s in SIGNALS:
                handler = signal.getsignal(s)
                if handler is signal.SIG_IGN or handler is None:
                    continue
                self._old[s] = handler
                signal.signal(s, self._record)
        except BaseException:
            self._restore()
            raise

    def _record(self, signum, frame) -> None:
        self._seen.append(signum)

    def _restore(self) -> None:
        while self._old:
            s, handler = self._old.popitem()
            signal.signal(s, handler)

    def _deliver(self, note: str | None) -> None:
        """Raise the recorded signals with the previous handlers in place; ``note`` goes on the interruption."""
        self._restore()
        seen = list(dict.fromkeys(self._seen))
        self._seen.clear()
        try:
            for s in seen:
                signal.raise_signal(s)
        except BaseException as exc:
            if note:
                note_on(exc, "kept_note", note)
            raise

    def finished(self, note: str) -> None:
        """The output is complete: a signal still waiting needs no check-point; ``note`` says so."""
        self._done = note

    def poll(self, state: State, observer: Observer) -> None:
        """Save if the interval has passed or a signal waits; then let a waiting signal act."""
        self._bound = (state, observer)
        if self._seen:
            self._deliver(self._save_for_signal(state, observer))
            if self._depth:
                self._install()  # a handler that did not stop the run: go on holding signals
            return
        if time.monotonic() - self._last < self.every:
            return
        try:
            self.save(state, observer)
        except OSError as exc:
            self._last = time.monotonic()  # try again after another interval
            if not self._warned:
                self._warned = True
                print(
                    f"membrane-nb: warning: check-point {self.path} could not be written "
                    f"({exc.strerror or exc}); the previous one is kept and the run goes on",
                    file=sys.stderr,
                )

    def _save_for_signal(self, state: State, observer: Observer) -> str:
        try:
            self.save(state, observer)
        except OSError as exc:
            kept = f"; the previous one at {self.path} is kept" if self.path.exists() else ""
            return f"check-point could not be written ({exc.strerror or exc}){kept}"
        return f"check-point {self.path} kept at t = {state.time:g}"

    def save(self, state: State, observer: Observer) -> None:
        """Write the check-point now."""
        t0 = time.perf_counter()
        save(self.path, state, observer)
        took = time.perf_counter() - t0
        self.save_seconds += took
        self.saves += 1
        if not self.fixed:
            self.every = max(DEFAULT_EVERY, took / MAX_SHARE)
        self._last = time.monotonic()

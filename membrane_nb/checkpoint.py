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
import threading
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from . import __version__
from .files import atomic_write
from .observer import Observer
from .state import State

# bump when the arrays a check-point holds change meaning
FORMAT = "membrane_nb-checkpoint-1"
# the default interval: DEFAULT_EVERY seconds of wall time, stretched so that saving takes at most
# MAX_SHARE of the run (docs/performance.md, "Check-points": a save of N = 512, R = 64 with two
# snapshots recorded takes 3 to 5 s, which alone would be 1-2 % of 300 s)
DEFAULT_EVERY = 300.0
MAX_SHARE = 0.01
# the signals held until a check-point is written
SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


class CheckpointError(ValueError):
    """A file that cannot be resumed from; the message is one line naming the file and why."""


def save(path: str | Path, state: State, observer: Observer) -> None:
    """Write ``state`` and ``observer`` to ``path`` (``.npz``) through a temporary file."""
    arrays = {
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

    with open(path, "rb") as fh:  # our own handle: np.load leaks its file on a truncated archive
        try:
            z = np.load(fh, allow_pickle=False)
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise ValueError("a single array, not an archive")
            with z:
                return {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise CheckpointError(f"{path}: not a readable check-point ({type(exc).__name__}: {exc})") from None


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
    _require(str(z["version"]) == __version__, path, f"written by membrane_nb {z['version']}, this is {__version__}")
    _require(str(z["scene_text"]) == state.scene.text, path, "check-point belongs to a different scene")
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

    Use it as a context manager around the run and call :meth:`poll` wherever the state and
    the observer are consistent (between two pieces of kernel work, after an observation). In
    the main thread, SIGINT, SIGTERM and SIGHUP are recorded instead of acting while the block
    runs (a signal that is ignored stays ignored); the next :meth:`poll` writes the check-point
    and then puts the previous handlers back and raises the signal again, so that it has its
    usual effect (an interruption, or the end of the process), one piece of work later.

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
        self._old: dict[int, object] = {}

    def __enter__(self) -> Periodic:
        self._last = time.monotonic()
        self._install()
        return self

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

    def __exit__(self, *exc) -> None:
        self._restore()
        self._deliver()

    def _record(self, signum, frame) -> None:
        self._seen.append(signum)

    def _restore(self) -> None:
        while self._old:
            s, handler = self._old.popitem()
            signal.signal(s, handler)

    def _deliver(self) -> None:
        seen = list(dict.fromkeys(self._seen))
        self._seen.clear()
        for s in seen:
            signal.raise_signal(s)

    @property
    def interrupted(self) -> bool:
        """A signal arrived and waits for the next :meth:`poll`."""
        return bool(self._seen)

    def poll(self, state: State, observer: Observer) -> None:
        """Save if the interval has passed or a signal waits; then let a waiting signal act."""
        if not (self._seen or time.monotonic() - self._last >= self.every):
            return
        self.save(state, observer)
        if self._seen:
            self._restore()
            try:
                self._deliver()
            except BaseException as exc:  # the signal's interruption: say what it kept
                exc.kept_note = (
                    f"check-point {self.path} kept at t = {state.time:g}; run the same command again to resume"
                )
                raise
            self._install()  # a handler that did not stop the run: go on holding signals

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

"""Check-points: a run's state and observations so far in one ``.npz`` file.

:func:`save` writes the displacements, step counter, status, the observer's records and the PIV
start states it is waiting on, atomically; :func:`load` restores them into a state and an
observer of the same scene, so that the run continues with the same random numbers (the noise
counter is the step) and the same records.

A check-point names its format (:data:`FORMAT`), the package version and the state's layout
(dtype and shape of ``u``); :func:`load` refuses, with a one-line :class:`CheckpointError`, a
file that is not a check-point, is truncated, or was written for another scene, another version
or another layout. It never loads part of one.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from . import __version__
from .files import atomic_write
from .observer import Observer
from .state import State

# bump when the arrays a check-point holds change meaning
FORMAT = "membrane_nb-checkpoint-1"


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

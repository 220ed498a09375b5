"""Check-points: a run's state and observations so far in one ``.npz`` file.

:func:`save` writes the displacements, step counter, status, the observer's records and the PIV
start states it is waiting on, atomically; :func:`load` restores them into a state and an
observer of the same scene, so that the run continues with the same random numbers (the noise
counter is the step) and the same records.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from .files import atomic_write
from .observer import Observer
from .state import State


def save(path: str | Path, state: State, observer: Observer) -> None:
    """Write ``state`` and ``observer`` to ``path`` (``.npz``) through a temporary file."""
    arrays = {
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


def load(path: str | Path, state: State, observer: Observer) -> None:
    """Restore what :func:`save` wrote into ``state`` and ``observer`` (built from the same scene).

    Raises
    ------
    ValueError
        The check-point belongs to a different scene.
    """
    from .observables import VARIABLES

    with np.load(path) as z:
        if str(z["scene_text"]) != state.scene.text:
            raise ValueError(f"{path}: check-point belongs to a different scene")
        unknown = sorted(k[4:] for k in z.files if k.startswith("rec:") and k[4:] not in VARIABLES)
        if unknown:  # e.g. written before the renames of CHANGELOG.md, "Names"
            raise ValueError(f"{path}: check-point records variables this version does not know ({', '.join(unknown)})")
        state.u[...] = z["u"]
        state.step = int(z["step"])
        state.status[...] = z["status"]
        observer.records = defaultdict(list)
        observer.times = defaultdict(list)
        observer.observed = {int(s) for s in z["observed"]}
        observer.piv_saved = {}
        for key in z.files:
            if key.startswith("piv:"):
                observer.piv_saved[int(key[4:])] = z[key]
            elif key.startswith("rec:"):
                observer.records[key[4:]] = list(z[key])
            elif key.startswith("time:"):
                observer.times[key[5:]] = [float(t) for t in z[key]]

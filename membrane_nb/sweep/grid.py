"""Grid points with stable identities.

A point's identity is a SHA-256 hash of its fully resolved scene (the base
scene, the ``set`` overrides and the grid values, as canonical JSON) plus the
package's major.minor version: the same parameters always map to the same
file name, and a point whose parameters changed gets a new one.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
from dataclasses import dataclass
from typing import Protocol

from .. import __version__

# bump when a change makes old point files incompatible
# (2: the variable renames of CHANGELOG.md, "Names"; 3: grid coordinates and per-point variables in the file)
FORMAT = "membrane_nb-point-3/" + ".".join(__version__.split(".")[:2])


@dataclass(frozen=True)
class Point:
    """One grid point: its index in the grid, its coordinates and its full scene."""

    index: tuple[int, ...]
    coords: dict
    raw: dict

    @property
    def key(self) -> str:
        """Stable 16-hex-digit identity of the resolved parameters."""
        canon = json.dumps(self.raw, sort_keys=True, separators=(",", ":"), default=list)
        return hashlib.sha256((FORMAT + canon).encode()).hexdigest()[:16]

    @property
    def label(self) -> str:
        """``grid point (xi=2.0, kappa=[0.25, 0.75])``: how messages name the point."""
        values = ", ".join(f"{k}={list(v) if isinstance(v, tuple) else v}" for k, v in self.coords.items())
        return f"grid point ({values})"

    @property
    def filename(self) -> str:
        return f"point-{self.key}.nc"


class Grid(Protocol):
    """What :func:`points` reads of a sweep (a :class:`~membrane_nb.sweep.config.SweepConfig`)."""

    @property
    def base(self) -> dict: ...
    @property
    def grid(self) -> tuple[tuple[str, tuple], ...]: ...


def points(cfg: Grid) -> list[Point]:
    """All grid points in C order of the grid axes: the base scene with each combination of values."""
    keys = [k for k, _ in cfg.grid]
    out = []
    for idx in itertools.product(*(range(len(v)) for _, v in cfg.grid)):
        raw = copy.deepcopy(cfg.base)
        model = raw.setdefault("model", {})
        coords = {}
        for key, i in zip(keys, idx, strict=True):
            value = cfg.grid[keys.index(key)][1][i]
            model[key] = list(value) if key == "kappa" else value
            coords[key] = value
        out.append(Point(index=idx, coords=coords, raw=raw))
    return out

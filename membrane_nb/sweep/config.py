"""Sweep files: a base scene, overrides, and a grid over model keys.

::

    scene: fig3-heterogeneous      # built-in name or path of the base scene
    set: {run.realizations: 32}    # optional overrides of the base scene
    grid:                          # keys of model:, each a non-empty list
      xi: [2.0, 5.0, 10.0]
      kappa: [[0.5, 0.5], [0.25, 0.75]]

Every error is a one-line :class:`SceneError` naming the file and the key.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ..params import SceneError
from ..scene import SCHEMA, apply_overrides, load_scene, read_raw

_TOP = ("scene", "set", "grid")
# N changes the shape of every observable; one sweep per N keeps the dataset rectangular
_NOT_IN_GRID = ("N",)


@dataclass(frozen=True)
class SweepConfig:
    """A validated sweep.

    Attributes
    ----------
    base : dict
        The raw base scene with the ``set`` overrides applied.
    grid : tuple of (key, tuple of values)
        Grid axes in file order; kappa values are (kappa_min, kappa_max) pairs.
    text : str
        The sweep file as given, for provenance.
    name : str
    """

    base: dict
    grid: tuple[tuple[str, tuple], ...]
    text: str
    name: str

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for _, v in self.grid)


def _err(where: str, key: str, msg: str) -> SceneError:
    return SceneError(f"{where}: {key}: {msg}")


def parse_sweep(raw: Any, where: str = "sweep", text: str = "") -> SweepConfig:
    """Check a parsed sweep mapping and build the :class:`SweepConfig`."""
    if not isinstance(raw, dict):
        raise SceneError(f"{where}: a sweep must be a mapping with scene, set and grid")
    for key in raw:
        if key not in _TOP:
            close = difflib.get_close_matches(str(key), _TOP, n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise _err(where, str(key), f"unknown key{hint} (allowed: {', '.join(_TOP)})")
    if "scene" not in raw or not isinstance(raw["scene"], str):
        raise _err(where, "scene", "required: a built-in scene name or a scene file path")
    overrides = raw.get("set") or {}
    if not isinstance(overrides, dict):
        raise _err(where, "set", "expected a mapping of dotted keys to values, e.g. {run.realizations: 32}")
    grid = raw.get("grid")
    if not isinstance(grid, dict) or not grid:
        raise _err(where, "grid", "required: a mapping of model keys to non-empty lists")
    scene_ref = raw["scene"]
    if not Path(scene_ref).is_absolute() and (Path(where).parent / scene_ref).exists() and where != "sweep":
        scene_ref = str(Path(where).parent / scene_ref)
    try:
        base_raw, _ = read_raw(scene_ref)
        base = apply_overrides(base_raw, overrides)
        load_scene(base)  # the base itself must be valid
    except SceneError as exc:
        raise SceneError(f"{where}: {exc}") from None
    axes = []
    allowed = [k for k in SCHEMA["model"] if k not in _NOT_IN_GRID]
    for key, values in grid.items():
        if key not in allowed:
            if key in _NOT_IN_GRID:
                raise _err(
                    where,
                    f"grid.{key}",
                    "cannot vary within one sweep (it changes every shape); run one sweep per value",
                )
            close = difflib.get_close_matches(str(key), allowed, n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise _err(where, f"grid.{key}", f"unknown model key{hint} (allowed: {', '.join(allowed)})")
        if not isinstance(values, list) or not values:
            raise _err(where, f"grid.{key}", f"expected a non-empty list, got {values!r}")
        if key == "kappa":
            vals = []
            for v in values:
                if isinstance(v, (int, float)) and not isinstance(v, bool):
                    v = [v, v]
                if not (isinstance(v, list) and len(v) == 2):
                    raise _err(where, "grid.kappa", f"expected [kappa_min, kappa_max] pairs, got {v!r}")
                vals.append(tuple(v))
            values = vals
        if len({repr(v) for v in values}) != len(values):
            raise _err(where, f"grid.{key}", f"values must be distinct, got {values!r}")
        axes.append((key, tuple(values)))
    cfg = SweepConfig(
        base=base,
        grid=tuple(axes),
        text=text or yaml.safe_dump(raw, sort_keys=False),
        name=Path(where).stem if where != "sweep" else "sweep",
    )
    # every point must be a valid scene: report the first bad one with its grid key
    from .grid import points

    for p in points(cfg):
        try:
            load_scene(p.raw)
        except SceneError as exc:
            coords = ", ".join(f"{k}={v}" for k, v in p.coords.items())
            raise SceneError(f"{where}: grid point ({coords}): {exc}") from None
    return cfg


def load_sweep(path: str | Path) -> SweepConfig:
    """Read and check a sweep file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SceneError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError:
        raise SceneError(f"{path}: not valid YAML") from None
    return parse_sweep(raw, str(path), text)

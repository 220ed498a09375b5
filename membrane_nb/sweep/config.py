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

import math
import numbers
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ..memory import check as check_memory
from ..params import SceneError, did_you_mean, short
from ..scene import (
    apply_overrides,
    builtin_names,
    clip,
    load_scene,
    parse_yaml,
    plain,
    read_raw,
    read_text,
    require_observables,
    schema,
)
from .grid import points

_TOP = ("scene", "set", "grid")
MAX_POINTS = 100_000  # grid points of one sweep (each is checked before anything runs)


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
    inputs : tuple of Path
        Files the sweep reads besides the sweep file (its base scene), which
        an output must never replace.
    """

    base: dict
    grid: tuple[tuple[str, tuple], ...]
    text: str
    name: str
    inputs: tuple[Path, ...] = ()

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for _, v in self.grid)


def _err(where: str, key: str, msg: str) -> SceneError:
    return SceneError(f"{where}: {clip(key)}: {msg}")


def parse_sweep(raw: Any, where: str = "sweep", text: str = "") -> SweepConfig:
    """Check a parsed sweep mapping and build the :class:`SweepConfig`."""
    raw = plain(raw)  # NumPy scalars given from Python as Python numbers (the provenance text is YAML)
    if not isinstance(raw, dict):
        raise SceneError(f"{where}: a sweep must be a mapping with scene, set and grid")
    for key in raw:
        if key not in _TOP:
            raise _err(where, str(key), f"unknown key{did_you_mean(str(key), _TOP)} (allowed: {', '.join(_TOP)})")
    if "scene" not in raw or not isinstance(raw["scene"], str):
        raise _err(where, "scene", "required: a built-in scene name or a scene file path")
    overrides = raw.get("set") or {}
    if not isinstance(overrides, dict):
        raise _err(where, "set", "expected a mapping of dotted keys to values, e.g. {run.realizations: 32}")
    grid = raw.get("grid")
    if not isinstance(grid, dict) or not grid:
        raise _err(where, "grid", "required: a mapping of model keys to non-empty lists")
    scene_ref, inputs = _base_scene(raw["scene"], where)
    try:
        base_raw, _ = read_raw(scene_ref)
        base = apply_overrides(base_raw, overrides)
        require_observables(load_scene(base))  # the base itself must be valid
    except SceneError as exc:
        raise SceneError(f"{where}: {exc}") from None
    axes = [_grid_axis(where, key, values) for key, values in grid.items()]
    n_points = 1
    for _, values in axes:
        n_points *= len(values)
    if n_points > MAX_POINTS:
        raise _err(where, "grid", f"has {n_points} points; at most {MAX_POINTS} are allowed in one sweep")
    cfg = SweepConfig(
        base=base,
        grid=tuple(axes),
        text=text or yaml.safe_dump(raw, sort_keys=False),
        name=Path(where).stem if where != "sweep" else "sweep",
        inputs=inputs,
    )
    # every point must be a valid scene: report the first bad one with its grid key
    for p in points(cfg):
        try:
            scene = load_scene(p.raw)
            check_memory(scene)
        except SceneError as exc:
            raise SceneError(f"{where}: {p.label}: {exc}") from None
        remember(p.key, scene)
    return cfg


# the scenes checked by parse_sweep, by point key, for the run of the point in the same process
# (building a scene costs about 2.5 ms; bounded, so that a sweep of 10^5 points keeps no more)
_CHECKED: dict = {}
_CHECKED_MAX = 4096


def remember(key: str, scene) -> None:
    if len(_CHECKED) >= _CHECKED_MAX:
        _CHECKED.pop(next(iter(_CHECKED)))
    _CHECKED[key] = scene


def checked_scene(key: str, raw: dict):
    """The scene of point ``key``: the one parse_sweep checked in this process, or built from ``raw``."""
    scene = _CHECKED.pop(key, None)
    return scene if scene is not None else load_scene(raw)


def _grid_axis(where: str, key: str, values: Any) -> tuple[str, tuple]:
    """One checked grid axis ``(key, values)``: a model key, distinct values, kappa as pairs."""
    model_keys = schema()["model"]
    allowed = list(model_keys)
    if key not in allowed:
        hint = did_you_mean(str(key), allowed)
        raise _err(where, f"grid.{key}", f"unknown model key{hint} (allowed: {', '.join(allowed)})")
    if not isinstance(values, list) or not values:
        raise _err(where, f"grid.{key}", f"expected a non-empty list, got {short(values)}")
    if model_keys[key] in ("int", "float", "kappa"):
        values = [_yaml11_number(v) for v in values]
    if model_keys[key] == "int":  # N: [16.0, 12] is N = 16 and 12 (groups N16, N12); 16.5 is refused per point
        values = [_integral(v) for v in values]
    if key == "kappa":
        vals = []
        for v in values:
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                v = [v, v]
            if not (isinstance(v, list) and len(v) == 2):
                raise _err(where, "grid.kappa", f"expected [kappa_min, kappa_max] pairs, got {short(v)}")
            vals.append(tuple(v))
        values = vals
    seen: list[Any] = []
    for v in values:
        same = [w for w in seen if _same_value(v, w)]
        if same:
            raise _err(where, f"grid.{key}", f"values must be distinct: {short(same[0])} and {short(v)} are equal")
        seen.append(v)
    return key, tuple(values)


def _base_scene(ref: str, where: str) -> tuple[str, tuple[Path, ...]]:
    """The base scene a sweep names: a file relative to the sweep file's folder, or a built-in name.

    A relative path is never looked up in the working directory (unless the
    sweep was given as a mapping, ``where == "sweep"``).
    """
    if where == "sweep" or Path(ref).is_absolute():
        path = Path(ref)
    else:
        path = Path(where).parent / ref
    if path.is_file():
        return str(path), (path,)
    if ref in builtin_names():
        return ref, ()
    if path.suffix in (".yaml", ".yml") or "/" in ref:
        raise _err(where, "scene", f"no such file {path} (a relative path is read from the sweep file's folder)")
    return ref, ()  # read_raw names the built-in scenes and suggests one


def _yaml11_number(v):
    """A grid value that PyYAML 1.1 read as a string (``1e-3``) as the number written; lists element-wise."""
    if isinstance(v, list):
        return [_yaml11_number(x) for x in v]
    if isinstance(v, str):
        try:
            return float(v)
        except ValueError:
            return v
    return v


def _integral(v):
    """A grid value of an integer key: a whole number (``16.0``, ``np.int64(16)``) as a Python int."""
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        return v
    if isinstance(v, numbers.Integral):
        return int(v)
    try:
        f = float(v)
    except (OverflowError, ValueError):
        return v
    return int(f) if math.isfinite(f) and f.is_integer() else v


def _same_value(a, b) -> bool:
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same_value(x, y) for x, y in zip(a, b, strict=True))
    try:
        return float(a) == float(b)
    except (TypeError, ValueError):
        return a == b


def load_sweep(path: str | Path) -> SweepConfig:
    """Read and check a sweep file.

    Parameters
    ----------
    path : path
        A YAML file with ``scene``, optional ``set`` and ``grid`` (docs/sweeps.md).

    Returns
    -------
    SweepConfig
        The base scene, the overrides and the grid, every point checked; :func:`run_sweep` runs
        it (its example shows both).

    Raises
    ------
    SceneError
        One line naming the file and the key, for anything the sweep or one of its points gets wrong.
    """
    path = Path(path)
    text = read_text(path, what="sweep")
    try:
        raw = parse_yaml(text)
    except SceneError as exc:
        raise SceneError(f"{path}: {exc}") from None
    if raw is None:
        raise SceneError(f"{path}: the sweep file is empty; it needs scene and grid (docs/sweeps.md)")
    return parse_sweep(plain(raw), str(path), text)

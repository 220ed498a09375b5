"""Scenes: YAML files that say what to simulate and what to observe.

A scene has three sections, ``model``, ``run`` and ``observe``; their keys
are the public interface (see ``docs/scenes.md``). The raw YAML is checked
against :data:`SCHEMA` before it becomes dataclasses: unknown keys are errors
with a suggestion, numbers written in a form that PyYAML reads as a string
(``1e-3``) are taken as the number meant, and every error is one line that
starts with the dotted key.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from .params import (
    CorrelationSpec,
    ModelParams,
    ObserveParams,
    OrderParameterSpec,
    RunParams,
    Scene,
    SceneError,
    Times,
    TractionSpec,
)

DEFAULT_SCENE = "demo"

# value kinds: "int", "float", "str", "bool", "kappa", "times", "ints", "pair"
SCHEMA: dict[str, dict[str, Any]] = {
    "model": {
        "N": "int",
        "a0": "float",
        "c0": "float",
        "F0": "float",
        "sigma": "float",
        "xi": "float",
        "drive": "str",
        "kappa": "kappa",
        "epsilon": "float",
        "delta": "float",
        "far_edge": "str",
    },
    "run": {
        "t_end": "float",
        "dt": "dt",
        "tolerance": "float",
        "integrator": "str",
        "precision": "str",
        "realizations": "int",
        "seed": "int",
        "first_realization": "int",
        "allow_unstable_dt": "bool",
    },
    "observe": {
        "row_velocity": {"times": "times"},
        "order_parameter": {"every": "float", "times": "times", "zero_below": "float"},
        "traction": {"layers": "ints", "times": "times"},
        "velocity_correlation": {"rows": "pair", "times": "times", "max_lag": "int"},
        "snapshot": {"times": "times"},
        "network": "bool",
        "velocity": "str",
        "piv_interval": "float",
    },
}


def _unknown(key: str, name: str, allowed) -> SceneError:
    close = difflib.get_close_matches(name, list(allowed), n=1)
    hint = f"; did you mean '{close[0]}'?" if close else ""
    return SceneError(f"{key}: unknown key{hint} (allowed: {', '.join(allowed)})")


def _number(key: str, v: Any, kind: str) -> float | int:
    if isinstance(v, str):  # YAML 1.1 reads 1e-3 (no dot) as a string
        try:
            v = float(v)
        except ValueError:
            raise SceneError(f"{key}: expected a number, got {v!r}") from None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise SceneError(f"{key}: expected a number, got {v!r}")
    if kind == "int":
        if isinstance(v, float) and not (math.isfinite(v) and v == int(v)):
            raise SceneError(f"{key}: expected an integer, got {v!r}")
        return int(v)
    v = float(v)
    if not math.isfinite(v):
        raise SceneError(f"{key}: expected a finite number, got {v!r}")
    return v


def _list(key: str, v: Any) -> list:
    if not isinstance(v, (list, tuple)):
        raise SceneError(f"{key}: expected a list, got {v!r}")
    return list(v)


def _convert(key: str, v: Any, kind: str) -> Any:
    if kind == "dt":
        return "auto" if v == "auto" else _number(key, v, "float")
    if kind in ("int", "float"):
        return _number(key, v, kind)
    if kind == "str":
        if not isinstance(v, str):
            raise SceneError(f"{key}: expected a string, got {v!r}")
        return v
    if kind == "bool":
        if not isinstance(v, bool):
            raise SceneError(f"{key}: expected true or false, got {v!r}")
        return v
    if kind == "kappa":
        if isinstance(v, (list, tuple)):
            if len(v) != 2:
                raise SceneError(f"{key}: expected a number or [kappa_min, kappa_max], got {v!r}")
            return (_number(key, v[0], "float"), _number(key, v[1], "float"))
        k = _number(key, v, "float")
        return (k, k)
    if kind == "times":
        return tuple(_number(key, t, "float") for t in _list(key, v))
    if kind == "ints":
        return tuple(_number(key, t, "int") for t in _list(key, v))
    if kind == "pair":
        items = _list(key, v)
        if len(items) != 2:
            raise SceneError(f"{key}: expected [first, last], got {v!r}")
        return tuple(_number(key, t, "int") for t in items)
    raise AssertionError(kind)


def _check(raw: Any, schema: Mapping[str, Any], prefix: str) -> dict:
    """Convert ``raw`` against ``schema``; unknown keys and wrong types raise."""
    if raw is None:
        return {}
    if not isinstance(raw, Mapping):
        raise SceneError(f"{prefix or 'scene'}: expected a mapping of keys, got {raw!r}")
    out = {}
    for name, v in raw.items():
        key = f"{prefix}.{name}" if prefix else str(name)
        if name not in schema:
            raise _unknown(key, str(name), schema)
        kind = schema[name]
        if isinstance(kind, dict):
            if v is None or v is True:
                v = {}
            out[name] = _check(v, kind, key)
        else:
            out[name] = _convert(key, v, kind)
    return out


def _every(key: str, every: float, t_end: float, dt: float) -> tuple[float, ...]:
    if not every > 0:
        raise SceneError(f"{key}: must be a number > 0, got {every!r}")
    if every < dt:
        # times are rounded to whole steps: a shorter interval would only repeat them
        raise SceneError(f"{key}: must be at least run.dt = {dt:g}, got {every!r}")
    n = int(math.floor(t_end / every + 1e-9))
    return tuple(round(k * every / dt) * dt for k in range(n + 1))


def _build(raw: dict, name: str) -> Scene:
    conv = _check(raw, SCHEMA, "")
    run_raw = conv.get("run", {})
    if run_raw.get("dt") == "auto":
        from .autodt import choose

        resolved, note = choose(raw, _build)
        scene = _build(resolved, name)
        return dataclasses.replace(scene, dt_auto=note)
    if "tolerance" in run_raw:
        raise SceneError("run.tolerance: only used with run.dt: auto")
    model = ModelParams(**conv.get("model", {}))
    run = RunParams(**conv.get("run", {}))
    obs = dict(conv.get("observe", {}))
    if "row_velocity" in obs:
        obs["row_velocity"] = Times(times=obs["row_velocity"].get("times", ()))
    if "snapshot" in obs:
        obs["snapshot"] = Times(times=obs["snapshot"].get("times", ()))
    if "order_parameter" in obs:
        spec = obs["order_parameter"]
        if "every" in spec and "times" in spec:
            raise SceneError("observe.order_parameter: give either every or times, not both")
        if "every" in spec:
            times = _every("observe.order_parameter.every", spec["every"], run.t_end, run.dt)
        else:
            times = spec.get("times", ())
        zb = spec.get("zero_below")
        obs["order_parameter"] = OrderParameterSpec(times=times, zero_below=zb)
    if "traction" in obs:
        spec = obs["traction"]
        obs["traction"] = TractionSpec(times=spec.get("times", ()), layers=spec.get("layers", ()))
    if "velocity_correlation" in obs:
        spec = obs["velocity_correlation"]
        for k in ("rows", "max_lag"):
            if k not in spec:
                raise SceneError(f"observe.velocity_correlation.{k}: required")
        obs["velocity_correlation"] = CorrelationSpec(
            times=spec.get("times", ()), rows=spec["rows"], max_lag=spec["max_lag"]
        )
    observe = ObserveParams(**obs)
    text = yaml.safe_dump(raw, sort_keys=False, default_flow_style=None)
    return Scene(model=model, run=run, observe=observe, name=name, text=text)


def builtin_names() -> list[str]:
    """Names of the scenes shipped with the package."""
    root = resources.files("membrane_nb") / "scenes"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".yaml"))


def builtin_text(name: str) -> str:
    """The YAML text of a built-in scene."""
    if name not in builtin_names():
        raise SceneError(f"scene: no built-in scene {name!r} (built-in: {', '.join(builtin_names())})")
    return (resources.files("membrane_nb") / "scenes" / f"{name}.yaml").read_text()


def describe(name: str) -> str:
    """First comment line of a built-in scene, its one-line description."""
    for line in builtin_text(name).splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").strip()
    return ""


def _parse_yaml(text: str, where: str) -> dict:
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f" (line {mark.line + 1})" if mark is not None else ""
        raise SceneError(f"{where}: not valid YAML{line}") from None
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise SceneError(f"{where}: a scene must be a mapping with model, run and observe sections")
    return raw


def read_raw(source: str | Path | Mapping) -> tuple[dict, str]:
    """The raw mapping of a scene given by built-in name, path or mapping, and its name."""
    if isinstance(source, Mapping):
        return copy.deepcopy(dict(source)), "scene"
    s = str(source)
    if s in builtin_names():
        return _parse_yaml(builtin_text(s), s), s
    p = Path(s)
    if p.suffix in (".yaml", ".yml") or p.exists():
        try:
            text = p.read_text()
        except OSError as exc:
            raise SceneError(f"scene: cannot read {s}: {exc.strerror}") from None
        return _parse_yaml(text, s), p.stem
    raise SceneError(f"scene: {s!r} is neither a file nor a built-in scene (built-in: {', '.join(builtin_names())})")


def parse_assignment(text: str) -> tuple[str, Any]:
    """``"run.dt=0.05"`` -> ``("run.dt", 0.05)``; the value is read as YAML."""
    if "=" not in text:
        raise SceneError(f"--set: expected KEY=VALUE, got {text!r}")
    key, value = text.split("=", 1)
    try:
        return key.strip(), yaml.safe_load(value)
    except yaml.YAMLError:
        raise SceneError(f"{key.strip()}: value {value!r} is not valid YAML") from None


def _bare_key(name: str) -> str:
    hits = [sec for sec, keys in SCHEMA.items() if name in keys]
    if len(hits) == 1:
        return f"{hits[0]}.{name}"
    allowed = [k for keys in SCHEMA.values() for k in keys]
    raise _unknown(name, name, allowed)


def apply_overrides(raw: dict, overrides: Mapping[str, Any]) -> dict:
    """Set dotted keys (``model.c0``, or a bare key such as ``dt``) in a raw scene."""
    raw = copy.deepcopy(raw)
    for dotted, value in overrides.items():
        if "." not in dotted:
            dotted = _bare_key(dotted)
        parts = dotted.split(".")
        schema: Any = SCHEMA
        node = raw
        for i, part in enumerate(parts):
            key = ".".join(parts[: i + 1])
            if not isinstance(schema, dict) or part not in schema:
                raise _unknown(key, part, schema if isinstance(schema, dict) else [])
            schema = schema[part]
            if i == len(parts) - 1:
                node[part] = value
            else:
                child = node.get(part)
                if not isinstance(child, dict):
                    child = {}
                    node[part] = child
                node = child
    return raw


def load_scene(source: str | Path | Mapping = DEFAULT_SCENE, overrides: Mapping[str, Any] | None = None) -> Scene:
    """Read, override and validate a scene.

    Parameters
    ----------
    source : str, path or mapping
        A built-in scene name (see ``membrane-nb scenes``), a YAML file, or
        the already-parsed mapping.
    overrides : mapping, optional
        Dotted keys to set, e.g. ``{"run.dt": 0.05, "model.c0": 7}``.

    Raises
    ------
    SceneError
        With a one-line message naming the key and what is allowed.
    """
    raw, name = read_raw(source)
    if overrides:
        raw = apply_overrides(raw, overrides)
    return _build(raw, name)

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
import numbers
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .params import (
    MAX_MAGNITUDE,
    MAX_TIMES,
    CorrelationSpec,
    ModelParams,
    ObserveParams,
    OrderParameterSpec,
    RunParams,
    Scene,
    SceneError,
    Times,
    TractionSpec,
    short,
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
            raise SceneError(f"{key}: expected a number, got {short(v)}") from None
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
        raise SceneError(f"{key}: expected a number, got {short(v)}")
    if kind == "int":
        if isinstance(v, numbers.Integral):
            return int(v)
        try:
            v = float(v)
        except OverflowError:
            v = math.inf
        if not (math.isfinite(v) and v == int(v)):
            raise SceneError(f"{key}: expected an integer, got {short(v)}")
        return int(v)
    try:
        v = float(v)
    except OverflowError:
        v = math.inf
    if not math.isfinite(v):
        raise SceneError(f"{key}: expected a finite number, got {short(v)}")
    if abs(v) > MAX_MAGNITUDE:
        raise SceneError(
            f"{key}: expected a number of magnitude at most {MAX_MAGNITUDE:g} (larger ones overflow the "
            f"model's float64 arithmetic), got {short(v)}"
        )
    return v


def _list(key: str, v: Any) -> list:
    if isinstance(v, np.ndarray) and v.ndim == 1:
        v = v.tolist()
    if not isinstance(v, (list, tuple)):
        raise SceneError(f"{key}: expected a list, got {short(v)}")
    return list(v)


def _convert(key: str, v: Any, kind: str) -> Any:
    if kind == "dt":
        if v == "auto":
            return v
        if isinstance(v, str) and v.strip().lower() == "auto":
            raise SceneError(f"{key}: write auto in lower case, got {short(v)}")
        if isinstance(v, str):
            try:
                float(v)
            except ValueError:
                raise SceneError(f"{key}: expected a number > 0 or auto, got {short(v)}") from None
        return _number(key, v, "float")
    if kind in ("int", "float"):
        return _number(key, v, kind)
    if kind == "str":
        if not isinstance(v, str):
            raise SceneError(f"{key}: expected a string, got {short(v)}")
        return v
    if kind == "bool":
        if isinstance(v, np.bool_):
            v = bool(v)
        if not isinstance(v, bool):
            raise SceneError(f"{key}: expected true or false, got {short(v)}")
        return v
    if kind == "kappa":
        if isinstance(v, (list, tuple)):
            if len(v) != 2:
                raise SceneError(f"{key}: expected a number or [kappa_min, kappa_max], got {short(v)}")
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
            raise SceneError(f"{key}: expected [first, last], got {short(v)}")
        return tuple(_number(key, t, "int") for t in items)
    raise AssertionError(kind)


def _check(raw: Any, schema: Mapping[str, Any], prefix: str) -> dict:
    """Convert ``raw`` against ``schema``; unknown keys and wrong types raise."""
    if raw is None:
        return {}
    if not isinstance(raw, Mapping):
        raise SceneError(f"{prefix or 'scene'}: expected a mapping of keys, got {short(raw)}")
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


def _no_builtin(name: str) -> SceneError:
    names = builtin_names()
    close = difflib.get_close_matches(name, names, n=1)
    hint = f"; did you mean '{close[0]}'?" if close else ""
    return SceneError(
        f"scene: {short(name)} is neither a file nor a built-in scene{hint} (built-in: {', '.join(names)})"
    )


def builtin_text(name: str) -> str:
    """The YAML text of a built-in scene."""
    if name not in builtin_names():
        raise _no_builtin(name)
    return (resources.files("membrane_nb") / "scenes" / f"{name}.yaml").read_text()


def describe(name: str) -> str:
    """First comment line of a built-in scene, its one-line description."""
    for line in builtin_text(name).splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").strip()
    return ""


def plain(obj: Any) -> Any:
    """``obj`` with NumPy scalars and arrays as Python numbers and lists, tuples as lists.

    Scenes given from Python may hold ``np.int64(8)`` or ``np.float32(0.1)``; the
    raw scene must be plain data for YAML (provenance) and JSON (sweep keys).
    """
    if isinstance(obj, Mapping):
        return {plain(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return plain(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()  # np.longdouble stays a NumPy scalar here: the cases below make it a float
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, numbers.Integral) and not isinstance(obj, int):
        return int(obj)
    if isinstance(obj, numbers.Real) and not isinstance(obj, (int, float)):
        return float(obj)  # np.longdouble, fractions.Fraction, decimal-like reals
    return obj


def _duplicate_keys(node: Any, path: str, seen: set[int]) -> None:
    """Raise on the first mapping key written twice under ``node`` (a composed YAML node)."""
    if id(node) in seen:
        return
    seen.add(id(node))
    if isinstance(node, yaml.MappingNode):
        lines: dict[str, int] = {}
        for k, v in node.value:
            if k.tag == "tag:yaml.org,2002:merge":
                _duplicate_keys(v, path, seen)
                continue
            name = str(k.value) if isinstance(k, yaml.ScalarNode) else "?"
            dotted = f"{path}.{name}" if path else name
            if isinstance(k, yaml.ScalarNode):
                line = k.start_mark.line + 1
                if name in lines:
                    raise SceneError(f"line {line}: duplicate key {dotted[:80]} (first written at line {lines[name]})")
                lines[name] = line
            _duplicate_keys(v, dotted, seen)
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            _duplicate_keys(v, f"{path}[{i}]", seen)


def parse_yaml(text: str) -> Any:
    """Parse YAML text strictly: a key written twice in one mapping is an error, at any depth.

    Raises
    ------
    SceneError
        One line: where the YAML is invalid (line and problem), or which key is duplicated.
    """
    try:
        loader = yaml.SafeLoader(text)  # what yaml.safe_load does, with the composed tree checked first
        try:
            node = loader.get_single_node()
            if node is None:
                return None
            _duplicate_keys(node, "", set())
            return loader.construct_document(node)
        finally:
            loader.dispose()
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None)
        raise SceneError(f"not valid YAML{where}" + (f": {problem}" if problem else "")) from None
    except RecursionError:
        raise SceneError("not valid YAML: nested too deeply") from None


def read_text(path: str | Path, what: str = "scene") -> str:
    """The text of a YAML input file; a binary, netCDF or non-UTF-8 file is a one-line error."""
    try:
        data = Path(path).read_bytes()
    except IsADirectoryError:
        raise SceneError(f"{path}: is a folder, not a {what} file") from None
    except OSError as exc:
        raise SceneError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if data.startswith((b"\x89HDF", b"CDF\x01", b"CDF\x02", b"CDF\x05")):
        hint = " (membrane-nb figures draws a run's netCDF file)" if what == "scene" else ""
        raise SceneError(f"{path}: is a netCDF file, not a {what} YAML file{hint}")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise SceneError(f"{path}: is not a UTF-8 text file; a {what} is YAML text (save it as UTF-8)") from None
    if "\x00" in text:
        raise SceneError(f"{path}: is a binary file, not a {what} YAML file")
    return text


def _parse_scene(text: str, where: str) -> dict:
    try:
        raw = parse_yaml(text)
    except SceneError as exc:
        raise SceneError(f"{where}: {exc}") from None
    if raw is None:
        raise SceneError(
            f"{where}: the scene is empty; it needs at least an observe section (docs/scenes.md), "
            "or run the built-in scene demo"
        )
    if not isinstance(raw, dict):
        raise SceneError(f"{where}: a scene must be a mapping with model, run and observe sections")
    return raw


def resolve_source(source: str | Path) -> Path | None:
    """The file a scene reference names, or None for a built-in name."""
    s = str(source)
    if s in builtin_names() and not Path(s).is_file():
        return None
    p = Path(s)
    if p.suffix in (".yaml", ".yml") or p.exists():
        return p
    raise _no_builtin(s)


def read_raw(source: str | Path | Mapping) -> tuple[dict, str]:
    """The raw mapping of a scene given by built-in name, path or mapping, and its name."""
    if isinstance(source, Mapping):
        return plain(copy.deepcopy(dict(source))), "scene"
    path = resolve_source(source)
    if path is None:
        return _parse_scene(builtin_text(str(source)), str(source)), str(source)
    if not path.exists():
        raise SceneError(f"scene: {path}: no such file")
    return _parse_scene(read_text(path), str(path)), path.stem


def parse_assignment(text: str) -> tuple[str, Any]:
    """``"run.dt=0.05"`` -> ``("run.dt", 0.05)``; the value is read as YAML."""
    if "=" not in text:
        raise SceneError(f"--set: expected KEY=VALUE, got {short(text)}")
    key, value = text.split("=", 1)
    key = key.strip()
    if not key:
        raise SceneError(f"--set: expected KEY=VALUE with a key, got {short(text)}")
    try:
        return key, parse_yaml(value)
    except SceneError as exc:
        raise SceneError(f"--set {key[:80]}: value {short(value)} is {exc}") from None


def _bare_key(name: str) -> str:
    hits = [sec for sec, keys in SCHEMA.items() if name in keys]
    if len(hits) == 1:
        return f"{hits[0]}.{name}"
    allowed = [k for keys in SCHEMA.values() for k in keys]
    raise _unknown(name, name, list(SCHEMA) + allowed)


def apply_overrides(raw: dict, overrides: Mapping[str, Any]) -> dict:
    """Set dotted keys (``model.c0``, or a bare key such as ``dt``) in a raw scene.

    A section (``model``, ``observe.traction``) may be set to a mapping, which
    replaces it; a key below a value (``model.N.x``) is an error.
    """
    raw = copy.deepcopy(raw)
    spelled: dict[str, str] = {}
    for dotted, value in overrides.items():
        value = plain(value)
        given = dotted = str(dotted)
        if "." not in dotted and dotted not in SCHEMA:
            dotted = _bare_key(dotted)
        if dotted in spelled:
            raise SceneError(f"{dotted}: set twice (as {spelled[dotted]} and as {given[:80]}); set it once")
        spelled[dotted] = given
        parts = dotted.split(".")
        schema: Any = SCHEMA
        node = raw
        for i, part in enumerate(parts):
            key = ".".join(parts[: i + 1])
            if not isinstance(schema, dict):
                parent = ".".join(parts[:i])
                raise SceneError(f"{key[:80]}: {parent} is a value, not a section; set it as {parent}=VALUE")
            if part not in schema:
                raise _unknown(key, part, schema)
            schema = schema[part]
            if i == len(parts) - 1:
                if isinstance(schema, dict) and not (value is None or value is True or isinstance(value, dict)):
                    keys = ", ".join(schema)
                    raise SceneError(
                        f"{key}: is a section; set one of its keys ({key}.KEY=VALUE with KEY in {keys}) "
                        f"or give a mapping, got {short(value)}"
                    )
                node[part] = value
            else:
                child = node.get(part)
                if not isinstance(child, dict):
                    child = {}
                    node[part] = child
                node = child
    return raw


def load_scene(
    source: str | Path | Mapping | Scene = DEFAULT_SCENE, overrides: Mapping[str, Any] | None = None
) -> Scene:
    """Read, override and validate a scene.

    Parameters
    ----------
    source : str, path, mapping or Scene
        A built-in scene name (see ``membrane-nb scenes``), a YAML file, the
        already-parsed mapping, or a validated :class:`Scene` (returned as it is
        when there are no overrides).
    overrides : mapping, optional
        Dotted keys to set, e.g. ``{"run.dt": 0.05, "model.c0": 7}``.

    Raises
    ------
    SceneError
        With a one-line message naming the key and what is allowed; its
        ``where`` names the file or built-in scene when the message does not.
    """
    if isinstance(source, Scene):
        if not overrides:
            return source
        raw, name = parse_yaml(source.text) or {}, source.name
    else:
        raw, name = read_raw(source)
    try:
        if overrides:
            raw = apply_overrides(raw, overrides)
        return _build(raw, name)
    except SceneError as exc:
        if exc.where is None and not isinstance(source, Mapping):
            exc.where = source.name if isinstance(source, Scene) else str(source)
        raise


def require_observables(scene: Scene) -> Scene:
    """Refuse a scene that would record nothing (an empty ``observe`` section)."""
    if scene.observe.records_nothing:
        keys = ", ".join(SCHEMA["observe"])
        raise SceneError(f"observe: nothing to record; ask for at least one observable ({keys}; docs/scenes.md)")
    return scene

"""Scenes: YAML files that say what to simulate and what to observe.

A scene has three sections, ``model``, ``run`` and ``observe``; their keys
are the public interface (see ``docs/scenes.md``). The raw YAML is checked
against :func:`schema` before it becomes dataclasses: unknown keys are errors
with a suggestion, numbers written in a form that PyYAML reads as a string
(``1e-3``) are taken as the number meant, and every error is one line that
starts with the dotted key.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import numbers
import sys
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .params import (
    MAX_MAGNITUDE,
    MAX_TIMES,
    ModelParams,
    ObserveParams,
    RunParams,
    Scene,
    SceneError,
    Times,
    did_you_mean,
    section_schema,
    short,
)
from .yamlfile import YAMLLimitError, clip, parse_stored_yaml, parse_yaml, read_text

DEFAULT_SCENE = "demo"


def _unknown(key: str, name: str, allowed) -> SceneError:
    return SceneError(f"{clip(key)}: unknown key{did_you_mean(name, allowed)} (allowed: {', '.join(allowed)})")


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
        items = _list(key, v)
        if len(items) > MAX_TIMES:  # before converting (and, later, dumping) a million numbers
            raise SceneError(f"{key}: lists {len(items)} times; at most {MAX_TIMES} are allowed")
        return tuple(_number(key, t, "float") for t in items)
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


def schema() -> dict[str, dict]:
    """Every scene key: section -> key -> value kind, or -> the keys of an ``observe`` entry.

    ``model`` and ``run`` are the fields of :class:`ModelParams` and :class:`RunParams`;
    ``observe`` has one entry per registered observable (the fields of its spec, or "bool"),
    then the velocity settings of :class:`ObserveParams`.
    """
    from .observables import OBSERVABLES

    observe = {k: section_schema(o.spec) if o.spec else "bool" for k, o in OBSERVABLES.items()}
    return {
        "model": section_schema(ModelParams),
        "run": section_schema(RunParams),
        "observe": {**observe, **section_schema(ObserveParams)},
    }


def __getattr__(name: str):
    if name == "SCHEMA":  # the schema as it is now (observables may be registered after import)
        return schema()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _observe(conv: dict, run: RunParams) -> ObserveParams:
    """The ``observe`` section from its converted mapping: each requested entry built by its spec."""
    from .observables import OBSERVABLES

    settings = {k: v for k, v in conv.items() if k not in OBSERVABLES}
    requested: dict[str, Times | bool] = {}
    for key, entry in conv.items():
        o = OBSERVABLES.get(key)
        if o is None:
            continue
        spec: type[Times] | None = o.spec  # the dataclass of the entry: Times or a subclass
        if spec is None:
            if entry:
                requested[key] = True
        else:
            requested[key] = spec.build(entry, run, f"observe.{key}")
    return ObserveParams(requested=tuple(requested.items()), **settings)


def _build(raw: dict, name: str, source: str = "") -> Scene:
    conv = _check(raw, schema(), "")
    run_raw = conv.get("run", {})
    if "tolerance" in run_raw and run_raw.get("dt") != "auto":
        raise SceneError("run.tolerance: only used with run.dt: auto")
    model = ModelParams(**conv.get("model", {}))
    run = RunParams(**run_raw)
    observe = _observe(conv.get("observe", {}), run)
    if run.auto_dt:
        from .autodt import choose

        dt, integrator, note = choose(Scene(model=model, run=run, observe=observe, name=name))
        resolved = copy.deepcopy(raw)
        resolved["run"] = {**resolved["run"], "dt": dt, **({"integrator": integrator} if integrator else {})}
        resolved["run"].pop("tolerance", None)
        return dataclasses.replace(_build(resolved, name, source), dt_auto=note)
    text = yaml.safe_dump(raw, sort_keys=False, default_flow_style=None)
    return Scene(model=model, run=run, observe=observe, name=name, text=text, source=source)


def builtin_names() -> list[str]:
    """Names of the scenes shipped with the package."""
    root = resources.files("membrane_nb") / "scenes"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".yaml"))


def _no_builtin(name: str) -> SceneError:
    names = builtin_names()
    return SceneError(
        f"scene: {short(name)} is neither a file nor a built-in scene{did_you_mean(name, names)} "
        f"(built-in: {', '.join(names)})"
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


def stored_scene(text: str, name: str | None = None) -> Scene:
    """The scene that a file of the package stores, from its ``scene_yaml`` text.

    The one way the package rebuilds a scene from a run's file or a check-point: the YAML is
    parsed as :func:`parse_stored_yaml` bounds it, checked as any scene, and named ``name`` (a
    file's ``scene_name``) when given.

    Raises
    ------
    SceneError
        The text is not a valid scene here (one line).
    """
    scene = load_scene(parse_stored_yaml(text))
    return dataclasses.replace(scene, name=name) if name else scene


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
    except YAMLLimitError as exc:
        raise SceneError(f"--set {clip(key)}: value {short(value)}: {exc}") from None
    except SceneError as exc:
        raise SceneError(f"--set {clip(key)}: value {short(value)} is {exc}") from None


def _bare_key(name: str) -> str:
    keys_of = schema()
    hits = [sec for sec, keys in keys_of.items() if name in keys]
    if len(hits) == 1:
        return f"{hits[0]}.{name}"
    allowed = [k for keys in keys_of.values() for k in keys]
    raise _unknown(name, name, list(keys_of) + allowed)


def apply_overrides(raw: dict, overrides: Mapping[str, Any]) -> dict:
    """Set dotted keys (``model.c0``, or a bare key such as ``dt``) in a raw scene.

    A section (``model``, ``observe.traction``) may be set to a mapping, which
    replaces it; a key below a value (``model.N.x``) is an error.
    """
    raw = copy.deepcopy(raw)
    keys_of = schema()
    spelled: dict[str, str] = {}
    for dotted, value in overrides.items():
        value = plain(value)
        given = dotted = str(dotted)
        if "." not in dotted and dotted not in keys_of:
            dotted = _bare_key(dotted)
        if dotted in spelled:
            raise SceneError(
                f"{clip(dotted)}: set twice (as {clip(spelled[dotted])} and as {clip(given)}); set it once"
            )
        spelled[dotted] = given
        parts = dotted.split(".")
        node_schema: Any = keys_of
        node = raw
        for i, part in enumerate(parts):
            key = ".".join(parts[: i + 1])
            if not isinstance(node_schema, dict):
                parent = ".".join(parts[:i])
                raise SceneError(f"{clip(key)}: {parent} is a value, not a section; set it as {parent}=VALUE")
            if part not in node_schema:
                raise _unknown(key, part, node_schema)
            node_schema = node_schema[part]
            if i == len(parts) - 1:
                if isinstance(node_schema, dict) and not (value is None or value is True or isinstance(value, dict)):
                    keys = ", ".join(node_schema)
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
        already-parsed mapping, or a validated :class:`~membrane_nb.params.Scene` (returned as it is
        when there are no overrides).
    overrides : mapping, optional
        Dotted keys to set, e.g. ``{"run.dt": 0.05, "model.c0": 7}``.

    Raises
    ------
    SceneError
        With a one-line message naming the key and what is allowed; its
        ``where`` names the file or built-in scene when the message does not.

    Examples
    --------
    >>> scene = load_scene("demo", {"run.dt": 0.05, "model.N": 32})
    >>> scene.model.N, scene.run.dt, scene.run.n_steps  # t_end = 500 in steps of 0.05
    (32, 0.05, 10000)
    >>> load_scene("demo", {"run.integrator": "rk4"})
    Traceback (most recent call last):
    ...
    membrane_nb.params.SceneError: run.integrator: must be one of euler, heun, got 'rk4'
    """
    if isinstance(source, Scene):
        if not overrides:
            return source
        raw, name = parse_yaml(source.text, limits=False) or {}, source.name  # text the package wrote
        origin = source.source
    else:
        raw, name = read_raw(source)
        origin = "" if isinstance(source, Mapping) else str(source)
    try:
        if overrides:
            raw = apply_overrides(raw, overrides)
        return _build(raw, name, origin)
    except SceneError as exc:
        if exc.where is None and not isinstance(source, Mapping):
            exc.where = source.name if isinstance(source, Scene) else str(source)
        raise


def require_observables(scene: Scene) -> Scene:
    """Refuse a scene that would record nothing (an empty ``observe`` section)."""
    if scene.observe.records_nothing:
        from .observables import OBSERVABLES

        keys = ", ".join(k for k in schema()["observe"] if k in OBSERVABLES)
        raise SceneError(
            f"observe: nothing to record; ask for at least one observable ({keys}; docs/scenes.md)",
            where=scene.source or None,  # the file or built-in scene, in front of the message as for any other
        )
    return scene


def _default(f) -> str:
    v = f.default
    if v is None or v is dataclasses.MISSING:
        return ""
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, tuple):
        return f"[{', '.join(str(x) for x in v)}]"
    return str(v)


KEYS_BEGIN = "<!-- scene keys: generated by python -m membrane_nb.scene, do not edit -->"
KEYS_END = "<!-- end of the generated scene keys -->"


def keys_markdown() -> str:
    """The key tables of docs/scenes.md, from the fields of ``params`` and the observable registry."""
    from . import observables as obs

    cell = obs.table_text
    lines = [KEYS_BEGIN, ""]
    for section, cls in (("model", ModelParams), ("run", RunParams)):
        lines += [f"## {section}", "", "| key | default | units | allowed | meaning |", "|---|---|---|---|---|"]
        for f in dataclasses.fields(cls):
            md = f.metadata
            units = "" if md["units"] in ("", "1") and md["kind"] in ("str", "bool") else md["units"]
            lines.append(f"| `{f.name}` | {_default(f)} | {units} | {cell(md['allowed'])} | {cell(md['doc'])} |")
        lines.append("")
    lines += [
        "## observe",
        "",
        "Every entry is optional; only what is listed is computed, and only at its times. Times must be",
        "whole numbers of steps within [0, t_end].",
        "",
        "| key | form | meaning | variables (dims) |",
        "|---|---|---|---|",
    ]
    for key, o in obs.OBSERVABLES.items():
        variables = ", ".join(f"`{v.name}` ({', '.join(v.dims)})" for v in o.variables)
        lines.append(f"| `{key}` | {cell(o.form)} | {cell(o.doc)} | {variables} |")
    for f in dataclasses.fields(ObserveParams):
        md = f.metadata
        if md.get("kind"):
            lines.append(f"| `{f.name}` | {cell(md['allowed'])} (default {_default(f)}) | {cell(md['doc'])} | |")
    lines += ["", "Keys of the observe entries:", ""]
    lines += ["| entry | key | units | allowed | meaning |", "|---|---|---|---|---|"]
    for key, o in obs.OBSERVABLES.items():
        for g in dataclasses.fields(o.spec) if o.spec else ():
            md = g.metadata
            lines.append(f"| `{key}` | `{g.name}` | {md['units']} | {cell(md['allowed'])} | {cell(md['doc'])} |")
    lines += ["", KEYS_END]
    return "\n".join(lines) + "\n"


def _replace_keys(text: str) -> str:
    """``text`` (docs/scenes.md) with its generated block replaced by :func:`keys_markdown`."""
    head, rest = text.split(KEYS_BEGIN, 1)
    _, tail = rest.split(KEYS_END + "\n", 1)
    return head + keys_markdown() + tail


if __name__ == "__main__":
    import sys

    doc = Path(sys.argv[1]) if len(sys.argv) > 1 else None
    if doc is None:
        print(keys_markdown(), end="")
    else:  # python -m membrane_nb.scene docs/scenes.md: rewrite the block in place
        doc.write_text(_replace_keys(doc.read_text()))

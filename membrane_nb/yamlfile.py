"""Strict YAML and the files it is read from: scene and sweep files, and the scenes files store.

Every YAML input of the package goes through here: :func:`read_text` refuses what is not a YAML
text file (a netCDF or binary file, a non-UTF-8 file, one larger than
:data:`~membrane_nb.params.MAX_YAML_BYTES`) before it is parsed, and :func:`parse_yaml` parses
what ``yaml.safe_load`` would, with duplicate keys refused and the composed document counted
before it is built, so that an alias bomb is refused in milliseconds
(:class:`YAMLLimitError`). It knows nothing of scenes: :mod:`membrane_nb.scene` checks what it
parses.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import yaml

from .params import MAX_TIMES, MAX_YAML_BYTES, MAX_YAML_NODES, SceneError

__all__ = ["MAX_STORED_NODES", "YAMLLimitError", "clip", "parse_stored_yaml", "parse_yaml", "read_text"]


def clip(key: str, limit: int = 80) -> str:
    """A dotted key (or a key the user wrote) for a message: at most about ``limit`` characters."""
    key = str(key)
    return key if len(key) <= limit else f"{key[: limit - 3]}..."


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


def _line(event: yaml.Event) -> int | str:
    """The line (from 1) where a YAML event starts; the parser always marks it (PyYAML's types allow None)."""
    return "?" if event.start_mark is None else event.start_mark.line + 1


class YAMLLimitError(SceneError):
    """Valid YAML that is refused: too large, aliases that expand too far, a recursive alias."""


class _BoundedLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that counts the nodes of the expanded document while composing it.

    Every node composed counts one; an alias counts every node of the subtree its anchor names (as
    measured when that subtree was composed), since validation, copies and messages see it expanded.
    Past ``max_nodes`` it refuses at once, before anything is constructed: an alias bomb (9 levels of
    ``&a [*b, *b, ...]``) or a list of a million values costs what the first ``max_nodes`` nodes cost.
    An alias inside its own anchor (a value that contains itself) and an anchor defined twice are refused
    with their names and lines.
    """

    def __init__(self, text: str, max_nodes: int | None) -> None:
        super().__init__(text)
        self._max_nodes = max_nodes
        self._nodes = 0  # nodes of the expanded document so far
        self._aliased = 0  # of them, repeated by aliases
        self._sizes: dict[str, int] = {}  # anchor -> nodes of its expanded subtree

    def _count(self, n: int, event, alias: str | None = None) -> None:
        self._nodes += n
        if alias is not None:
            self._aliased += n
        if self._max_nodes is None or self._nodes <= self._max_nodes:
            return
        line = event.start_mark.line + 1
        if self._aliased:
            at = f"alias *{clip(alias, 40)}" if alias is not None else "the document"
            raise YAMLLimitError(
                f"line {line}: YAML aliases expand to more than {self._max_nodes} nodes ({at} repeats "
                f"{self._aliased if alias is None else n} of them); a scene or sweep may have at most "
                f"{self._max_nodes} values, aliases counted expanded (docs/scenes.md, Limits)"
            )
        raise YAMLLimitError(
            f"line {line}: has more than {self._max_nodes} YAML values (list items, keys and values); at "
            f"most {self._max_nodes} are allowed, so a long series of observation times is written with "
            "every: (docs/scenes.md, Limits)"
        )

    def compose_node(self, parent, index):
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            anchor = event.anchor  # an alias event always names its anchor
            if anchor is not None and anchor in self.anchors:  # an undefined alias is the parser's error
                if anchor not in self._sizes:
                    raise YAMLLimitError(
                        f"line {_line(event)}: alias *{clip(anchor, 40)} is used inside its own "
                        f"anchor &{clip(anchor, 40)} (line {self.anchors[anchor].start_mark.line + 1}), a value "
                        "that contains itself; no scene value does"
                    )
                self._count(self._sizes[anchor], event, alias=anchor)
            return super().compose_node(parent, index)
        anchor = getattr(event, "anchor", None)
        if anchor is not None and anchor in self.anchors:
            first, second = self.anchors[anchor].start_mark.line + 1, event.start_mark.line + 1
            raise SceneError(
                f"not valid YAML at line {second}: anchor &{clip(anchor, 40)} defined twice (lines {first} and "
                f"{second}); give each anchor its own name"
            )
        before = self._nodes
        self._count(1, event)
        node = super().compose_node(parent, index)
        if anchor is not None:
            self._sizes[anchor] = self._nodes - before
        return node

    def construct_yaml_int(self, node):
        try:
            return super().construct_yaml_int(node)
        except ValueError:  # more digits than int() converts (sys.get_int_max_str_digits)
            raise YAMLLimitError(
                f"line {node.start_mark.line + 1}: an integer of {len(node.value)} digits; at most "
                f"{sys.get_int_max_str_digits()} digits are allowed"
            ) from None


_BoundedLoader.add_constructor("tag:yaml.org,2002:int", _BoundedLoader.construct_yaml_int)


def parse_yaml(text: str, *, limits: bool = True) -> Any:
    """Parse YAML text strictly: a key written twice in one mapping is an error, at any depth.

    With ``limits`` (the default; off only for YAML the package wrote itself), a text of more than
    :data:`~membrane_nb.params.MAX_YAML_BYTES` characters, or whose expanded document has more than
    :data:`~membrane_nb.params.MAX_YAML_NODES` nodes (aliases counted expanded), is refused while it is
    parsed: the work is bounded whatever the text.

    Raises
    ------
    SceneError
        One line: where the YAML is invalid (line and problem), which key is duplicated, or which
        limit the text exceeds (a :class:`YAMLLimitError`).
    """
    if limits and len(text) > MAX_YAML_BYTES:
        raise YAMLLimitError(
            f"the YAML text has {len(text)} characters; at most {MAX_YAML_BYTES} (1 MiB) are allowed "
            "(docs/scenes.md, Limits)"
        )
    return _parse(text, MAX_YAML_NODES if limits else None)


# the scene a file of the package stores (its scene_yaml) may list up to MAX_TIMES times for each observable
# (a scene given from Python): room for all of them, with aliases still counted expanded
MAX_STORED_NODES = 8 * MAX_TIMES + MAX_YAML_NODES


def parse_stored_yaml(text: str) -> Any:
    """Parse the scene YAML that a file of the package stores (``scene_yaml``), bounded for that.

    A stored scene may be larger than a scene file (a scene given from Python may list
    :data:`~membrane_nb.params.MAX_TIMES` times for each observable), so neither the 1 MiB size
    limit nor the node limit of :func:`parse_yaml` applies; the expanded document may still have at
    most :data:`MAX_STORED_NODES` nodes, so that an alias bomb in a crafted file is refused too.
    """
    return _parse(text, MAX_STORED_NODES)


def _parse(text: str, max_nodes: int | None) -> Any:
    try:
        # what yaml.safe_load does, with the composed tree counted and checked first
        loader = _BoundedLoader(text, max_nodes)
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


def _too_large(path, size: str, what: str) -> SceneError:
    return YAMLLimitError(
        f"{path}: is {size} bytes; a {what} file may have at most {MAX_YAML_BYTES} bytes (1 MiB; a long series "
        "of observation times is written with every:, docs/scenes.md, Limits)"
    )


def read_text(path: str | Path, what: str = "scene") -> str:
    """The text of a YAML input file; a binary, netCDF or non-UTF-8 file is a one-line error.

    A file of more than :data:`~membrane_nb.params.MAX_YAML_BYTES` bytes is refused by its size, before
    it is read (a device or pipe that never ends, after that many bytes).
    """
    try:
        with open(path, "rb") as f:
            data = f.read(8)
            if data.startswith((b"\x89HDF", b"CDF\x01", b"CDF\x02", b"CDF\x05")):
                hint = " (membrane-nb figures draws a run's netCDF file)" if what == "scene" else ""
                raise SceneError(f"{path}: is a netCDF file, not a {what} YAML file{hint}")
            size = os.fstat(f.fileno()).st_size
            if size > MAX_YAML_BYTES:
                raise _too_large(path, str(size), what)
            data += f.read(MAX_YAML_BYTES + 1 - len(data))
            if len(data) > MAX_YAML_BYTES:
                raise _too_large(path, f"more than {MAX_YAML_BYTES}", what)
    except IsADirectoryError:
        raise SceneError(f"{path}: is a folder, not a {what} file") from None
    except OSError as exc:
        raise SceneError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise SceneError(f"{path}: is not a UTF-8 text file; a {what} is YAML text (save it as UTF-8)") from None
    if "\x00" in text:
        raise SceneError(f"{path}: is a binary file, not a {what} YAML file")
    return text

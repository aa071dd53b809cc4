"""Reading configuration files strictly and in bounded time: the bytes, then YAML or JSON.

What a ``--config`` file may be, and why each limit:

* a **regular file** of at most :data:`MAX_CONFIG_BYTES`: a directory, a FIFO, a socket or a
  device is called what it is and never opened for reading (a FIFO would block, ``/dev/zero``
  never ends); the whole configuration, commented, is under 2 KiB;
* **JSON when the name ends in ``.json``**, read as JSON (``json.loads``: ``4e-1`` is a number);
  anything else is YAML, read with a :class:`yaml.SafeLoader` subclass (no objects from data),
  which also reads exponents without a dot (``1e-3``) as numbers, as YAML 1.2 and JSON do;
* **no YAML aliases** (``*name``): a configuration file has no use for them, and a few hundred
  bytes of nested aliases expand to 10⁹ values (the "billion laughs"); refusing them altogether
  is simpler and stricter than counting expansions;
* nesting at most :data:`MAX_NESTING` levels (a configuration is ``section: setting: value``), so
  no hostile file reaches Python's recursion limit;
* keys are names (strings), each given once (the error names the dotted key and its line);
* an integer of more than :data:`MAX_INTEGER_DIGITS` digits is kept as an
  :class:`OversizedInteger`, which the setting's type check refuses naming the key (converting
  it would take quadratic time, and Python refuses beyond 4300 digits).

Every refusal is a :class:`~marsnav.env.config.ConfigError` naming the dotted key (or the file)
and quoting at most a few hundred characters of it (:func:`~marsnav.env.config.quote`); a path
that is missing or not a regular file is an ``OSError`` naming the path.
"""

from __future__ import annotations

import json
import os
import re
import stat
from typing import Any

import yaml

from marsnav.env.config import ConfigError, clip, quote

MAX_CONFIG_BYTES = 64 * 1024
"""The largest configuration file read (the full configuration, commented, is under 2 KiB;
64 KiB parse in well under a second)."""
MAX_NESTING = 8
"""The deepest nesting of mappings and lists a configuration file may have (it needs 2)."""
MAX_INTEGER_DIGITS = 100
"""Longer integer literals become :class:`OversizedInteger` (no setting needs 100 digits)."""


class OversizedInteger:
    """An integer literal too long to be a setting, kept by its length only (its ``repr`` is
    what an error quotes: ``an integer of 400 digits``)."""

    def __init__(self, digits: int) -> None:
        self.digits = digits

    def __repr__(self) -> str:
        return f"an integer of {self.digits} digits, too long for any setting"


def file_kind(mode: int) -> str | None:
    """What a ``stat`` mode is when it is not a regular file (``a directory``, ...), else None."""
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device")):
        if test(mode):
            return name
    return None if stat.S_ISREG(mode) else "not a regular file"


def read_config_file(path: str | os.PathLike[str]) -> str:
    """The text of a configuration file, checked before it is opened.

    Raises:
        FileNotFoundError: it does not exist.
        OSError: it is not a regular file (a directory, a FIFO, ...; never opened), or cannot be
            read (the message names the path and the reason).
        ConfigError: it is larger than :data:`MAX_CONFIG_BYTES`, or not UTF-8 text.
    """
    shown = clip(os.fspath(path))
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"configuration file {shown} does not exist") from None
    except OSError as error:
        raise OSError(f"configuration file {shown} cannot be read ({error.strerror or error})") from None
    kind = file_kind(info.st_mode)
    if kind is not None:
        raise OSError(f"configuration file {shown} is {kind}, not a regular file; give a YAML or JSON file")
    if info.st_size > MAX_CONFIG_BYTES:
        raise ConfigError(shown, f"is {info.st_size} bytes; a configuration file is at most "
                          f"{MAX_CONFIG_BYTES} (the whole configuration is under 2 KiB)")
    try:
        # O_NONBLOCK: should the path have become a FIFO since the stat, opening it cannot block.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as error:
        raise OSError(f"configuration file {shown} cannot be read ({error.strerror or error})") from None
    with os.fdopen(fd, "rb") as handle:
        kind = file_kind(os.fstat(handle.fileno()).st_mode)
        if kind is not None:
            raise OSError(f"configuration file {shown} is {kind}, not a regular file")
        data = handle.read(MAX_CONFIG_BYTES + 1)
    if len(data) > MAX_CONFIG_BYTES:
        raise ConfigError(shown, f"is larger than {MAX_CONFIG_BYTES} bytes; a configuration file is "
                          "under 2 KiB")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(shown, "is not a UTF-8 text file") from None


def parse_config_data(text: str, source: str) -> Any:
    """The data of a configuration file's ``text``: JSON when ``source`` ends in ``.json``, else
    YAML (module docstring). Raises :class:`ConfigError` naming the key or ``source``."""
    if text.startswith("\ufeff"):  # a byte-order mark some editors write
        text = text[1:]
    if source.lower().endswith(".json"):
        return _parse_json(text, source)
    return _parse_yaml(text, source)


# -- JSON ----------------------------------------------------------------------------------------
class _Pairs(list):  # type: ignore[type-arg]
    """A JSON object as json.loads saw it: its (key, value) pairs in order, duplicates kept."""


def _json_int(text: str) -> int | OversizedInteger:
    digits = len(text.lstrip("-"))
    return OversizedInteger(digits) if digits > MAX_INTEGER_DIGITS else int(text)


def _parse_json(text: str, source: str) -> Any:
    try:
        data = json.loads(text, object_pairs_hook=_Pairs, parse_int=_json_int)
    except json.JSONDecodeError as error:
        raise ConfigError(clip(source), f"is not valid JSON at line {error.lineno}, column {error.colno}: "
                          f"{error.msg}") from None
    except RecursionError:
        raise ConfigError(clip(source), f"nests deeper than {MAX_NESTING} levels (a configuration is "
                          "section: setting: value)") from None
    return _json_value(data, [], source)


def _json_value(value: Any, path: list[str], source: str) -> Any:
    """``value`` with every object a dict, duplicates and deep nesting refused."""
    if not isinstance(value, list):
        return value
    if len(path) >= MAX_NESTING:
        raise ConfigError(_dotted(path, source), f"nests deeper than {MAX_NESTING} levels (a "
                          "configuration is section: setting: value)")
    if not isinstance(value, _Pairs):
        return [_json_value(item, [*path, "[]"], source) for item in value]
    out: dict[str, Any] = {}
    for key, item in value:
        if key in out:
            raise ConfigError(_dotted([*path, key], source), "is given twice")
        out[key] = _json_value(item, [*path, key], source)
    return out


def _dotted(path: list[str], source: str) -> str:
    return ".".join(path) if path else source


# -- YAML ----------------------------------------------------------------------------------------
class _StrictLoader(yaml.SafeLoader):
    """The safe loader, refusing aliases, non-name and duplicate keys, and deep nesting, and
    keeping the dotted key of what it reads (for the error that names it)."""

    def __init__(self, stream: str, source: str) -> None:
        super().__init__(stream)
        self.source = source
        self.keys: list[str] = []
        self.depth = 0

    def where(self, key: str | None = None) -> str:
        return _dotted([*self.keys, key] if key is not None else list(self.keys), self.source)

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node:
        key = index.value if isinstance(parent, yaml.MappingNode) and isinstance(index, yaml.ScalarNode) else None
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise ConfigError(self.where(key), f"uses the YAML alias *{clip(event.anchor, 40)} (line "
                              f"{event.start_mark.line + 1}); a configuration file takes no anchors or "
                              "aliases: write the value out")
        if self.depth >= MAX_NESTING:
            raise ConfigError(self.where(key), f"nests deeper than {MAX_NESTING} levels (line "
                              f"{self.peek_event().start_mark.line + 1}; a configuration is section: "
                              "setting: value)")
        self.depth += 1
        if key is not None:
            self.keys.append(str(key))
        try:
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1
            if key is not None:
                self.keys.pop()


def _mapping(loader: _StrictLoader, node: yaml.MappingNode) -> dict[str, Any]:
    seen: dict[str, Any] = {}
    for key_node, value_node in node.value:
        line = key_node.start_mark.line + 1
        key = loader.construct_object(key_node, deep=True) if isinstance(key_node, yaml.ScalarNode) else None
        if not isinstance(key, str):
            shown = quote(key) if isinstance(key_node, yaml.ScalarNode) else f"a {key_node.id}"
            raise ConfigError(loader.where(), f"has a key that is not a name: {shown} (line {line})")
        if key in seen:
            raise ConfigError(loader.where(key), f"is given twice (line {line})")
        loader.keys.append(key)
        try:
            seen[key] = loader.construct_object(value_node, deep=True)
        finally:
            loader.keys.pop()
    return seen


def _integer(loader: _StrictLoader, node: yaml.ScalarNode) -> int | OversizedInteger:
    digits = len(node.value.replace("_", "").lstrip("+-"))
    if digits > MAX_INTEGER_DIGITS:
        return OversizedInteger(digits)
    return yaml.SafeLoader.construct_yaml_int(loader, node)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping)
_StrictLoader.add_constructor("tag:yaml.org,2002:int", _integer)
_StrictLoader.add_implicit_resolver(  # 1e-3, 4E+2: numbers in YAML 1.2 and JSON, strings in 1.1
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"), list("-+0123456789"))


def _parse_yaml(text: str, source: str) -> Any:
    loader = _StrictLoader(text, source)
    try:
        return loader.get_single_data()
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(clip(source), f"is not valid YAML{where}: "
                          f"{clip(getattr(error, 'problem', None) or error)}") from None
    finally:
        loader.dispose()

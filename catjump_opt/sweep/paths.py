"""Key paths into a nested config mapping: ``environment.roof_y``, ``robot.m[3]``,
``phases[*].intervals``.

A path is a dot-separated list of table keys, each optionally followed by list indices in
brackets; ``[*]`` stands for every element of a list.  Setting a path returns a new mapping
(the input is never modified); intermediate tables that are missing are created, missing lists
are not (their length is unknown).
"""

from __future__ import annotations

import copy
import re
from collections.abc import Mapping
from typing import Any

from catjump_opt.errors import ConfigError

#: Token of a path: a table key (str), a list index (int) or ``'*'`` (every element).
Token = str | int

_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_\-]*")
_INDEX = re.compile(r"\[(\d+|\*)\]")


def parse_path(path: str, where: str = "") -> tuple[Token, ...]:
    """Split a key path into tokens.

    Parameters
    ----------
    path : str
        E.g. ``'robot.m[3]'`` -> ``('robot', 'm', 3)``; ``'phases[*].intervals'`` ->
        ``('phases', '*', 'intervals')``.
    where : str
        Key path of the sweep-config entry holding ``path`` (for error messages).

    Raises
    ------
    ConfigError
        If ``path`` is not a string or is malformed.
    """
    if not isinstance(path, str) or not path:
        raise ConfigError(where, f"expected a key path string like 'environment.roof_y', "
                                 f"got {path!r}")
    tokens: list[Token] = []
    for part in path.split("."):
        m = _KEY.match(part)
        if m is None:
            raise ConfigError(where, f"malformed key path {path!r} at {part!r}")
        tokens.append(m.group(0))
        rest = part[m.end():]
        while rest:
            mi = _INDEX.match(rest)
            if mi is None:
                raise ConfigError(where, f"malformed key path {path!r} at {rest!r}")
            tokens.append("*" if mi.group(1) == "*" else int(mi.group(1)))
            rest = rest[mi.end():]
    return tuple(tokens)


def format_path(tokens: tuple[Token, ...]) -> str:
    """Inverse of :func:`parse_path`."""
    out = ""
    for t in tokens:
        if isinstance(t, int) or t == "*":
            out += f"[{t}]"
        else:
            out += ("." if out else "") + t
    return out


def _set(node: Any, tokens: tuple[Token, ...], value: Any, done: tuple[Token, ...],
         path: str) -> Any:
    if not tokens:
        return copy.deepcopy(value)
    head, rest = tokens[0], tokens[1:]
    here = format_path(done + (head,))
    if isinstance(head, str) and head != "*":
        if node is None:
            node = {}
        if not isinstance(node, Mapping):
            raise ConfigError(path, f"{format_path(done) or 'the config'} is not a table")
        new = dict(node)
        if rest and (isinstance(rest[0], int) or rest[0] == "*") and head not in node:
            raise ConfigError(path, f"{here} is not in the base config; set the whole list "
                                    f"(path {here!r}) instead of one element")
        new[head] = _set(node.get(head), rest, value, done + (head,), path)
        return new
    if not isinstance(node, list):
        raise ConfigError(path, f"{format_path(done)} is not a list "
                                f"(cannot index it with [{head}])")
    new_list = list(node)
    indices = range(len(node)) if head == "*" else [head]
    for i in indices:
        if i >= len(node):
            raise ConfigError(path, f"index {i} out of range: {format_path(done)} has "
                                    f"{len(node)} elements")
        new_list[i] = _set(node[i], rest, value, done + (i,), path)
    return new_list


def set_path(config: Mapping[str, Any], path: str, value: Any) -> dict[str, Any]:
    """A deep copy of ``config`` with the value at ``path`` replaced by ``value``.

    Parameters
    ----------
    config : mapping
        A config as read from TOML.
    path : str
        Key path (see the module docstring).
    value : any TOML value
        Copied, never shared with the result.

    Raises
    ------
    ConfigError
        ``path`` names the key; the message says what does not fit (a scalar indexed, an
        index out of range, one element of a list the base config does not have).
    """
    return _set(config, parse_path(path, path), value, (), path)


def get_path(config: Mapping[str, Any], path: str) -> Any:
    """The value at ``path`` (no ``[*]``); ``KeyError``/``IndexError`` if absent."""
    node: Any = config
    for t in parse_path(path, path):
        if t == "*":
            raise ConfigError(path, "get_path does not accept [*]")
        node = node[t]
    return node

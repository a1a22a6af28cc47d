"""Dotted-key overrides of nested frozen dataclasses (scenario ``[overrides]`` tables and ``--set k=v``).

``apply_overrides(TwinConfig(), {"model.gimbal.tilt_ratio": 4})`` returns a new config; the dataclasses validate
the new values themselves. Unknown keys, wrong types and invalid values raise :class:`OverrideError` naming the
key, the value and what is allowed. Degrees never appear here: keys are the SI field names.
"""
from __future__ import annotations

import dataclasses
import tomllib
from typing import Any
from controllers.core.validation import ParameterError


class OverrideError(ParameterError):
    """A ``--set`` / ``[overrides]`` key or value that does not fit the configuration."""


def parse_value(text: str) -> Any:
    """A ``--set`` value: any TOML value (``4``, ``0.5``, ``true``, ``[0.01, 0, 0]``, ``"kalman"``); bare words are strings."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if text and all(c.isalnum() or c in "-_." for c in text):
            return text
        raise OverrideError(f"cannot parse value {text!r}; expected a TOML value (number, true/false, [list], \"text\")")


def parse_assignment(text: str) -> tuple[str, Any]:
    if "=" not in text:
        raise OverrideError(f"--set {text!r}: expected dotted.key=value")
    key, _, value = text.partition("=")
    try:
        return key.strip(), parse_value(value.strip())
    except OverrideError as e:                 # name the key the value was for
        raise OverrideError(f"--set {key.strip()}: {e}") from None


def _coerce(key: str, current: Any, value: Any) -> Any:
    if isinstance(current, bool):
        if not isinstance(value, bool):
            raise OverrideError(f"{key} = {value!r} is not allowed; expected true or false")
        return value
    if isinstance(current, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise OverrideError(f"{key} = {value!r} is not allowed; expected a number")
        return float(value)
    if isinstance(current, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise OverrideError(f"{key} = {value!r} is not allowed; expected an integer")
        return value
    if isinstance(current, tuple):
        if not isinstance(value, (list, tuple)) or len(value) != len(current):
            raise OverrideError(f"{key} = {value!r} is not allowed; expected a list of {len(current)} numbers")
        return tuple(_coerce(f"{key}[{i}]", c, v) for i, (c, v) in enumerate(zip(current, value)))
    if isinstance(current, str) and not isinstance(value, str):
        raise OverrideError(f"{key} = {value!r} is not allowed; expected a string")
    return value


class _InvalidTogether(OverrideError):
    """A value the dataclass refuses in combination with the others (raised by its __post_init__)."""


class _Leaf:
    __slots__ = ("key", "value")

    def __init__(self, key: str, value: Any):
        self.key, self.value = key, value


def _leaves(tree: dict) -> list[_Leaf]:
    out = []
    for v in tree.values():
        out += [v] if isinstance(v, _Leaf) else _leaves(v)
    return out


def _build(obj: Any, tree: dict, prefix: str) -> Any:
    """One ``dataclasses.replace`` per dataclass, with all its changed fields at once (so that fields validated
    together, e.g. the two PIDs' common period, can be changed together)."""
    if not dataclasses.is_dataclass(obj):
        first = _leaves(tree)[0].key
        raise OverrideError(f"unknown parameter {first!r}: {type(obj).__name__} has no fields")
    names = [f.name for f in dataclasses.fields(obj)]
    changes = {}
    for head, sub in tree.items():
        if head not in names:
            full = sub.key if isinstance(sub, _Leaf) else _leaves(sub)[0].key
            raise OverrideError(f"unknown parameter {full!r}: {type(obj).__name__} has no field {head!r} "
                                f"(fields: {', '.join(names)})")
        current = getattr(obj, head)
        if isinstance(sub, _Leaf):
            if dataclasses.is_dataclass(current):
                raise OverrideError(f"{sub.key!r} is a group of parameters ({type(current).__name__}); set one of "
                                    f"its fields: {', '.join(f.name for f in dataclasses.fields(current))}")
            changes[head] = _coerce(sub.key, current, sub.value) if current is not None else sub.value
        else:
            changes[head] = _build(current, sub, prefix + head + ".")
    try:
        return dataclasses.replace(obj, **changes)
    except OverrideError:
        raise
    except (ValueError, TypeError) as e:
        given = ", ".join(f"{leaf.key} = {leaf.value!r}" for leaf in _leaves(tree))
        raise _InvalidTogether(f"{given}: {e}") from None


def _apply_together(obj: Any, items: list[tuple[str, Any]]) -> Any:
    tree: dict = {}
    for key, value in items:
        *path, last = key.split(".")
        node = tree
        for p in path:
            node = node.setdefault(p, {})
            if isinstance(node, _Leaf):
                raise OverrideError(f"{key!r} and {node.key!r} set the same parameter")
        if last in node:
            other = node[last]
            raise OverrideError(f"{key!r} and {other.key if isinstance(other, _Leaf) else _leaves(other)[0].key!r} "
                                "set the same parameter")
        node[last] = _Leaf(key, value)
    return _build(obj, tree, "") if tree else obj


def apply_overrides(obj: Any, overrides: dict[str, Any]) -> Any:
    """A copy of ``obj`` with every dotted key set, in order (a later key wins over an earlier one where they
    interact, e.g. ``model.drive.preset`` then ``model.drive.tilt.*``). Keys that the dataclasses accept only
    together (e.g. both PIDs' period, validated as one loop) are applied together: a key whose value is refused
    on its own is retried with the keys after it, one more at a time."""
    items = list(overrides.items())
    for key, _ in items:
        if not isinstance(key, str) or not key or any(not p for p in key.split(".")):
            raise OverrideError(f"bad parameter key {key!r}; expected dotted.field.names")
    i = 0
    while i < len(items):
        first_error = None
        for j in range(i + 1, len(items) + 1):
            try:
                obj = _apply_together(obj, items[i:j])
            except _InvalidTogether as e:
                first_error = first_error or e
                continue
            i = j
            break
        else:
            raise OverrideError(str(first_error)) from None
    return obj


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested TOML tables -> dotted keys ({"a": {"b": 1}} -> {"a.b": 1})."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out

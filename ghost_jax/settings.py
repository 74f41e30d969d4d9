"""Nested settings (frozen dataclasses and ``flax.struct`` pytrees of floats) to and from the
JSON-ready dicts of ``config.json``, and ``KEY=VALUE`` overrides from the command line.

A key is dotted down the nesting: ``ppo.lr``, ``task.reward.body_pos_sigma``,
``task.obs_noise.joint_vel``. A value is JSON (``3e-4``, ``[0.5, 1.2]``, ``true``) and must
match the kind of the default it replaces: a number for a number, a list of the same length
for a tuple, a bool for a bool. Unknown keys and mismatched values raise ``ValueError`` naming
the key and what it could have been, before anything runs; so do NaN and infinities.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from typing import Any, TypeVar

T = TypeVar("T")


def from_dict(template: T, values: Mapping[str, Any], where: str = "") -> T:
    """``template`` with the settings of ``values`` (nested as ``dataclasses.asdict`` writes
    them, tuples as lists); keys that ``values`` leaves out keep the template's value."""
    children = _children(template)
    if children is None or not isinstance(values, Mapping):
        raise ValueError(f"{where or 'settings'}: expected a mapping of "
                         f"{', '.join(children or ())}, got {values!r}")
    updates = {}
    for name, value in values.items():
        key = f"{where}.{name}" if where else name
        if name not in children:
            raise ValueError(f"unknown setting {key!r}; {where or 'the top level'} has: "
                             f"{', '.join(children)}")
        child = children[name]
        updates[name] = (_leaf(child, value, key) if _children(child) is None
                         else from_dict(child, value, key))
    if isinstance(template, dict):
        return {**template, **updates}  # type: ignore[return-value]
    return dataclasses.replace(template, **updates)  # type: ignore[type-var]


def with_overrides(template: T, pairs: Sequence[str]) -> T:
    """``template`` with ``KEY=VALUE`` overrides applied (see the module docstring)."""
    return from_dict(template, nest(parse_pairs(pairs)))


def parse_pairs(pairs: Sequence[str], form: str = "KEY=VALUE") -> dict[str, Any]:
    """``["ppo.lr=3e-4", ...]`` as ``{"ppo.lr": 3e-4, ...}`` (values parsed as JSON; a key
    given twice is refused). ``form`` names the expected shape in the errors."""
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep or not key:
            raise ValueError(f"{pair!r} is not {form}")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            raise ValueError(f"{pair!r}: the value is not JSON (a number, a list [a, b], true "
                             "or false)") from None
        if key in out:
            raise ValueError(f"{key}: given twice")
        out[key] = value
    return out


def nest(dotted: Mapping[str, Any]) -> dict[str, Any]:
    """``{"ppo.lr": 3e-4, "task.reward.body_pos_sigma": 0.25}`` as the nested dict
    ``{"ppo": {"lr": 3e-4}, "task": {"reward": {"body_pos_sigma": 0.25}}}``."""
    nested: dict[str, Any] = {}
    for key, value in dotted.items():
        *parents, leaf = key.split(".")
        node = nested
        for part in parents:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ValueError(f"{key} conflicts with {part} set as a value")
        node[leaf] = value
    return nested


def _children(obj: Any) -> dict[str, Any] | None:
    """The named sub-settings of a dataclass or dict; None for a leaf."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return dict(obj)
    return None


def _leaf(default: Any, value: Any, key: str) -> Any:
    """``value`` as the kind of ``default`` (bool, int, float, or a tuple of those)."""
    if isinstance(default, tuple):
        if not isinstance(value, list | tuple) or len(value) != len(default):
            raise ValueError(f"{key}: expected a list of {len(default)} numbers, got {value!r}")
        pairs = enumerate(zip(default, value, strict=True))
        return tuple(_leaf(d, v, f"{key}[{i}]") for i, (d, v) in pairs)
    if isinstance(default, bool) or isinstance(value, bool):
        if not (isinstance(default, bool) and isinstance(value, bool)):
            raise ValueError(f"{key}: expected {type(default).__name__}, got {value!r}")
        return value
    if isinstance(default, int) and isinstance(value, int):
        return value
    if isinstance(default, int | float) and isinstance(value, int | float):
        if isinstance(default, int):
            raise ValueError(f"{key}: expected an integer, got {value!r}")
        if not math.isfinite(value):
            raise ValueError(f"{key}: expected a finite number, got {value!r}")
        return float(value)
    if default is None and value is None:
        return None
    raise ValueError(f"{key}: expected {type(default).__name__}, got {value!r}")

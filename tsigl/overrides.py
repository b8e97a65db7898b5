"""``KEY=VALUE`` overrides of a config dataclass, typed by the field's annotation (the CLI's --ppo, --set).

``parse_overrides(PPOConfig, ["init_std=0.3"])`` -> ``{"init_std": 0.3}``. Supported annotations: bool,
int, float, str, ``X | None`` (the value "none"), and tuples of int/float/str (comma-separated). Unknown
keys, unparsable values, keys given twice and keys in ``fixed`` are one-line ValueErrors. A config with
groups (fields that are dataclasses, as :class:`tsigl.tasks.config.TaskConfig` has) takes ``GROUP.FIELD=VALUE``.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any

_NONE = ("none", "null")


def _convert(text: str, tp: Any) -> Any:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if type(None) in args and text.strip().lower() in _NONE:
            return None
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(text, a)
            except ValueError:
                pass
        raise ValueError(text)
    if origin is tuple:
        parts = [p.strip() for p in text.split(",") if p.strip()]
        if not parts:
            raise ValueError(text)
        item = args[0] if args else str
        return tuple(_convert(p, item) for p in parts)
    if tp is bool:
        low = text.strip().lower()
        if low not in ("true", "false", "1", "0"):
            raise ValueError(text)
        return low in ("true", "1")
    if tp is int:
        return int(text)
    if tp is float:
        return float(text)
    if tp is str:
        return text.strip()
    raise ValueError(text)


def _settable(cls: type) -> tuple[dict[str, tuple[str, Any]], list[str]]:
    """Every name a ``KEY=VALUE`` may use -> (the field's name alone, its annotation), and the names an error
    lists (each setting once: a group's field by its dotted name). A field whose type is a dataclass is a
    group: its fields are set as ``GROUP.FIELD``, or by the field's name alone where no other field has it."""
    hints = typing.get_type_hints(cls)
    out: dict[str, tuple[str, Any]] = {}
    leaves: dict[str, list[str]] = {}
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            sub = typing.get_type_hints(tp)
            for g in dataclasses.fields(tp):
                out[f"{f.name}.{g.name}"] = (g.name, sub[g.name])
                leaves.setdefault(g.name, []).append(f"{f.name}.{g.name}")
        else:
            out[f.name] = (f.name, tp)
    shown = list(out)
    for leaf, dotted in leaves.items():
        if len(dotted) == 1 and leaf not in out:
            out[leaf] = out[dotted[0]]
    return out, shown


def parse_overrides(cls: type, pairs: list[str] | tuple[str, ...], label: str,
                    fixed: dict[str, str] | None = None) -> dict[str, Any]:
    """Typed ``{field: value}`` for ``KEY=VALUE`` strings over dataclass ``cls``; ``label`` names it in
    errors ("PPO", "task"); ``fixed`` maps keys that may not be set to the reason. A group's field (a field
    of a dataclass-typed field) is set as ``GROUP.FIELD`` or by its name alone, and keyed by its name alone."""
    settable, shown = _settable(cls)
    fixed = fixed or {}
    values: dict[str, Any] = {}
    for pair in pairs:
        key, sep, text = str(pair).partition("=")
        key = key.strip()
        if not sep or not text.strip():
            raise ValueError(f"bad {label} override {pair!r}: write KEY=VALUE, e.g. {shown[0]}=...")
        if key not in settable:
            valid = ", ".join(n for n in shown if settable[n][0] not in fixed)
            raise ValueError(f"unknown {label} setting {key!r}; valid settings: {valid}")
        name, tp = settable[key]
        if name in fixed:
            raise ValueError(f"{label} setting {key!r} cannot be overridden here: {fixed[name]}")
        if name in values:
            raise ValueError(f"{label} setting {key!r} given twice")
        try:
            values[name] = _convert(text, tp)
        except ValueError:
            raise ValueError(f"bad value {text!r} for {label} setting {key} (type {tp})") from None
    return values

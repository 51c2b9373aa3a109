"""World settings as ``FIELD=VALUE`` text: the one parser behind every command's ``--set``.

A setting names any leaf of ``ShepherdConfig`` as ``ShepherdConfig.replace`` does (``n_sheep``,
``elasticity``, ``contacts``, or ``group_field`` for shared names: ``dog_speed``, ``sheep_e``) or
``preset``; its value is read as TOML reads it (``10``, ``0.5``, ``true``, ``[10, 10]``, ``"gate"``),
and a bare word stays a string, exactly as ``shepherd-phys sweep`` reads its fields. The values'
types and ranges are then checked by the config itself (``shepherd_phys.config.validate``), as for
``gymnasium.make``. Every refusal is a ``ValueError`` naming the field.
"""

from __future__ import annotations

import difflib
import json
import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

from shepherd_phys.config import _FIELD_NAME, _LEAF_OWNER, PRESETS, ShepherdConfig, make_config

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

PRESET = "preset"
"""The one setting that is not a leaf: the preset the world starts from (its obstacles)."""
INT_LIMIT = 2**63 - 1
"""Largest integer a setting may hold: a larger one fits no 64-bit integer (numpy's, pymunk's) and
overflows a float, so no field can take it."""


def parse_value(text: str) -> Any:
    """A value as TOML reads it (``10``, ``0.5``, ``true``, ``"gate"``); bare words stay strings."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def canonical_field(name: str) -> str:
    """The shortest name of the config field ``name`` names (``physics_elasticity`` -> ``elasticity``);
    ``ValueError`` for an unknown or ambiguous name, with the likely one."""
    if name == PRESET:
        return name
    if name in _LEAF_OWNER:
        return _FIELD_NAME[_LEAF_OWNER[name]]
    shared = sorted(k for k, (_, leaf) in _LEAF_OWNER.items() if leaf == name and k != name)
    if shared:
        raise ValueError(f"--set: ambiguous field {name!r}: say {' or '.join(shared)}")
    known = sorted({*_FIELD_NAME.values(), PRESET})
    close = difflib.get_close_matches(name, [*known, *_LEAF_OWNER], n=1)
    hint = f"did you mean {close[0]}?" if close else f"fields: {', '.join(known)} (or GROUP_FIELD: dog_speed, ...)"
    raise ValueError(f"--set: unknown field {name!r}; {hint}")


def check_finite(field: str, text: str, value: Any) -> None:
    """Refuse numbers in ``value`` (``parse_value(text)``) that no field can hold: NaN, infinities
    (``1e400`` reads as one), integers past 64 bits (``ValueError`` naming ``field``)."""
    if isinstance(value, list):
        for item in value:
            check_finite(field, text, item)
    elif isinstance(value, dict):
        for item in value.values():
            check_finite(field, text, item)
    elif isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"--set {field}={_short(text)}: not a finite number")
    elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > INT_LIMIT:
        raise ValueError(f"--set {field}={_short(text)}: integer too large (the limit is 2**63 - 1)")


def _short(text: str, limit: int = 24) -> str:
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def parse_settings(items: Sequence[str]) -> dict[str, Any]:
    """``FIELD=VALUE`` items as ``{field: value}`` under each field's shortest name, in order.

    Refused (``ValueError`` naming the item): no ``=`` or no field, an unknown or ambiguous field,
    the same field twice (under any of its names), a number that is not finite or not 64-bit."""
    settings: dict[str, Any] = {}
    given: dict[str, str] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"--set takes FIELD=VALUE (e.g. elasticity=0.5), got {_short(item)!r}")
        field = canonical_field(name)
        if field in settings:
            raise ValueError(f"--set: {field} given twice ({given[field]}, {_short(item)}); give it once")
        value = parse_value(text)
        check_finite(field, text, value)
        settings[field], given[field] = value, _short(item)
    return settings


def merge_flags(settings: Mapping[str, Any], flags: Mapping[str, tuple[str, Any]]) -> dict[str, Any]:
    """``settings`` plus the fields dedicated flags give (``{"--sheep": ("n_sheep", 20)}``); a flag and a
    ``--set`` of the same field must agree (``ValueError`` naming both otherwise)."""
    merged = dict(settings)
    for flag, (field, value) in flags.items():
        if field in settings and settings[field] != value:
            raise ValueError(f"{flag} {value} contradicts --set {field}={show(settings[field])}; give the field once")
        merged[field] = value
    return merged


def world_config(settings: Mapping[str, Any], base: ShepherdConfig | None = None) -> ShepherdConfig:
    """The world ``settings`` ask for, on top of ``base`` (default: their preset's, else ``open``).

    ``preset`` in ``settings`` swaps ``base``'s obstacles for that preset's and keeps the rest of it.
    The config checks every value (``ValueError``); an error that names none of the given fields is
    prefixed with the settings, so the message always says which input it is about."""
    overrides = dict(settings)
    preset = overrides.pop(PRESET, None)
    try:
        if preset is not None and (not isinstance(preset, str) or preset not in PRESETS):
            raise ValueError(f"unknown preset {preset!r}; choose from {sorted(PRESETS)}")
        if base is None:
            return make_config(preset or "open", **overrides)
        if preset is not None:
            overrides.update(preset=preset, obstacles=PRESETS[preset])
        return base.replace(**overrides)
    except ValueError as exc:
        named = {*settings, *(alias for alias, owner in _LEAF_OWNER.items() if _FIELD_NAME[owner] in settings)}
        if any(re.search(rf"\b{re.escape(name)}\b", str(exc)) for name in named):
            raise
        given = " ".join(f"{k}={show(v)}" for k, v in settings.items())
        raise ValueError(f"--set {given}: {exc}") from exc


def stored_config(data: Mapping[str, Any]) -> ShepherdConfig:
    """A config stored as ``ShepherdConfig.to_dict`` (a checkpoint's world), fields it lacks (it was
    written before they existed) taken from its preset's defaults; ``ValueError`` if it is malformed."""
    if not isinstance(data, Mapping):
        raise ValueError(f"a config must be a dict of groups, got {type(data).__name__}")
    preset = data.get(PRESET, "open")
    if not isinstance(preset, str) or preset not in PRESETS:  # a custom world: its fields as stored
        return ShepherdConfig.from_dict(dict(data))
    merged = make_config(preset).to_dict()
    for group, values in data.items():
        merged[group] = {**merged[group], **values} if isinstance(values, Mapping) and group in merged else values
    return ShepherdConfig.from_dict(merged)


def world_diff(a: ShepherdConfig, b: ShepherdConfig) -> list[tuple[str, Any, Any]]:
    """``(field, value in a, value in b)`` for every field that differs, in ``to_dict`` form; the
    obstacles of two different presets are named by ``preset`` alone."""
    da, db = a.to_dict(), b.to_dict()
    diff = [(PRESET, a.preset, b.preset)] if a.preset != b.preset else []
    presets_only = all(c.task.obstacles == PRESETS.get(c.preset) for c in (a, b))
    for group, fields in da.items():
        if not isinstance(fields, dict):
            continue
        for leaf, value in fields.items():
            if value != db[group][leaf] and not (leaf == "obstacles" and presets_only):
                diff.append((_FIELD_NAME[(group, leaf)], value, db[group][leaf]))
    return diff


def show(value: Any) -> str:
    """A setting's value as it is typed after ``=`` (``true``, ``[10.0, 10.0]``, ``gate``)."""
    return value if isinstance(value, str) else json.dumps(value)

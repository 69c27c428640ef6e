"""Typed settings from a config file's options: a TOML table becomes the dataclass a
backend's setting is typed with.

The embedded backends keep their thresholds in frozen dataclasses (the depth localizer's
:class:`~pipeline.localize.merge_parts.MergeConfig`, the geometric reasoner's
:class:`~pipeline.reasoning.grounding.GroundingConfig`, ...). :func:`settings_from_options`
builds one from plain values, so that ``freegrasp.toml`` can change a single threshold::

    [localizer.merge]          # the depth localizer's part joining
    absorb_prior = 0.02

    [reasoner.grounding]       # the geometric reasoner's grounding
    recognized_full = 0.2

Each key is checked against the dataclass's fields, and each value against the field's
type (finite numbers, booleans, strings, nested tables for nested settings); anything
else is a :class:`~pipeline.backend_errors.BackendError` that names the key and the valid
ones.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

from pipeline.backend_errors import BackendError

T = TypeVar("T")

_PLAIN = {bool: "true or false", int: "a whole number", float: "a number", str: "a string"}
_NOT_SETTINGS = {"name"}  # what records report the backend as: not for a config to change


def settings_from_options(cls: type[T], options: Mapping[str, Any], table: str, owner: str,
                          base: T | None = None) -> T:
    """``base`` (default: ``cls()``) with the fields ``options`` names replaced; a nested
    table sets the fields of a nested dataclass the same way. Errors name the config
    ``table`` ("localizer", nested: "localizer.merge") and the backend, ``owner``."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    current = base if base is not None else cls()
    hints = typing.get_type_hints(cls)
    settable = sorted(f.name for f in dataclasses.fields(cls)
                      if f.init and f.name not in _NOT_SETTINGS and _settable(hints[f.name]))
    changes: dict[str, Any] = {}
    for key, value in options.items():
        if key not in settable:
            raise BackendError(f"[{table}] of {owner}: unknown option {key!r}; valid: "
                               f"{', '.join(settable) or 'none'} (another backend's options "
                               "go with a [backends] line that chooses it)")
        tp = hints[key]
        if dataclasses.is_dataclass(tp):
            if not isinstance(value, Mapping):
                raise BackendError(f"[{table}] of {owner}: {key} must be a table of settings "
                                   f"([{table}.{key}]), not {value!r}")
            changes[key] = settings_from_options(tp, value, f"{table}.{key}", owner,
                                                 getattr(current, key))
        elif tp is float and isinstance(value, int | float) and not isinstance(value, bool):
            if not math.isfinite(value):
                raise BackendError(f"[{table}] of {owner}: {key} = {value}: give a finite "
                                   "number")
            changes[key] = float(value)
        elif isinstance(value, tp) and (tp is bool or not isinstance(value, bool)):
            changes[key] = value
        else:
            raise BackendError(f"[{table}] of {owner}: {key} must be {_PLAIN[tp]}, not "
                               f"{value!r}")
    return dataclasses.replace(current, **changes)  # type: ignore[type-var]


def _settable(tp: Any) -> bool:
    """A plain value or nested settings (not a model object, a tuple, ...)."""
    return tp in _PLAIN or (isinstance(tp, type) and dataclasses.is_dataclass(tp))

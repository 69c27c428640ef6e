"""One TOML file that selects the backends and their settings (``--config FILE`` of
``console``, ``run`` and ``eval``; flags given on the command line override it).

Example (``freegrasp.toml``)::

    [backends]                 # a backend name per stage; stages left out keep the default
    localizer = "molmo-api"
    reasoner = "openai"

    [localizer]                # keyword options of the chosen localizer
    base_url = "http://gpu-host:8000/v1"
    model = "allenai/Molmo-7B-D-0924"

    [reasoner]
    model = "gpt-4o"
    occlusion_hint = true      # the key: $OPENAI_API_KEY, or api_key_env / api_key here

Names are checked against :data:`pipeline.backends.REGISTRY` when the file is read;
options are checked by the backend when it is built (an unknown one lists the valid ones).
An ``api_key`` may be given here (better: the environment variable ``api_key_env`` names);
it is never printed or written into a record (:func:`public_options`).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

from pipeline.backends import REGISTRY, BackendChoice, BackendError

STAGES = tuple(f.name for f in fields(BackendChoice) if f.name != "options")
SECRET_OPTIONS = ("api_key",)


def load_backend_config(path: Path | str) -> BackendChoice:
    """The :class:`BackendChoice` a TOML file describes (see the module doc)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise BackendError(f"{path}: no such config file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise BackendError(f"{path}: cannot read the config file ({err})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise BackendError(f"{path}: not valid TOML: {err}") from None
    return choice_from_mapping(data, str(path))


def choice_from_mapping(data: Mapping[str, Any], where: str = "config") -> BackendChoice:
    """The :class:`BackendChoice` of a parsed config (``where`` names it in errors)."""
    unknown = sorted(set(data) - {"backends", *STAGES})
    if unknown:
        raise BackendError(f"{where}: unknown section(s) {', '.join(unknown)}; valid: "
                           f"backends, {', '.join(STAGES)}")
    names = data.get("backends", {})
    if not isinstance(names, Mapping):
        raise BackendError(f"{where}: [backends] must be a table of stage = \"name\"")
    bad = sorted(set(names) - set(STAGES))
    if bad:
        raise BackendError(f"{where}: [backends] has unknown stage(s) {', '.join(bad)}; "
                           f"valid: {', '.join(STAGES)}")
    chosen: dict[str, str] = {}
    for stage, name in names.items():
        if not isinstance(name, str) or name not in REGISTRY[stage]:
            raise BackendError(f"{where}: [backends] {stage} = {name!r} is not a {stage}; "
                               f"valid: {', '.join(REGISTRY[stage])}")
        chosen[stage] = name
    options: dict[str, dict[str, Any]] = {}
    for stage in STAGES:
        table = data.get(stage)
        if table is None:
            continue
        if not isinstance(table, Mapping):
            raise BackendError(f"{where}: [{stage}] must be a table of options")
        _finite(table, stage, where)
        options[stage] = dict(table)
    return BackendChoice(**chosen, options=options)


def _finite(table: Mapping[str, Any], name: str, where: str) -> None:
    """Refuse ``nan`` and ``inf`` (TOML allows both) anywhere in a stage's table: no
    threshold, weight or temperature means anything at either."""
    for key, value in table.items():
        if isinstance(value, Mapping):
            _finite(value, f"{name}.{key}", where)
        elif isinstance(value, list):
            _finite(dict(enumerate(value)), f"{name}.{key}", where)
        elif isinstance(value, float) and not math.isfinite(value):
            raise BackendError(f"{where}: [{name}] {key} = {value}: give a finite number")


def check_choice(choice: BackendChoice, where: str | None = None) -> BackendChoice:
    """``choice`` once every stage's options are known to its chosen backend: each stage
    given options is built with them (building loads no model), so an option the backend
    does not take, or a value of the wrong type, is a :class:`BackendError` (naming the
    config file ``where``) before anything runs. ``doctor`` and every command that takes
    ``--config`` check the same way."""
    for stage in STAGES:
        if choice.options.get(stage):
            try:
                choice.make(stage)
            except BackendError as err:
                if where is None:
                    raise
                raise BackendError(f"{where}: {err}") from None
    return choice


def with_flags(choice: BackendChoice, **names: str | None) -> BackendChoice:
    """``choice`` with the stages whose flag was given (not None) set to that backend; a
    stage switched to another backend than the config's loses the config's options for it
    (they were meant for the other one)."""
    given = {s: n for s, n in names.items() if n is not None}
    options = {s: o for s, o in choice.options.items()
               if s not in given or given[s] == getattr(choice, s)}
    return replace(choice, **given, options=options)


def public_options(choice: BackendChoice) -> dict[str, Any]:
    """What a record may say about ``choice``: the names and the options, without secrets."""
    return {**{s: getattr(choice, s) for s in STAGES},
            "options": {s: {k: v for k, v in o.items() if k not in SECRET_OPTIONS}
                        for s, o in choice.options.items()}}

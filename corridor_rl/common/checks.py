"""One way to reject a bad setting: name the key, the value and what is allowed, in one line.

`require` is for range checks in the configs' `__post_init__`; `config_error_from` turns Hydra's
and OmegaConf's multi-line composition errors (unknown key, wrong type, missing preset, bad
override syntax) into the same kind of one-line `ConfigError`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

OVERRIDE_GRAMMAR = "https://hydra.cc/docs/advanced/override_grammar/basic/"
TYPE_NAMES = {
    "float": "a number",
    "int": "an integer",
    "bool": "true or false",
    "str": "a string",
    "list": "a list",
}


class ConfigError(ValueError):
    """A setting that cannot be used. The message is one line, fit to show a user as is.

    `key=None` leaves the whole message to `allowed` (for errors that name no single key)."""

    def __init__(self, key: str | None, value, allowed: str):
        self.key, self.value, self.allowed = key, value, allowed
        super().__init__(allowed if key is None else f"{key}={value!r}: {allowed}")

    def __reduce__(self):  # picklable, so errors cross process boundaries (joblib, submitit)
        # with their attributes (the failed job JobReport names on it travels along)
        return (type(self), (self.key, self.value, self.allowed), self.__dict__)


def require(ok: bool, key: str, value, allowed: str) -> None:
    if not ok:
        raise ConfigError(key, value, allowed)


def is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def field_names(schema) -> list[str]:
    return [f.name for f in dataclasses.fields(schema)] if dataclasses.is_dataclass(schema) else []


def unknown_key(full_key: str, value, schema) -> ConfigError:
    """The error for a key that the dataclass `schema` (at the key's parent) does not have."""
    parent = full_key.rpartition(".")[0]
    where = f" in {parent}" if parent else ""
    allowed = f"; allowed keys{where}: {', '.join(field_names(schema))}" if schema else ""
    return ConfigError(full_key, value, f"unknown key{allowed}")


def override_values(overrides: Sequence[str]) -> dict[str, object]:
    """key -> value as typed on the command line (`+`, `++` and `~` stripped), the last one
    winning, as in Hydra. Values are parsed as Hydra parses them; sweeps stay text."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser = OverridesParser.create()
    values: dict[str, object] = {}
    for text in overrides:
        key, _, raw = text.lstrip("~+").partition("=")
        key = key.partition("@")[0]
        try:
            parsed = parser.parse_override(text)
            values[key] = raw if parsed.is_sweep_override() else parsed.value()
        except Exception:  # unparsable: show it as typed
            values[key] = raw
    return values


def config_error_from(ex: BaseException, overrides: Sequence[str] = (), config=None) -> ConfigError:
    """One line from Hydra's or OmegaConf's error, naming the key, the value and what is
    allowed; `overrides` (the command line's, or one sweep job's) or the composed `config`
    supply the value when the error omits it."""
    from hydra.errors import MissingConfigException, OverrideParseException
    from omegaconf.errors import (
        ConfigAttributeError,
        ConfigKeyError,
        OmegaConfBaseException,
        ValidationError,
    )

    if isinstance(ex, MissingConfigException) and ex.missing_cfg_file and ex.options is not None:
        group, _, name = ex.missing_cfg_file.rpartition("/")
        # not the base_* schemas (run/config.py's ConfigStore entries): nobody picks those
        available = ", ".join(o for o in ex.options if not o.startswith("base_")) or "none"
        hint = ""
        if group == "hydra/launcher":
            hint = f"; launchers come from plugins, e.g. pip install hydra-{name}-launcher"
        return ConfigError(group, name, f"no such config in {group}/; available: {available}{hint}")
    if isinstance(ex, OverrideParseException):
        reason = [s.strip() for s in ex.message.splitlines() if s.strip()]
        reason = [s for s in reason if not s.startswith(("Error parsing override", "See "))]
        why = f" ({reason[0]})" if reason else ""
        return ConfigError(
            "override",
            ex.override,
            f"not valid override syntax{why}; write key=value, see {OVERRIDE_GRAMMAR}",
        )
    cause = ex if isinstance(ex, OmegaConfBaseException) else ex.__cause__
    if isinstance(cause, OmegaConfBaseException) and getattr(cause, "full_key", None):
        key = cause.full_key
        value = cause.value
        if value is None:
            value = override_values(overrides).get(key, raw_value(config, key))
        schema = getattr(cause, "object_type", None)
        if isinstance(cause, ConfigAttributeError | ConfigKeyError) and "not in" in str(cause):
            return unknown_key(key, value, schema)
        msg = first_line(getattr(cause, "msg", None) or str(cause))
        if isinstance(cause, ValidationError):
            wanted = field_type(schema, getattr(cause, "key", None))
            if "is not Optional" in msg:
                return ConfigError(key, value, f"must not be null; must be {wanted or 'set'}")
            if wanted:
                return ConfigError(key, value, f"wrong type: must be {wanted}")
        return ConfigError(key, value, msg)
    lines = [s.strip() for s in str(ex).strip().splitlines() if s.strip()]
    return ConfigError(None, None, " ".join(lines) if lines else type(ex).__name__)


def raw_value(config, full_key: str):
    """The value at `full_key` of an OmegaConf config as written (interpolations unresolved)."""
    if config is None:
        return None
    from omegaconf import OmegaConf

    node = OmegaConf.to_container(config, resolve=False)
    for part in full_key.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def field_type(schema, key) -> str | None:
    """'a number', 'an integer', ... for the field `key` of the dataclass `schema`."""
    for f in dataclasses.fields(schema) if dataclasses.is_dataclass(schema) else ():
        if f.name == key:
            name = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "")
            return TYPE_NAMES.get(name, name or None)
    return None


def first_line(text: str) -> str:
    lines = [s.strip() for s in str(text).strip().splitlines() if s.strip()]
    return lines[0] if lines else ""


def one_line(ex: BaseException) -> str:
    """An exception as one line for a message: its first line, or its type's name."""
    return first_line(str(ex)) or type(ex).__name__

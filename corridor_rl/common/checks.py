"""One way to reject a bad setting: name the key, the value and what is allowed, in one line.

Each config dataclass declares its keys' constraints as data, a table of `Rule`s (type, range or
choices, and the reason the refusal gives), which `check` applies in its `__post_init__`, as
scikit-learn checks its `_parameter_constraints`. `require` is left for the checks that tie
several keys together; `config_error_from` turns Hydra's and OmegaConf's multi-line composition
errors (unknown key, wrong type, missing preset, bad override syntax) into the same kind of
one-line `ConfigError`.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable, Mapping, Sequence
from types import SimpleNamespace
from typing import Any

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


@dataclasses.dataclass(frozen=True)
class Rule:
    """One key's constraint. `low`/`high` are numbers or functions of the whole config (for a
    bound set by another key, checked earlier in the table); `closed` says which ends belong to
    the interval; `form` "list" takes a non-empty list of such values and "one_or_list" either
    one value or such a list. The refusal's reason is `reason` (text, or a function of the
    config), else said from the rule, with `note` after it in brackets."""

    kind: str = "number"  # number (finite), int, str, bool, any
    low: float | Callable[[Any], float] | None = None
    high: float | Callable[[Any], float] | None = None
    closed: str = "both"  # both, left, right, neither
    choices: tuple = ()
    null: bool = False  # None is allowed too
    form: str = "one"  # one, list, one_or_list
    test: Callable[[Any], bool] | None = None  # a further test of the value as given
    reason: str | Callable[[Any], str] | None = None
    note: str = ""

    def allows(self, value, config) -> bool:
        if self.null and value is None:
            return True
        if self.form != "one" and is_list(value):
            ok = len(value) > 0 and all(self.allows_one(v, config) for v in value)
        else:
            ok = self.form != "list" and self.allows_one(value, config)
        return ok and (self.test is None or self.test(value))

    def allows_one(self, value, config) -> bool:
        if not KINDS[self.kind](value):
            return False
        if self.choices and value not in self.choices:
            return False
        low, high = bound(self.low, config), bound(self.high, config)
        if low is not None and not (value >= low if self.low_closed else value > low):
            return False
        return high is None or (value <= high if self.high_closed else value < high)

    @property
    def low_closed(self) -> bool:
        return self.closed in ("both", "left")

    @property
    def high_closed(self) -> bool:
        return self.closed in ("both", "right")

    def says(self, config, value=None) -> str:
        """The reason for refusing `value`: a number that is not finite is told so first."""
        infinite = self.kind == "number" and not is_number(value) and not is_list(value)
        if self.reason is not None and not infinite:
            return self.reason(config) if callable(self.reason) else self.reason
        low, high = bound(self.low, config), bound(self.high, config)
        if self.reason is not None:
            low = high = None
        kinds = {"int": "an integer", "str": "a string", "bool": "true or false"}
        what = "a finite number" if infinite else kinds.get(self.kind, "")
        if self.choices:
            what = f"one of {', '.join(str(c) for c in self.choices)}"
        elif low is not None and high is not None:
            left, right = "[("[not self.low_closed], "])"[not self.high_closed]
            what = f"{what} in {left}{low}, {high}{right}".strip()
        elif low is not None:
            what = f"{what} {'>=' if self.low_closed else '>'} {low}".strip()
        elif high is not None:
            what = f"{what} {'<=' if self.high_closed else '<'} {high}".strip()
        what = what or "a finite number"
        if self.form == "list":
            what = f"a non-empty list, each {what}"
        elif self.form == "one_or_list":
            what = f"{what}, or a non-empty list of such values"
        text = f"must be {'null or ' if self.null else ''}{what}"
        return f"{text} ({self.note})" if self.note else text


def check(config, rules: Mapping[str, Rule], prefix: str = "") -> None:
    """Every key of `config` (a dataclass or a mapping) against its rule, in the table's order;
    the first that fails raises its one-line ConfigError, `prefix` before the key."""
    config = SimpleNamespace(**config) if isinstance(config, Mapping) else config
    for key, rule in rules.items():
        value = getattr(config, key)
        if not rule.allows(value, config):
            shown = list(value) if is_list(value) else value
            raise ConfigError(prefix + key, shown, rule.says(config, value))


def bound(value, config):
    return value(config) if callable(value) else value


def is_list(value) -> bool:
    return isinstance(value, Sequence) and not isinstance(value, str)


def is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


KINDS = {
    "number": is_number,
    "int": is_int,
    "str": lambda v: isinstance(v, str),
    "bool": lambda v: isinstance(v, bool),
    "any": lambda v: True,
}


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
        key, _, value = (ex.override or "").partition("=")
        if value.startswith("~"):  # no shell expands it after `key=`
            why = f"the shell does not expand ~ after {key}=; write the whole path, {key}=$HOME/..."
            return ConfigError(None, None, f"{ex.override}: {why}")
        reason = [s.strip() for s in ex.message.splitlines() if s.strip()]
        reason = [s for s in reason if not s.startswith(("Error parsing override", "See "))]
        why = f" ({reason[0]})" if reason else ""
        return ConfigError(
            "override",
            ex.override,
            f"not valid override syntax{why}; write key=value, see {OVERRIDE_GRAMMAR}",
        )
    twice = re.match(r"Multiple values for (\S+)\. To override a value use 'override", str(ex))
    if twice:  # Hydra's hint is for a defaults list, not a command line
        group = twice[1]
        given = [t.partition("=")[2] for t in overrides if t.lstrip("+").startswith(f"{group}=")]
        if len(given) > 1:
            why = f"given {len(given)} times ({', '.join(given)}); a group takes one, choose one"
            return ConfigError(None, None, f"+{group}: {why}")
    ambiguous = re.match(r"Ambiguous value for argument '([^=']+)=(.*)'", str(ex))
    if ambiguous:  # Hydra's three numbered lines, as one
        key, value = ambiguous.groups()
        why = f"a comma list: add -m (--multirun) to sweep over it; a list is {key}=[{value}]"
        return ConfigError(None, None, f"{key}={value}: {why}, a text {key}='{value}'")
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

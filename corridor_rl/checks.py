"""One way to reject a bad setting: name the key, the value and what is allowed, in one line."""

from __future__ import annotations

import math


class ConfigError(ValueError):
    """A setting out of its allowed range. The message is one line, fit to show a user as is."""

    def __init__(self, key: str, value, allowed: str):
        self.key, self.value, self.allowed = key, value, allowed
        super().__init__(f"{key}={value!r}: {allowed}")

    def __reduce__(self):  # picklable, so errors cross process boundaries (joblib, submitit)
        return (type(self), (self.key, self.value, self.allowed))


def require(ok: bool, key: str, value, allowed: str) -> None:
    if not ok:
        raise ConfigError(key, value, allowed)


def is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)

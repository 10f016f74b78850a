"""The exception types raised at jaxarm's boundaries, one per kind of mistaken input.

Every type is a ``ValueError`` (through ``JaxarmError``), so code that catches ``ValueError``
keeps working. A message names the argument, field or file, shows the offending value
truncated with ``short_repr`` (a hostile file cannot make an error line hundreds of MB long),
and says what was expected. ``docs/errors.md`` lists where each is raised, with example messages.
"""

from __future__ import annotations

import reprlib
from typing import Any

__all__ = [
    "JaxarmError",
    "RobotSpecError",
    "ConfigError",
    "ArgumentError",
    "CheckpointError",
    "LogFormatError",
    "UntrustedCacheError",
    "short_repr",
]


class JaxarmError(ValueError):
    """Base of jaxarm's input errors: a value given to jaxarm is wrong, and the message says how."""


class RobotSpecError(JaxarmError):
    """A robot model (YAML file, dict, URDF, bundled name or ``Robot.replace`` arrays) is invalid."""


class ConfigError(JaxarmError):
    """A config file or its ``key=value`` overrides are invalid (the message names the key)."""


class ArgumentError(JaxarmError):
    """A function or method was called with an invalid argument, or at the wrong time (e.g. an
    env stepped after its episode ended without a reset)."""


class CheckpointError(JaxarmError):
    """A run folder's saved state (checkpoint, progress file, parameter archive) is unreadable or
    does not match the run being resumed. The run folder is left as it was."""


class LogFormatError(JaxarmError):
    """A joint log (CSV, NPZ, text, ROS 2 bag) is missing data, holds invalid values, or cannot be read
    as its format (raised by ``jaxarm.sysid.readers.read_log`` and the sysid functions)."""


class UntrustedCacheError(JaxarmError):
    """A cached build artefact (the C backend's shared library) failed its ownership, permission
    or hash check, so it is not loaded."""


_REPR = reprlib.Repr()
_REPR.maxlevel = 3
_REPR.maxdict = 8
_REPR.maxlist = _REPR.maxtuple = _REPR.maxset = _REPR.maxfrozenset = _REPR.maxdeque = 12
_REPR.maxarray = 12
_REPR.maxstring = 160
_REPR.maxlong = 60
_REPR.maxother = 160


def short_repr(value: Any, limit: int = 200) -> str:
    """``repr(value)`` cut to at most ``limit`` characters (``reprlib`` elides deep or long parts).

    Error messages echo what the user gave; this keeps that echo bounded whatever the value
    (a nested YAML alias expansion, a whole file's text, a large array), and never calls a
    ``repr`` that walks the whole value first.
    """
    text = _REPR.repr(value)
    if len(text) > limit:
        text = text[: max(limit - 4, 0)] + " ..." if limit >= 8 else text[:limit]
    return text

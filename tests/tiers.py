"""Which tier a parametrised case runs in: the default suite, ``-m extended`` (CI runs it after the
default suite: ``make test-extended``) or ``-m slow`` (opt-in)."""

from __future__ import annotations

import pytest


def tiered(names, default, rest=pytest.mark.extended, marks=None):
    """``pytest.param`` per name: unmarked if in ``default``, else ``marks[name]`` if given, else ``rest``."""
    marks = marks or {}
    return [pytest.param(n, marks=() if n in default else marks.get(n, rest)) for n in names]

"""The C backend's boundary: the JAX versions it supports, declared once, and a clear refusal of a
primitive its translator does not know.

Independent truth: pyproject.toml (the declaration), the installed JAX's own version, and a primitive
made here that no translator can know.
"""

import re
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxarm import _jaxpr_c

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


def _declared_range() -> str:
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover - the 3.10 fallback
        tomllib = pytest.importorskip("tomli")
    return tomllib.loads(PYPROJECT.read_text())["tool"]["jaxarm"]["c-backend-jax"]


def _unknown_primitive():
    """A primitive JAX traces but the translator cannot know (it is created here)."""
    try:
        from jax.extend.core import Primitive
    except ImportError:  # pragma: no cover - older JAX
        from jax.core import Primitive
    primitive = Primitive("jaxarm_boundary_probe")
    primitive.def_abstract_eval(lambda x: x)
    primitive.def_impl(lambda x: x)
    return primitive


def test_pyproject_declares_the_translators_jax_range_and_the_installed_jax_is_inside():
    assert _declared_range() == ",".join(_jaxpr_c.SUPPORTED_JAX), (
        "pyproject.toml [tool.jaxarm] c-backend-jax and jaxarm._jaxpr_c.SUPPORTED_JAX disagree")
    assert _jaxpr_c.jax_in_supported_range(jax.__version__), (
        f"JAX {jax.__version__} is outside the C backend's declared range {_declared_range()}: run "
        "tests/test_c_backend.py on it, extend the translator for any new primitive, then move the bound")
    low, high = (bound.lstrip("<>=") for bound in _jaxpr_c.SUPPORTED_JAX)
    assert _jaxpr_c.jax_in_supported_range(low) and not _jaxpr_c.jax_in_supported_range(high)
    assert not _jaxpr_c.jax_in_supported_range("0.4.29") and _jaxpr_c.jax_in_supported_range("0.5.0.dev20250101")


def test_a_traced_step_with_an_unknown_primitive_is_refused_by_name_with_the_supported_range():
    probe = _unknown_primitive()

    def step(q, qd):  # a step whose middle uses the unknown primitive, inside a jit as the simulator's is
        return jax.jit(lambda a: probe.bind(jnp.sin(a)) * 2.0)(q) + qd

    closed = jax.make_jaxpr(step)(jnp.zeros(3), jnp.ones(3))
    with pytest.raises(NotImplementedError) as caught:
        _jaxpr_c.translate(closed)
    message = str(caught.value)
    assert "'jaxarm_boundary_probe'" in message
    assert ">=0.4.30,<0.11" in message and jax.__version__ in message
    assert "inside that range" in message and "backend='xla'" in message


def test_the_refusal_says_when_the_running_jax_is_outside_the_range(monkeypatch):
    monkeypatch.setattr(jax, "__version__", "9.0.0")
    closed = jax.make_jaxpr(lambda x: _unknown_primitive().bind(x))(np.zeros(2))
    with pytest.raises(NotImplementedError, match=re.escape("this is JAX 9.0.0, OUTSIDE that range")):
        _jaxpr_c.translate(closed)

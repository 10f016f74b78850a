"""Mistaken and hostile inputs at jaxarm's boundaries (issue 31): each gets one clear error.

Each test builds the input a careless or hostile user would give and checks the error type
(``jaxarm.errors``), that the message names what is wrong, and where the issue asked for it,
the time and memory the refusal costs. Every test here failed on the code before the fix
(the reason is in its docstring).
"""

from __future__ import annotations

import time
import tracemalloc
from pathlib import Path

import pytest

import jaxarm
from jaxarm.errors import ArgumentError, CheckpointError, ConfigError, JaxarmError, RobotSpecError, short_repr


def _alias_bomb(levels: int, at: str | None) -> str:
    """A "billion laughs" YAML: anchor k lists anchor k-1 nine times (9**(levels+1) scalars)."""
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, levels + 1)]
    use = f"{at}: *a{levels}\n" if at else ""
    return "notes:\n" + "\n".join("  " + line for line in lines) + "\n" + use


def _refusal_cost(fn):
    """(error, seconds, peak traced MB) of a call that must raise a JaxarmError."""
    tracemalloc.start()
    start = time.perf_counter()
    try:
        with pytest.raises(JaxarmError) as info:
            fn()
        return info.value, time.perf_counter() - start, tracemalloc.get_traced_memory()[1] / 1e6
    finally:
        tracemalloc.stop()


# --- jaxarm.errors ---

def test_error_types_are_value_errors_and_short_repr_is_bounded():
    for kind in (RobotSpecError, ConfigError, ArgumentError, CheckpointError):
        assert issubclass(kind, JaxarmError) and issubclass(kind, ValueError)
    assert jaxarm.RobotSpecError is RobotSpecError  # the one type, wherever it is imported from
    deep = [1] * 9
    for _ in range(7):
        deep = [deep] * 9  # 43 M elements if expanded
    start = time.perf_counter()
    text = short_repr(deep)
    assert len(text) <= 200 and time.perf_counter() - start < 0.5
    assert short_repr("x" * 10_000, limit=50).endswith(" ...") and len(short_repr("x" * 10_000, limit=50)) == 50
    assert short_repr([1, 2]) == "[1, 2]"


# --- 1. YAML alias bombs ---

def test_robot_yaml_alias_bomb_is_refused_fast_and_small(tmp_path):
    """Before: the bad ``links`` value was echoed whole (7 levels: a ~130 MB repr, seconds)."""
    path = tmp_path / "bomb.yaml"
    path.write_text("name: bomb\n" + _alias_bomb(6, "links"))
    assert len(path.read_bytes()) < 500
    err, seconds, peak_mb = _refusal_cost(lambda: jaxarm.load_robot(path))
    assert isinstance(err, RobotSpecError)
    assert "aliases" in str(err) and str(path) in str(err) and len(str(err)) < 600
    assert seconds < 1.0 and peak_mb < 50, (seconds, peak_mb)


def test_robot_yaml_with_a_few_aliases_still_loads(tmp_path):
    """Aliases are allowed within the budget: a link reused by anchor loads as written twice."""
    link = "{joint: R, dh: {a: 0.3}, mass: 1.0, com: [-0.15, 0, 0], inertia: [0.001, 0.01, 0.01, 0, 0, 0]}"
    path = tmp_path / "two.yaml"
    path.write_text(f"name: two\nlinks:\n  - &l {link}\n  - *l\n")
    robot = jaxarm.load_robot(path, check_mass_matrix=False)
    assert robot.dof == 2 and float(robot.dh_a[1]) == 0.3


def test_training_config_alias_bomb_is_refused_fast(tmp_path):
    """Before: ``env_kwargs.horizon`` echoed the whole expanded value (a 312 MB line at 8 levels)."""
    from jaxarm.train.config import load_config

    path = tmp_path / "bomb.yaml"
    anchors = _alias_bomb(6, None).replace("notes:", "name:")  # name: the anchors, a valid key
    path.write_text(anchors + "env_id: jaxarm/Reach-v0\nenv_kwargs:\n  robot: rrpr\n  horizon: *a6\n")
    err, seconds, peak_mb = _refusal_cost(lambda: load_config(path))
    assert isinstance(err, ConfigError) and "aliases" in str(err) and len(str(err)) < 600
    assert seconds < 1.0 and peak_mb < 50, (seconds, peak_mb)


def test_yaml_syntax_error_message_is_cut(tmp_path):
    path = tmp_path / "long.yaml"
    path.write_text("links: [" + "x, " * 200_000 + "\n")
    with pytest.raises(RobotSpecError, match="not valid YAML") as info:
        jaxarm.load_robot(path)
    assert len(str(info.value)) < 1000


# --- 2. model names never walk the filesystem ---

def test_load_robot_names_are_bundled_names_only(tmp_path, monkeypatch):
    """Before: ``load_robot("../../x")`` read ``jaxarm/models/../../x.yaml``."""
    models = Path(jaxarm.__file__).parent / "models"
    outside = models.parent.parent / "x_issue31.yaml"  # what "../../x_issue31" named from models/
    monkeypatch.chdir(tmp_path)
    try:
        outside.write_text((models / "planar2.yaml").read_text())
    except OSError:
        pytest.skip("the package folder is read-only")
    try:
        with pytest.raises(RobotSpecError, match="does not exist") as info:
            jaxarm.load_robot("../../x_issue31")
        assert "planar2" in str(info.value)  # the valid names are listed
        with pytest.raises(RobotSpecError, match="not a bundled model") as info:
            jaxarm.load_robot("x_issue31")
        assert "rrpr" in str(info.value)
    finally:
        outside.unlink()
    assert jaxarm.load_robot("planar2").dof == 2
    (tmp_path / "mine").write_text((models / "planar2.yaml").read_text())
    assert jaxarm.load_robot("./mine").dof == 2  # a file without a suffix: an explicit path
    with pytest.raises(RobotSpecError, match="not a bundled model"):
        jaxarm.load_robot("mine")
    with pytest.raises(RobotSpecError, match=r"\(int\)"):
        jaxarm.load_robot(3)


def test_a_file_read_by_mistake_is_not_echoed(tmp_path):
    """Before: any readable file's whole text was echoed as the value of ``robot``."""
    path = tmp_path / "secret.yaml"
    path.write_text("the secret text " * 1000)
    with pytest.raises(RobotSpecError, match="the model is a str; expected a mapping") as info:
        jaxarm.load_robot(path)
    assert "secret text" not in str(info.value)
    path.write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(RobotSpecError, match="cannot be read as text"):
        jaxarm.load_robot(path)


def test_training_config_robot_name_is_not_a_path(tmp_path):
    from jaxarm.train.config import load_config

    path = tmp_path / "c.yaml"
    path.write_text("env_id: jaxarm/Reach-v0\nenv_kwargs: {robot: ../../models/rrpr}\n")
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(path)
    path.write_text("env_id: jaxarm/Reach-v0\nenv_kwargs: {robot: rrpr_nope}\n")
    with pytest.raises(ConfigError, match="not a bundled model"):
        load_config(path)

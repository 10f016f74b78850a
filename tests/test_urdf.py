"""URDF import (``jaxarm.urdf``): the dict it builds, its errors, and the robots against Pinocchio.

References, none of them jaxarm code:

* closed forms for the mapping (composed placements, parallel-axis merges, unit conversions)
  on small URDFs written here;
* trimesh's ``euler_matrix`` (what yourdfpy uses for ``rpy``) for the roll-pitch-yaw round trip;
* Pinocchio's own URDF parser (urdfdom) and algorithms on the same files:
  ``buildModelFromUrdf`` (fixed joints merged into the parent body), ``buildReducedModel`` where
  jaxarm locks joints, then ``oMi`` / ``oMf`` (FK), ``crba`` (D), ``computeCoriolisMatrix`` (C),
  ``nonLinearEffects`` (C qd + g), ``computeGeneralizedGravity`` (g), ``rnea`` and ``aba``, at 20
  random states inside Pinocchio's limits, in float64, to 1e-9 relative to each quantity's scale.
  Pinocchio's ``rnea``/``aba`` ignore ``model.damping`` / ``model.friction`` (checked below), so
  those comparisons use jaxarm's robot with its URDF friction zeroed; a separate test ties the
  friction to Pinocchio's parse of ``<dynamics>``. URDF has no armature.

The published URDFs come from example-robot-data (dev extra, ~400 MB installed); without it those
tests skip.
"""

from __future__ import annotations

import functools
import math
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxarm
from jaxarm import _fast
from jaxarm.robot import RobotSpecError
from jaxarm.structure import RobotStructure

pytest.importorskip("yourdfpy", reason="URDF import needs yourdfpy (pip install 'jaxarm[urdf]')")
from jaxarm import robot_data, urdf_cli  # noqa: E402
from jaxarm import urdf as jurdf  # noqa: E402
from jaxarm.urdf import LockedJointWarning, load_urdf, urdf_to_dict  # noqa: E402
from tiers import tiered  # noqa: E402

_RTOL = 1e-9
_SAMPLES = 20


# ---------------------------------------------------------------------------------------------
# Small URDFs written in the tests


def _inertial(mass, com=(0, 0, 0), rpy=(0, 0, 0), inertia=(1e-3, 1e-3, 1e-3, 0, 0, 0)):
    ixx, iyy, izz, ixy, ixz, iyz = inertia
    return (f'<inertial><origin xyz="{" ".join(map(repr, map(float, com)))}" '
            f'rpy="{" ".join(map(repr, map(float, rpy)))}"/><mass value="{float(mass)!r}"/>'
            f'<inertia ixx="{ixx!r}" iyy="{iyy!r}" izz="{izz!r}" ixy="{ixy!r}" ixz="{ixz!r}" '
            f'iyz="{iyz!r}"/></inertial>')


def _link(name, inertial=""):
    return f'<link name="{name}">{inertial}</link>'


def _joint(name, kind, parent, child, xyz=(0, 0, 0), rpy=(0, 0, 0), axis=(0, 0, 1), limit=None,
           dynamics=None, mimic=None):
    text = (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{" ".join(map(repr, map(float, xyz)))}" '
            f'rpy="{" ".join(map(repr, map(float, rpy)))}"/>')
    if axis is not None:
        text += f'<axis xyz="{" ".join(map(repr, map(float, axis)))}"/>'
    if limit is not None:
        text += "<limit " + " ".join(f'{k}="{v!r}"' for k, v in limit.items()) + "/>"
    if dynamics is not None:
        text += "<dynamics " + " ".join(f'{k}="{v!r}"' for k, v in dynamics.items()) + "/>"
    if mimic is not None:
        text += f'<mimic joint="{mimic}" multiplier="1.0" offset="0.0"/>'
    return text + "</joint>"


def _write(tmp_path, parts, name="test_arm"):
    path = Path(tmp_path) / f"{name}.urdf"
    path.write_text(f'<?xml version="1.0"?>\n<robot name="{name}">\n' + "\n".join(parts) + "\n</robot>\n")
    return path


_LIMIT = {"lower": -2.5, "upper": 2.5, "effort": 30.0, "velocity": 2.0}


def _two_link(**overrides):
    """A valid RR arm: base -> j1 -> l1 -> j2 -> l2; overrides replace parts by key."""
    parts = {
        "base": _link("base", _inertial(2.0)),
        "l1": _link("l1", _inertial(1.0, com=(0, 0, 0.1))),
        "l2": _link("l2", _inertial(0.5, com=(0.1, 0, 0))),
        "j1": _joint("j1", "revolute", "base", "l1", xyz=(0, 0, 0.2), limit=_LIMIT),
        "j2": _joint("j2", "revolute", "l1", "l2", xyz=(0, 0, 0.3), axis=(0, 1, 0), limit=_LIMIT),
    }
    parts.update(overrides)
    return [p for p in parts.values() if p]


def _rejects(path, *fragments, **kwargs):
    with pytest.raises(RobotSpecError) as info:
        urdf_to_dict(path, **kwargs)
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, f"{fragment!r} not in: {message}"
    return message


# ---------------------------------------------------------------------------------------------
# The dict: closed forms


def _rot_z(deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def test_fixed_joints_compose_into_placements_and_tool(tmp_path):
    """world -(fixed: +x 1, yaw 90)-> base -(revolute: +z 0.5)-> l1 -(fixed: +x 0.2)-> l1b
    -(prismatic: +y 0.1, yaw 90)-> l2 -(fixed: +z 0.3)-> tip: placements and tool by hand."""
    path = _write(tmp_path, [
        _link("world"), _link("base", _inertial(1.0)), _link("l1", _inertial(1.0)),
        _link("l1b"), _link("l2", _inertial(1.0)), _link("tip"),
        _joint("mount", "fixed", "world", "base", xyz=(1, 0, 0), rpy=(0, 0, math.pi / 2)),
        _joint("j1", "revolute", "base", "l1", xyz=(0, 0, 0.5), limit=_LIMIT),
        _joint("offset", "fixed", "l1", "l1b", xyz=(0.2, 0, 0)),
        _joint("j2", "prismatic", "l1b", "l2", xyz=(0, 0.1, 0), rpy=(0, 0, math.pi / 2), axis=(1, 0, 0),
               limit={"lower": 0.0, "upper": 0.4, "effort": 100.0, "velocity": 0.5}),
        _joint("flange", "fixed", "l2", "tip", xyz=(0, 0, 0.3)),
    ])
    spec = urdf_to_dict(path)
    first, second = spec["links"][0]["placement"], spec["links"][1]["placement"]
    # mount then j1: T(1,0,0) Rz(90) T(0,0,0.5) = translation (1, 0, 0.5), yaw 90
    np.testing.assert_allclose(first["xyz"], [1.0, 0.0, 0.5], atol=1e-15)
    np.testing.assert_allclose(first["rpy"], [0.0, 0.0, 90.0], atol=1e-12)
    # offset then j2: T(0.2,0,0) T(0,0.1,0) Rz(90)
    np.testing.assert_allclose(second["xyz"], [0.2, 0.1, 0.0], atol=1e-15)
    np.testing.assert_allclose(second["rpy"], [0.0, 0.0, 90.0], atol=1e-12)
    assert [link["joint"] for link in spec["links"]] == ["R", "P"]
    assert [link["name"] for link in spec["links"]] == ["l1", "l2"]
    np.testing.assert_allclose(spec["tool"]["xyz"], [0, 0, 0.3], atol=1e-15)
    np.testing.assert_allclose(spec["tool"]["rpy"], [0, 0, 0], atol=1e-12)
    assert spec["convention"] == "placement" and spec["gravity"] == [0.0, 0.0, -9.81]
    assert "tip_link tip" in spec["source"] and "test_arm.urdf" in spec["source"]


def test_limits_and_dynamics_convert_units(tmp_path):
    path = _write(tmp_path, [
        _link("base"), _link("a", _inertial(1.0)), _link("b", _inertial(1.0)), _link("c", _inertial(1.0)),
        _joint("rev", "revolute", "base", "a", limit={"lower": -math.pi / 2, "upper": math.pi / 4,
                                                      "effort": 12.0, "velocity": math.pi},
               dynamics={"damping": 0.7, "friction": 0.25}),
        _joint("cont", "continuous", "a", "b", limit={"effort": 5.0, "velocity": 1.0}),
        _joint("pri", "prismatic", "b", "c", axis=(0, 0, 2),
               limit={"lower": -0.1, "upper": 0.2, "effort": 0.0, "velocity": 0.3}),
    ])
    rev, cont, pri = urdf_to_dict(path)["links"]
    assert rev["limits"] == pytest.approx([-90.0, 45.0], rel=1e-14)
    assert rev["velocity_limit"] == pytest.approx(180.0, rel=1e-14)
    assert rev["effort_limit"] == 12.0 and rev["viscous"] == 0.7 and rev["coulomb"] == 0.25
    assert "limits" not in cont  # continuous: no position limits
    assert cont["velocity_limit"] == pytest.approx(math.degrees(1.0), rel=1e-14) and cont["effort_limit"] == 5.0
    assert cont["joint"] == "R"
    assert pri["joint"] == "P" and pri["limits"] == [-0.1, 0.2] and pri["velocity_limit"] == 0.3
    assert "effort_limit" not in pri  # effort="0": not given
    assert pri["placement"]["axis"] == [0.0, 0.0, 1.0]  # normalised
    assert "viscous" not in cont and "coulomb" not in pri


def test_fixed_child_inertia_merges_by_parallel_axis(tmp_path):
    """Two point-like masses m at +-a on x (one the link, one a fixed child), and a rotated child
    box: total mass, COM and inertia about the COM by hand."""
    m, a = 0.5, 0.2
    box = (1e-3, 2e-3, 3e-3, 0, 0, 0)
    path = _write(tmp_path, [
        _link("base"),
        _link("l1", _inertial(m, com=(a, 0, 0), inertia=(0, 0, 0, 0, 0, 0))),
        _link("mirror", _inertial(m, inertia=(0, 0, 0, 0, 0, 0))),
        _link("boxlink", _inertial(1.0, rpy=(0, 0, math.pi / 2), inertia=box)),  # COM at l1's origin
        _joint("j1", "revolute", "base", "l1", limit=_LIMIT),
        _joint("fix_mirror", "fixed", "l1", "mirror", xyz=(-a, 0, 0)),
        _joint("fix_box", "fixed", "l1", "boxlink"),
    ])
    (link,) = urdf_to_dict(path)["links"]
    assert link["mass"] == pytest.approx(2 * m + 1.0, rel=1e-15)
    np.testing.assert_allclose(link["com"], [0, 0, 0], atol=1e-17)
    # masses: 2 m a^2 about y and z; box rotated 90 deg about z swaps ixx and iyy
    expected = [2e-3, 1e-3 + 2 * m * a**2, 3e-3 + 2 * m * a**2, 0, 0, 0]
    np.testing.assert_allclose(link["inertia"], expected, rtol=1e-13, atol=1e-18)
    assert "mirror" in link["notes"] and "boxlink" in link["notes"]


def test_missing_inertial_on_moving_link_is_fine_with_a_massive_fixed_child(tmp_path):
    path = _write(tmp_path, _two_link(
        l2=_link("l2"), l2b=_link("l2b", _inertial(0.3, com=(0, 0, 0.05))),
        fix=_joint("fix", "fixed", "l2", "l2b", xyz=(0.1, 0, 0))))
    link = urdf_to_dict(path)["links"][1]
    assert link["mass"] == 0.3
    np.testing.assert_allclose(link["com"], [0.1, 0, 0.05], atol=1e-16)


def test_explicit_tip_locks_off_path_joints_with_a_warning(tmp_path):
    """A finger on l1 (off the chain to l2) is locked at q = 0: its mass joins l1."""
    path = _write(tmp_path, _two_link(
        finger=_link("finger", _inertial(0.2, com=(0, 0, 0.05))),
        jf=_joint("finger_joint", "prismatic", "l1", "finger", xyz=(0.1, 0, 0), axis=(1, 0, 0),
                  limit={"lower": 0, "upper": 0.04, "effort": 10, "velocity": 0.1})))
    _rejects(path, "finger_joint", "tip_link", "l2", "finger")  # branching without a tip
    with pytest.warns(LockedJointWarning, match="finger_joint"):
        spec = urdf_to_dict(path, tip_link="l2")
    l1 = spec["links"][0]
    assert l1["mass"] == pytest.approx(1.2, rel=1e-15)
    np.testing.assert_allclose(l1["com"], np.array([0.2 * 0.1, 0, 1.0 * 0.1 + 0.2 * 0.05]) / 1.2, rtol=1e-14)
    assert "finger_joint" in l1["notes"] and "finger_joint" in spec["notes"]


def test_tip_in_mid_chain_locks_the_rest(tmp_path):
    path = _write(tmp_path, _two_link())
    with pytest.warns(LockedJointWarning, match="j2"):
        spec = urdf_to_dict(path, tip_link="l1")
    (l1,) = spec["links"]
    assert l1["mass"] == pytest.approx(1.5, rel=1e-15)  # l2 locked onto l1


def test_base_link_below_the_root_is_frame_0(tmp_path):
    """base_link = l1: the chain is j2 alone, its placement relative to l1; what is above is ignored."""
    path = _write(tmp_path, _two_link())
    (link,) = urdf_to_dict(path, base_link="l1")["links"]
    assert link["name"] == "l2" and link["placement"]["xyz"] == [0.0, 0.0, 0.3]


def test_locked_mimic_joint_sits_at_its_offset(tmp_path):
    """Two fingers off the chain, the second mimicking the first with offset 0.01 m: locked at
    q1 = 0 and q2 = 0.01, so the second finger's mass sits 0.01 m along its axis."""
    finger_limit = {"lower": 0.0, "upper": 0.04, "effort": 10.0, "velocity": 0.1}
    mimic = '<mimic joint="f1" multiplier="1.0" offset="0.01"/>'
    path = _write(tmp_path, _two_link(
        fa=_link("finger_a", _inertial(0.1)), fb=_link("finger_b", _inertial(0.1)),
        jf1=_joint("f1", "prismatic", "l2", "finger_a", axis=(0, 1, 0), limit=finger_limit),
        jf2=_joint("f2", "prismatic", "l2", "finger_b", axis=(0, -1, 0), limit=finger_limit).replace(
            "</joint>", mimic + "</joint>")))
    with pytest.warns(LockedJointWarning, match="f2"):
        spec = urdf_to_dict(path, tip_link="l2")
    l2 = spec["links"][1]
    assert l2["mass"] == pytest.approx(0.7, rel=1e-15)
    np.testing.assert_allclose(l2["com"], np.array([0.5 * 0.1, -0.1 * 0.01, 0.0]) / 0.7, rtol=1e-13, atol=1e-18)


def test_movable_joints_on_the_fixed_base_are_ignored_and_noted(tmp_path):
    path = _write(tmp_path, _two_link(
        fan=_link("fan", _inertial(0.1)), jfan=_joint("fan_joint", "continuous", "base", "fan")))
    _rejects(path, "fan_joint", "tip_link")
    spec = urdf_to_dict(path, tip_link="l2")
    assert "ignored" in spec["notes"] and "fan_joint" in spec["notes"]
    assert [link["name"] for link in spec["links"]] == ["l1", "l2"]


def test_default_tip_follows_the_single_movable_branch(tmp_path):
    """A fixed-only side branch (a sensor frame) does not stop the chain; a fork of fixed-only
    branches after the last joint ends it there."""
    path = _write(tmp_path, _two_link(
        cam=_link("camera", _inertial(0.1)), jc=_joint("cam_mount", "fixed", "l1", "camera"),
        t1=_link("tool_a"), t2=_link("tool_b"),
        jt1=_joint("ta", "fixed", "l2", "tool_a", xyz=(0, 0, 0.1)),
        jt2=_joint("tb", "fixed", "l2", "tool_b", xyz=(0, 0, 0.2))))
    spec = urdf_to_dict(path)
    assert [link["name"] for link in spec["links"]] == ["l1", "l2"]
    assert spec["links"][0]["mass"] == pytest.approx(1.1)
    assert "tip_link l2" in spec["source"] and spec["tool"]["xyz"] == [0.0, 0.0, 0.0]
    assert urdf_to_dict(path, tip_link="tool_b")["tool"]["xyz"] == [0.0, 0.0, 0.2]


def _trimesh_euler(roll, pitch, yaw):
    from trimesh import transformations

    return transformations.euler_matrix(roll, pitch, yaw, "sxyz")[:3, :3]


def test_rpy_extraction_round_trips_including_gimbal_lock():
    """``matrix_rpy`` (what the loader writes as ``rpy``) inverts trimesh's URDF rpy (what
    yourdfpy uses) to round-off, also at and near pitch = +-90 deg, where an asin-based
    extraction loses up to ~sqrt(eps)."""
    from jaxarm.spatial import matrix_rpy, rpy_matrix

    rng = np.random.default_rng(0)
    angles = [tuple(rng.uniform(-math.pi, math.pi, 3)) for _ in range(200)]
    for pitch in (math.pi / 2, -math.pi / 2, 1.5708, -1.5708, math.pi / 2 - 1e-9):
        angles += [(0.3, pitch, -1.1), (-2.0, pitch, 0.0), (0.0, pitch, 2.5)]
    for roll, pitch, yaw in angles:
        rot = _trimesh_euler(roll, pitch, yaw)
        back = rpy_matrix(*matrix_rpy(rot))
        np.testing.assert_allclose(back, rot, rtol=0, atol=2e-15, err_msg=str((roll, pitch, yaw)))


# ---------------------------------------------------------------------------------------------
# Bad URDFs: one test per documented error, each naming the joint or link


def test_no_path_from_base_to_tip(tmp_path):
    path = _write(tmp_path, _two_link())
    _rejects(path, "no path", "'l1'", "'base'", base_link="l1", tip_link="base")


def test_unknown_tip_link(tmp_path):
    path = _write(tmp_path, _two_link())
    _rejects(path, "unknown tip_link", "'gripper'", tip_link="gripper")


def test_unknown_base_link(tmp_path):
    path = _write(tmp_path, _two_link())
    _rejects(path, "unknown base_link", "'pedestal'", base_link="pedestal")


@pytest.mark.parametrize("kind", ["floating", "planar"])
def test_floating_or_planar_joint_on_the_chain(tmp_path, kind):
    path = _write(tmp_path, _two_link(j1=_joint("j1", kind, "base", "l1")))
    _rejects(path, "'j1'", kind)


def test_mimic_joint_on_the_chain(tmp_path):
    path = _write(tmp_path, _two_link(
        j2=_joint("j2", "revolute", "l1", "l2", axis=(0, 1, 0), limit=_LIMIT, mimic="j1")))
    _rejects(path, "'j2'", "mimic", "'j1'")


def test_mimic_of_a_chain_joint_cannot_be_locked(tmp_path):
    path = _write(tmp_path, _two_link(
        f=_link("finger", _inertial(0.1)),
        jf=_joint("jf", "revolute", "l2", "finger", limit=_LIMIT, mimic="j2")))
    _rejects(path, "'jf'", "'j2'", "mimic", tip_link="l2")


def test_missing_inertial_on_a_moving_link(tmp_path):
    path = _write(tmp_path, _two_link(l2=_link("l2")))
    _rejects(path, "link 'l2'", "joint 'j2'", "no mass", "<inertial>")


def test_zero_mass_on_a_moving_link(tmp_path):
    path = _write(tmp_path, _two_link(l1=_link("l1", _inertial(0.0))))
    _rejects(path, "link 'l1'", "no mass")


def test_non_positive_definite_inertia(tmp_path):
    path = _write(tmp_path, _two_link(l2=_link("l2", _inertial(0.5, inertia=(1e-3, 1e-3, -1e-3, 0, 0, 0)))))
    _rejects(path, "link 'l2'", "not positive semi-definite", "-0.001")


def test_negative_mass(tmp_path):
    path = _write(tmp_path, _two_link(l1=_link("l1", _inertial(-1.0))))
    _rejects(path, "link 'l1'", "mass")


def test_inertial_without_inertia_tag(tmp_path):
    path = _write(tmp_path, _two_link(l1=_link("l1", '<inertial><mass value="1.0"/></inertial>')))
    _rejects(path, "link 'l1'", "without <inertia>")


def test_zero_length_axis(tmp_path):
    path = _write(tmp_path, _two_link(
        j2=_joint("j2", "revolute", "l1", "l2", axis=(0, 0, 0), limit=_LIMIT)))
    _rejects(path, "joint 'j2'", "axis", "non-zero")


def test_empty_limit_range(tmp_path):
    path = _write(tmp_path, _two_link(
        j1=_joint("j1", "revolute", "base", "l1", limit={"lower": 0.0, "upper": 0.0, "effort": 1, "velocity": 1})))
    _rejects(path, "joint 'j1'", "lower < upper", "continuous")


def test_negative_damping(tmp_path):
    path = _write(tmp_path, _two_link(
        j1=_joint("j1", "revolute", "base", "l1", limit=_LIMIT, dynamics={"damping": -0.1})))
    _rejects(path, "joint 'j1'", "damping")


def test_branching_without_a_tip_names_the_branch_joints(tmp_path):
    path = _write(tmp_path, _two_link(
        l3=_link("l3", _inertial(0.2)), j3=_joint("j3", "revolute", "l1", "l3", limit=_LIMIT)))
    _rejects(path, "'l1'", "'j2'", "'j3'", "tip_link", "'l2'", "'l3'")


def test_no_movable_joint(tmp_path):
    path = _write(tmp_path, [_link("a"), _link("b", _inertial(1.0)), _joint("f", "fixed", "a", "b")])
    _rejects(path, "no movable joint", "'f'")


def test_unreadable_file_and_missing_file(tmp_path):
    bad = Path(tmp_path) / "bad.urdf"
    bad.write_text('<robot name="x"><joint name="j" type="revolute"></joint></robot>')
    _rejects(bad, "bad.urdf")
    _rejects(Path(tmp_path) / "absent.urdf", "does not exist")


# ---------------------------------------------------------------------------------------------
# Through robot_from_dict, the CLI, and the bundled so101


def test_load_urdf_builds_the_placement_robot(tmp_path):
    path = _write(tmp_path, _two_link())
    robot = load_urdf(path)
    assert robot.convention == "placement" and robot.joint_types == ("R", "R")
    np.testing.assert_allclose(robot.placement_xyz, [[0, 0, 0.2], [0, 0, 0.3]], atol=1e-16)
    np.testing.assert_allclose(robot.joint_axis, [[0, 0, 1], [0, 1, 0]], atol=1e-16)
    np.testing.assert_allclose(robot.q_lower, [-2.5, -2.5], rtol=1e-15)
    np.testing.assert_allclose(robot.velocity_limit, [2.0, 2.0], rtol=1e-15)
    np.testing.assert_allclose(robot.armature, [0.0, 0.0])


def test_load_robot_reads_a_urdf_path(tmp_path):
    path = _write(tmp_path, _two_link())
    robot = jaxarm.load_robot(str(path), check_mass_matrix=False)
    np.testing.assert_array_equal(robot.placement_xyz, load_urdf(path, check_mass_matrix=False).placement_xyz)
    assert robot.name == "test_arm"


def test_cli_writes_yaml_that_loads_to_the_same_robot(tmp_path):
    path = _write(tmp_path, _two_link())
    out = Path(tmp_path) / "arm.yaml"
    assert urdf_cli.main([str(path), "--tip-link", "l2", "--name", "two_link", "-o", str(out)]) == 0
    text = out.read_text()
    assert text.startswith("# Generated from a URDF") and "--tip-link l2" in text
    import yaml

    assert yaml.safe_load(text)["source"] == "URDF test_arm.urdf: base_link base, tip_link l2"
    assert urdf_cli.main([str(path), "--tip-link", "nowhere", "-o", str(out)]) == 2  # error, file kept
    from_yaml = jaxarm.load_robot(out, check_mass_matrix=False)
    direct = load_urdf(path, tip_link="l2", check_mass_matrix=False)
    assert from_yaml.name == "two_link"
    for field in ("placement_xyz", "placement_rotation", "joint_axis", "mass", "com", "inertia",
                  "q_lower", "q_upper", "velocity_limit", "effort_limit", "tool"):
        np.testing.assert_array_equal(getattr(from_yaml, field), getattr(direct, field), err_msg=field)


def test_cli_error_is_one_line_and_exit_2(tmp_path, capsys):
    assert urdf_cli.main([str(Path(tmp_path) / "missing.urdf")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("jaxarm-urdf: error: ") and err.count("\n") == 1, err


def test_moved_urdf_names_warn_and_still_work(tmp_path):
    """``jaxarm.urdf.main`` / ``.example_robot_data_path`` and ``python -m jaxarm.urdf``: deprecated
    aliases of ``jaxarm.urdf_cli.main`` and ``jaxarm.robot_data.example_robot_data_path`` (one release)."""
    import subprocess
    import sys

    with pytest.warns(DeprecationWarning, match=r"jaxarm\.urdf\.main is deprecated; use jaxarm\.urdf_cli\.main"):
        assert jurdf.main is urdf_cli.main
    with pytest.warns(DeprecationWarning, match=r"use jaxarm\.robot_data\.example_robot_data_path"):
        assert jurdf.example_robot_data_path is robot_data.example_robot_data_path
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        jurdf.no_such_name  # noqa: B018
    path = _write(tmp_path, _two_link())
    run = subprocess.run([sys.executable, "-m", "jaxarm.urdf", str(path), "--tip-link", "l2"],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert "python -m jaxarm.urdf is deprecated; use jaxarm-urdf" in run.stderr
    assert run.stdout.startswith("# Generated from a URDF by jaxarm-urdf")


# ---------------------------------------------------------------------------------------------
# Against Pinocchio


def _erd(relative):
    try:
        return robot_data.example_robot_data_path(relative)
    except FileNotFoundError as err:
        pytest.skip(f"example-robot-data not available: {err}")


def _synthetic_urdf(tmp_path):
    """A chain with everything the loader maps: a rotated fixed mount, off-diagonal and rotated
    inertials, a fixed joint between movable ones, an unaligned continuous joint, an unaligned
    prismatic joint, a locked side branch, and a fixed tool at pitch 90 deg exactly."""
    def full_inertial(mass, com, rpy):
        return _inertial(mass, com=com, rpy=rpy, inertia=(0.02, 0.03, 0.025, 0.002, -0.001, 0.003))
    return _write(tmp_path, [
        _link("world"),
        _link("base", full_inertial(3.0, (0, 0, 0.05), (0, 0, 0))),
        _link("l1", full_inertial(2.0, (0.01, 0.02, 0.15), (0.2, -0.1, 0.4))),
        _link("l1b", full_inertial(0.7, (0.03, 0.0, 0.02), (0.0, 0.5, 0.0))),
        _link("l2", full_inertial(1.5, (0.1, -0.02, 0.01), (-0.3, 0.2, 0.1))),
        _link("l3", full_inertial(1.0, (0.05, 0.01, -0.02), (0.1, 0.1, 0.1))),
        _link("l4", full_inertial(0.6, (0.0, 0.02, 0.04), (0.0, 0.0, 0.7))),
        _link("flap", full_inertial(0.3, (0.02, 0.0, 0.0), (0.4, 0.0, 0.0))),
        _link("tool", _inertial(0.05, com=(0, 0, 0.01))),
        _joint("mount", "fixed", "world", "base", xyz=(0.1, -0.2, 0.3), rpy=(0.0, 0.0, 0.5)),
        _joint("j1", "revolute", "base", "l1", xyz=(0, 0, 0.3), rpy=(0.1, -0.2, 0.3), axis=(0, 0, 1),
               limit={"lower": -2.5, "upper": 2.5, "effort": 50, "velocity": 2},
               dynamics={"damping": 0.5, "friction": 0.2}),
        _joint("j1_fixed", "fixed", "l1", "l1b", xyz=(0.05, 0.02, 0.1), rpy=(0.3, 0.2, 0.1)),
        _joint("j2", "continuous", "l1b", "l2", xyz=(0, 0.1, 0.2), rpy=(math.pi / 2, 0, 0), axis=(0, 1, 1),
               limit={"effort": 40, "velocity": 3}, dynamics={"damping": 0.3}),
        _joint("j3", "prismatic", "l2", "l3", xyz=(0.2, 0, 0), rpy=(0, 0.3, 0), axis=(1, 0, 0.5),
               limit={"lower": -0.1, "upper": 0.3, "effort": 200, "velocity": 0.5}),
        _joint("j4", "revolute", "l3", "l4", xyz=(0.1, 0.05, 0), axis=(1, 0, 0),
               limit={"lower": -1.5, "upper": 1.5, "effort": 10, "velocity": 4}),
        _joint("flap_joint", "revolute", "l3", "flap", xyz=(0, -0.05, 0.02), axis=(0, 1, 0),
               limit={"lower": -1, "upper": 1, "effort": 1, "velocity": 1}),
        _joint("flange", "fixed", "l4", "tool", xyz=(0, 0, 0.1), rpy=(0, math.pi / 2, 0)),
    ], name="synthetic")


# name, file (example-robot-data path or "synthetic"), tip_link, joints Pinocchio locks, chain joints
_CASES = {
    "panda": ("robots/panda_description/urdf/panda.urdf", "panda_hand",
              ["panda_finger_joint1", "panda_finger_joint2"], [f"panda_joint{i}" for i in range(1, 8)]),
    "ur5": ("robots/ur_description/urdf/ur5_robot.urdf", None, [],
            ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
             "wrist_2_joint", "wrist_3_joint"]),
    "xarm7": ("robots/xarm_description/urdf/xarm7.urdf", None, [], [f"joint{i}" for i in range(1, 8)]),
    "so101": ("robots/so_arm_description/urdf/so101.urdf", "gripper_frame_link", ["gripper"],
              ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll"]),
    "synthetic": ("synthetic", "tool", ["flap_joint"], ["j1", "j2", "j3", "j4"]),
}
# the tip frame whose pose Pinocchio gives (a BODY frame named after the URDF link)
_TIPS = {"ur5": "wrist_3_link", "xarm7": "link_eef"}


def _kinematic_outputs(robot, q, qd, qdd, tau):
    return {
        "frames": jaxarm.forward_kinematics(robot, q),
        "tip": jaxarm.end_effector_pose(robot, q),
        "D": jaxarm.mass_matrix(robot, q),
        "g": jaxarm.gravity_vector(robot, q),
    }


def _dynamic_outputs(robot, q, qd, qdd, tau):
    frictionless = robot.replace(viscous=jnp.zeros_like(robot.viscous), coulomb=jnp.zeros_like(robot.coulomb))
    return {
        "C": jaxarm.coriolis_matrix(robot, q, qd),
        "g": jaxarm.gravity_vector(robot, q),  # for C qd + g, without compiling the other group
        "rnea": jaxarm.inverse_dynamics(frictionless, q, qd, qdd),
        "aba": jaxarm.forward_dynamics(frictionless, q, qd, tau),
    }


def _row_path_outputs(structure, robot, q, qd, qdd, tau):
    """The equations ``jaxarm.Simulator`` steps (``jaxarm._fast``, default formulation, the robot's
    structure folded): D, C qd + g, rnea ``D qdd + C qd + g`` and aba ``D^-1 (tau - C qd - g)``."""
    n = robot.dof
    rows = lambda x: tuple(x[j] for j in range(n))
    stack = lambda xs: jnp.stack([jnp.broadcast_to(jnp.asarray(x, q.dtype), ()) for x in xs])

    D_rows, bias_rows = _fast.dynamics_rows(structure.view(robot), rows(q), rows(qd))
    D, bias = jnp.stack([stack(row) for row in D_rows]), stack(bias_rows)
    return {"D": D, "C qd + g": bias, "rnea": D @ qdd + bias,
            "aba": stack(_fast.cholesky_solve(D_rows, rows(tau - bias)))}


# Each group is jitted once per robot structure (robots of one structure share it through a common
# name: panda and xarm7) and called per state. Compiling the vmapped function cost 1.5x the CPU
# time of the unbatched one (SO-101, all quantities: 17.3 s vs 11.5 s; 2026-12-15, 2-core machine
# under load), and a call costs milliseconds. The dynamic group is the expensive one (Panda: 20 s
# of CPU against 4 s for FK, D, g), so for the 5-7 joint arms it is opt-in (-m slow), as in
# tests/test_properties.py; the 4-joint synthetic arm runs it by default.
_GROUPS = {"kinematic": jax.jit(_kinematic_outputs), "dynamic": jax.jit(_dynamic_outputs)}
_ROW_PATH = {}  # per robot name: the row path folds the robot's own structure (a static argument)
_CACHE: dict = {}


def _pin_q(model, angles):
    """Pinocchio configuration from one coordinate per joint (continuous joints: cos, sin)."""
    q = []
    for j in range(1, model.njoints):
        x = angles[j - 1]
        q.extend([math.cos(x), math.sin(x)] if model.joints[j].nq == 2 else [x])
    return np.array(q)


def _case(name, tmp_path_factory):
    """(robot, reduced pin model, states, Pinocchio's values), once per case."""
    if name in _CACHE:
        return _CACHE[name]
    pin = pytest.importorskip("pinocchio")
    relative, tip, locked, chain = _CASES[name]
    path = _synthetic_urdf(tmp_path_factory.mktemp("urdf")) if relative == "synthetic" else _erd(relative)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LockedJointWarning)
        robot = load_urdf(path, tip_link=tip, check_mass_matrix=False)  # D is compared below
    full = pin.buildModelFromUrdf(str(path))
    if locked:
        model = pin.buildReducedModel(full, [full.getJointId(j) for j in locked], pin.neutral(full))
    else:
        model = full
    assert list(model.names)[1:] == chain, f"{name}: Pinocchio's chain {list(model.names)[1:]}"
    assert model.nv == robot.dof

    rng = np.random.default_rng(7)
    lower, upper = np.empty(model.nv), np.empty(model.nv)
    for j in range(1, model.njoints):
        idx_q, idx_v, joint = model.joints[j].idx_q, model.joints[j].idx_v, model.joints[j]
        if joint.nq == 2:  # continuous
            lower[idx_v], upper[idx_v] = -math.pi, math.pi
        else:
            lower[idx_v], upper[idx_v] = model.lowerPositionLimit[idx_q], model.upperPositionLimit[idx_q]
    q = rng.uniform(lower, upper, size=(_SAMPLES, model.nv))
    qd = rng.uniform(-1, 1, size=q.shape) * np.minimum(model.velocityLimit, 2.0)
    qdd = rng.uniform(-2, 2, size=q.shape)
    tau = rng.uniform(-1, 1, size=q.shape) * np.minimum(model.effortLimit, 10.0)

    data = model.createData()
    tip_frame = model.getFrameId(_TIPS.get(name, tip))
    ref = {key: [] for key in ("frames", "tip", "D", "g", "C", "C qd + g", "rnea", "aba")}
    for k in range(_SAMPLES):
        qp = _pin_q(model, q[k])
        pin.forwardKinematics(model, data, qp)
        pin.updateFramePlacements(model, data)
        ref["frames"].append([np.eye(4)] + [data.oMi[j].homogeneous for j in range(1, model.njoints)])
        ref["tip"].append(data.oMf[tip_frame].homogeneous)
        D = pin.crba(model, data, qp)
        ref["D"].append(np.triu(D) + np.triu(D, 1).T)
        ref["g"].append(pin.computeGeneralizedGravity(model, data, qp).copy())
        ref["C"].append(pin.computeCoriolisMatrix(model, data, qp, qd[k]).copy())
        ref["C qd + g"].append(pin.nonLinearEffects(model, data, qp, qd[k]).copy())
        ref["rnea"].append(pin.rnea(model, data, qp, qd[k], qdd[k]).copy())
        ref["aba"].append(pin.aba(model, data, qp, qd[k], tau[k]).copy())
    ref = {key: np.array(value) for key, value in ref.items()}
    _CACHE[name] = (robot, model, (q, qd, qdd, tau), ref)
    return _CACHE[name]


def _jaxarm(robot, states, group):
    """jaxarm's values of one output group at every state, (samples, ...) numpy arrays."""
    shared = robot.replace(name=f"urdf_{''.join(robot.joint_types)}")
    if group == "row path":  # the robot as an argument, its structure folded, as Simulator(robot) runs it
        if robot.name not in _ROW_PATH:
            _ROW_PATH[robot.name] = jax.jit(functools.partial(_row_path_outputs, RobotStructure.of(robot)))
        fn, shared = _ROW_PATH[robot.name], robot
    else:
        fn = _GROUPS[group]
    values = [fn(shared, *(jnp.asarray(x[k]) for x in states)) for k in range(_SAMPLES)]
    return {key: np.array([np.asarray(v[key]) for v in values]) for key in values[0]}


def _assert_matches(name, out, ref):
    for key, actual in out.items():
        scale = max(float(np.abs(ref[key]).max()), 1e-300)
        err = float(np.abs(actual - ref[key]).max())
        assert err <= _RTOL * scale, f"{name} {key}: max error {err:.3g} vs scale {scale:.3g}"


# panda.urdf and the synthetic arm by default; ur5, xarm7 and so101 with -m extended
_BY_DEFAULT = tiered(_CASES, ("panda", "synthetic"))


@pytest.mark.parametrize("name", _BY_DEFAULT)
def test_kinematics_mass_matrix_and_gravity_match_pinocchio(name, tmp_path_factory):
    """FK of every joint frame (oMi) and of the tip frame (oMf), D (crba), g at 20 states."""
    robot, _, states, ref = _case(name, tmp_path_factory)
    _assert_matches(name, _jaxarm(robot, states, "kinematic"), ref)


@pytest.mark.parametrize("name", tiered(_CASES, ("synthetic",), rest=pytest.mark.slow,
                                        marks={"panda": pytest.mark.extended}))
def test_simulator_row_path_matches_pinocchio(name, tmp_path_factory):
    """The simulator's equations on the published URDFs: D (crba), C qd + g (nonLinearEffects),
    inverse (rnea) and forward (aba) dynamics at 20 states: the synthetic arm by default, panda.urdf
    with ``-m extended`` (test_mujoco checks the panda's row path by default), ur5, xarm7 and so101
    with ``-m slow`` (float64 compiles of the 7-DOF row program take ~20-30 s on 2 cores; the
    reference path's Christoffel C, rnea and aba below are opt-in likewise)."""
    robot, _, states, ref = _case(name, tmp_path_factory)
    frictionless = robot.replace(viscous=jnp.zeros_like(robot.viscous), coulomb=jnp.zeros_like(robot.coulomb))
    _assert_matches(name, _jaxarm(frictionless, states, "row path"), ref)


@pytest.mark.parametrize("name", tiered(_CASES, ("synthetic",), rest=pytest.mark.slow))
def test_coriolis_bias_and_dynamics_match_pinocchio(name, tmp_path_factory):
    """C (computeCoriolisMatrix: the Christoffel one), C qd + g (nonLinearEffects), rnea, aba."""
    robot, _, states, ref = _case(name, tmp_path_factory)
    out = _jaxarm(robot, states, "dynamic")
    out["C qd + g"] = np.einsum("skj,sj->sk", out["C"], states[1]) + out["g"]
    _assert_matches(name, out, ref)


@pytest.mark.parametrize("name", _BY_DEFAULT)
def test_limits_and_friction_match_pinocchios_parse(name, tmp_path_factory):
    robot, model, _, _ = _case(name, tmp_path_factory)
    continuous = np.array([model.joints[j].nq == 2 for j in range(1, model.njoints)])
    idx_q = [model.joints[j].idx_q for j in range(1, model.njoints)]
    lower = np.where(continuous, -np.inf, model.lowerPositionLimit[idx_q])
    upper = np.where(continuous, np.inf, model.upperPositionLimit[idx_q])
    np.testing.assert_allclose(robot.q_lower, lower, rtol=1e-14)
    np.testing.assert_allclose(robot.q_upper, upper, rtol=1e-14)
    np.testing.assert_allclose(robot.velocity_limit, model.velocityLimit, rtol=1e-14)
    np.testing.assert_allclose(robot.effort_limit, model.effortLimit, rtol=1e-14)
    np.testing.assert_allclose(robot.viscous, model.damping, rtol=1e-14)
    np.testing.assert_allclose(robot.coulomb, model.friction, rtol=1e-14)
    np.testing.assert_array_equal(robot.armature, np.zeros(robot.dof))


def test_pinocchio_dynamics_ignore_urdf_damping_and_friction():
    """Why the rnea/aba comparisons zero jaxarm's friction: xarm7's <dynamics> reach Pinocchio's
    model.damping / model.friction, but not its rnea or aba."""
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(str(_erd("robots/xarm_description/urdf/xarm7.urdf")))
    assert np.all(model.damping > 0) and np.all(model.friction > 0)
    data = model.createData()
    q, v, a = pin.neutral(model) + 0.3, np.full(model.nv, 0.5), np.full(model.nv, -0.2)
    tau, qdd = pin.rnea(model, data, q, v, a).copy(), pin.aba(model, data, q, v, np.ones(model.nv)).copy()
    model.damping[:] = 0.0
    model.friction[:] = 0.0
    np.testing.assert_array_equal(pin.rnea(model, data, q, v, a), tau)
    np.testing.assert_array_equal(pin.aba(model, data, q, v, np.ones(model.nv)), qdd)


def test_panda_tip_link8_is_panda_hand_less_the_flange():
    """tip_link panda_link8 keeps the same bodies (hand and fingers merged into link 7) and only
    moves the tool frame by the panda_hand_joint placement (rpy 0 0 -pi/4, xyz 0 0 0.107 -> 0)."""
    path = _erd("robots/panda_description/urdf/panda.urdf")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LockedJointWarning)
        hand = urdf_to_dict(path, tip_link="panda_hand")
        link8 = urdf_to_dict(path, tip_link="panda_link8")
    assert hand["links"] == link8["links"]
    np.testing.assert_allclose(link8["tool"]["xyz"], [0, 0, 0.107], atol=1e-15)
    np.testing.assert_allclose(link8["tool"]["rpy"], [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(hand["tool"]["rpy"], [0, 0, -45.0], atol=1e-12)


def test_bundled_so101_is_the_urdf_it_was_generated_from():
    path = _erd("robots/so_arm_description/urdf/so101.urdf")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LockedJointWarning)
        fresh = load_urdf(path, tip_link="gripper_frame_link", check_mass_matrix=False)
    bundled = jaxarm.load_robot("so101", check_mass_matrix=False)
    assert bundled.name == "so101" and bundled.joint_types == fresh.joint_types
    for field in ("placement_xyz", "placement_rotation", "joint_axis", "mass", "com", "inertia",
                  "q_lower", "q_upper", "velocity_limit", "effort_limit", "viscous", "coulomb", "tool"):
        np.testing.assert_array_equal(getattr(bundled, field), getattr(fresh, field), err_msg=field)

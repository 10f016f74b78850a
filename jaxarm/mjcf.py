"""Export a rigid-body arm (DH or placements) to MuJoCo's MJCF, so MuJoCo can cross-check and race our simulator.

Frames: a fixed body ``base`` sits at ``robot.base`` in the world; inside it the links
are nested bodies ``link1 ... linkN``. Body ``i`` is frame ``i`` at ``q = 0``
relative to frame ``i-1`` (i.e. ``A_i(0)``), and its joint reproduces ``A_i(q)``. With the
general joint model ``A_i(q) = pre_i M(axis_i, q + offset_i) post_i``
(``jaxarm.kinematics.joint_placements``), ``A_i(q) = A_i(0) post_i^{-1} M(axis_i, q) post_i``: the
joint moves about / along ``post_i^R^T axis_i`` through ``-post_i^R^T post_i^p`` in body ``i``
coordinates. For standard DH that is ``z_{i-1}`` through the origin of frame ``i-1``; for
modified DH and placements (``post = I``) it is the body's own axis through its origin.

Inertial parameters map one to one: ``mass``, ``com`` (``inertial pos``), the full inertia
about the COM in link axes (``fullinertia``), ``armature``, viscous friction (``damping``),
joint ranges, gravity (rotated into the world by ``robot.base``). Each joint gets a
``motor`` with unit gear so that ``ctrl`` is the joint torque / force, clipped to the effort limit.

Approximations (documented in docs/simulator.md):

* Coulomb friction becomes ``frictionloss``, MuJoCo's constraint-based dry friction,
  which is not our smooth ``f_c tanh(qd / v_c)``; trajectories agree only with ``coulomb = 0``.
* Joint ranges become MuJoCo limit constraints (soft, solver-based), not our spring-damper.
* ``velocity_limit`` is not exported: MuJoCo has no joint velocity limit (compare with
  ``velocity_limits=False`` or infinite limits). ``integrator="implicitfast"`` is MuJoCo's
  ``implicitfast``, the scheme of ours of the same name (damping implicit, Coriolis explicit).
* MuJoCo's ``Euler`` integrator treats joint damping implicitly unless the ``eulerdamp``
  flag is disabled (``eulerdamp=False`` here), which makes it our semi-implicit Euler.

Reference: MuJoCo XML reference, https://mujoco.readthedocs.io/en/stable/XMLreference.html
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import jax
import numpy as np

from jaxarm.inertia_order import YAML_INERTIA_ORDER, inertia6_from_matrix
from jaxarm.kinematics import joint_placements
from jaxarm.robot import Robot, SingularMassMatrixError
from jaxarm.spatial import joint_motion

__all__ = ["to_mjcf", "MJCF_INTEGRATORS"]

MJCF_INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")


def _num(x: float) -> str:
    return repr(float(x))


def _vec(v) -> str:
    return " ".join(_num(x) for x in np.asarray(v, dtype=np.float64).ravel())


def _motion_matrix(revolute, axis, x):
    """(4, 4) rotation by ``x`` about the unit ``axis`` or translation ``x axis``, float64."""
    return joint_motion(axis, x, revolute=revolute)


# Relative slack of the triangle inequality of principal moments that the export absorbs: a moment
# that exceeds the sum of the other two by at most this fraction is lowered to that sum. It covers
# float32 round-off (eps 1.2e-7) of models whose moments meet the inequality with equality (a thin
# rod, PUMA 560 link 3); MuJoCo refuses any violation ("inertia must satisfy A + B >= C").
TRIANGLE_SLACK = 1e-6


def _meet_triangle_inequality(robot, i, inertia):
    moments, axes = np.linalg.eigh(inertia)
    excess = moments[2] - moments[0] - moments[1]
    if excess <= 0:
        return inertia
    if excess > TRIANGLE_SLACK * moments[2]:
        raise ValueError(
            f"to_mjcf: robot {robot.name!r} link {i + 1} inertia has principal moments {moments.tolist()}, "
            f"whose largest exceeds the sum of the other two by {excess:.3g} (more than the round-off slack "
            f"{TRIANGLE_SLACK:g} relative): no rigid body has it and MuJoCo refuses it.")
    moments = np.array([moments[0], moments[1], moments[0] + moments[1]])
    return axes @ np.diag(moments) @ axes.T


def _frame_attrs(h):
    # xyaxes = first two columns of R (x and y axes of the child in the parent) is exact.
    return f'pos="{_vec(h[:3, 3])}" xyaxes="{_vec(np.concatenate([h[:3, 0], h[:3, 1]]))}"'


def to_mjcf(robot: Robot, *, timestep: float = 1e-3, integrator: str = "Euler",
            eulerdamp: bool = False, actuators: bool = True, inertia_floor: float = 0.0,
            mass_floor: float = 0.0) -> str:
    """MJCF text of a rigid-body robot whose joint-space dynamics equal ``jaxarm.dynamics``.

    Args:
        robot: a rigid (non-telescoping), non-singular model; array fields are read on the host.
        timestep: ``option timestep`` [s].
        integrator: MuJoCo integrator, one of ``MJCF_INTEGRATORS``.
        eulerdamp: keep MuJoCo's implicit treatment of joint damping in ``Euler``
            (its default, ``True``); ``False`` (ours) makes it plain semi-implicit Euler.
        actuators: add a unit-gear ``motor`` per joint (``ctrl`` = joint effort [N m | N]).
        inertia_floor: [kg m^2] added to every principal moment of a link inertia that has a
            zero one (MuJoCo requires positive eigenvalues; a thin rod has none about its axis).
            With the default 0 such a link is an error naming it.
        mass_floor: [kg] given to a link of zero mass (MuJoCo requires every moving body to
            have mass; e.g. PUMA 560 link 1). With the default 0 such a link is an error.

    Returns:
        The MJCF document as a string (load with ``mujoco.MjModel.from_xml_string``).

    Raises:
        ValueError: for a telescoping link (its COM and inertia change with q, which no
            rigid-body engine can express), or a bad ``integrator``.
        SingularMassMatrixError: for a robot with joints that move no inertia.
    """
    if integrator not in MJCF_INTEGRATORS:
        raise ValueError(f"to_mjcf: integrator={integrator!r}; expected one of {list(MJCF_INTEGRATORS)}")
    if not timestep > 0:
        raise ValueError(f"to_mjcf: timestep={timestep!r}; expected a positive step [s]")
    for i, tele in enumerate(robot.telescoping):
        if tele:
            raise ValueError(
                f"to_mjcf: robot {robot.name!r} link {i + 1} (joint q{i + 1}) is telescoping: its COM "
                "and inertia change with q, which MuJoCo's rigid bodies cannot express. Export a "
                "rigid variant (e.g. the 'rrpr' model instead of 'rrpr_seed').")
    if robot.singular_joints:
        joints = ", ".join(f"joint {j + 1} (q{j + 1})" for j in robot.singular_joints)
        raise SingularMassMatrixError(
            f"to_mjcf: robot {robot.name!r} has a singular mass matrix ({joints} moves no inertia); "
            "MuJoCo cannot simulate it either. Give that link inertia about its joint axis or an armature.")

    f = lambda x: np.asarray(x, dtype=np.float64)
    with jax.enable_x64(True):  # placements in float64 whatever the caller's dtype
        pre, axes, offsets, post = (f(x) for x in joint_placements(jax.tree.map(f, robot)))
    mass, com, inertia = f(robot.mass), f(robot.com), f(robot.inertia)
    armature, viscous, coulomb = f(robot.armature), f(robot.viscous), f(robot.coulomb)
    lower, upper, effort = f(robot.q_lower), f(robot.q_upper), f(robot.effort_limit)
    base, tool = f(robot.base), f(robot.tool)
    gravity_world = base[:3, :3] @ f(robot.gravity)

    lines = [
        f"<mujoco model={quoteattr(robot.name)}>",
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{_num(timestep)}" integrator="{integrator}" gravity="{_vec(gravity_world)}">',
        f'    <flag eulerdamp="{"enable" if eulerdamp else "disable"}" contact="disable"/>',
        "  </option>",
        "  <worldbody>",
        f'    <body name="base" {_frame_attrs(base)}>',
    ]
    indent = "      "
    for i in range(robot.dof):
        # body i = A_i(0) = pre_i M(axis_i, offset_i) post_i; the joint acts between M and post, i.e.
        # about / along axis_i through the origin of the frame post_i starts from, seen from body i.
        motion = _motion_matrix(robot.joint_types[i] == "R", axes[i], offsets[i])
        h0 = pre[i] @ motion @ post[i]
        axis = post[i][:3, :3].T @ axes[i]
        joint_pos = -post[i][:3, :3].T @ post[i][:3, 3]
        kind = "hinge" if robot.joint_types[i] == "R" else "slide"
        joint = (f'<joint name="joint{i + 1}" type="{kind}" pos="{_vec(joint_pos)}" axis="{_vec(axis)}" '
                 f'armature="{_num(armature[i])}" damping="{_num(viscous[i])}"')
        if coulomb[i] > 0:
            joint += f' frictionloss="{_num(coulomb[i])}"'
        if np.isfinite(lower[i]) or np.isfinite(upper[i]):
            lo = lower[i] if np.isfinite(lower[i]) else -1e10
            hi = upper[i] if np.isfinite(upper[i]) else 1e10
            joint += f' range="{_num(lo)} {_num(hi)}"'
        joint += "/>"
        m_i = mass[i]
        if m_i <= 0:
            if not mass_floor > 0:
                raise ValueError(
                    f"to_mjcf: robot {robot.name!r} link {i + 1} has mass {m_i}; MuJoCo needs every "
                    "moving body to have mass. Pass e.g. mass_floor=1e-9 [kg] (placed at the link's "
                    "COM; it changes D by mass_floor * distance^2).")
            m_i = mass_floor
        I = inertia[i]
        if np.linalg.eigvalsh(I).min() <= 0:
            if not inertia_floor > 0:
                raise ValueError(
                    f"to_mjcf: robot {robot.name!r} link {i + 1} inertia has eigenvalues "
                    f"{np.linalg.eigvalsh(I).tolist()}; MuJoCo needs all positive. Pass e.g. "
                    "inertia_floor=1e-9 to add a negligible moment (it changes D by that much).")
            I = I + inertia_floor * np.eye(3)
        I = _meet_triangle_inequality(robot, i, I)
        full = inertia6_from_matrix(I, YAML_INERTIA_ORDER)  # MuJoCo's fullinertia: ixx iyy izz ixy ixz iyz
        lines += [
            f'{indent}<body name="link{i + 1}" {_frame_attrs(h0)}>',
            f"{indent}  {joint}",
            f'{indent}  <inertial pos="{_vec(com[i])}" mass="{_num(m_i)}" fullinertia="{_vec(full)}"/>',
        ]
        indent += "  "
    lines.append(f'{indent}<site name="tool" {_frame_attrs(tool)}/>')
    for i in range(robot.dof):
        indent = indent[:-2]
        lines.append(f"{indent}</body>")
    lines += ["    </body>", "  </worldbody>"]
    if actuators:
        lines.append("  <actuator>")
        for i in range(robot.dof):
            motor = f'    <motor name="motor{i + 1}" joint="joint{i + 1}" gear="1"'
            if np.isfinite(effort[i]):
                motor += f' ctrlrange="{_num(-effort[i])} {_num(effort[i])}"'
            lines.append(motor + "/>")
        lines.append("  </actuator>")
    lines.append("</mujoco>")
    return "\n".join(lines) + "\n"

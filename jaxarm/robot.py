"""The robot model: a frozen pytree of joint placements (DH or general) and link inertial parameters.

Array fields are traced pytree leaves (changing a mass never recompiles);
structural fields (joint types, convention, name, telescoping flags) are static
metadata hashed into the jit cache (MJX's rule, ``mujoco/mjx/_src/dataclasses.py``).

Conventions
-----------
* ``convention="standard"`` (Spong / Denavit-Hartenberg 1955):
  ``A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``; joint ``i`` moves about / along
  ``z_{i-1}``.
* ``convention="modified"`` (Craig 1986): ``A_i = Rx(alpha_{i-1}) Tx(a_{i-1})
  Rz(theta_i) Tz(d_i)``; row ``i`` of the table stores ``alpha_{i-1}, a_{i-1}``
  as printed in Craig's tables, and joint ``i`` moves about / along ``z_i``.

* ``convention="placement"`` (URDF): ``A_i = T(placement_xyz_i) R(placement_rotation_i) M_i(q_i)``,
  where ``M_i`` rotates by ``q_i`` about the unit ``joint_axis_i`` (revolute) or translates by
  ``q_i joint_axis_i`` (prismatic), the axis being expressed in the frame after the placement;
  frame ``i`` is the frame after the motion (URDF's child-link frame).

All three are exact instances of one joint model, ``jaxarm.kinematics.joint_transform_rows``.
The DH fields are read only by the DH conventions and the placement fields only by
``"placement"`` (the others hold zeros / identities).

In all, link ``i`` is rigidly attached to frame ``i``: its centre of mass
``com[i]`` and its inertia about the centre of mass ``inertia[i]`` are
expressed in frame ``i``. Joint variable ``q_i`` adds to ``theta_i`` (revolute)
or ``d_i`` (prismatic).

A *telescoping* link (only on a prismatic joint) has a COM and an inertia that
depend on its own joint variable, ``com_i(q_i) = com[i] + q_i * com_per_q[i]``
and ``I_i(q_i) = inertia[i] + q_i**2 * inertia_per_q2[i]``, as in the seed
derivation whose link 3 is a uniform rod of length ``d_3``. No rigid-body
engine can express it; the Lagrangian can.
"""

from __future__ import annotations

import dataclasses
from typing import Tuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxarm.errors import RobotSpecError, short_repr

__all__ = ["Robot", "RobotSpecError", "SingularMassMatrixError"]


class SingularMassMatrixError(RuntimeError):
    """Forward dynamics were asked of a robot whose mass matrix is singular."""


_ARRAY_FIELDS = (
    "dh_a", "dh_alpha", "dh_d", "dh_theta", "placement_xyz", "placement_rotation", "joint_axis",
    "mass", "com", "inertia", "com_per_q", "inertia_per_q2",
    "armature", "viscous", "coulomb", "coulomb_velocity",
    "q_lower", "q_upper", "velocity_limit", "effort_limit",
    "gravity", "base", "tool",
)
_STATIC_FIELDS = ("joint_types", "convention", "name", "telescoping", "singular_joints")


@dataclasses.dataclass(frozen=True)
class Robot:
    """A serial arm with ``n`` joints (DH or general placements).

    Traced array fields (shapes for ``n`` joints; SI units, radians):
        dh_a: (n,) link lengths a_i [m]
        dh_alpha: (n,) link twists alpha_i [rad]
        dh_d: (n,) link offsets d_i [m] (offset added to q_i for prismatic joints)
        dh_theta: (n,) joint angles theta_i [rad] (offset added to q_i for revolute joints)
        placement_xyz: (n, 3) joint origin in frame i-1 [m] (convention "placement")
        placement_rotation: (n, 3, 3) joint frame's rotation in frame i-1 (convention "placement")
        joint_axis: (n, 3) unit joint axis in the joint frame (convention "placement")
        mass: (n,) link masses [kg]
        com: (n, 3) centre of mass of link i in frame i [m]
        inertia: (n, 3, 3) inertia of link i about its COM, axes of frame i [kg m^2]
        com_per_q: (n, 3) telescoping COM rate d com_i / d q_i [m/m]
        inertia_per_q2: (n, 3, 3) telescoping inertia coefficient of q_i^2 [kg]
        armature: (n,) reflected rotor inertia added to D_ii [kg m^2 | kg]
        viscous: (n,) viscous friction [N m s/rad | N s/m]
        coulomb: (n,) Coulomb friction magnitude [N m | N]
        coulomb_velocity: () velocity scale of the smooth sign tanh(qd / v) [rad/s | m/s]
        q_lower, q_upper: (n,) joint position limits [rad | m] (may be +-inf)
        velocity_limit: (n,) [rad/s | m/s] (may be inf)
        effort_limit: (n,) [N m | N] (may be inf)
        gravity: (3,) gravitational acceleration in the base frame 0 [m/s^2]
        base: (4, 4) pose of base frame 0 in the world
        tool: (4, 4) pose of the tool tip in frame n

    Static fields:
        joint_types: tuple of "R" / "P"
        convention: "standard" | "modified" | "placement"
        name: model name
        telescoping: tuple of bools, True where a link's COM/inertia depend on q_i
        singular_joints: joints found at construction to move no inertia (D singular);
            forward dynamics refuse such a robot.
    """

    dh_a: jax.Array
    dh_alpha: jax.Array
    dh_d: jax.Array
    dh_theta: jax.Array
    placement_xyz: jax.Array
    placement_rotation: jax.Array
    joint_axis: jax.Array
    mass: jax.Array
    com: jax.Array
    inertia: jax.Array
    com_per_q: jax.Array
    inertia_per_q2: jax.Array
    armature: jax.Array
    viscous: jax.Array
    coulomb: jax.Array
    coulomb_velocity: jax.Array
    q_lower: jax.Array
    q_upper: jax.Array
    velocity_limit: jax.Array
    effort_limit: jax.Array
    gravity: jax.Array
    base: jax.Array
    tool: jax.Array
    joint_types: Tuple[str, ...]
    convention: str = "standard"
    name: str = "robot"
    telescoping: Tuple[bool, ...] = ()
    singular_joints: Tuple[int, ...] = ()

    @property
    def dof(self) -> int:
        """Number of joints ``n``."""
        return len(self.joint_types)

    @property
    def is_revolute(self) -> np.ndarray:
        """(n,) bool mask of revolute joints (static)."""
        return np.array([t == "R" for t in self.joint_types])

    @property
    def is_rigid(self) -> bool:
        """True when no link telescopes (every link is a rigid body)."""
        return not any(self.telescoping)

    def replace(self, **changes) -> "Robot":
        """A copy with some fields changed (e.g. new masses for domain randomisation), checked as a
        loaded model is.

        Concrete new arrays (and Python numbers or lists, converted to arrays of the field's
        dtype) are checked by the rules ``robot_from_dict`` applies to a file
        (``jaxarm.model_io.check_robot_values`` with ``physical="raise"``): the shape for ``dof``
        joints (leading batch axes allowed: a stack of robots for ``vmap``), finite values (limits
        may be infinite), masses >= 0 (0 only with the COM at the origin), symmetric positive
        semi-definite inertias, armature and friction >= 0, ``q_lower < q_upper``, positive
        velocity / effort limits and Coulomb velocity scale, unit joint axes, rigid placements and
        base / tool transforms. An inertia that breaks the triangle inequality of principal
        moments warns (``PhysicalConsistencyWarning``), as the loader does: textbook point-mass
        models (the bundled ``rrpr_seed``) have such inertias.

        Traced values (inside ``jit``, ``vmap``, ``grad``) have their shapes checked but not their
        values (there are none to read on the host), so ``replace`` stays free in compiled code.
        Code that builds intermediate robots on the host which may legitimately break a rule
        (a least-squares estimate with a negative mass) uses ``replace_unchecked`` and checks the
        result itself (``jaxarm.sysid.is_physically_consistent``).

        Raises:
            RobotSpecError: a value breaks a rule; the message names the field and joint, shows the
                value (truncated) and what was expected.
            TypeError: an unknown field name.
        """
        changes = {name: _as_array(name, value, getattr(self, name, None)) for name, value in changes.items()}
        robot = dataclasses.replace(self, **changes)
        arrays = [name for name in changes if name in _ARRAY_FIELDS]
        traced = [name for name in arrays if isinstance(changes[name], jax.core.Tracer)]
        if traced:
            _check_traced_shapes(robot, traced)
        concrete = [name for name in arrays if name not in traced]
        if concrete:
            from jaxarm.model_io import check_robot_values  # the loader's rules (model_io imports robot)

            check_robot_values(_with_placeholders(robot, concrete), concrete, origin="Robot.replace",
                               physical="raise")
        return robot

    def replace_unchecked(self, **changes) -> "Robot":
        """``replace`` without the value checks: for code that builds many intermediate robots on
        the host and checks them itself (or needs no check), at no cost per call."""
        return dataclasses.replace(self, **changes)

    def without_limits(self) -> "Robot":
        """A copy with every joint range removed (``q_lower`` = -inf, ``q_upper`` = +inf): no limit
        contact anywhere. Traceable. A robot without finite limits has another ``RobotStructure`` (a
        ``Simulator`` folds infinite limits), so a specialised ``Simulator`` of this robot refuses it."""
        return self.replace_unchecked(q_lower=jnp.full_like(self.q_lower, -jnp.inf),
                                      q_upper=jnp.full_like(self.q_upper, jnp.inf))


def _as_array(name, value, old):
    """Python numbers and lists for an array field become arrays of the old field's dtype."""
    if name in _ARRAY_FIELDS and isinstance(value, (int, float, list, tuple)) and not isinstance(value, bool):
        try:
            return jnp.asarray(value, dtype=getattr(old, "dtype", None))
        except (TypeError, ValueError):
            raise RobotSpecError(f"Robot.replace: {name} = {short_repr(value)}: expected a numeric array "
                                 f"of shape {getattr(old, 'shape', '?')}") from None
    return value


def _field_shape(robot: Robot, name: str) -> Tuple[int, ...]:
    """The shape of array field ``name`` for ``robot.dof`` joints (without batch axes)."""
    n = robot.dof
    if name in ("placement_xyz", "joint_axis", "com", "com_per_q"):
        return (n, 3)
    if name in ("placement_rotation", "inertia", "inertia_per_q2"):
        return (n, 3, 3)
    return {"coulomb_velocity": (), "gravity": (3,), "base": (4, 4), "tool": (4, 4)}.get(name, (n,))


def _check_traced_shapes(robot: Robot, names) -> None:
    """Shapes of traced fields (static under tracing, so checkable at no runtime cost)."""
    for name in names:
        shape, expected = tuple(getattr(robot, name).shape), _field_shape(robot, name)
        if len(shape) < len(expected) or shape[len(shape) - len(expected):] != expected:
            raise RobotSpecError(f"Robot.replace: {name} has shape {shape}; expected {expected} for robot "
                                 f"{short_repr(robot.name)} with {robot.dof} joints (leading batch axes allowed)")


# Rules that read two fields (the mass with the COM, the lower with the upper limit).
_PARTNERS = {"mass": "com", "com": "mass", "q_lower": "q_upper", "q_upper": "q_lower"}


def _with_placeholders(robot: Robot, concrete) -> Robot:
    """``robot`` with each traced partner of a concrete field replaced by a value that passes the
    shared rule (unit masses, a COM at the origin, infinite limits), so the concrete field's own
    rules still run on the host."""
    fill = {}
    for name in concrete:
        partner = _PARTNERS.get(name)
        value = getattr(robot, partner) if partner else None
        if partner and isinstance(value, jax.core.Tracer):
            constant = {"mass": 1.0, "com": 0.0, "q_lower": -np.inf, "q_upper": np.inf}[partner]
            fill[partner] = np.full(value.shape, constant)
    return dataclasses.replace(robot, **fill) if fill else robot


jax.tree_util.register_dataclass(
    Robot, data_fields=list(_ARRAY_FIELDS), meta_fields=list(_STATIC_FIELDS)
)

"""Forward kinematics, COM positions and the geometric Jacobian of a serial arm.

Everything is expressed in the base frame 0, as in Spong, Hutchinson &
Vidyasagar, *Robot Modeling and Control* (2006), ch. 3-4. Jacobians are obtained
with ``jax.jacfwd`` of the kinematics, never typed in by hand. The public functions of a robot and
``q`` are jitted (one compiled program per robot structure; they inline in a caller's jit).

The joint model (one definition, ``joint_transform_rows``): joint ``i`` maps frame ``i-1``
to frame ``i`` by ``A_i(q_i) = pre_i · M(axis_i, q_i + offset_i) · post_i``, where ``M`` is a
rotation about the unit ``axis_i`` (revolute) or a translation along it (prismatic), and
``pre_i``, ``post_i`` are fixed rigid transforms. Each convention is an exact instance:

* standard DH, ``Rz(theta + q) Tz(d) Tx(a) Rx(alpha)`` (revolute) or ``Rz(theta) Tz(d + q) Tx(a) Rx(alpha)``
  (prismatic): ``pre = I``, ``axis = z``, ``offset = theta`` and ``post = Tz(d) Tx(a) Rx(alpha)``
  (revolute), or ``offset = d`` and ``post = Rz(theta) Tx(a) Rx(alpha)`` (prismatic; ``Rz`` and ``Tz``
  commute);
* modified DH (Craig), ``Rx(alpha) Tx(a) Rz(theta + q) Tz(d)``: ``pre = Rx(alpha) Tx(a)``, ``axis = z``,
  ``offset = theta`` and ``post = Tz(d)`` (revolute), or ``pre = Rx(alpha) Tx(a) Rz(theta)``, ``offset = d``,
  ``post = I`` (prismatic);
* placement (URDF): ``pre = T(placement_xyz) R(placement_rotation)``, ``axis = joint_axis``,
  ``offset = 0``, ``post = I``.

Transforms are carried as rows: a rotation is a row-major 9-tuple and a translation a
3-tuple of scalars. Entries that are structurally zero or one (the ``0`` and ``1`` of
``Rx(alpha)``, an identity ``post``) are Python numbers, and the products below skip them, so
the composed DH transform costs what the hand-expanded DH matrix did. The same rows serve
the reference path and the scalar fast path (``jaxarm._fast``). The reference path evaluates them
once per joint type, on (g,) arrays over all joints of that type, and stacks them into 4x4 arrays
(``_joint_group_matrices``): per joint, a URDF arm's placements cost ~100 scalar operations, which
the reference dynamics then differentiate three times over (so101's regressor: 13 000 jaxpr equations
with the rows evaluated joint by joint, 4 300 type by type: ``bench/program_size.py``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxarm._shapes import check_joint_index, check_joint_vectors, check_scalar
from jaxarm.robot import Robot

__all__ = [
    "joint_transform_rows",
    "joint_placements",
    "link_transform",
    "forward_kinematics",
    "end_effector_pose",
    "end_effector_position",
    "com_positions",
    "link_rotations_and_coms",
    "geometric_jacobian",
    "to_world",
]


# ---- rows with structural zeros and ones -------------------------------------------------------
def _is_const(x, value):
    return isinstance(x, (int, float)) and x == value


def _mul(x, y):
    if _is_const(x, 0) or _is_const(y, 0):
        return 0.0
    if _is_const(x, 1):
        return y
    if _is_const(y, 1):
        return x
    if _is_const(x, -1):
        return -y
    if _is_const(y, -1):
        return -x
    return x * y


def _add(*terms):
    terms = [t for t in terms if not _is_const(t, 0)]
    if not terms:
        return 0.0
    total = terms[0]
    for t in terms[1:]:
        total = total + t
    return total


IDENTITY_ROWS = ((1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0))


def rotate_rows(rot, v):
    """``R v`` for a row-major 9-tuple ``R`` and a 3-tuple ``v``."""
    return tuple(_add(_mul(rot[3 * r], v[0]), _mul(rot[3 * r + 1], v[1]), _mul(rot[3 * r + 2], v[2]))
                 for r in range(3))


def compose_rows(a, b):
    """``(R_a, p_a) · (R_b, p_b) = (R_a R_b, p_a + R_a p_b)`` on rows."""
    (ra, pa), (rb, pb) = a, b
    rot = tuple(_add(_mul(ra[3 * r], rb[c]), _mul(ra[3 * r + 1], rb[3 + c]), _mul(ra[3 * r + 2], rb[6 + c]))
                for r in range(3) for c in range(3))
    return rot, tuple(_add(p, o) for p, o in zip(rotate_rows(ra, pb), pa))


def _rot_x_rows(s, c):
    return (1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)


def _rot_z_rows(s, c):
    return (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)


def _jnp_sincos(x):
    return jnp.sin(x), jnp.cos(x)


_Z_AXIS = (0.0, 0.0, 1.0)


def _joint_parts(robot: Robot, i, sincos, revolute: bool | None = None):
    """(pre rows or None, axis 3-tuple, offset, post rows or None) of joint ``i``; see the module doc.

    ``i`` is a joint index, or a slice / integer index array selecting several joints of one type
    (``revolute`` then given): every entry is then a (g,) array over those joints (``_joint_group_matrices``).
    """
    revolute = robot.joint_types[i] == "R" if revolute is None else revolute
    if robot.convention == "placement":
        rot = tuple(robot.placement_rotation[i, r, c] for r in range(3) for c in range(3))
        pre = (rot, tuple(robot.placement_xyz[i, k] for k in range(3)))
        return pre, tuple(robot.joint_axis[i, k] for k in range(3)), 0.0, None
    a, d = robot.dh_a[i], robot.dh_d[i]
    rot_alpha = _rot_x_rows(*sincos(robot.dh_alpha[i]))
    if robot.convention == "standard":
        if revolute:  # Tz(d) Tx(a) Rx(alpha)
            return None, _Z_AXIS, robot.dh_theta[i], (rot_alpha, (a, 0.0, d))
        # Rz(theta) Tx(a) Rx(alpha)
        st, ct = sincos(robot.dh_theta[i])
        rot_theta = _rot_z_rows(st, ct)
        return None, _Z_AXIS, d, compose_rows((rot_theta, (0.0, 0.0, 0.0)), (rot_alpha, (a, 0.0, 0.0)))
    pre = (rot_alpha, (a, 0.0, 0.0))  # modified: Rx(alpha) Tx(a) first
    if revolute:
        return pre, _Z_AXIS, robot.dh_theta[i], (IDENTITY_ROWS[0], (0.0, 0.0, d))
    pre = compose_rows(pre, (_rot_z_rows(*sincos(robot.dh_theta[i])), (0.0, 0.0, 0.0)))
    return pre, _Z_AXIS, d, None


def _motion_rows(revolute: bool, axis, x, sincos):
    """``M(axis, x)``: rotation by ``x`` about the unit ``axis`` (Rodrigues) or translation ``x axis``."""
    if not revolute:
        return IDENTITY_ROWS[0], tuple(_mul(k, x) for k in axis)
    s, c = sincos(x)
    if axis is _Z_AXIS:
        return _rot_z_rows(s, c), (0.0, 0.0, 0.0)
    # R = c I + s [k]x + (1 - c) k k^T  (Rodrigues' formula)
    kx, ky, kz = axis  # entries may be Python 0/+-1 (a folded RobotStructure): the products skip them
    v = 1.0 - c
    vk = lambda a, b: _mul(_mul(v, a), b)
    rot = (_add(c, vk(kx, kx)), _add(vk(kx, ky), -_mul(s, kz)), _add(vk(kx, kz), _mul(s, ky)),
           _add(vk(ky, kx), _mul(s, kz)), _add(c, vk(ky, ky)), _add(vk(ky, kz), -_mul(s, kx)),
           _add(vk(kz, kx), -_mul(s, ky)), _add(vk(kz, ky), _mul(s, kx)), _add(c, vk(kz, kz)))
    return rot, (0.0, 0.0, 0.0)


def joint_transform_rows(robot: Robot, i: int, qi, sincos=_jnp_sincos, revolute: bool | None = None):
    """``A_i(q_i)`` of joint ``i`` as rows ``(R 9-tuple, p 3-tuple)``; the one joint model.

    Args:
        robot: the model; i: joint index (0-based, static); qi: () joint variable [rad | m].
        sincos: ``x -> (sin x, cos x)``; the fast path passes a vectorisable polynomial.
        revolute: with ``i`` a slice or index array of joints of one type (their entries and ``qi``
            then (g,) arrays): whether they are revolute.
    """
    if revolute is None:
        revolute = robot.joint_types[i] == "R"
    pre, axis, offset, post = _joint_parts(robot, i, sincos, revolute)
    x = qi if _is_const(offset, 0) else qi + offset
    rows = _motion_rows(revolute, axis, x, sincos)
    if pre is not None:
        rows = compose_rows(pre, rows)
    if post is not None:
        rows = compose_rows(rows, post)
    return rows


def _rows_to_matrix(rows, dtype, shape=()):
    """(*shape, 4, 4) homogeneous transforms of rows whose entries are numbers or ``shape`` arrays."""
    rot, pos = rows
    as_array = lambda x: jnp.broadcast_to(jnp.asarray(x, dtype=dtype), shape)
    top = [[as_array(rot[3 * r + c]) for c in range(3)] + [as_array(pos[r])] for r in range(3)]
    bottom = [as_array(0.0), as_array(0.0), as_array(0.0), as_array(1.0)]
    return jnp.stack([jnp.stack(row, axis=-1) for row in top] + [jnp.stack(bottom, axis=-1)], axis=-2)


def joint_placements(robot: Robot):
    """The general joint model of every joint, ``A_i(q) = pre_i M(axis_i, q_i + offset_i) post_i``.

    Returns:
        pre: (n, 4, 4); axis: (n, 3) unit axes in the frame after ``pre``; offset: (n,)
        [rad | m]; post: (n, 4, 4). Traced like the robot (use it under jit or on concrete
        values; ``to_mjcf`` reads it in float64).
    """
    dtype = robot.mass.dtype
    pres, axes, offsets, posts = [], [], [], []
    for i in range(robot.dof):
        pre, axis, offset, post = _joint_parts(robot, i, _jnp_sincos)
        pres.append(_rows_to_matrix(pre or IDENTITY_ROWS, dtype))
        posts.append(_rows_to_matrix(post or IDENTITY_ROWS, dtype))
        axes.append(jnp.stack([jnp.asarray(k, dtype=dtype) for k in axis]))
        offsets.append(jnp.asarray(offset, dtype=dtype))
    return jnp.stack(pres), jnp.stack(axes), jnp.stack(offsets), jnp.stack(posts)


def link_transform(robot: Robot, i: int, qi: jax.Array) -> jax.Array:
    """Homogeneous transform A_i from frame i-1 to frame i.

    Args:
        robot: the model.
        i: joint index (0-based, static).
        qi: () joint variable [rad | m].

    Returns:
        (4, 4) ``H_i^{i-1}``.
    """
    check_joint_index("link_transform", robot, i)
    check_scalar("link_transform", "qi", qi)
    return _rows_to_matrix(joint_transform_rows(robot, i, qi), robot.mass.dtype)


def _tip_rows(robot: Robot, q: jax.Array):
    """Rows of the tool-tip pose ``H_n^0 · tool``, composed joint by joint.

    Composing rows (scalar products that skip the structural zeros and ones) instead of
    multiplying 4x4 matrices matters under ``vmap``: a batch of 4x4 ``dot``s runs at ~4 us per
    4-DOF arm on XLA:CPU, the rows at a few tens of ns (the envs' observation and reward,
    docs/envs.md). ``forward_kinematics`` keeps the matrix products: the reference dynamics
    differentiate it twice (Christoffel symbols), and nested ``jacfwd`` of the scalar rows
    compiles 3-5x slower (panda's forward dynamics: 2.7 s -> 14.5 s).
    """
    rows = IDENTITY_ROWS
    for i in range(robot.dof):
        rows = compose_rows(rows, joint_transform_rows(robot, i, q[i]))
    tool = robot.tool
    return compose_rows(rows, (tuple(tool[r, c] for r in range(3) for c in range(3)),
                               tuple(tool[r, 3] for r in range(3))))


def _joint_group_matrices(robot: Robot, q: jax.Array) -> list:
    """The n link transforms ``A_i(q_i)`` as (4, 4) arrays, from ``joint_transform_rows`` evaluated once per
    joint type on (g,) arrays over all joints of that type (instead of once per joint).

    Same arithmetic, entry by entry, as ``link_transform`` of each joint; a fraction of the operations for
    the reference dynamics to trace and differentiate (a URDF arm's placements are ~100 scalar
    operations per joint, so per-joint rows made so101's regressor 13 000 jaxpr equations).
    """
    dtype = robot.mass.dtype
    matrices = [None] * robot.dof
    for revolute in (True, False):
        joints = [i for i, t in enumerate(robot.joint_types) if (t == "R") == revolute]
        if not joints:
            continue
        index = slice(None) if len(joints) == robot.dof else np.asarray(joints)
        rows = joint_transform_rows(robot, index, q[index], revolute=revolute)
        stacked = _rows_to_matrix(rows, dtype, (len(joints),))
        for k, i in enumerate(joints):
            matrices[i] = stacked[k]
    return matrices


@jax.jit
def forward_kinematics(robot: Robot, q: jax.Array) -> jax.Array:
    """Frames of the arm in the base frame.

    Args:
        robot: the model.
        q: (n,) joint positions [rad | m].

    Returns:
        (n+1, 4, 4) stack ``H_0^0 (identity), H_1^0, ..., H_n^0``.
    """
    check_joint_vectors("forward_kinematics", robot, q=q)
    frame = jnp.eye(4, dtype=robot.mass.dtype)
    frames = [frame]
    for link in _joint_group_matrices(robot, q):
        frame = frame @ link
        frames.append(frame)
    return jnp.stack(frames)


@jax.jit
def end_effector_pose(robot: Robot, q: jax.Array) -> jax.Array:
    """(4, 4) pose of the tool tip in the base frame: ``H_n^0 @ robot.tool`` (composed as rows)."""
    check_joint_vectors("end_effector_pose", robot, q=q)
    return _rows_to_matrix(_tip_rows(robot, q), robot.mass.dtype)


@jax.jit
def end_effector_position(robot: Robot, q: jax.Array) -> jax.Array:
    """(3,) tool-tip position in the base frame [m]."""
    check_joint_vectors("end_effector_position", robot, q=q)
    return end_effector_pose(robot, q)[:3, 3]


def _link_com_local(robot: Robot, q: jax.Array) -> jax.Array:
    """(n, 3) COMs in their own link frames, with the telescoping term."""
    if robot.is_rigid:
        return robot.com
    return robot.com + q[:, None] * robot.com_per_q


def link_inertias(robot: Robot, q: jax.Array) -> jax.Array:
    """(n, 3, 3) inertias about the COM in link frames [kg m^2], telescoping included."""
    if robot.is_rigid:
        return robot.inertia
    return robot.inertia + (q**2)[:, None, None] * robot.inertia_per_q2


def link_rotations_and_coms(robot: Robot, q: jax.Array):
    """Rotations R_i^0 and COM positions of every link in the base frame.

    Args:
        q: (n,) joint positions.

    Returns:
        rotations: (n, 3, 3); coms: (n, 3) [m].
    """
    frames = forward_kinematics(robot, q)[1:]
    rotations = frames[:, :3, :3]
    coms = frames[:, :3, 3] + jnp.einsum("nij,nj->ni", rotations, _link_com_local(robot, q))
    return rotations, coms


@jax.jit
def com_positions(robot: Robot, q: jax.Array) -> jax.Array:
    """(n, 3) link centres of mass in the base frame [m] (``o_ci`` of the seed)."""
    check_joint_vectors("com_positions", robot, q=q)
    return link_rotations_and_coms(robot, q)[1]


def _vee(skew):
    return jnp.stack([skew[..., 2, 1], skew[..., 0, 2], skew[..., 1, 0]], axis=-1)


@jax.jit
def geometric_jacobian(robot: Robot, q: jax.Array) -> jax.Array:
    """Geometric Jacobian of the tool tip, ``[v; omega] = J(q) qd``, in the base frame.

    Obtained by ``jax.jacfwd`` of the tip pose: the linear rows are d p / d q and the
    angular rows are ``vee(dR/dq_j R^T)``; this equals Spong's
    ``[z_{i-1} x (o_n - o_{i-1}); z_{i-1}]`` (revolute) / ``[z_{i-1}; 0]`` (prismatic),
    and Pinocchio's ``LOCAL_WORLD_ALIGNED`` frame Jacobian.

    Returns:
        (6, n): rows 0-2 linear [m/rad | 1], rows 3-5 angular [1 | 0].
    """
    check_joint_vectors("geometric_jacobian", robot, q=q)
    pose = end_effector_pose(robot, q)
    dpose = jax.jacfwd(end_effector_pose, argnums=1)(robot, q)  # (4, 4, n)
    linear = dpose[:3, 3, :]
    angular = _vee(jnp.einsum("ijn,kj->nik", dpose[:3, :3, :], pose[:3, :3])).T
    return jnp.concatenate([linear, angular], axis=0)


def to_world(robot: Robot, frames: jax.Array) -> jax.Array:
    """Map (..., 4, 4) poses from the base frame to the world with ``robot.base``."""
    return robot.base @ frames

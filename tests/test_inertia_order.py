"""The two 6-number inertia orders (``jaxarm.inertia_order``): YAML ``[ixx, iyy, izz, ixy, ixz, iyz]``
and the regressor's ``[XX, XY, YY, XZ, YZ, ZZ]``, and the one conversion every packer uses."""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxarm
from jaxarm.inertia_order import (
    REGRESSOR_INERTIA_ORDER,
    YAML_INERTIA_ORDER,
    inertia6_from_matrix,
    inertia_matrix_from6,
)
from jaxarm.sysid import LINK_PARAMETER_NAMES, parameter_names, robot_to_theta, theta_to_robot

AXIS = {"x": 0, "y": 1, "z": 2}
ORDERS = {"yaml": YAML_INERTIA_ORDER, "regressor": REGRESSOR_INERTIA_ORDER}


def _symmetric(rng, shape=()):
    a = rng.standard_normal((*shape, 3, 3))
    return a + np.swapaxes(a, -1, -2)


def test_the_two_orders_are_the_documented_ones():
    assert YAML_INERTIA_ORDER == ("xx", "yy", "zz", "xy", "xz", "yz")
    assert REGRESSOR_INERTIA_ORDER == ("xx", "xy", "yy", "xz", "yz", "zz")
    assert LINK_PARAMETER_NAMES[4:] == tuple(name.upper() for name in REGRESSOR_INERTIA_ORDER)


@pytest.mark.parametrize("which", list(ORDERS))
def test_round_trip_of_a_random_symmetric_matrix(which):
    order = ORDERS[which]
    rng = np.random.default_rng(14)
    M = _symmetric(rng, (5, 2))
    six = inertia6_from_matrix(M, order)
    assert isinstance(six, np.ndarray) and six.shape == (5, 2, 6)
    for k, name in enumerate(order):  # each entry is the matrix entry its name says
        np.testing.assert_array_equal(six[..., k], M[..., AXIS[name[0]], AXIS[name[1]]])
    np.testing.assert_array_equal(inertia_matrix_from6(six, order), M)
    traced = jax.jit(lambda m: inertia_matrix_from6(inertia6_from_matrix(m, order), order))(jnp.asarray(M))
    assert isinstance(traced, jax.Array)
    np.testing.assert_array_equal(np.asarray(traced), M)
    # the other order lists the same six numbers, permuted by name
    other = ORDERS["regressor" if which == "yaml" else "yaml"]
    permuted = inertia6_from_matrix(M, other)[..., [other.index(name) for name in order]]
    np.testing.assert_array_equal(permuted, six)


def test_an_order_that_is_not_the_six_entries_is_refused():
    with pytest.raises(ValueError, match="each of the 6 entries"):
        inertia6_from_matrix(np.eye(3), ("xx", "xx", "zz", "xy", "xz", "yz"))
    with pytest.raises(ValueError, match="two of the letters"):
        inertia_matrix_from6(np.zeros(6), ("xx", "yy", "zz", "xy", "xz", "yw"))


def test_regressor_and_yaml_entries_carry_their_names():
    """With the COMs at the link origins (I_O = I_C), the parameter named ``XY2`` is link 2's
    I[0, 1], and so on; the YAML dict's 6 numbers are [ixx, iyy, izz, ixy, ixz, iyz]."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = jaxarm.load_robot("rrpr")
    rng = np.random.default_rng(3)
    a = rng.standard_normal((robot.dof, 3, 3))
    inertia = a @ np.swapaxes(a, -1, -2) + 0.1 * np.eye(3)  # positive definite, products of inertia != 0
    robot = robot.replace(com=jnp.zeros_like(robot.com), inertia=jnp.asarray(inertia))
    theta = np.asarray(robot_to_theta(robot))
    names = parameter_names(robot)
    for i in range(robot.dof):
        for name in REGRESSOR_INERTIA_ORDER:
            assert theta[names.index(f"{name.upper()}{i + 1}")] == inertia[i, AXIS[name[0]], AXIS[name[1]]]
    np.testing.assert_allclose(np.asarray(theta_to_robot(robot, jnp.asarray(theta)).inertia), inertia,
                               rtol=0, atol=1e-15)
    spec = jaxarm.robot_to_dict(robot)
    for i, link in enumerate(spec["links"]):
        assert link["inertia"] == [inertia[i, AXIS[a], AXIS[b]] for a, b in YAML_INERTIA_ORDER]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (the triangle inequality may not hold: a warning only)
        loaded = jaxarm.robot_from_dict(spec, check_mass_matrix=False)
    np.testing.assert_array_equal(np.asarray(loaded.inertia), inertia)

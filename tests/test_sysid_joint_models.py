"""Joint models (offsets, friction laws): torques against the equations written out here, linear
columns against finite differences, the maps to a Robot and YAML, and recovery of known joint
parameters (v_c, Stribeck, Gaz sigmoid) from synthetic logs made with the equations below."""

import warnings

import jax.numpy as jnp
import numpy as np
import pytest
import yaml

import jaxarm
from jaxarm.sysid import fit_to_limits, generate_data, random_fourier, robot_to_theta, stacked_regressor
from jaxarm.sysid import joint_models as jm
from jaxarm.sysid.estimators.consistent import fit_consistent_regularized

EXACT = 1e-12          # float64 evaluations of the same formula
FD_TOL = 1e-7          # central differences, step 1e-5
RECOVERY_TOL = 1e-4    # relative error of identified joint parameters, noise-free log

SPECS = [
    jm.JointModel(offset=True, viscous=True, coulomb="tanh", coulomb_velocity=0.05),
    jm.JointModel(offset=False, viscous=True, coulomb="identified_smoothing"),
    jm.JointModel(offset=True, viscous=False, coulomb="stribeck"),
    jm.JointModel(offset=True, viscous=True, coulomb="gaz_sigmoid"),
    jm.JointModel(offset=True, viscous=False, coulomb=None),
]

# Gaz et al. 2019, Table I of the supplementary material (the bundled panda.yaml header), joints 1-3.
GAZ = dict(phi1=np.array([0.54615, 0.87224, 0.64068]), phi2=np.array([5.1181, 9.0657, 10.136]),
           phi3=np.array([0.039533, 0.025882, -0.04607]))


def _params(spec, n=3, seed=0):
    rng = np.random.default_rng(seed)
    values = dict(offset=rng.normal(size=n), fv=rng.uniform(0.05, 0.5, n), fc=rng.uniform(0.2, 1.0, n),
                  fs=rng.uniform(0.5, 1.5, n), vc=rng.uniform(0.01, 0.1, n), vs=rng.uniform(0.1, 0.5, n), **GAZ)
    return {name: values[name] for name in jm.parameter_names(spec)}


def _reference(spec, p, qd):
    """The module docstring's equations, in numpy, (N, n)."""
    tau = np.zeros_like(qd)
    if spec.offset:
        tau += p["offset"]
    if spec.viscous:
        tau += p["fv"] * qd
    if spec.coulomb == "tanh":
        tau += p["fc"] * np.tanh(qd / spec.coulomb_velocity)
    elif spec.coulomb == "identified_smoothing":
        tau += p["fc"] * np.tanh(qd / p["vc"])
    elif spec.coulomb == "stribeck":
        tau += (p["fc"] + (p["fs"] - p["fc"]) * np.exp(-((qd / p["vs"]) ** 2))) * np.tanh(qd / p["vc"])
    elif spec.coulomb == "gaz_sigmoid":
        tau += (p["phi1"] / (1 + np.exp(-p["phi2"] * (qd + p["phi3"])))
                - p["phi1"] / (1 + np.exp(-p["phi2"] * p["phi3"])))
    return tau


QD = np.linspace(-2.0, 2.0, 41)[:, None] * np.array([1.0, 0.7, 1.3])[None, :]


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: f"{s.coulomb}-offset{s.offset}-viscous{s.viscous}")
def test_torque_matches_equation_and_columns_match_finite_differences(spec):
    p = _params(spec)
    tau = np.asarray(jm.joint_torque(spec, {k: jnp.asarray(v) for k, v in p.items()}, jnp.asarray(QD)))
    np.testing.assert_allclose(tau, _reference(spec, p, QD), rtol=EXACT, atol=EXACT)
    cols = np.asarray(jm.linear_columns(spec, p, jnp.asarray(QD)))
    assert cols.shape == QD.shape + (len(jm.linear_names(spec)),)
    h = 1e-5
    for l, name in enumerate(jm.linear_names(spec)):
        up, down = dict(p), dict(p)
        up[name], down[name] = p[name] + h, p[name] - h
        fd = (_reference(spec, up, QD) - _reference(spec, down, QD)) / (2 * h)
        np.testing.assert_allclose(cols[..., l], fd, rtol=FD_TOL, atol=FD_TOL, err_msg=name)


def test_gaz_sigmoid_is_zero_at_rest_and_saturates_at_its_levels():
    spec = jm.JointModel(viscous=False, coulomb="gaz_sigmoid")
    p = {k: jnp.asarray(v) for k, v in GAZ.items()}
    big = np.array([[0.0, 0.0, 0.0], [1e3, 1e3, 1e3], [-1e3, -1e3, -1e3]])
    tau = np.asarray(jm.joint_torque(spec, p, jnp.asarray(big)))
    s = 1 / (1 + np.exp(-GAZ["phi2"] * GAZ["phi3"]))
    np.testing.assert_allclose(tau, np.stack([0 * s, GAZ["phi1"] * (1 - s), -GAZ["phi1"] * s]), atol=EXACT)


def test_stacked_columns_layout():
    spec = SPECS[2]
    p = _params(spec)
    cols = np.asarray(jm.linear_columns(spec, p, jnp.asarray(QD)))
    stacked = np.asarray(jm.stacked_columns(spec, p, jnp.asarray(QD)))
    n, L = 3, cols.shape[-1]
    assert stacked.shape == (QD.shape[0] * n, L * n)
    coeffs = np.concatenate([p[k] for k in jm.linear_names(spec)])
    np.testing.assert_allclose(stacked @ coeffs, _reference(spec, p, QD).reshape(-1), rtol=EXACT, atol=EXACT)
    assert stacked[5 * n + 1, 1 * n + 2] == 0.0 and stacked[5 * n + 2, 1 * n + 2] == cols[5, 2, 1]


@pytest.mark.parametrize("spec", SPECS[1:4], ids=lambda s: s.coulomb)
def test_constrain_round_trip_and_kinds(spec):
    p = _params(spec)
    back = jm.constrain(spec, jm.unconstrain(spec, p))
    for name in p:
        np.testing.assert_allclose(np.asarray(back[name]), p[name], rtol=1e-10)
    kinds = jm.parameter_kinds(spec)
    raw = {name: jnp.full((3,), -50.0) for name in p}
    out = jm.constrain(spec, raw)
    for name, kind in kinds.items():
        if kind == "nonnegative":
            assert np.all(np.asarray(out[name]) >= 0)
        if kind == "positive":
            assert np.all(np.asarray(out[name]) > 0)
    flat = jm.flatten(spec, p)
    assert len(jm.parameter_labels(spec, 3)) == flat.shape[0]
    name = jm.linear_names(spec)[-1]
    np.testing.assert_array_equal(np.asarray(jm.unflatten(spec, flat, 3)[name]), p[name])


def _robot(name="rrpr"):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return jaxarm.load_robot(name)


@pytest.mark.parametrize("coulomb", ["tanh", "identified_smoothing", "stribeck", "gaz_sigmoid"])
def test_initial_parameters_reproduce_the_robot_friction(coulomb):
    robot = _robot()
    spec = jm.JointModel(coulomb=coulomb, coulomb_velocity=float(robot.coulomb_velocity))
    qd = jnp.asarray(np.linspace(-1.0, 1.0, 201)[:, None] * np.ones((1, robot.dof)))
    robot_friction = np.asarray(robot.viscous)[None] * qd + np.asarray(robot.coulomb)[None] * np.tanh(
        qd / float(robot.coulomb_velocity))
    tau = np.asarray(jm.joint_torque(spec, jm.initial_parameters(spec, robot), qd))
    # Stribeck with fs = fc is the same curve; the sigmoid identity sigma(2x) - 1/2 = tanh(x)/2.
    np.testing.assert_allclose(tau, robot_friction, atol=1e-12)


def test_to_robot_and_yaml_round_trip():
    robot = _robot()
    n = robot.dof
    # identified_smoothing with one v_c on to_robot's grid (10^-1): to_robot must find it exactly.
    spec = jm.JointModel(offset=True, coulomb="identified_smoothing")
    p = dict(offset=jnp.arange(n) * 0.1, fv=jnp.full((n,), 0.3), fc=jnp.linspace(0.1, 0.4, n), vc=jnp.full((n,), 0.1))
    out = jm.to_robot(spec, p, robot, qd_range=np.full(n, 2.0))
    assert float(out.coulomb_velocity) == pytest.approx(0.1, rel=1e-12)
    np.testing.assert_allclose(np.asarray(out.viscous), 0.3, rtol=1e-8)
    np.testing.assert_allclose(np.asarray(out.coulomb), np.asarray(p["fc"]), rtol=1e-8)
    text = yaml.safe_dump(jm.to_dict(spec, p, joint_names=[f"j{k}" for k in range(n)]))
    spec2, p2 = jm.from_dict(yaml.safe_load(text))
    assert spec2 == spec
    for name in p:
        np.testing.assert_allclose(np.asarray(p2[name]), np.asarray(p[name]), rtol=1e-15)


def test_errors_name_the_field():
    with pytest.raises(ValueError, match="coulomb='coulomb'"):
        jm.JointModel(coulomb="coulomb")
    with pytest.raises(ValueError, match="coulomb_velocity"):
        jm.JointModel(coulomb_velocity=0.0)
    spec = jm.JointModel(coulomb="identified_smoothing")
    with pytest.raises(ValueError, match="lacks \\['vc'\\]"):
        jm.joint_torque(spec, {"fv": jnp.ones(2), "fc": jnp.ones(2)}, jnp.ones((3, 2)))
    with pytest.raises(ValueError, match="expected > 0"):
        jm.unconstrain(spec, {"fv": jnp.ones(2), "fc": jnp.ones(2), "vc": jnp.array([0.1, -1.0])})


# --- recovery from synthetic logs -------------------------------------------------------------------

def _synthetic(spec, truth, rate=50.0):
    """rrpr log whose torque is the frictionless rigid body plus ``_reference`` (noise-free)."""
    robot = _robot()
    rigid = robot.replace(viscous=jnp.zeros(robot.dof), coulomb=jnp.zeros(robot.dof))
    traj = fit_to_limits(rigid, random_fourier(rigid, 5, 10.0, seed=0), margin=0.1)
    data, _, _ = generate_data(rigid, traj, duration=10.0, rate=rate, seed=1)
    tau = data.tau + _reference(spec, truth, data.qd)
    W = np.asarray(stacked_regressor(rigid, data.q, data.qd, data.qdd))
    return rigid, W, tau.reshape(-1), data.qd


def _recover(spec, truth, start):
    rigid, W, y, qd = _synthetic(spec, truth)
    prior = np.asarray(robot_to_theta(rigid))
    # The rigid prior is the truth, held by a weak divergence (at 0 the links the data cannot see
    # drift along the physical boundary and the fit converges only linearly); no pull on the joint
    # parameters, so their start does not bias them.
    fit = fit_consistent_regularized(W, y, qd, rigid.dof, prior, joint_model=spec, regularization=1e-6,
                                     joint_regularization=0.0,
                                     prior_joint={k: jnp.asarray(v) for k, v in start.items()})
    assert fit.convergence.converged, fit.convergence.sentence()
    for name, value in truth.items():
        err = np.abs(fit.joint_params[name] - value) / np.maximum(np.abs(value), 1e-2)
        assert err.max() < RECOVERY_TOL, (name, fit.joint_params[name], value)


@pytest.mark.extended
def test_recovers_offset_and_identified_smoothing_velocity():
    spec = jm.JointModel(offset=True, coulomb="identified_smoothing")
    truth = dict(offset=np.array([0.3, -0.2, 1.5, -0.05]), fv=np.array([0.1, 0.2, 2.0, 0.02]),
                 fc=np.array([0.5, 0.4, 3.0, 0.1]), vc=np.array([0.05, 0.1, 0.02, 0.08]))
    start = dict(truth, offset=np.zeros(4), vc=np.full(4, 0.2), fc=np.full(4, 0.2), fv=np.full(4, 0.5))
    _recover(spec, truth, start)


@pytest.mark.extended
def test_recovers_stribeck():
    spec = jm.JointModel(offset=False, coulomb="stribeck")
    truth = dict(fv=np.array([0.1, 0.2, 2.0, 0.02]), fc=np.array([0.5, 0.4, 3.0, 0.1]),
                 fs=np.array([0.9, 0.6, 4.0, 0.2]), vc=np.array([0.02, 0.03, 0.01, 0.02]),
                 vs=np.array([0.2, 0.3, 0.15, 0.25]))
    start = dict(truth, fs=truth["fc"], vc=np.full(4, 0.05), vs=np.full(4, 0.4))
    _recover(spec, truth, start)


@pytest.mark.extended
def test_recovers_gaz_sigmoid():
    spec = jm.JointModel(offset=True, viscous=False, coulomb="gaz_sigmoid")
    truth = dict(offset=np.array([0.3, -0.2, 1.5, -0.05]), phi1=np.array([1.0, 0.8, 6.0, 0.3]),
                 phi2=np.array([5.1, 9.0, 10.1, 17.0]), phi3=np.array([0.04, 0.026, -0.046, -0.021]))
    start = dict(truth, offset=np.zeros(4), phi2=np.full(4, 4.0), phi3=np.zeros(4), phi1=np.full(4, 0.5))
    _recover(spec, truth, start)

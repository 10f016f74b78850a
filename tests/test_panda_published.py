"""Gaz et al.'s published Panda model as this repository stores it (configs/sysid/models/panda_gaz2019*.yaml).

References:

* the friction file's sigmoid, against its formula written out here and the limits the formula implies;
* the rigid body, against values printed by Gaz et al.'s own generated code
  (``cpp/panda_dyn_model_example/src/GravityVector.cpp`` and ``MassMatrix.cpp`` of
  github.com/marcocognetti/FrankaEmikaPandaDynModel, commit 24d85ce), compiled with g++ outside this
  repository and run at the three configurations below. These values come from their code, not from jaxarm.
"""

from __future__ import annotations

import importlib.util
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

import jaxarm

MODELS = Path(__file__).resolve().parents[1] / "configs" / "sysid" / "models"
BENCH = Path(__file__).resolve().parents[1] / "bench" / "panda_published_models.py"

# q [rad]: Franka's ready pose, the first sample of Gaz et al.'s excitation log, and one more.
_Q = np.array([
    [0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4],
    [-0.9584, 0.5622, -1.4576, -2.2141, -2.5711, 3.0661, -0.164597],
    [0.5, -0.3, 1.0, -2.0, -1.0, 1.2, 0.8],
])
# Their GravityVector(q) [N m] and the diagonal of their MassMatrix(q) [kg m^2] at _Q, printed by
# their compiled code with %.10g.
_THEIR_G = np.array([
    [0.0, -1.738756837, -0.6682579274, 18.52397994, 0.7158143236, 1.671367932, 1.219131346e-18],
    [0.0, -14.37286451, -11.94417352, 12.93053268, -0.8080400304, 0.2540705207, -0.01867595817],
    [0.0, -5.273500924, -6.102393991, 17.89501337, -0.8258331399, 0.08073966772, 0.05625203995],
])
_THEIR_M_DIAG = np.array([
    [0.4354183289, 1.446832132, 0.86854062, 0.7845146214, 0.0094561226, 0.02619061938, 0.001272243011],
    [1.087644795, 0.6653878084, 0.8638233677, 0.6909062706, 0.01980266628, 0.02569246825, 0.001272243011],
    [0.9349334134, 1.137571028, 1.051094668, 0.751831462, 0.01339520784, 0.02615374614, 0.001272243011],
])
# panda_gaz2019.yaml reproduces their code to 1.0e-3 N m (g) and 1.1e-3 kg m^2 (M) at worst over 300
# configurations (docs/panda-published-models.md); the bundled panda (Tables VIII/IX) is 0.20 N m and
# 0.049 kg m^2 away at worst.
G_TOL, M_TOL = 2e-3, 2e-3


def _sigmoid(qd, phi1, phi2, phi3):
    return phi1 / (1.0 + np.exp(-phi2 * (qd + phi3))) - phi1 / (1.0 + np.exp(-phi2 * phi3))


def _friction() -> dict:
    spec = yaml.safe_load((MODELS / "panda_gaz2019_friction.yaml").read_text())
    return {k: np.asarray(spec[k], dtype=np.float64) for k in ("phi1", "phi2", "phi3")} | {
        "model": spec["model"], "source": spec["source"]}


def _gaz_robot():
    with warnings.catch_warnings():
        # The realisation violates the triangle inequality on links 2-7 (its header says why).
        warnings.simplefilter("ignore", jaxarm.PhysicalConsistencyWarning)
        return jaxarm.load_robot(str(MODELS / "panda_gaz2019.yaml"))


def test_friction_file_has_seven_finite_values_per_coefficient():
    f = _friction()
    assert f["model"] == "gaz_sigmoid"
    assert "Gaz" in f["source"] and "FrankaEmikaPandaDynModel" in f["source"]
    for key in ("phi1", "phi2", "phi3"):
        assert f[key].shape == (7,), key
        assert np.all(np.isfinite(f[key])), key
    assert np.all(f["phi1"] > 0) and np.all(f["phi2"] > 0)  # a step up, of positive slope
    # Table I's first and last columns, as a spot check of the transcription.
    np.testing.assert_array_equal(f["phi1"][[0, 6]], [0.54615, 0.56489])
    np.testing.assert_array_equal(f["phi3"][[2, 6]], [-0.04607, 0.0035526])


def test_sigmoid_zero_at_rest_monotone_and_odd_up_to_its_shift():
    f = _friction()
    phi1, phi2, phi3 = f["phi1"], f["phi2"], f["phi3"]
    spec = importlib.util.spec_from_file_location("panda_published_models", BENCH)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    qd = np.linspace(-3.0, 3.0, 6001)[:, None]
    tau = bench.gaz_sigmoid(qd, phi1, phi2, phi3)
    np.testing.assert_allclose(tau, _sigmoid(qd, phi1, phi2, phi3), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(bench.gaz_sigmoid(np.zeros(7), phi1, phi2, phi3), np.zeros(7))
    assert np.all(np.diff(tau, axis=0) >= 0)  # increasing: phi1, phi2 > 0 (flat only where float64 saturates)
    inner = np.abs(qd[:, 0]) <= 1.0
    assert np.all(np.diff(tau[inner], axis=0) > 0)  # strictly, away from saturation
    assert np.all(np.sign(tau[qd[:, 0] != 0]) == np.sign(qd[qd[:, 0] != 0]))  # opposes no motion
    # Saturation levels phi1 (1 - s) and -phi1 s, s = sigmoid(phi2 phi3): equal magnitudes only if phi3 = 0.
    s = 1.0 / (1.0 + np.exp(-phi2 * phi3))
    big = bench.gaz_sigmoid(np.array([[1e3], [-1e3]]), phi1, phi2, phi3)
    np.testing.assert_allclose(big, np.stack([phi1 * (1 - s), -phi1 * s]), rtol=1e-12)
    # Even part bounded by phi1 tanh(phi2 |phi3| / 2) (its limit as |qd| -> inf), zero if phi3 = 0.
    even = tau + tau[::-1]
    bound = phi1 * np.tanh(phi2 * np.abs(phi3) / 2)
    assert np.all(np.abs(even) <= bound * (1 + 1e-9))
    np.testing.assert_allclose(np.abs(even[-1]), bound, rtol=1e-3)
    odd_only = bench.gaz_sigmoid(qd, phi1, phi2, 0.0)
    np.testing.assert_allclose(odd_only, -odd_only[::-1], atol=1e-15)
    np.testing.assert_allclose(odd_only, phi1 / 2 * np.tanh(phi2 * qd / 2), atol=1e-14)


@pytest.mark.parametrize("k", range(3))
def test_panda_gaz2019_gravity_and_inertia_match_their_compiled_code(k):
    gaz, panda = _gaz_robot(), jaxarm.load_robot("panda")
    q = jnp.asarray(_Q[k])
    g = np.asarray(jaxarm.gravity_vector(gaz, q))
    np.testing.assert_allclose(g, _THEIR_G[k], rtol=0, atol=G_TOL, err_msg=f"g at q = {_Q[k]}")
    d = np.diag(np.asarray(jaxarm.mass_matrix(gaz, q)))
    np.testing.assert_allclose(d, _THEIR_M_DIAG[k], rtol=0, atol=M_TOL, err_msg=f"diag M at q = {_Q[k]}")
    # The reference separates the two parameter sets: the bundled panda misses it by far more.
    g_panda = np.asarray(jaxarm.gravity_vector(panda, q))
    assert np.abs(g_panda - _THEIR_G[k]).max() > 5 * G_TOL


def test_panda_gaz2019_shares_the_bundled_kinematics_and_has_no_friction():
    gaz, panda = _gaz_robot(), jaxarm.load_robot("panda")
    assert gaz.dof == 7
    q = jnp.asarray(_Q)
    pose = jax.vmap(lambda x, r=gaz: jaxarm.end_effector_pose(r, x))(q)
    pose_panda = jax.vmap(lambda x, r=panda: jaxarm.end_effector_pose(r, x))(q)
    np.testing.assert_allclose(np.asarray(pose), np.asarray(pose_panda), rtol=0, atol=1e-12)
    for field in ("viscous", "coulomb", "armature"):
        np.testing.assert_array_equal(np.asarray(getattr(gaz, field)), np.zeros(7), err_msg=field)
    np.testing.assert_allclose(np.asarray(gaz.gravity), [0.0, 0.0, -9.80665])
    with pytest.warns(jaxarm.PhysicalConsistencyWarning):  # documented: their pi_R-E is not consistent
        jaxarm.load_robot(str(MODELS / "panda_gaz2019.yaml"))

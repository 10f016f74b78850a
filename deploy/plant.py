"""The "real" robot of the loop: a physically consistent perturbation of the nominal model.

``perturbed_robot`` draws the model the plant is built from; what an engineer has before
identification is the nominal model, and the loop measures how far identification brings it
back to this one.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jaxarm.spatial import rotation_vector_matrix

__all__ = ["perturbed_robot"]


def perturbed_robot(robot, fraction: float = 0.3, seed: int = 0, *, friction_fraction: float | None = None,
                    rotation: float = 0.2, name: str | None = None):
    """A physically consistent copy of ``robot`` with every inertial parameter off by up to ``fraction``.

    Per link ``i`` (``u`` uniform in [-1, 1], drawn from ``numpy.random.default_rng(seed)``):

    * mass ``m (1 + fraction u)``;
    * each COM coordinate moves by ``fraction u rho``, ``rho = max(|c|, r_g)`` with the radius of
      gyration ``r_g = sqrt(tr(I_C) / (2 m))`` (a COM at the joint axis still moves);
    * the inertia about the COM through its second moments ``S = tr(I_C)/2 1 - I_C`` (the
      covariance of the mass distribution, positive semi-definite for any body): each principal
      second moment scaled by ``1 + fraction u``, the principal axes turned by a random angle of
      at most ``rotation`` [rad], and ``I_C = tr(S) 1 - S``. Any positive second moments give an
      inertia that meets the triangle inequality (``I_x + I_y - I_z = 2 s_z``), so the result is a
      rigid body whatever the draw.
    * armature, viscous and Coulomb friction ``x (1 + friction_fraction u)`` (default ``fraction``).

    Geometry, limits, gravity and the tool are unchanged (the same arm, other mass properties).

    Args:
        robot: a rigid model (no telescoping link).
        fraction: largest relative change of the inertial parameters, in [0, 1).
        seed: the draw.
        friction_fraction: largest relative change of armature and friction (default ``fraction``).
        rotation: largest rotation of each link's principal axes of inertia [rad].
        name: the new model's name (default ``<name>_perturbed``).

    Returns:
        A ``Robot`` (same dtype as ``robot``).

    Raises:
        ValueError: a fraction outside [0, 1), or a telescoping link.
    """
    ff = fraction if friction_fraction is None else friction_fraction
    for key, value in (("fraction", fraction), ("friction_fraction", ff)):
        if not (isinstance(value, (int, float)) and 0.0 <= value < 1.0):
            raise ValueError(f"perturbed_robot: {key}={value!r}; expected a number in [0, 1)")
    if any(robot.telescoping):
        raise ValueError(f"perturbed_robot: robot {robot.name!r} has a telescoping link; a rigid-body plant "
                         "cannot express it (use e.g. 'rrpr', not 'rrpr_seed')")
    rng = np.random.default_rng(seed)
    n = robot.dof
    u = lambda *shape: rng.uniform(-1.0, 1.0, shape)
    mass, com, inertia = (np.asarray(x, dtype=np.float64) for x in (robot.mass, robot.com, robot.inertia))
    new_mass = mass * (1.0 + fraction * u(n))
    new_com, new_inertia = com.copy(), inertia.copy()
    for i in range(n):
        I = inertia[i]
        r_g = np.sqrt(max(np.trace(I), 0.0) / (2.0 * mass[i])) if mass[i] > 0 else 0.0
        new_com[i] = com[i] + fraction * u(3) * max(np.linalg.norm(com[i]), r_g)
        S = 0.5 * np.trace(I) * np.eye(3) - I
        s, V = np.linalg.eigh(0.5 * (S + S.T))
        s = np.clip(s, 0.0, None) * (1.0 + fraction * u(3))
        direction = rng.standard_normal(3)
        R = rotation_vector_matrix(direction / np.linalg.norm(direction) * rotation * rng.uniform(0.0, 1.0))
        S_new = R @ V @ np.diag(s) @ V.T @ R.T
        new_inertia[i] = np.trace(S_new) * np.eye(3) - S_new
    scale = lambda x: np.asarray(x, dtype=np.float64) * (1.0 + ff * u(n))
    dtype = robot.mass.dtype
    f = lambda x: jnp.asarray(x, dtype=dtype)
    return robot.replace(mass=f(new_mass), com=f(new_com), inertia=f(new_inertia),
                         armature=f(scale(robot.armature)), viscous=f(scale(robot.viscous)),
                         coulomb=f(scale(robot.coulomb)), name=name or f"{robot.name}_perturbed")

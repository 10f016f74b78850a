"""The MuJoCo adapter: the plant the controllers act on, MuJoCo running ``jaxarm.to_mjcf(robot)``.

With a real arm, ``MujocoPlant`` is what gets replaced: the loop only calls ``data``, ``applied``
and ``step``.
"""

from __future__ import annotations

import numpy as np

from jaxarm.mjcf import to_mjcf

__all__ = ["MujocoPlant"]


def _mujoco():
    try:
        import mujoco
    except ModuleNotFoundError:
        raise ModuleNotFoundError("jaxarm.deploy needs 'mujoco' (the plant), which is not installed. "
                                  'Install it with: pip install mujoco  (or pip install "jaxarm[dev]")') from None
    return mujoco


class MujocoPlant:
    """The stand-in for the real arm: MuJoCo running ``jaxarm.to_mjcf(robot)``.

    Joint damping, ``frictionloss`` (the Coulomb coefficient as MuJoCo's dry-friction
    constraint), ``armature``, joint-range constraints and the actuators' effort clipping
    (``ctrlrange``) are MuJoCo's; so is the integrator.

    Args:
        robot: the model the plant is built from (the "true" model).
        timestep: MuJoCo's step [s].
        integrator: one of ``jaxarm.mjcf.MJCF_INTEGRATORS``.

    Raises:
        ModuleNotFoundError: mujoco is not installed (the message says how to install it).
    """

    def __init__(self, robot, *, timestep: float = 1e-3, integrator: str = "implicitfast"):
        mujoco = _mujoco()
        self.robot = robot
        self.timestep = float(timestep)
        self.integrator = integrator
        self.xml = to_mjcf(robot, timestep=timestep, integrator=integrator, eulerdamp=True)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.effort_limit = np.asarray(robot.effort_limit, dtype=np.float64)
        self._mujoco = mujoco

    def data(self, q, qd=None):
        """A fresh ``MjData`` at joint positions ``q`` and velocities ``qd`` (default 0), (n,) each."""
        d = self._mujoco.MjData(self.model)
        d.qpos[:] = np.asarray(q, dtype=np.float64)
        d.qvel[:] = 0.0 if qd is None else np.asarray(qd, dtype=np.float64)
        self._mujoco.mj_forward(self.model, d)
        return d

    def applied(self, tau) -> np.ndarray:
        """(n,) the effort the actuators apply for a command ``tau`` (clipped to the effort limits)."""
        return np.clip(np.asarray(tau, dtype=np.float64), -self.effort_limit, self.effort_limit)

    def step(self, data, tau, nstep: int = 1) -> None:
        """Hold the command ``tau`` (n,) for ``nstep`` MuJoCo steps, advancing ``data`` in place."""
        data.ctrl[:] = np.asarray(tau, dtype=np.float64)
        self._mujoco.mj_step(self.model, data, nstep=int(nstep))

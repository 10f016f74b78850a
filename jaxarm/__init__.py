"""jaxarm: differentiable, batched robot-arm dynamics derived from the Lagrangian of a DH table or URDF.

The public API, in the order data flows: model -> kinematics -> Lagrangian -> dynamics.
"""

from jaxarm.robot import Robot, RobotSpecError, SingularMassMatrixError
from jaxarm.errors import (
    ArgumentError,
    CheckpointError,
    ConfigError,
    JaxarmError,
    LogFormatError,
    UntrustedCacheError,
)
from jaxarm.model_io import (
    PhysicalConsistencyWarning,
    SingularMassMatrixWarning,
    list_robots,
    load_robot,
    robot_from_dict,
    robot_to_dict,
    sample_configurations,
)
from jaxarm.kinematics import (
    com_positions,
    end_effector_pose,
    end_effector_position,
    forward_kinematics,
    geometric_jacobian,
    joint_placements,
    link_transform,
    to_world,
)
from jaxarm.dynamics import (
    bias_force,
    christoffel_symbols,
    coriolis_force,
    coriolis_matrix,
    forward_dynamics,
    friction_torque,
    gravity_vector,
    inverse_dynamics,
    kinetic_energy,
    lagrangian,
    mass_matrix,
    potential_energy,
)
from jaxarm.sim import (
    INTEGRATORS,
    SimState,
    StiffLimitWarning,
    acceleration,
    init_state,
    batched_rollout,
    rollout,
    rollout_closed_loop,
    step,
)
from jaxarm.simulator import RobotStructure, Simulator, StructureMismatchError
from jaxarm.stepper import Stepper
from jaxarm.mjcf import to_mjcf
from jaxarm.urdf import LockedJointWarning, URDFSpecWarning, load_urdf, urdf_to_dict
from jaxarm.sharding import batch_mesh, shard_batch, sharded_rollout
from jaxarm import controllers

__all__ = [
    "Robot", "RobotSpecError", "SingularMassMatrixError",
    "JaxarmError", "ArgumentError", "CheckpointError", "ConfigError", "LogFormatError", "UntrustedCacheError",
    "PhysicalConsistencyWarning", "SingularMassMatrixWarning",
    "list_robots", "load_robot", "robot_from_dict", "robot_to_dict", "sample_configurations",
    "load_urdf", "urdf_to_dict", "LockedJointWarning", "URDFSpecWarning",
    "forward_kinematics", "joint_placements", "link_transform", "end_effector_pose", "end_effector_position",
    "com_positions", "geometric_jacobian", "to_world",
    "kinetic_energy", "potential_energy", "lagrangian", "mass_matrix", "christoffel_symbols",
    "coriolis_matrix", "coriolis_force", "gravity_vector", "friction_torque", "bias_force",
    "inverse_dynamics", "forward_dynamics",
    "SimState", "StiffLimitWarning", "INTEGRATORS", "init_state", "acceleration", "step",
    "rollout", "batched_rollout", "rollout_closed_loop", "Simulator", "Stepper", "RobotStructure", "StructureMismatchError", "controllers", "to_mjcf",
    "batch_mesh", "shard_batch", "sharded_rollout",
]

__version__ = "0.1.0"

# `gymnasium.make("jaxarm/Reach-v0")` works once jaxarm is imported, and this imports no Gymnasium:
# the ids are registered now if Gymnasium is imported, else right after its import (jaxarm.envs).
from jaxarm.envs import register_envs_lazily as _register_envs_lazily

_register_envs_lazily()

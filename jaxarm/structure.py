"""A robot's *structure*: what the fast simulator may fold into its compiled program.

A program that closes over a robot lets XLA fold every constant of it (the zeros of a DH table,
``sin``/``cos`` of ``alpha = +-90 deg``); a program that takes the robot as an argument (as the
environments, sysid, domain randomisation and every JAX trainer do) folds nothing, and on XLA:CPU
the two differ by an order of magnitude. ``RobotStructure`` makes the folding explicit
(MJX's ``put_model`` rule): recorded once on the host from a concrete
robot, it lists the entries that are *structural*:

* exact zeros of the geometry (``dh_a``, ``dh_d``, ``placement_xyz``), the inertials (``mass``,
  ``com``, ``inertia`` -- typically the products of inertia --, the telescoping coefficients),
  ``armature``, ``viscous``, ``coulomb`` and ``gravity``;
* entries of ``placement_rotation`` and ``joint_axis`` equal to 0, +1 or -1;
* DH angles (``dh_alpha``, ``dh_theta``) that are multiples of pi/2 to within 4 ulp, whose
  ``sin``/``cos`` become exact 0/+-1 (they differ from ``jnp.sin``/``jnp.cos`` of the rounded
  angle by that rounding: 6e-17 in float64, 4e-8 in float32);
* infinite limits (``q_lower = -inf``, ``q_upper = inf``, ``effort_limit = inf``): no contact or
  clip is computed for that joint.

Everything else (every non-zero mass, inertia, COM, length, friction, finite limit, armature,
gravity, ``coulomb_velocity``) stays a traced value read from the robot passed at call time, so
changing it never recompiles. Changing a structural entry (a zero that becomes non-zero, an angle
that leaves its multiple of pi/2, a limit that becomes finite) would make the compiled program
wrong, so it is detected: ``check`` raises ``StructureMismatchError`` naming the field and entry
for a concrete robot, and ``matches`` is the same test as a traced boolean (the simulator marks
such arms diverged and their state NaN: never a silent wrong answer). Build a new structure (a new
``jaxarm.Simulator``) for the new pattern, or ``exclude`` the fields you vary through zero.

``view(robot)`` gives the row path its entries: Python numbers where the structure has a constant
(which ``jaxarm.kinematics``' row products and ``jaxarm.physics`` skip), traced 0-d values
elsewhere. ``RobotStructure.generic(robot)`` specialises nothing.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Tuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxarm.robot import Robot

__all__ = ["RobotStructure", "StructureMismatchError", "SPECIALISABLE_FIELDS"]

# field -> which values are structural
_KINDS = {
    "dh_a": "zero", "dh_d": "zero", "dh_alpha": "angle", "dh_theta": "angle",
    "placement_xyz": "zero", "placement_rotation": "unit", "joint_axis": "unit",
    "mass": "zero", "com": "zero", "inertia": "zero", "com_per_q": "zero", "inertia_per_q2": "zero",
    "armature": "zero", "viscous": "zero", "coulomb": "zero", "gravity": "zero",
    "q_lower": "-inf", "q_upper": "inf", "effort_limit": "inf",
}
SPECIALISABLE_FIELDS = tuple(_KINDS)
# fields the row path reads (the specialisable ones and coulomb_velocity, always traced)
_VIEW_FIELDS = SPECIALISABLE_FIELDS + ("coulomb_velocity",)
_STATIC = ("joint_types", "convention", "telescoping", "singular_joints")
_HALF_PI = math.pi / 2
_ANGLE_ULPS = 4.0


class StructureMismatchError(ValueError):
    """A robot's structural entries differ from those a simulator was built for."""


def _angle_tolerance(dtype, k):
    return _ANGLE_ULPS * float(np.finfo(dtype).eps) * max(1.0, abs(k) * _HALF_PI)


def _constant_of(kind, value, dtype):
    """The structural constant ``value`` stands for, or None."""
    if kind == "zero":
        return 0.0 if value == 0.0 else None
    if kind == "unit":
        return float(value) if value in (0.0, 1.0, -1.0) else None
    if kind in ("inf", "-inf"):
        target = math.inf if kind == "inf" else -math.inf
        return target if value == target else None
    if not math.isfinite(value):  # angle
        return None
    k = round(value / _HALF_PI)
    if abs(value - k * _HALF_PI) <= _angle_tolerance(dtype, k):
        return k * _HALF_PI
    return None


def _format(value):
    if value in (math.inf, -math.inf):
        return "inf" if value > 0 else "-inf"
    k = value / _HALF_PI
    if value != 0.0 and abs(k - round(k)) < 1e-12:
        return f"{round(k)}*pi/2"
    return repr(float(value))


def _concrete(robot: Robot, caller: str):
    leaves = jax.tree.leaves(robot)
    if any(isinstance(leaf, jax.core.Tracer) for leaf in leaves):
        raise TypeError(f"{caller}: the robot is traced (inside jit/vmap/grad); a RobotStructure is recorded on "
                        "the host from concrete values -- build it (or the Simulator) outside the transformation")


@dataclasses.dataclass(frozen=True)
class RobotStructure:
    """The static structure of a robot plus its structural constants (hashable: a jit static argument).

    Attributes:
        joint_types, convention, telescoping, singular_joints: the robot's static fields.
        constants: per field, ``(flat_index, value)`` pairs of its structural entries.
        shapes: per field, the array shape the structure was recorded for.
        name: the model's name (messages only; not compared).
    """

    joint_types: Tuple[str, ...]
    convention: str
    telescoping: Tuple[bool, ...]
    singular_joints: Tuple[int, ...]
    constants: Tuple[Tuple[str, Tuple[Tuple[int, float], ...]], ...]
    shapes: Tuple[Tuple[str, Tuple[int, ...]], ...]
    name: str = dataclasses.field(default="robot", compare=False)

    def __hash__(self):  # cached: the structure is a jit static argument, hashed on every call
        try:
            return self.__dict__["_hash"]
        except KeyError:
            value = hash((self.joint_types, self.convention, self.telescoping, self.singular_joints,
                          self.constants, self.shapes))
            object.__setattr__(self, "_hash", value)
            return value

    @property
    def dof(self) -> int:
        return len(self.joint_types)

    @property
    def is_specialised(self) -> bool:
        """True when at least one entry is folded."""
        return any(pairs for _, pairs in self.constants)

    @classmethod
    def of(cls, robot: Robot, *, exclude=()) -> "RobotStructure":
        """Record the structure of a concrete ``robot`` (host side).

        Args:
            exclude: field names never specialised (e.g. ``("mass",)`` to fit a mass that starts at 0).
        """
        _concrete(robot, "RobotStructure.of")
        unknown = sorted(set(exclude) - set(SPECIALISABLE_FIELDS))
        if unknown:
            raise ValueError(f"RobotStructure.of: exclude={tuple(exclude)!r} names unknown fields {unknown}; "
                             f"expected names from {list(SPECIALISABLE_FIELDS)}")
        constants, shapes = [], []
        for field in SPECIALISABLE_FIELDS:
            array = np.asarray(getattr(robot, field))
            shapes.append((field, array.shape))
            pairs = []
            if field not in exclude:
                for flat, value in enumerate(array.reshape(-1).tolist()):
                    constant = _constant_of(_KINDS[field], value, array.dtype)
                    if constant is not None:
                        pairs.append((flat, constant))
            constants.append((field, tuple(pairs)))
        return cls(joint_types=tuple(robot.joint_types), convention=robot.convention,
                   telescoping=tuple(robot.telescoping), singular_joints=tuple(robot.singular_joints),
                   constants=tuple(constants), shapes=tuple(shapes), name=robot.name)

    @classmethod
    def generic(cls, robot: Robot, robot_axis=None) -> "RobotStructure":
        """The structure with nothing folded: every value is read from the robot at call time
        (``robot_axis=0``: the robot's fields carry a leading per-arm axis, left out of the shapes)."""
        skip = 0 if robot_axis is None else 1
        shapes = tuple((f, tuple(np.shape(getattr(robot, f)))[skip:]) for f in SPECIALISABLE_FIELDS)
        return cls(joint_types=tuple(robot.joint_types), convention=robot.convention,
                   telescoping=tuple(robot.telescoping), singular_joints=tuple(robot.singular_joints),
                   constants=tuple((f, ()) for f in SPECIALISABLE_FIELDS), shapes=shapes, name=robot.name)

    def count(self) -> dict:
        """Number of folded entries per field (fields with none left out)."""
        return {f: len(pairs) for f, pairs in self.constants if pairs}

    # ---- checks ----------------------------------------------------------------------------------
    def _static_mismatches(self, robot: Robot, robot_axis):
        problems = []
        for field in _STATIC:
            mine, theirs = getattr(self, field), getattr(robot, field)
            if isinstance(mine, tuple):
                theirs = tuple(theirs)
            if mine != theirs:
                problems.append(f"{field}: built for {mine!r}, got {theirs!r}")
        for field, shape in self.shapes:
            got = tuple(np.shape(getattr(robot, field)))
            got = got if robot_axis is None else got[1:]
            if got != tuple(shape):
                problems.append(f"{field}: built for shape {tuple(shape)}, got {got}"
                                + ("" if robot_axis is None else " after the robot axis"))
        return problems

    def mismatches(self, robot: Robot, robot_axis=None) -> list:
        """Host-side list of human-readable differences between ``robot`` and this structure."""
        problems = self._static_mismatches(robot, robot_axis)
        if problems:
            return problems
        for field, pairs in self.constants:
            if not pairs:
                continue
            array = np.asarray(getattr(robot, field))
            shape = array.shape if robot_axis is None else array.shape[1:]
            flat = array.reshape((1, -1) if robot_axis is None else (array.shape[0], -1))
            for index, value in pairs:
                bad = ~self._entry_ok(field, flat[:, index], value, array.dtype, np)
                if bad.any():
                    entry = ", ".join(str(int(i)) for i in np.unravel_index(index, shape))
                    arms = "" if robot_axis is None else f" (arms {np.flatnonzero(bad).tolist()[:5]})"
                    problems.append(f"{field}[{entry}]: the simulator was built with it fixed at {_format(value)} "
                                    f"(a structural constant), got {float(flat[bad, index][0])!r}{arms}")
        return problems

    @staticmethod
    def _entry_ok(field, got, value, dtype, xp):
        if _KINDS[field] == "angle":
            k = round(value / _HALF_PI)
            return xp.abs(got - value) <= _angle_tolerance(dtype, k)
        return got == value

    def check(self, robot: Robot, caller: str = "simulator", robot_axis=None) -> None:
        """Raise ``StructureMismatchError`` if ``robot`` does not fit this structure.

        Static fields and shapes are checked always (they are static even under a trace); the
        structural values only when the robot is concrete (traced, see ``matches``).
        """
        problems = self._static_mismatches(robot, robot_axis)
        if not problems and not any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(robot)):
            problems = self.mismatches(robot, robot_axis)
        if problems:
            raise StructureMismatchError(
                f"{caller}: robot {robot.name!r} does not have the structure the simulator was built for "
                f"(robot {self.name!r}): " + "; ".join(problems) + ". Build a new simulator for it "
                "(jaxarm.Simulator(robot, ...)), or exclude the fields you vary through these values "
                "(jaxarm.Simulator(robot, exclude=(...)))")

    def matches(self, robot: Robot) -> jax.Array:
        """() bool, traceable: every structural entry of ``robot`` (one arm) has its recorded value."""
        ok = jnp.asarray(True)
        for field, pairs in self.constants:
            if not pairs:
                continue
            array = getattr(robot, field)
            got = jnp.reshape(array, (-1,))[np.array([i for i, _ in pairs])]
            want = np.array([v for _, v in pairs])
            if _KINDS[field] == "angle":
                tol = np.array([_angle_tolerance(array.dtype, round(v / _HALF_PI)) for _, v in pairs])
                ok = ok & jnp.all(jnp.abs(got - want.astype(array.dtype)) <= tol.astype(array.dtype))
            else:
                ok = ok & jnp.all(got == want.astype(array.dtype))
        return ok

    # ---- the row path's entries ----------------------------------------------------------------------
    def view(self, robot: Robot) -> "RobotRows":
        """The entries the row path reads: structural constants as Python numbers, the rest from ``robot``."""
        return RobotRows(self, robot)


class RobotRows:
    """A robot's fields as object arrays of scalars for the row path (``jaxarm._fast``).

    ``rows.mass[k]``, ``rows.com[k, i]``, ``rows.placement_rotation[i, r, c]`` ... are Python numbers
    where the structure folds the entry and 0-d traced values elsewhere; ``joint_types``,
    ``convention``, ``telescoping`` and ``dof`` are the static fields. It reads like a ``Robot`` to
    ``jaxarm.kinematics.joint_transform_rows``.
    """

    def __init__(self, structure: RobotStructure, robot: Robot):
        self._robot = robot
        self._constants = dict(structure.constants)
        self.joint_types = structure.joint_types
        self.convention = structure.convention
        self.telescoping = structure.telescoping
        self.name = structure.name
        self.dtype = robot.mass.dtype

    @property
    def dof(self) -> int:
        return len(self.joint_types)

    def __getattr__(self, field):
        if field.startswith("_") or field not in _VIEW_FIELDS:
            raise AttributeError(field)
        array = getattr(self._robot, field)
        constants = dict(self._constants.get(field, ()))
        shape = tuple(np.shape(array))
        if shape == ():
            entries = constants.get(0, array)
        else:
            entries = np.empty(shape, dtype=object)
            flat = entries.reshape(-1)
            for index in range(flat.size):
                flat[index] = constants[index] if index in constants else array[np.unravel_index(index, shape)]
        self.__dict__[field] = entries  # cached: built once per trace
        return entries

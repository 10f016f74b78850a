"""Robot models from YAML files and dicts: schema, validation and the bundled models.

The schema is documented in ``docs/robot-yaml.md``. In YAML and dicts, angles are
in degrees (as DH tables are printed); the Python API is in radians. Every
rule is checked on the host when the model is built, and a failure raises
``RobotSpecError`` naming the field, echoing its value and saying what was expected.

One idea, the robot-YAML schema, over ~700 lines: reading it (``robot_from_dict``, ``load_robot``,
``load_yaml`` with its alias budget), checking it (the same rules for ``Robot.replace``:
``check_robot_values``) and writing it (``robot_to_dict``) are the schema's three directions and
must agree on every field. Other file formats register a reader (``register_file_reader``;
``jaxarm.urdf`` registers ``.urdf``) so that this module imports none of them.
"""

from __future__ import annotations

import math
import numbers
import os
import warnings
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import jax
import jax.numpy as jnp
import numpy as np
import yaml

from jaxarm._xla import ONE_OFF
from jaxarm.errors import short_repr
from jaxarm.inertia_order import YAML_INERTIA_ORDER, inertia6_from_matrix, inertia_matrix_from6
from jaxarm.joint_ranges import joint_ranges
from jaxarm.robot import Robot, RobotSpecError
from jaxarm.spatial import matrix_rpy, rpy_matrix  # noqa: F401 (also importable from here, as before)

__all__ = [
    "load_robot",
    "robot_from_dict",
    "robot_to_dict",
    "list_robots",
    "PhysicalConsistencyWarning",
    "SingularMassMatrixWarning",
    "sample_configurations",
    "load_yaml",
    "YAML_ALIAS_BUDGET",
    "check_robot_values",
    "register_file_reader",
]


class PhysicalConsistencyWarning(UserWarning):
    """Inertial values that cannot belong to a real rigid body: an inertia that violates the
    triangle inequality (the loader), or a negative mass, a non-positive-semi-definite inertia or
    a negative friction given to ``Robot.replace`` (which an estimate may legitimately have)."""


class SingularMassMatrixWarning(UserWarning):
    """The model loads, but its mass matrix is singular: forward dynamics will refuse it."""


_TOP_KEYS = {"name", "source", "notes", "convention", "gravity", "base", "tool",
             "coulomb_velocity", "links"}
_REQUIRED_TOP = {"links"}
_LINK_KEYS = {"name", "joint", "dh", "placement", "mass", "com", "inertia", "telescoping", "armature",
              "viscous", "coulomb", "limits", "velocity_limit", "effort_limit", "notes"}
_REQUIRED_LINK = {"joint", "mass"}
_DH_KEYS = {"a", "alpha", "d", "theta"}
_PLACEMENT_KEYS = {"xyz", "rpy", "axis"}
_TELESCOPING_KEYS = {"com_per_q", "inertia_per_q2"}
_POSE_KEYS = {"xyz", "rpy"}
_JOINT_TYPES = ("R", "P")
_CONVENTIONS = ("standard", "modified", "placement")
_AXIS_TOL = 1e-12
_SYMMETRY_TOL = 1e-9
_PSD_TOL = 1e-12


YAML_ALIAS_BUDGET = 10_000
"""Most YAML nodes that aliases (``*name``) may add to a document, counted as expanded."""


class _BoundedLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that counts the nodes each alias adds once expanded and stops past a
    budget: a few hundred bytes of nested aliases (a "billion laughs" document) would otherwise
    become a structure whose every walk or ``repr`` costs gigabytes."""

    budget = YAML_ALIAS_BUDGET

    def __init__(self, stream):
        super().__init__(stream)
        self._expanded = 0
        self._sizes: dict[int, int] = {}

    def _size(self, node) -> int:
        """Nodes of ``node`` with aliases expanded (memoised: linear in the distinct nodes)."""
        key = id(node)
        if key not in self._sizes:
            self._sizes[key] = 1  # a recursive alias counts once while it is being sized
            if isinstance(node, yaml.SequenceNode):
                size = 1 + sum(self._size(child) for child in node.value)
            elif isinstance(node, yaml.MappingNode):
                size = 1 + sum(self._size(k) + self._size(v) for k, v in node.value)
            else:
                size = 1
            self._sizes[key] = size
        return self._sizes[key]

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            if event.anchor in self.anchors:
                self._expanded += self._size(self.anchors[event.anchor])
                if self._expanded > self.budget:
                    raise _AliasBudgetExceeded(
                        f"YAML aliases (*{short_repr(event.anchor, 40)[1:-1]} at line {event.start_mark.line + 1}) "
                        f"expand to more than {self.budget} nodes; expected a model or config without "
                        "deeply nested anchors and aliases (a few hundred bytes of them can expand to gigabytes)")
        return super().compose_node(parent, index)


class _AliasBudgetExceeded(yaml.YAMLError):
    pass


def load_yaml(text: str, origin: str, error: type[Exception] = RobotSpecError):
    """``yaml.safe_load(text)`` with a bounded alias expansion and bounded error messages.

    The one YAML reader of robot models and training configs: no Python objects are built
    (``SafeLoader``), aliases may add at most ``YAML_ALIAS_BUDGET`` nodes, and a syntax error's
    message is cut so a hostile one-line file cannot make it huge.

    Args:
        text: the document.
        origin: how the message names the source (a path or "bundled model 'rrpr'").
        error: the exception type to raise (``RobotSpecError``, ``ConfigError``).

    Raises:
        error: ``"{origin}: not valid YAML: ..."`` or the alias budget's message.
    """
    try:
        return yaml.load(text, Loader=_BoundedLoader)  # noqa: S506 (a SafeLoader subclass)
    except _AliasBudgetExceeded as err:
        raise error(f"{origin}: {err}") from None
    except yaml.YAMLError as err:
        message = " ".join(str(err).replace('in "<unicode string>", ', "").split())
        if len(message) > 600:
            message = message[:600] + " ..."
        raise error(f"{origin}: not valid YAML: {message}") from None


def _models_dir():
    return resources.files("jaxarm") / "models"


def list_robots() -> list[str]:
    """Names of the bundled robot models."""
    return sorted(p.name[: -len(".yaml")] for p in _models_dir().iterdir() if p.name.endswith(".yaml"))


_MODEL_SUFFIXES = (".yaml", ".yml", ".urdf")

# Readers of robot files that are not YAML, by lower-case suffix. An adapter registers its reader
# when it is imported (jaxarm.urdf: ".urdf"; `import jaxarm` imports it), so that this module, which
# the adapters build on, imports none of them.
_FILE_READERS: dict = {}


def register_file_reader(suffix: str, reader) -> None:
    """Make ``load_robot(path)`` read files ending in ``suffix`` (e.g. ``".urdf"``) with
    ``reader(path, check_mass_matrix=...) -> Robot``.

    Raises:
        ValueError: ``suffix`` does not start with a dot or is a YAML suffix.
    """
    suffix = suffix.lower()
    if not suffix.startswith(".") or suffix in (".yaml", ".yml"):
        raise ValueError(f"register_file_reader: suffix={suffix!r}; expected a non-YAML file suffix such as '.urdf'")
    _FILE_READERS[suffix] = reader


def load_robot(name_or_path: str | Path, *, check_mass_matrix: bool = True) -> Robot:
    """Load a bundled model by name (``"rrpr"``), a robot YAML file or a URDF file by path.

    A name is looked up only among the bundled models; anything else is read only as an
    explicit path, never by joining a name onto the models folder (``"../../x"`` does not walk
    out of it).

    Args:
        name_or_path: a name from ``list_robots()``; or a path: a ``pathlib.Path``, or a string
            with a path separator or ending in ``.yaml`` / ``.yml`` / ``.urdf`` (``.urdf``:
            ``jaxarm.load_urdf`` with its default base and tip links; anything else is read as
            robot YAML). A file without a suffix in the current folder is ``"./name"``.
        check_mass_matrix: sample D(q) inside the limits and record joints that move
            no inertia (see ``robot_from_dict``).

    Raises:
        RobotSpecError: an unknown name (listing the bundled ones), a path that is not a file,
            invalid YAML (or aliases past ``YAML_ALIAS_BUDGET``), or an invalid model.
    """
    if not isinstance(name_or_path, (str, Path)):
        raise RobotSpecError(f"load_robot: name_or_path = {short_repr(name_or_path)} "
                             f"({type(name_or_path).__name__}); expected a bundled name from "
                             f"{list_robots()} or a path (str or pathlib.Path)")
    text_form = str(name_or_path)
    path = Path(name_or_path)
    is_path = (isinstance(name_or_path, Path) or path.suffix.lower() in _MODEL_SUFFIXES
               or "/" in text_form or (os.sep != "/" and os.sep in text_form)
               or (os.altsep is not None and os.altsep in text_form))
    if not is_path:
        if text_form not in list_robots():
            raise RobotSpecError(
                f"unknown robot {short_repr(text_form)}: not a bundled model (choose from {list_robots()}); "
                "a file is read only as a path (ending in .yaml, .yml or .urdf, or containing a '/')")
        bundled = _models_dir() / f"{text_form}.yaml"
        text, origin = bundled.read_text(), f"bundled model {text_form!r}"
    else:
        if not path.is_file():
            raise RobotSpecError(
                f"robot file {short_repr(text_form)} does not exist (or is not a file); expected a path to "
                f"a robot YAML or URDF file, or a bundled model name from {list_robots()}")
        reader = _FILE_READERS.get(path.suffix.lower())
        if reader is not None:  # .urdf: jaxarm.load_urdf with its default base and tip links
            return reader(path, check_mass_matrix=check_mass_matrix)
        origin = short_repr(str(path))[1:-1]
        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as err:
            raise RobotSpecError(f"robot file {origin}: cannot be read as text ({type(err).__name__}); "
                                 "expected a robot YAML file") from None
    spec = load_yaml(text, origin, RobotSpecError)
    return robot_from_dict(spec, check_mass_matrix=check_mass_matrix, origin=origin)


def _fail(origin, field, value, expected):
    raise RobotSpecError(f"{origin}: {field} = {short_repr(value)}: expected {expected}")


def _check_keys(origin, field, mapping, allowed, required=()):
    if not isinstance(mapping, Mapping):
        _fail(origin, field, mapping, "a mapping")
    unknown = sorted((k for k in mapping if k not in allowed), key=str)
    if unknown:
        raise RobotSpecError(
            f"{origin}: {field} has unknown key(s) {short_repr(unknown)}; allowed keys are {sorted(allowed)}"
        )
    missing = sorted(set(required) - set(mapping))
    if missing:
        raise RobotSpecError(f"{origin}: {field} is missing required key(s) {missing}")


def _number(origin, field, value, *, finite=True):
    if isinstance(value, str):
        # PyYAML (YAML 1.1) reads exponents without a dot (1e-3) and the .inf spellings as strings.
        try:
            value = float(value.strip().lower().replace(".inf", "inf"))
        except ValueError:
            _fail(origin, field, value, "a number")
    elif isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        _fail(origin, field, value, "a number")  # numbers.Real admits numpy scalars too
    value = float(value)
    if math.isnan(value) or (finite and math.isinf(value)):
        _fail(origin, field, value, "a finite number")
    return value


def _vector(origin, field, value, length):
    if isinstance(value, np.ndarray):  # dicts built in Python may carry arrays
        value = value.tolist()
    if not isinstance(value, (list, tuple)) or len(value) != length:
        _fail(origin, field, value, f"a list of {length} numbers")
    return np.array([_number(origin, f"{field}[{k}]", v) for k, v in enumerate(value)])


def _inertia_matrix(origin, field, value):
    """3x3 list, or 6 numbers [ixx, iyy, izz, ixy, ixz, iyz] (``jaxarm.inertia_order.YAML_INERTIA_ORDER``)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)) and len(value) == 6 and not isinstance(value[0], (list, tuple)):
        return inertia_matrix_from6(_vector(origin, field, value, 6), YAML_INERTIA_ORDER)
    if (not isinstance(value, (list, tuple)) or len(value) != 3
            or any(not isinstance(row, (list, tuple)) or len(row) != 3 for row in value)):
        _fail(origin, field, value, "a 3x3 matrix or 6 numbers [ixx, iyy, izz, ixy, ixz, iyz]")
    matrix = np.array([[_number(origin, f"{field}[{r}][{c}]", value[r][c]) for c in range(3)]
                       for r in range(3)])
    scale = max(1.0, float(np.abs(matrix).max()))
    if np.abs(matrix - matrix.T).max() > _SYMMETRY_TOL * scale:
        _fail(origin, field, value, "a symmetric matrix")
    return 0.5 * (matrix + matrix.T)  # exactly symmetric, as the 6-number form is


# The value rules of a model, one definition each: the loader applies them to YAML values (and
# echoes the value as written), ``check_robot_values`` to a Robot's arrays (``Robot.replace``).
_EXPECT_MASS = "a positive mass [kg] (or 0 for a link with com [0, 0, 0])"
_EXPECT_NONNEGATIVE = "a non-negative number"
_EXPECT_LIMITS = "lower < upper"
_EXPECT_VELOCITY_LIMIT = "a positive number (deg/s or m/s)"
_EXPECT_EFFORT_LIMIT = "a positive number (N m or N)"
_EXPECT_COULOMB_VELOCITY = "a positive velocity scale"


def _mass_problem(mass: float, com) -> str | None:
    """What a link's mass should have been, or None: m >= 0, and m = 0 only with its COM at the
    origin (a link carrying rotational inertia alone; a COM without mass means nothing)."""
    if mass < 0:
        return _EXPECT_MASS
    com = np.asarray(com, dtype=float)
    if mass == 0 and np.any(com != 0):
        return (f"a positive mass [kg] for a link with com {com.tolist()} (zero is accepted only "
                "with com [0, 0, 0], for a link that carries rotational inertia alone)")
    return None


def _check_psd(origin, field, matrix, value):
    eig = np.linalg.eigvalsh(matrix)
    if eig.min() < -_PSD_TOL * max(1.0, float(np.abs(eig).max())):
        raise RobotSpecError(
            f"{origin}: {field} = {short_repr(value)} must be symmetric positive semi-definite; "
            f"got eigenvalues {eig.tolist()}"
        )
    return eig


def _check_triangle(origin, field, eig):
    """Principal moments of a real body satisfy I_a + I_b >= I_c (warn, do not refuse)."""
    e = np.sort(eig)
    if e[0] + e[1] < e[2] * (1 - 1e-9) - 1e-15:
        warnings.warn(
            f"{origin}: {field} has principal moments {e.tolist()}, which violate the triangle "
            "inequality I1 + I2 >= I3: no rigid body has this inertia (accepted, e.g. for "
            "point-mass textbook models; physically consistent models must not do this)",
            PhysicalConsistencyWarning, stacklevel=4,
        )


def _rotation(origin, field, value):
    roll, pitch, yaw = np.deg2rad(_vector(origin, field, value, 3))
    return rpy_matrix(roll, pitch, yaw)


def _pose(origin, field, value):
    """A pose as {xyz: [m], rpy: [deg]} (roll-pitch-yaw, R = Rz(yaw) Ry(pitch) Rx(roll))."""
    if value is None:
        return np.eye(4)
    _check_keys(origin, field, value, _POSE_KEYS)
    xyz = _vector(origin, f"{field}.xyz", value.get("xyz", [0, 0, 0]), 3)
    rot = _rotation(origin, f"{field}.rpy", value.get("rpy", [0, 0, 0]))
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rot, xyz
    return pose


def _require_one_joint_form(origin, field, link, wanted, other, convention):
    """A link of a DH model has a ``dh`` row, a link of a placement model a ``placement`` block."""
    if other in link:
        raise RobotSpecError(
            f"{origin}: {field} has key {other!r}, but the model's convention is {convention!r}, whose links "
            f"take {wanted!r}: one model cannot mix DH rows and placements (set convention: "
            f"{'placement' if other == 'placement' else 'standard or modified'} and use {other!r} in every link)")
    if wanted not in link:
        raise RobotSpecError(f"{origin}: {field} is missing required key(s) [{wanted!r}] "
                             f"(convention {convention!r})")


def _link_arrays(origin, i, link, convention):
    field = f"links[{i}]"
    _check_keys(origin, field, link, _LINK_KEYS, _REQUIRED_LINK)
    joint = link["joint"]
    if joint not in _JOINT_TYPES:
        _fail(origin, f"{field}.joint", joint, f"one of {list(_JOINT_TYPES)}")
    revolute = joint == "R"
    angle_scale = math.pi / 180.0  # YAML angles are degrees
    pos_scale = angle_scale if revolute else 1.0

    a = alpha = d = theta = 0.0
    xyz, rotation, axis = np.zeros(3), np.eye(3), np.array([0.0, 0.0, 1.0])
    if convention == "placement":
        _require_one_joint_form(origin, field, link, "placement", "dh", convention)
        placement = link["placement"]
        _check_keys(origin, f"{field}.placement", placement, _PLACEMENT_KEYS, ("axis",))
        xyz = _vector(origin, f"{field}.placement.xyz", placement.get("xyz", [0, 0, 0]), 3)
        rotation = _rotation(origin, f"{field}.placement.rpy", placement.get("rpy", [0, 0, 0]))
        axis = _vector(origin, f"{field}.placement.axis", placement["axis"], 3)
        norm = float(np.linalg.norm(axis))
        if not norm > _AXIS_TOL:
            _fail(origin, f"{field}.placement.axis", placement["axis"], "a non-zero 3-vector (the joint axis)")
        axis = axis / norm
    else:
        _require_one_joint_form(origin, field, link, "dh", "placement", convention)
        dh = link["dh"]
        _check_keys(origin, f"{field}.dh", dh, _DH_KEYS)
        a = _number(origin, f"{field}.dh.a", dh.get("a", 0.0))
        alpha = _number(origin, f"{field}.dh.alpha", dh.get("alpha", 0.0)) * angle_scale
        d = _number(origin, f"{field}.dh.d", dh.get("d", 0.0))
        theta = _number(origin, f"{field}.dh.theta", dh.get("theta", 0.0)) * angle_scale

    mass = _number(origin, f"{field}.mass", link["mass"])
    com = _vector(origin, f"{field}.com", link.get("com", [0.0, 0.0, 0.0]), 3)
    problem = _mass_problem(mass, com)
    if problem:
        _fail(origin, f"{field}.mass", link["mass"], problem)

    raw_inertia = link.get("inertia", [0.0] * 6)
    inertia = _inertia_matrix(origin, f"{field}.inertia", raw_inertia)
    eig = _check_psd(origin, f"{field}.inertia", inertia, raw_inertia)
    _check_triangle(origin, f"{field}.inertia", eig)

    com_per_q, inertia_per_q2, telescoping = np.zeros(3), np.zeros((3, 3)), False
    if link.get("telescoping") is not None:
        tele = link["telescoping"]
        _check_keys(origin, f"{field}.telescoping", tele, _TELESCOPING_KEYS)
        if revolute:
            _fail(origin, f"{field}.telescoping", tele,
                  "no telescoping block on a revolute joint (a link can only stretch with a prismatic joint)")
        com_per_q = _vector(origin, f"{field}.telescoping.com_per_q", tele.get("com_per_q", [0, 0, 0]), 3)
        raw = tele.get("inertia_per_q2", [0.0] * 6)
        inertia_per_q2 = _inertia_matrix(origin, f"{field}.telescoping.inertia_per_q2", raw)
        _check_psd(origin, f"{field}.telescoping.inertia_per_q2", inertia_per_q2, raw)
        telescoping = bool(np.any(com_per_q != 0) or np.any(inertia_per_q2 != 0))

    def nonnegative(key):
        value = _number(origin, f"{field}.{key}", link.get(key, 0.0))
        if value < 0:
            _fail(origin, f"{field}.{key}", link[key], _EXPECT_NONNEGATIVE)
        return value

    armature = nonnegative("armature")
    viscous = nonnegative("viscous")
    coulomb = nonnegative("coulomb")

    limits = link.get("limits")
    if limits is None:
        lower, upper = -math.inf, math.inf
    else:
        if not isinstance(limits, (list, tuple)) or len(limits) != 2:
            _fail(origin, f"{field}.limits", limits,
                  "[lower, upper] in degrees (revolute) or metres (prismatic)")
        lower = _number(origin, f"{field}.limits[0]", limits[0], finite=False) * pos_scale
        upper = _number(origin, f"{field}.limits[1]", limits[1], finite=False) * pos_scale
        if not lower < upper:
            _fail(origin, f"{field}.limits", limits, _EXPECT_LIMITS)
    velocity_limit = _number(origin, f"{field}.velocity_limit", link.get("velocity_limit", math.inf), finite=False)
    if not velocity_limit > 0:
        _fail(origin, f"{field}.velocity_limit", link["velocity_limit"], _EXPECT_VELOCITY_LIMIT)
    effort_limit = _number(origin, f"{field}.effort_limit", link.get("effort_limit", math.inf), finite=False)
    if not effort_limit > 0:
        _fail(origin, f"{field}.effort_limit", link["effort_limit"], _EXPECT_EFFORT_LIMIT)

    return dict(
        joint=joint, a=a, alpha=alpha, d=d, theta=theta, xyz=xyz, rotation=rotation, axis=axis, mass=mass, com=com, inertia=inertia,
        com_per_q=com_per_q, inertia_per_q2=inertia_per_q2, telescoping=telescoping,
        armature=armature, viscous=viscous, coulomb=coulomb, lower=lower, upper=upper,
        velocity_limit=velocity_limit * pos_scale, effort_limit=effort_limit,
    )


def robot_from_dict(spec: Mapping[str, Any], *, check_mass_matrix: bool = True,
                    origin: str = "robot spec") -> Robot:
    """Build a ``Robot`` from a dict with the YAML schema (``docs/robot-yaml.md``).

    Args:
        spec: the model; angles in degrees.
        check_mass_matrix: evaluate D(q) at sample configurations inside the limits;
            joints that move no inertia are recorded in ``robot.singular_joints`` with a
            ``SingularMassMatrixWarning`` (D, C, g still evaluate; forward dynamics refuse).
        origin: how error messages name the source.

    Raises:
        RobotSpecError: on any schema or value error, naming the field and value.
    """
    if not isinstance(spec, Mapping):  # the type only: a file read by mistake is not echoed
        raise RobotSpecError(f"{origin}: the model is a {type(spec).__name__}; expected a mapping "
                             "with a 'links' list (docs/robot-yaml.md)")
    _check_keys(origin, "robot", spec, _TOP_KEYS, _REQUIRED_TOP)
    links = spec["links"]
    if not isinstance(links, (list, tuple)) or not links:
        _fail(origin, "links", links, "a non-empty list of links")
    first = links[0] if isinstance(links[0], Mapping) else {}
    convention = spec.get("convention", "placement" if "placement" in first else "standard")
    if convention not in _CONVENTIONS:
        _fail(origin, "convention", convention, f"one of {list(_CONVENTIONS)}")
    arrays = [_link_arrays(origin, i, link, convention) for i, link in enumerate(links)]
    gravity = _vector(origin, "gravity", spec.get("gravity", [0.0, 0.0, -9.81]), 3)
    coulomb_velocity = _number(origin, "coulomb_velocity", spec.get("coulomb_velocity", 0.01))
    if not coulomb_velocity > 0:
        _fail(origin, "coulomb_velocity", spec["coulomb_velocity"], _EXPECT_COULOMB_VELOCITY)
    name = spec.get("name", "robot")
    if not isinstance(name, str):
        _fail(origin, "name", name, "a string")

    def stack(key):
        return jnp.asarray(np.array([link[key] for link in arrays]), dtype=float)

    robot = Robot(
        dh_a=stack("a"), dh_alpha=stack("alpha"), dh_d=stack("d"), dh_theta=stack("theta"),
        placement_xyz=stack("xyz"), placement_rotation=stack("rotation"), joint_axis=stack("axis"),
        mass=stack("mass"), com=stack("com"), inertia=stack("inertia"),
        com_per_q=stack("com_per_q"), inertia_per_q2=stack("inertia_per_q2"),
        armature=stack("armature"), viscous=stack("viscous"), coulomb=stack("coulomb"),
        coulomb_velocity=jnp.asarray(coulomb_velocity, dtype=float),
        q_lower=stack("lower"), q_upper=stack("upper"),
        velocity_limit=stack("velocity_limit"), effort_limit=stack("effort_limit"),
        gravity=jnp.asarray(gravity, dtype=float),
        base=jnp.asarray(_pose(origin, "base", spec.get("base")), dtype=float),
        tool=jnp.asarray(_pose(origin, "tool", spec.get("tool")), dtype=float),
        joint_types=tuple(link["joint"] for link in arrays),
        convention=convention, name=name,
        telescoping=tuple(link["telescoping"] for link in arrays),
    )
    if check_mass_matrix:
        robot = _record_singular_joints(robot, origin)
    return robot


def _field_shapes(n: int) -> dict[str, tuple[int, ...]]:
    """The shape of each array field of a Robot with n joints (``jaxarm.robot.Robot``)."""
    shapes = {name: (n,) for name in ("dh_a", "dh_alpha", "dh_d", "dh_theta", "mass", "armature", "viscous",
                                      "coulomb", "q_lower", "q_upper", "velocity_limit", "effort_limit")}
    shapes.update({name: (n, 3) for name in ("placement_xyz", "joint_axis", "com", "com_per_q")})
    shapes.update({name: (n, 3, 3) for name in ("placement_rotation", "inertia", "inertia_per_q2")})
    shapes.update(coulomb_velocity=(), gravity=(3,), base=(4, 4), tool=(4, 4))
    return shapes


_JOINT_FIELDS = ("dh_a", "dh_alpha", "dh_d", "dh_theta", "mass", "armature", "viscous", "coulomb", "q_lower",
                 "q_upper", "velocity_limit", "effort_limit", "placement_xyz", "joint_axis", "com", "com_per_q",
                 "placement_rotation", "inertia", "inertia_per_q2")
# Fields that may hold +-inf (unbounded limits); NaN is refused everywhere.
_MAY_BE_INFINITE = ("q_lower", "q_upper", "velocity_limit", "effort_limit")


def check_robot_values(robot: Robot, fields=None, *, origin: str = "Robot.replace",
                       physical: str = "raise") -> None:
    """Apply the model's rules (those ``robot_from_dict`` applies to a file) to a Robot's arrays.

    Checked, for each field in ``fields`` (default: every array field) and the rules that involve it:
    the shape for ``robot.dof`` joints (leading batch axes allowed: a stack of robots is checked
    element by element), finite values (limits may be infinite), masses >= 0 and zero only with
    the COM at the origin, symmetric positive semi-definite inertias (the triangle inequality
    warns, as the loader does), armature / friction >= 0, lower < upper, positive velocity and
    effort limits and Coulomb velocity scale, unit joint axes, orthonormal placement rotations
    and rigid base / tool transforms.

    Args:
        robot: a Robot with concrete (not traced) arrays in ``fields``.
        fields: names of the array fields to check.
        origin: how the message names the caller.
        physical: ``"raise"``, or ``"warn"`` (``PhysicalConsistencyWarning``) for the rules a
            parameter estimate may break and still be a useful model: the mass rule, positive
            semi-definite inertias, non-negative armature and friction.

    Raises:
        RobotSpecError: naming the field, the joint index, the value (truncated) and what was expected.
    """
    if physical not in ("raise", "warn"):
        raise ValueError(f"physical = {physical!r}: expected 'raise' or 'warn'")

    def unphysical(field, value, expected):
        if physical == "raise":
            _fail(origin, field, value, expected)
        warnings.warn(f"{origin}: {field} = {short_repr(value)}: expected {expected}; accepted (no rigid "
                      "body has it; an estimate may: jaxarm.sysid.is_physically_consistent)",
                      PhysicalConsistencyWarning, stacklevel=4)
    shapes = _field_shapes(robot.dof)
    fields = tuple(shapes) if fields is None else tuple(fields)
    values = {}
    for name in fields:
        raw = getattr(robot, name)
        try:
            value = np.asarray(raw, dtype=np.float64)
        except (TypeError, ValueError):
            _fail(origin, name, raw, f"a numeric array of shape {shapes[name]}")
        expected = shapes[name]
        if value.shape[value.ndim - len(expected):] != expected or value.ndim < len(expected):
            raise RobotSpecError(f"{origin}: {name} has shape {value.shape}; expected {expected} for "
                                 f"robot {short_repr(robot.name)} with {robot.dof} joints "
                                 "(leading batch axes allowed)")
        bad = np.isnan(value) | (np.isinf(value) if name not in _MAY_BE_INFINITE else False)
        if np.any(bad):
            index = tuple(int(k) for k in np.argwhere(bad)[0])
            _fail(origin, f"{name}{list(index)}", float(value[index]), "a finite number")
        values[name] = value

    def label(name, index):
        return f"{name}[{', '.join(str(int(i)) for i in index)}]" if len(index) else name

    def each(name, rule):
        """rule(value, label) at every joint (and batch element) of a field."""
        value = values[name]
        per = shapes[name][1:] if name in _JOINT_FIELDS else shapes[name]
        lead = value.shape[: value.ndim - len(per)]
        for k, item in enumerate(value.reshape((-1,) + per)):
            rule(item, label(name, np.unravel_index(k, lead) if lead else ()))

    def pair(a, b):
        """(values of a, values of b, the field to name): a rule that involves two fields."""
        get = lambda name: values[name] if name in values else np.asarray(getattr(robot, name), dtype=np.float64)
        return get(a), get(b), a if a in values else b

    if "mass" in values or "com" in values:
        mass, com, name = pair("mass", "com")
        mass, com = np.broadcast_arrays(mass[..., None], com)
        for index in np.ndindex(mass.shape[:-1]):
            problem = _mass_problem(float(mass[index][0]), com[index])
            if problem:
                unphysical(label(name, index), float(mass[index][0]), problem)
    for name in ("inertia", "inertia_per_q2"):
        if name in values:
            def inertia_rule(matrix, field, name=name):
                scale = max(1.0, float(np.abs(matrix).max()))
                if np.abs(matrix - matrix.T).max() > _SYMMETRY_TOL * scale:
                    _fail(origin, field, matrix.tolist(), "a symmetric matrix")
                eig = np.linalg.eigvalsh(matrix)
                if eig.min() < -_PSD_TOL * max(1.0, float(np.abs(eig).max())):
                    unphysical(field, matrix.tolist(), f"a symmetric positive semi-definite matrix (eigenvalues "
                               f"{eig.tolist()})")
                elif name == "inertia":
                    _check_triangle(origin, field, eig)
            each(name, inertia_rule)
    for name in ("armature", "viscous", "coulomb"):
        if name in values:
            each(name, lambda v, field: v < 0 and unphysical(field, float(v), _EXPECT_NONNEGATIVE))
    if "q_lower" in values or "q_upper" in values:
        lower, upper, name = pair("q_lower", "q_upper")
        lower, upper = np.broadcast_arrays(lower, upper)
        for index in np.ndindex(lower.shape):
            if not lower[index] < upper[index]:
                _fail(origin, label(name, index), [float(lower[index]), float(upper[index])],
                      f"[q_lower, q_upper] with {_EXPECT_LIMITS}")
    for name, expected in (("velocity_limit", _EXPECT_VELOCITY_LIMIT), ("effort_limit", _EXPECT_EFFORT_LIMIT),
                           ("coulomb_velocity", _EXPECT_COULOMB_VELOCITY)):
        if name in values:
            each(name, lambda v, field, expected=expected: not v > 0 and _fail(origin, field, float(v), expected))
    tol = 1e-6  # float32 models are built to ~1e-7
    if "joint_axis" in values:
        each("joint_axis", lambda v, field: abs(np.linalg.norm(v) - 1) > tol
             and _fail(origin, field, v.tolist(), "a unit 3-vector (the joint axis)"))
    if "placement_rotation" in values:
        each("placement_rotation", lambda r, field: (np.abs(r.T @ r - np.eye(3)).max() > tol or np.linalg.det(r) < 0)
             and _fail(origin, field, r.tolist(), "a rotation (orthonormal, det +1)"))
    for name in ("base", "tool"):
        if name in values:
            def rigid(pose, field):
                rot = pose[:3, :3]
                if (np.abs(pose[3] - [0, 0, 0, 1]).max() > tol or np.abs(rot.T @ rot - np.eye(3)).max() > tol
                        or np.linalg.det(rot) < 0):
                    _fail(origin, field, pose.tolist(),
                          "a rigid transform (orthonormal rotation with det +1, last row [0, 0, 0, 1])")
            each(name, rigid)


def sample_configurations(robot: Robot, count: int, seed: int = 0) -> np.ndarray:
    """(count, n) float64 joint positions drawn uniformly inside ``jaxarm.joint_ranges.joint_ranges``.

    That is the joint limits, with unbounded sides replaced by the one rule in
    ``jaxarm.joint_ranges`` (prismatic [0, 1] m; a revolute joint unbounded on both sides
    gets [-pi, pi] rad, see there).
    """
    rng = np.random.default_rng(seed)
    lower, upper = joint_ranges(robot)
    return rng.uniform(lower, upper, size=(count, robot.dof))


def _mass_matrices_impl(robot: Robot, qs: jax.Array) -> jax.Array:
    from jaxarm.dynamics import mass_matrix

    return jax.vmap(mass_matrix, in_axes=(None, 0))(robot, qs)


# A one-off evaluation at load time, compiled for compile speed rather than run speed, once per
# robot structure and process.
_mass_matrices = jax.jit(_mass_matrices_impl, compiler_options=ONE_OFF)


def _record_singular_joints(robot: Robot, origin: str) -> Robot:
    qs = jnp.asarray(sample_configurations(robot, 16), dtype=robot.mass.dtype)
    D = np.asarray(_mass_matrices(robot, qs), dtype=np.float64)
    scale = max(float(np.abs(D).max()), 1e-300)
    eig_min = np.linalg.eigvalsh(D)[:, 0]
    tol = 1e-9 * scale
    if np.all(eig_min <= tol):
        diag = np.abs(np.diagonal(D, axis1=1, axis2=2)).max(axis=0)
        joints = tuple(int(j) for j in np.flatnonzero(diag <= tol))
        if not joints:  # singular without a zero diagonal: name the joints of a null vector
            _, vecs = np.linalg.eigh(D[0])
            joints = tuple(int(j) for j in np.flatnonzero(np.abs(vecs[:, 0]) > 1e-3))
        names = ", ".join(f"joint {j + 1}" for j in joints)
        warnings.warn(
            f"{origin}: the mass matrix D(q) of robot {short_repr(robot.name)} is singular at every "
            f"sampled configuration ({names} moves no inertia; smallest eigenvalue "
            f"{eig_min.max():.3g}). D, C and g evaluate, but forward dynamics and simulation "
            "will raise SingularMassMatrixError.",
            SingularMassMatrixWarning, stacklevel=3,
        )
        robot = robot.replace(singular_joints=joints)
    return robot


def robot_to_dict(robot: Robot, *, source: str | None = None) -> dict:
    """The YAML-schema dict of a robot (degrees), so ``robot_from_dict(robot_to_dict(r))`` == r."""
    deg = 180.0 / math.pi

    def num(x):
        x = float(x)
        return x if math.isfinite(x) else (".inf" if x > 0 else "-.inf")

    def inertia6(m):  # [ixx, iyy, izz, ixy, ixz, iyz], the schema's 6-number form
        return [float(x) for x in inertia6_from_matrix(np.asarray(m, dtype=float), YAML_INERTIA_ORDER)]

    links = []
    for i, joint in enumerate(robot.joint_types):
        scale = deg if joint == "R" else 1.0
        link = {"joint": joint}
        if robot.convention == "placement":
            roll, pitch, yaw = matrix_rpy(robot.placement_rotation[i])
            link["placement"] = {"xyz": [float(x) for x in robot.placement_xyz[i]],
                                 "rpy": [roll * deg, pitch * deg, yaw * deg],
                                 "axis": [float(x) for x in robot.joint_axis[i]]}
        else:
            link["dh"] = {"a": float(robot.dh_a[i]), "alpha": float(robot.dh_alpha[i]) * deg,
                          "d": float(robot.dh_d[i]), "theta": float(robot.dh_theta[i]) * deg}
        link.update({
            "mass": float(robot.mass[i]),
            "com": [float(x) for x in robot.com[i]],
            "inertia": inertia6(robot.inertia[i]),
            "armature": float(robot.armature[i]),
            "viscous": float(robot.viscous[i]),
            "coulomb": float(robot.coulomb[i]),
            "limits": [num(robot.q_lower[i] * scale), num(robot.q_upper[i] * scale)],
            "velocity_limit": num(robot.velocity_limit[i] * scale),
            "effort_limit": num(robot.effort_limit[i]),
        })
        if robot.telescoping[i]:
            link["telescoping"] = {"com_per_q": [float(x) for x in robot.com_per_q[i]],
                                   "inertia_per_q2": inertia6(robot.inertia_per_q2[i])}
        links.append(link)

    def pose(h):
        h = np.asarray(h, dtype=float)
        roll, pitch, yaw = matrix_rpy(h[:3, :3])
        return {"xyz": [float(x) for x in h[:3, 3]], "rpy": [roll * deg, pitch * deg, yaw * deg]}

    spec = {"name": robot.name, "convention": robot.convention,
            "gravity": [float(x) for x in robot.gravity],
            "coulomb_velocity": float(robot.coulomb_velocity),
            "base": pose(robot.base), "tool": pose(robot.tool), "links": links}
    if source:
        spec["source"] = source
    return spec

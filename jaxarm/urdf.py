"""URDF import: the serial chain of a URDF file as a jaxarm ``Robot`` (placement form).

``load_urdf(path)`` reads a URDF, picks the serial chain from ``base_link`` to ``tip_link``, merges
every rigidly attached body into the link that carries it, and builds the robot through the one
construction path of the library, ``jaxarm.robot_from_dict`` (which validates it like any YAML
model). ``urdf_to_dict`` stops one step earlier and returns the YAML-schema dict (convention
``placement``); the command line ``jaxarm-urdf PATH -o arm.yaml`` (``jaxarm.urdf_cli``) writes it as a
YAML file.

Mapping (URDF specification: http://wiki.ros.org/urdf/XML/joint and .../link):

* A movable joint (``revolute``, ``continuous``, ``prismatic``) is one jaxarm joint. Its
  ``<origin>`` is the placement (``A_i(q) = T(xyz) R(rpy) M(axis, q)``), its ``<axis>`` the joint
  axis in the frame after the placement (normalised; URDF's default ``1 0 0`` when absent), and
  jaxarm's link frame ``i`` is the joint's child-link frame. ``continuous`` has no position limits.
* ``fixed`` joints between base_link and the first movable joint compose into the first
  placement (frame 0 is the base_link frame; gravity is ``[0, 0, -9.81]`` in it); fixed joints
  between two movable joints compose into the next one's placement; fixed joints after the last
  movable joint, up to tip_link, become the ``tool`` pose.
* Inertia: each moving link absorbs the inertials of every link rigidly attached to it -- its
  fixed children (recursively) and, with an explicit tip_link, every off-path subtree hanging from
  it, with the joints in those subtrees locked at q = 0 (a mimic joint at its ``offset``) -- by
  the parallel-axis theorem, rotated into the link frame. This is what Pinocchio's URDF parser
  does for fixed joints (it appends the child inertia to the parent body) and what
  ``pinocchio.buildReducedModel`` does for locked joints; the tests compare with both.
* ``<limit lower upper effort velocity>`` (rad | m, N m | N, rad/s | m/s) become ``limits``,
  ``effort_limit``, ``velocity_limit`` (the dict is in degrees, as every jaxarm YAML);
  an ``effort`` or ``velocity`` of 0 or absent means "not given" (unbounded).
  ``<dynamics damping friction>`` become ``viscous`` [N m s/rad | N s/m] and ``coulomb`` [N m | N].
  URDF has no armature: it is 0.

Parser: yourdfpy (https://github.com/clemense/yourdfpy, MIT), imported lazily (``pip install
"jaxarm[urdf]"``): maintained, pure Python, typed joint / link / inertial objects, and it reads the
robot description without touching meshes (``build_scene_graph=False, load_meshes=False``); the
alternatives are compared in docs/urdf.md ("Why yourdfpy"). What yourdfpy does not check (it parses
leniently), this module checks, and every failure is a ``RobotSpecError`` naming the joint or link;
the list is in docs/urdf.md.

One idea, URDF to the robot-YAML dict, over ~600 lines: the mapping (the chain, fixed-joint
composition, the inertial merge of rigidly attached and locked bodies) and the strict checks of
every value it reads share the one traversal of the kinematic tree (``_Tree``).
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from jaxarm.errors import short_repr
from jaxarm.model_io import register_file_reader, robot_from_dict
from jaxarm.robot import Robot, RobotSpecError
from jaxarm.spatial import combine_inertias, joint_motion, matrix_rpy

__all__ = ["load_urdf", "urdf_to_dict", "LockedJointWarning", "URDFSpecWarning"]

_MOVABLE = ("revolute", "continuous", "prismatic")
_KNOWN_TYPES = _MOVABLE + ("fixed", "floating", "planar")
_PSD_TOL = 1e-12
_GRAVITY = [0.0, 0.0, -9.81]


class LockedJointWarning(UserWarning):
    """Movable URDF joints off the chosen chain were locked (their bodies merged rigidly)."""


class URDFSpecWarning(UserWarning):
    """``strict=False`` loaded a URDF that breaks the specification (e.g. a revolute joint without
    ``<limit>``); what was assumed is in the message."""


# ---------------------------------------------------------------------------------------------
# Rigid-body helpers (float64, host side)


def _pose_dict(h: np.ndarray) -> dict:
    roll, pitch, yaw = matrix_rpy(h[:3, :3])  # accurate at gimbal lock (SO-101: pitch ~ -90 deg)
    return {"xyz": [float(x) for x in h[:3, 3]],
            "rpy": [math.degrees(roll) + 0.0, math.degrees(pitch) + 0.0, math.degrees(yaw) + 0.0]}


def _motion(kind: str, axis: np.ndarray, q: float) -> np.ndarray:
    """(4, 4) joint motion ``M(axis, q)`` of a URDF joint type (a fixed joint does not move)."""
    if kind == "fixed":
        return np.eye(4)
    return joint_motion(axis, q, revolute=kind != "prismatic")


class _Body:
    """Mass, COM and inertia about the COM, accumulated in one frame."""

    def __init__(self):
        self.mass, self.com, self.inertia = 0.0, np.zeros(3), np.zeros((3, 3))

    def add(self, mass: float, com: np.ndarray, inertia: np.ndarray) -> None:
        """Add a body (inertia about its own COM, same axes) by the parallel-axis rule
        (``jaxarm.spatial.combine_inertias``)."""
        self.mass, self.com, self.inertia = combine_inertias(self.mass, self.com, self.inertia, mass, com, inertia)


# ---------------------------------------------------------------------------------------------
# Parsing and the kinematic tree


def _import_yourdfpy():
    from jaxarm._optional import optional_dependency

    with optional_dependency("urdf", "jaxarm.load_urdf (URDF import)"):  # names pip install "jaxarm[urdf]"
        import yourdfpy
    return yourdfpy


def _check_well_formed(path: Path) -> None:
    """Parse ``path`` with a strict XML parser (no recovery, no entities, no network), so a file
    that is not well-formed XML (e.g. missing ``</robot>``) is refused rather than read as much of
    it as the lenient parser of yourdfpy recovers."""
    from jaxarm._optional import optional_dependency

    with optional_dependency("urdf", "jaxarm.load_urdf (URDF import)"):
        from lxml import etree

    parser = etree.XMLParser(recover=False, resolve_entities=False, no_network=True, load_dtd=False)
    try:
        root = etree.parse(str(path), parser).getroot()
    except etree.XMLSyntaxError as err:
        raise RobotSpecError(f"{path}: not well-formed XML (line {err.lineno}): {str(err.msg)[:300]}; "
                             "expected a complete URDF document (<robot> ... </robot>)") from None
    if root.tag != "robot":
        raise RobotSpecError(f"{path}: the root element is <{short_repr(str(root.tag), 60)[1:-1]}>; "
                             "expected <robot> (a URDF file)")


def _parse(path: Path):
    yourdfpy = _import_yourdfpy()
    if not path.is_file():
        raise RobotSpecError(f"URDF file {short_repr(str(path))} does not exist")
    _check_well_formed(path)
    try:
        urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False,
                                  build_collision_scene_graph=False, load_collision_meshes=False)
    except Exception as err:  # yourdfpy raises whatever lxml or attribute access raises
        raise RobotSpecError(f"{path}: not a readable URDF: {type(err).__name__}: {str(err)[:300]}") from err
    return urdf.robot


def _float(origin: str, what: str, value, default: float) -> float:
    if value is None:
        return default
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise RobotSpecError(f"{origin}: {what} = {short_repr(value)}: expected a number") from None
    if math.isnan(value):
        raise RobotSpecError(f"{origin}: {what} = {value!r}: expected a number, not NaN")
    return value


class _Tree:
    """Links and joints of a URDF with parent/child maps, checked for consistency."""

    def __init__(self, robot, origin: str):
        self.origin = origin
        self.name = robot.name or "robot"
        self.links = {}
        for link in robot.links:
            if link.name in self.links:
                raise RobotSpecError(f"{origin}: link {link.name!r} is defined twice")
            self.links[link.name] = link
        self.joints = {}
        self.parent_joint = {}  # link name -> joint whose child it is
        self.child_joints = {name: [] for name in self.links}
        for joint in robot.joints:
            if joint.name in self.joints:
                raise RobotSpecError(f"{origin}: joint {joint.name!r} is defined twice")
            if joint.type not in _KNOWN_TYPES:
                raise RobotSpecError(
                    f"{origin}: joint {joint.name!r} has type {joint.type!r}: expected one of "
                    f"{list(_KNOWN_TYPES)}")
            for role, link in (("parent", joint.parent), ("child", joint.child)):
                if link not in self.links:
                    raise RobotSpecError(
                        f"{origin}: joint {joint.name!r} names {role} link {link!r}, which is not "
                        "a <link> of the file")
            if joint.child in self.parent_joint:
                raise RobotSpecError(
                    f"{origin}: link {joint.child!r} is the child of two joints "
                    f"({self.parent_joint[joint.child].name!r} and {joint.name!r}): URDF is a tree")
            self.joints[joint.name] = joint
            self.parent_joint[joint.child] = joint
            self.child_joints[joint.parent].append(joint)
        self.roots = [name for name in self.links if name not in self.parent_joint]
        reached, stack = set(self.roots), list(self.roots)
        while stack:
            for joint in self.child_joints[stack.pop()]:
                if joint.child not in reached:
                    reached.add(joint.child)
                    stack.append(joint.child)
        cycle = [name for name in self.links if name not in reached]
        if cycle:
            raise RobotSpecError(
                f"{origin}: links {short_repr(cycle)} are joined in a cycle (every one is some joint's "
                "child, so none is reachable from the root link); URDF is a tree of links")
        if len(self.roots) > 1:
            raise RobotSpecError(
                f"{origin}: the URDF has {len(self.roots)} root links {short_repr(self.roots)} (links "
                "that are no joint's child: all but one are detached from the tree); URDF is one tree "
                "of links, joined by joints")

    def check_link(self, what: str, name: str | None) -> None:
        if name is not None and name not in self.links:
            names = list(self.links)
            shown = names if len(names) <= 40 else names[:40] + ["..."]
            raise RobotSpecError(f"{self.origin}: unknown {what} {name!r}: the links are {shown}")

    def subtree_joints(self, link: str) -> list:
        """Every joint below ``link`` (depth first)."""
        out, stack, seen = [], [link], {link}
        while stack:
            for joint in self.child_joints[stack.pop()]:
                if joint.child in seen:
                    raise RobotSpecError(f"{self.origin}: the joints below link {link!r} form a cycle")
                seen.add(joint.child)
                out.append(joint)
                stack.append(joint.child)
        return out

    def leaves(self, link: str) -> list[str]:
        return [j.child for j in self.subtree_joints(link) if not self.child_joints[j.child]] or [link]

    def movable_below(self, joint) -> list[str]:
        """Names of the non-fixed joints at or below ``joint``."""
        joints = [joint] + self.subtree_joints(joint.child)
        return [j.name for j in joints if j.type != "fixed"]

    def path(self, base: str, tip: str) -> list:
        """Joints from base to tip, base side first."""
        joints, link = [], tip
        while link != base:
            joint = self.parent_joint.get(link)
            if joint is None:
                raise RobotSpecError(
                    f"{self.origin}: no path from base_link {base!r} to tip_link {tip!r}: "
                    f"{tip!r} is not below {base!r} (walking up from {tip!r} ends at the root "
                    f"link {link!r})")
            joints.append(joint)
            link = joint.parent
            if len(joints) > len(self.joints):
                raise RobotSpecError(f"{self.origin}: the joints above link {tip!r} form a cycle")
        return joints[::-1]

    def default_tip(self, base: str) -> str:
        """Follow the only branch that holds movable joints; see docs/urdf.md."""
        link = base
        while True:
            children = self.child_joints[link]
            movable = [j for j in children if self.movable_below(j)]
            if len(movable) > 1:
                branches = {j.name: self.movable_below(j) for j in movable}
                tips = [leaf for j in movable for leaf in self.leaves(j.child)]
                raise RobotSpecError(
                    f"{self.origin}: the tree branches at link {link!r} into joints "
                    f"{sorted(branches)} that each lead to movable joints ({branches}); a serial "
                    f"chain needs tip_link=...: candidate tips are {tips}")
            if movable:
                link = movable[0].child
            elif len(children) == 1:
                link = children[0].child
            else:  # a leaf, or a fork of fixed-only branches: the chain ends here
                return link


# ---------------------------------------------------------------------------------------------
# URDF -> dict


def _axis(origin: str, joint) -> np.ndarray:
    axis = np.asarray(joint.axis if joint.axis is not None else [1.0, 0.0, 0.0], dtype=np.float64)
    norm = float(np.linalg.norm(axis)) if axis.shape == (3,) and np.all(np.isfinite(axis)) else 0.0
    if not norm > 1e-12:
        raise RobotSpecError(
            f"{origin}: joint {joint.name!r} ({joint.type}) has <axis xyz={axis.tolist()!r}>: "
            "expected a non-zero 3-vector")
    return axis / norm


def _origin_matrix(joint) -> np.ndarray:
    return np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=np.float64)


def _add_link_inertial(origin: str, body: _Body, link, frame: np.ndarray) -> None:
    """Add ``link``'s <inertial> (if any) to ``body``; ``frame`` is the link frame in body's frame."""
    inertial = link.inertial
    if inertial is None:
        return
    where = f"link {link.name!r}"
    if inertial.mass is None:
        raise RobotSpecError(f"{origin}: {where} has an <inertial> without <mass>")
    mass = _float(origin, f"{where} <mass value>", inertial.mass, 0.0)
    if not (math.isfinite(mass) and mass >= 0.0):
        raise RobotSpecError(f"{origin}: {where} has <mass value={mass!r}>: expected a finite mass >= 0 [kg]")
    if inertial.inertia is None:
        raise RobotSpecError(f"{origin}: {where} has an <inertial> without <inertia>")
    inertia = np.asarray(inertial.inertia, dtype=np.float64)
    if not np.all(np.isfinite(inertia)):
        raise RobotSpecError(f"{origin}: {where} has a non-finite <inertia>: {inertia.tolist()}")
    moments = np.linalg.eigvalsh(inertia)
    if moments[0] < -_PSD_TOL * max(1.0, float(np.abs(moments).max())):
        raise RobotSpecError(
            f"{origin}: {where} has an <inertia> that is not positive semi-definite: principal "
            f"moments {moments.tolist()} [kg m^2] (ixx={inertia[0, 0]!r}, iyy={inertia[1, 1]!r}, "
            f"izz={inertia[2, 2]!r}, ixy={inertia[0, 1]!r}, ixz={inertia[0, 2]!r}, "
            f"iyz={inertia[1, 2]!r}); no body has a negative moment of inertia")
    com_frame = frame @ (np.eye(4) if inertial.origin is None else np.asarray(inertial.origin, float))
    rot = com_frame[:3, :3]
    body.add(mass, com_frame[:3, 3], rot @ inertia @ rot.T)


def _lock_value(origin: str, tree: _Tree, joint, chain_joints: set) -> float:
    if joint.type in ("floating", "planar"):
        raise RobotSpecError(
            f"{origin}: joint {joint.name!r} is {joint.type}: jaxarm models revolute, continuous, "
            "prismatic and fixed joints only (it hangs from the chain, so it cannot be left out "
            "either)")
    mimic = joint.mimic
    if mimic is None:
        return 0.0
    if mimic.joint in chain_joints:
        raise RobotSpecError(
            f"{origin}: mimic joint {joint.name!r} follows chain joint {mimic.joint!r}, so its "
            "subtree moves relative to the chain link and cannot be locked")
    return _float(origin, f"joint {joint.name!r} <mimic offset>", mimic.offset, 0.0)


def _merge_subtree(origin: str, tree: _Tree, body: _Body, link: str, frame: np.ndarray,
                   skip: set, chain_joints: set, locked: list) -> None:
    """Add ``link`` and everything below it (except the joints in ``skip``) to ``body``."""
    _add_link_inertial(origin, body, tree.links[link], frame)
    for joint in tree.child_joints[link]:
        if joint.name in skip:
            continue
        child_frame = frame @ _origin_matrix(joint)
        if joint.type != "fixed":
            q = _lock_value(origin, tree, joint, chain_joints)
            axis = _axis(origin, joint) if q != 0.0 else np.array([0.0, 0.0, 1.0])
            child_frame = child_frame @ _motion(joint.type, axis, q)
            locked.append(joint.name)
        _merge_subtree(origin, tree, body, joint.child, child_frame, skip, chain_joints, locked)


def _joint_limits(origin: str, joint, revolute: bool, strict: bool = True) -> dict:
    """The dict's limit keys (degrees for revolute joints), only those the URDF gives.

    The URDF specification requires ``<limit>`` on revolute and prismatic joints: without it the
    joint is refused, or with ``strict=False`` loaded unbounded with a ``URDFSpecWarning``."""
    out: dict[str, Any] = {}
    if joint.limit is None and joint.type in ("revolute", "prismatic"):
        message = (f"{origin}: joint {joint.name!r} ({joint.type}) has no <limit>: the URDF specification "
                   "requires <limit lower upper effort velocity> on revolute and prismatic joints (a "
                   "revolute joint without position limits is type=\"continuous\")")
        if strict:
            raise RobotSpecError(message + "; pass strict=False to load it without limits")
        warnings.warn(message + "; loaded without position, velocity or effort limits (strict=False)",
                      URDFSpecWarning, stacklevel=4)
    scale = 180.0 / math.pi if revolute else 1.0
    limit = joint.limit
    what = f"joint {joint.name!r} <limit"
    if limit is not None:
        if joint.type != "continuous" and (limit.lower is not None or limit.upper is not None):
            lower = _float(origin, f"{what} lower>", limit.lower, 0.0)  # URDF's default is 0
            upper = _float(origin, f"{what} upper>", limit.upper, 0.0)
            if not lower < upper:
                raise RobotSpecError(
                    f"{origin}: {what} lower={lower!r} upper={upper!r}>: expected lower < upper "
                    "(a revolute joint without position limits is type=\"continuous\")")
            out["limits"] = [lower * scale, upper * scale]
        velocity = _float(origin, f"{what} velocity>", limit.velocity, 0.0)
        effort = _float(origin, f"{what} effort>", limit.effort, 0.0)
        for key, value, unit in (("velocity_limit", velocity, "rad/s | m/s"), ("effort_limit", effort, "N m | N")):
            if value < 0:
                raise RobotSpecError(f"{origin}: {what} {key.split('_')[0]}={value!r}>: expected >= 0 [{unit}]")
        if velocity > 0 and math.isfinite(velocity):
            out["velocity_limit"] = velocity * scale
        if effort > 0 and math.isfinite(effort):
            out["effort_limit"] = effort
    dynamics = joint.dynamics
    if dynamics is not None:
        for key, value in (("viscous", dynamics.damping), ("coulomb", dynamics.friction)):
            tag = "damping" if key == "viscous" else "friction"
            value = _float(origin, f"joint {joint.name!r} <dynamics {tag}>", value, 0.0)
            if not (math.isfinite(value) and value >= 0):
                raise RobotSpecError(
                    f"{origin}: joint {joint.name!r} <dynamics {tag}={value!r}>: expected a finite "
                    "number >= 0")
            if value:
                out[key] = value
    return out


def urdf_to_dict(path: str | Path, *, base_link: str | None = None,
                 tip_link: str | None = None, strict: bool = True) -> dict:
    """The serial chain of a URDF as a robot-YAML dict in the placement form.

    Args:
        path: the ``.urdf`` file (meshes are never read).
        base_link: frame 0 of the robot (default: the URDF's root link). Only the tree below it
            is read; gravity is ``[0, 0, -9.81]`` in its frame.
        tip_link: the last link of the chain (default: follow the tree from base_link while it
            does not branch into movable joints; see docs/urdf.md). Fixed joints after the last
            movable joint up to tip_link become ``tool``. With an explicit tip, movable joints off
            the chain are locked at q = 0 (``LockedJointWarning``).
        strict: refuse what the URDF specification forbids but a reader could guess at: a
            revolute or prismatic joint without ``<limit>`` (``strict=False``: loaded unbounded,
            with a ``URDFSpecWarning``). Malformed XML, cycles and detached links are always refused.

    Returns:
        dict for ``jaxarm.robot_from_dict``: ``convention: placement``, one link per movable
        joint of the chain (link ``name`` = the URDF child link; ``notes`` name the URDF joint and
        the merged links), angles in degrees.

    Raises:
        RobotSpecError: naming the joint or link (the cases are listed in docs/urdf.md).
        ImportError: yourdfpy is not installed (``pip install "jaxarm[urdf]"``).
    """
    path = Path(path)
    origin = str(path)
    tree = _Tree(_parse(path), origin)
    tree.check_link("base_link", base_link)
    tree.check_link("tip_link", tip_link)
    if base_link is None:
        if len(tree.roots) != 1:
            raise RobotSpecError(
                f"{origin}: the URDF has {len(tree.roots)} root links {tree.roots} (links that are "
                "no joint's child); it must be one tree, or name base_link=...")
        base_link = tree.roots[0]
    explicit_tip = tip_link is not None
    if tip_link is None:
        tip_link = tree.default_tip(base_link)
    path_joints = tree.path(base_link, tip_link)
    chain_names = {j.name for j in path_joints}

    for joint in path_joints:
        if joint.type in ("floating", "planar"):
            raise RobotSpecError(
                f"{origin}: joint {joint.name!r} on the chain from {base_link!r} to {tip_link!r} "
                f"is {joint.type}: jaxarm models revolute, continuous, prismatic and fixed joints "
                "only (for a mobile base, pass base_link= the link after it)")
        if joint.mimic is not None and joint.type != "fixed":
            raise RobotSpecError(
                f"{origin}: joint {joint.name!r} on the chain mimics joint {joint.mimic.joint!r} "
                f"(multiplier {joint.mimic.multiplier}, offset {joint.mimic.offset}): a jaxarm "
                "joint has its own coordinate; choose a tip_link before it")
    movable = [k for k, j in enumerate(path_joints) if j.type != "fixed"]
    if not movable:
        raise RobotSpecError(
            f"{origin}: the chain from {base_link!r} to {tip_link!r} has no movable joint "
            f"(joints {[j.name for j in path_joints]} are all fixed)")

    if not explicit_tip:  # branching off the chain is an error without a chosen tip
        for joint in path_joints:
            for side in tree.child_joints[joint.parent]:
                if side.name not in chain_names and tree.movable_below(side):
                    raise RobotSpecError(
                        f"{origin}: link {joint.parent!r} branches off the chain into joint "
                        f"{side.name!r} (movable joints {tree.movable_below(side)}); name tip_link= "
                        "to lock them")

    links, locked, ignored = [], [], []
    # Off-path movable joints hanging from the static links before the first movable joint move
    # no chain link: they are reported, not modelled.
    for joint in path_joints[: movable[0] + 1]:  # their parents are the static links
        for side in tree.child_joints[joint.parent]:
            if side.name not in chain_names:
                ignored.extend(tree.movable_below(side))
    for index, k in enumerate(movable):
        joint = path_joints[k]
        start = movable[index - 1] + 1 if index else 0
        placement = np.eye(4)
        for fixed in path_joints[start:k]:
            placement = placement @ _origin_matrix(fixed)
        placement = placement @ _origin_matrix(joint)
        axis = _axis(origin, joint)
        revolute = joint.type != "prismatic"

        # The moving body: joint's child link, the fixed path links up to the next movable joint
        # (or the tip), and everything hanging from them off the path.
        end = movable[index + 1] if index + 1 < len(movable) else len(path_joints)
        body, frame, merged_locked = _Body(), np.eye(4), []
        body_links = [joint.child]
        stop = {path_joints[end].name} if end < len(path_joints) else set()
        segment = path_joints[k + 1:end]
        skip = {j.name for j in segment} | stop
        _merge_subtree(origin, tree, body, joint.child, frame, skip, chain_names, merged_locked)
        for fixed in segment:
            frame = frame @ _origin_matrix(fixed)
            body_links.append(fixed.child)
            _merge_subtree(origin, tree, body, fixed.child, frame, skip, chain_names, merged_locked)
        locked.extend(merged_locked)
        if not body.mass > 0.0:
            raise RobotSpecError(
                f"{origin}: link {joint.child!r} moves with joint {joint.name!r} but has no mass: "
                "its <inertial> is missing or has mass 0, and no link rigidly attached to it "
                "carries mass either; give it an <inertial> with a positive mass")
        inertia = 0.5 * (body.inertia + body.inertia.T)
        notes = f"URDF joint {joint.name} ({joint.type})"
        extra = [name for name in _body_link_names(tree, body_links, skip) if name != joint.child]
        if extra:
            notes += f"; rigidly attached links merged: {', '.join(extra)}"
        if merged_locked:
            notes += f"; locked joints merged at q = 0: {', '.join(merged_locked)}"
        link = {
            "name": joint.child,
            "joint": "R" if revolute else "P",
            "placement": {**_pose_dict(placement), "axis": [float(x) for x in axis]},
            "mass": float(body.mass),
            "com": [float(x) for x in body.com],
            "inertia": [float(inertia[0, 0]), float(inertia[1, 1]), float(inertia[2, 2]),
                        float(inertia[0, 1]), float(inertia[0, 2]), float(inertia[1, 2])],
            "notes": notes,
        }
        link.update(_joint_limits(origin, joint, revolute, strict))
        links.append(link)

    tool = np.eye(4)
    for fixed in path_joints[movable[-1] + 1:]:
        tool = tool @ _origin_matrix(fixed)

    notes = (f"from URDF robot {tree.name}: base_link {base_link}, tip_link {tip_link}, "
             f"{len(links)} joints: {', '.join(path_joints[k].name for k in movable)}")
    if locked:
        notes += f"; locked at q = 0 and merged: {', '.join(locked)}"
        warnings.warn(
            f"{origin}: joints {locked} are off the chain {base_link!r} -> {tip_link!r}; they are "
            "locked at q = 0 (a mimic joint at its offset) and their links merged rigidly into the "
            "chain link they hang from", LockedJointWarning, stacklevel=2)
    if ignored:
        notes += f"; ignored (they hang from the fixed base): {', '.join(ignored)}"
    return {
        "name": tree.name,
        "source": f"URDF {path.name}: base_link {base_link}, tip_link {tip_link}",
        "notes": notes,
        "convention": "placement",
        "gravity": list(_GRAVITY),
        "tool": _pose_dict(tool),
        "links": links,
    }


def _body_link_names(tree: _Tree, roots: list[str], skip: set) -> list[str]:
    names = []
    for root in roots:
        names.append(root)
        names.extend(j.child for j in _subtree_until(tree, root, skip))
    return list(dict.fromkeys(names))


def _subtree_until(tree: _Tree, link: str, skip: set) -> list:
    out, stack = [], [link]
    while stack:
        for joint in tree.child_joints[stack.pop()]:
            if joint.name not in skip:
                out.append(joint)
                stack.append(joint.child)
    return out


def load_urdf(path: str | Path, *, base_link: str | None = None, tip_link: str | None = None,
              check_mass_matrix: bool = True, strict: bool = True) -> Robot:
    """Load the serial chain of a URDF file as a ``Robot`` (placement convention).

    ``robot_from_dict(urdf_to_dict(path, ...), origin=str(path))``; see ``urdf_to_dict`` for the
    arguments and docs/urdf.md for the mapping and the errors.

    Example:
        >>> robot = jaxarm.load_urdf("panda.urdf", tip_link="panda_hand")  # fingers locked
        >>> jaxarm.mass_matrix(robot, jnp.zeros(robot.dof))
    """
    spec = urdf_to_dict(path, base_link=base_link, tip_link=tip_link, strict=strict)
    return robot_from_dict(spec, check_mass_matrix=check_mass_matrix, origin=str(path))


register_file_reader(".urdf", load_urdf)  # jaxarm.load_robot("arm.urdf")


# ---------------------------------------------------------------------------------------------
# Names that moved (kept for one release): the example-robot-data lookup is jaxarm.robot_data, the
# command line is jaxarm.urdf_cli (console script jaxarm-urdf).

_MOVED = {"example_robot_data_path": ("jaxarm.robot_data", "example_robot_data_path"),
          "main": ("jaxarm.urdf_cli", "main")}


def __getattr__(name: str):
    if name in _MOVED:
        module, attribute = _MOVED[name]
        warnings.warn(f"jaxarm.urdf.{name} is deprecated; use {module}.{attribute}", DeprecationWarning,
                      stacklevel=2)
        import importlib

        return getattr(importlib.import_module(module), attribute)
    raise AttributeError(f"module 'jaxarm.urdf' has no attribute {name!r}")


if __name__ == "__main__":
    warnings.warn("python -m jaxarm.urdf is deprecated; use jaxarm-urdf (python -m jaxarm.urdf_cli)",
                  DeprecationWarning, stacklevel=1)
    from jaxarm.urdf_cli import main as _main

    raise SystemExit(_main())

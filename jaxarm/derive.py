"""Print the seed derivation's tables numerically for any robot: H_i^0, J_i, D, C, g, tau.

The seed derivation (``rrpr-arm-derivation.md``, audited in ``docs/seed.md``) derives its arm in five steps; this
command evaluates each step's result with jaxarm at one ``(q, qd, qdd)`` so the printed
symbolic forms can be checked by hand (docs/seed.md)::

    python -m jaxarm.derive rrpr_seed --q 0.1 0.2 0.3 0.4 --qd 0.5 -0.3 0.2 0.7
    jaxarm-derive rrpr --q 0 0.5 0.4 0 --set links.3.mass=0.8 --digits 10
    jaxarm-derive path/to/robot.yaml --q ...
    jaxarm-derive planar2 --latex --symbolic mass,com,inertia    # closed form (jaxarm.symbolic)
    jaxarm-derive puma560 --code c

* Step 1: ``H_i^0`` from ``jaxarm.forward_kinematics``.
* Step 2: COM Jacobians ``J_i = [J_vi; J_wi]`` (6 x n): ``J_vi = d p_ci / d q`` by
  ``jax.jacfwd`` of ``jaxarm.com_positions``; ``J_wi`` column j is
  ``vee(dR_i/dq_j R_i^T)`` by ``jax.jacfwd`` of the kinematics (equal to Spong's
  ``z_{j-1}`` / ``0``).
* Steps 3-5: ``D`` (``mass_matrix``), ``C`` (``coriolis_matrix``, Christoffel form),
  ``g`` (``gravity_vector``), and the equations of motion
  ``tau = D qdd + C qd + g + tau_friction`` (``inverse_dynamics``).

``--latex`` and ``--code python|c`` print ``D``, ``C`` and ``g`` in closed form instead,
from ``jaxarm.symbolic`` (sympy, an independent derivation; ``--symbolic GROUPS`` keeps
parameter groups as symbols, ``--simplify none|light|full``).

The command computes in float64 (inside ``jax.enable_x64``, so a process that imports
this module keeps its own setting) unless ``--float32`` is given.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from importlib import resources
from pathlib import Path
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np
import yaml

from jaxarm.dynamics import coriolis_matrix, gravity_vector, inverse_dynamics, mass_matrix, friction_torque
from jaxarm.kinematics import _vee, com_positions, forward_kinematics
from jaxarm.model_io import list_robots, robot_from_dict
from jaxarm.robot import Robot, RobotSpecError

__all__ = ["com_jacobians", "seed_tables", "format_tables", "apply_override", "main"]


def com_jacobians(robot: Robot, q: jax.Array) -> jax.Array:
    """COM Jacobians of every link, ``[v_ci; w_i] = J_i(q) qd``, in the base frame.

    Args:
        robot: the model.
        q: (n,) joint positions [rad | m].

    Returns:
        (n, 6, n): ``J[i, :3]`` = d p_ci / d q [m/rad | 1] (``jax.jacfwd`` of
        ``com_positions``, telescoping COMs included); ``J[i, 3:]`` = angular velocity
        Jacobian of link i, column j = ``vee(dR_i/dq_j R_i^T)`` [1 | 0].
    """
    linear = jax.jacfwd(com_positions, argnums=1)(robot, q)                     # (n, 3, n)
    rotations = forward_kinematics(robot, q)[1:, :3, :3]                         # (n, 3, 3)
    d_rotations = jax.jacfwd(forward_kinematics, argnums=1)(robot, q)[1:, :3, :3, :]  # (n, 3, 3, n)
    spin = jnp.einsum("lijk,lmj->lkim", d_rotations, rotations)                  # (n, n, 3, 3)
    angular = jnp.swapaxes(_vee(spin), 1, 2)                                     # (n, 3, n)
    return jnp.concatenate([linear, angular], axis=1)


def _tables(robot: Robot, q: jax.Array, qd: jax.Array, qdd: jax.Array) -> dict:
    C = coriolis_matrix(robot, q, qd)
    return dict(
        H=forward_kinematics(robot, q), J=com_jacobians(robot, q), D=mass_matrix(robot, q),
        C=C, g=gravity_vector(robot, q), Cqd=C @ qd, friction=friction_torque(robot, qd),
        tau=inverse_dynamics(robot, q, qd, qdd),
    )


# One compiled program for all tables: op-by-op evaluation of the nested jacfwd's is far slower.
_tables_jit = jax.jit(_tables)


def seed_tables(robot: Robot, q, qd, qdd) -> dict:
    """Every table of the seed's five steps at one state, as numpy arrays.

    Args:
        q, qd, qdd: (n,) joint positions [rad | m], velocities, accelerations.

    Returns:
        dict with H (n+1, 4, 4), J (n, 6, n), D (n, n), C (n, n), g (n,), Cqd (n,),
        friction (n,), tau (n,) [N m | N].
    """
    q, qd, qdd = (jnp.asarray(x, dtype=robot.mass.dtype) for x in (q, qd, qdd))
    return {k: np.asarray(v) for k, v in _tables_jit(robot, q, qd, qdd).items()}


def _format_matrix(matrix: np.ndarray, digits: int, chop: float = 0.0, indent: str = "  ") -> list[str]:
    matrix = np.atleast_2d(np.asarray(matrix, dtype=float))
    matrix = np.where(np.abs(matrix) < chop, 0.0, matrix) + 0.0  # + 0.0 turns -0.0 into 0.0
    cells = [[f"{x:.{digits}g}" for x in row] for row in matrix]
    width = max(len(c) for row in cells for c in row)
    return [indent + "[ " + "  ".join(c.rjust(width) for c in row) + " ]" for row in cells]


def format_tables(robot: Robot, tables: dict, q, qd, qdd, digits: int = 6, chop: float = 0.0) -> str:
    """The tables as text, labelled like the seed (one matrix row per line).

    Args:
        digits: significant digits per entry.
        chop: entries with absolute value below this print as 0 (rounding residue such
            as cos(pi/2) = 6e-17); 0 prints every value as computed.
    """
    fmt = lambda m: _format_matrix(m, digits, chop)
    n = robot.dof
    unit = {"R": "N m", "P": "N"}
    generalized = [("tau" if t == "R" else "f") + f"_{i + 1} [{unit[t]}]"
                   for i, t in enumerate(robot.joint_types)]
    vec = lambda x: _format_matrix(np.asarray(x)[None, :], digits, indent="")[0]
    lines = [
        f"robot {robot.name!r}: {n} joints ({' '.join(robot.joint_types)}), {robot.convention} DH, "
        f"{tables['D'].dtype}",
        f"q   = {vec(q)}", f"qd  = {vec(qd)}", f"qdd = {vec(qdd)}", "",
        "Step 1: forward kinematics, frames in the base frame 0",
    ]
    for i in range(1, n + 1):
        lines += [f"H_{i}^0 =", *fmt(tables["H"][i])]
    lines += ["", "Step 2: COM Jacobians J_i = [J_vi; J_wi] (6 x n): rows 1-3 d p_ci/dq, rows 4-6 angular"]
    for i in range(n):
        lines += [f"J_{i + 1} =", *fmt(tables["J"][i])]
    lines += ["", "Step 3: inertia matrix", "D(q) =", *fmt(tables["D"]),
              "", "Step 4: Coriolis/centrifugal matrix, C[k, j] = sum_i c_ijk(q) qd_i",
              "C(q, qd) =", *fmt(tables["C"]),
              "", "Step 5: gravity vector g(q) = dV/dq", "g(q) =", *fmt(tables["g"][:, None]),
              "", "Equations of motion: D(q) qdd + C(q, qd) qd + g(q) + friction(qd) = tau",
              "C(q, qd) qd =", *fmt(tables["Cqd"][:, None]),
              "friction(qd) =", *fmt(tables["friction"][:, None]),
              f"tau ({', '.join(generalized)}) =", *fmt(tables["tau"][:, None])]
    return "\n".join(lines) + "\n"


def _read_spec(name_or_path: str) -> tuple[dict, str]:
    """The YAML dict of a bundled model name or a file path, and how to name it in errors."""
    path = Path(name_or_path)
    if path.is_file():
        text, origin = path.read_text(), str(path)
    else:
        bundled = resources.files("jaxarm") / "models" / f"{name_or_path}.yaml"
        if path.suffix or not bundled.is_file():
            raise RobotSpecError(
                f"unknown robot {name_or_path!r}: not a bundled model (choose from "
                f"{list_robots()}) and not an existing file"
            )
        text, origin = bundled.read_text(), f"bundled model {name_or_path!r}"
    try:
        return yaml.safe_load(text), origin
    except yaml.YAMLError as err:
        raise RobotSpecError(f"{origin}: not valid YAML: {err}") from err


def apply_override(spec: dict, assignment: str) -> None:
    """Set one value of a robot spec in place from ``PATH=VALUE``.

    ``PATH`` is dotted, list entries by 0-based index (``links.2.mass`` is the third
    link's mass, ``links[2]`` in error messages); ``VALUE`` is parsed as YAML, so
    ``gravity=[0, 0, -9.81]`` and ``links.0.dh.alpha=90`` work. The result is
    validated like any YAML model when the robot is built.

    Raises:
        ValueError: naming the assignment, when it is malformed or the path does not exist.
    """
    if "=" not in assignment:
        raise ValueError(f"--set {assignment!r}: expected PATH=VALUE, e.g. links.2.mass=2.0")
    path, _, raw = assignment.partition("=")
    keys = path.strip().split(".")
    if not path.strip() or any(not k for k in keys):
        raise ValueError(f"--set {assignment!r}: PATH {path!r} is empty or has an empty segment")
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError as err:
        raise ValueError(f"--set {assignment!r}: VALUE {raw!r} is not valid YAML: {err}") from err
    node = spec
    for depth, key in enumerate(keys):
        last = depth == len(keys) - 1
        where = ".".join(keys[:depth]) or "the robot"
        if isinstance(node, list):
            if not key.lstrip("-").isdigit() or not 0 <= int(key) < len(node):
                raise ValueError(f"--set {assignment!r}: {where} is a list of {len(node)} entries; "
                                 f"expected an index 0..{len(node) - 1}, got {key!r}")
            key = int(key)
        elif isinstance(node, dict):
            if not last and key not in node:
                node[key] = {}  # e.g. links.3.telescoping.com_per_q on a link without the block
        else:
            raise ValueError(f"--set {assignment!r}: {where} is {node!r}, not a mapping or list")
        if last:
            node[key] = value
        else:
            node = node[key]


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jaxarm-derive",
        description="Print the seed's tables (H_i^0, COM Jacobians J_i, D, C, g, tau) numerically "
                    "for a robot at one (q, qd, qdd).",
    )
    parser.add_argument("robot", help=f"bundled model ({', '.join(list_robots())}) or a robot YAML path")
    parser.add_argument("--q", type=float, nargs="+", metavar="Q",
                        help="joint positions [rad | m] (default: 0, clipped into the joint limits)")
    parser.add_argument("--qd", type=float, nargs="+", metavar="QD", help="joint velocities (default 0)")
    parser.add_argument("--qdd", type=float, nargs="+", metavar="QDD", help="joint accelerations (default 0)")
    parser.add_argument("--set", action="append", default=[], metavar="PATH=VALUE", dest="overrides",
                        help="change a model value before building it, YAML units (degrees): "
                             "links.2.mass=2.0, gravity=[0,0,-9.81]; repeatable")
    parser.add_argument("--digits", type=int, default=6, help="significant digits (default 6)")
    parser.add_argument("--chop", type=float, default=1e-13, metavar="EPS",
                        help="print entries smaller than EPS in magnitude as 0 (default 1e-13; 0 disables)")
    parser.add_argument("--float32", action="store_true", help="compute in float32 instead of float64")
    closed = parser.add_argument_group(
        "closed form (sympy: pip install \"jaxarm[symbolic]\")",
        "print D(q), C(q, qd) and g(q) in closed form instead of the numeric tables "
        "(jaxarm.symbolic: an independent derivation, no AD)")
    closed.add_argument("--latex", action="store_true", help="print D, C, g as LaTeX bmatrix blocks")
    closed.add_argument("--code", choices=("python", "c"), help="print D, C, g as Python or C functions")
    closed.add_argument("--symbolic", metavar="GROUPS", default="",
                        help="comma-separated parameter groups kept as symbols, or 'all' "
                             "(mass, com, inertia, armature, gravity, com_per_q, inertia_per_q2, "
                             "dh_a, dh_d, dh_alpha, dh_theta, placement_xyz; default: none, every "
                             "number from the model)")
    closed.add_argument("--simplify", choices=("none", "light", "full"), default="light",
                        help="display simplification (default light: canonical form, collected; "
                             "full: also compound angles such as cos(q2 + q4), slower)")
    closed.add_argument("--no-simplify", dest="simplify", action="store_const", const="none",
                        help="same as --simplify none (the expanded canonical polynomial)")
    closed.add_argument("--entries", action="store_true",
                        help="LaTeX: the nonzero entries one per line (d_ij, C_kj, g_k in an aligned "
                             "block) instead of bmatrix, for matrices too wide to read")
    closed.add_argument("--no-shorthand", action="store_true",
                        help="LaTeX: write cos(q_1) instead of c_1 (and cos(q_2 + q_4) instead of c_24)")
    return parser


_INERTIAL = ("mass", "com", "inertia", "armature", "gravity", "com_per_q", "inertia_per_q2")


def _closed_form(parser, robot: Robot, args) -> str:
    """The --latex / --code output."""
    try:
        from jaxarm import symbolic
    except ImportError as err:  # pragma: no cover - only without sympy
        parser.error(str(err))
    groups = [g.strip() for g in args.symbolic.split(",") if g.strip()]
    if groups == ["all"]:
        groups = list(_INERTIAL) + (["placement_xyz"] if robot.convention == "placement"
                                    else ["dh_a", "dh_d", "dh_alpha", "dh_theta"])
    try:
        sym = symbolic.derive(robot, groups or None, simplify=args.simplify)
    except (ValueError, ImportError) as err:
        parser.error(str(err))
    out = []
    if args.latex:
        out += [f"% {sym.legend()}", f"% C[k, j] = sum_i c_ijk qd_i (Christoffel symbols of the first kind)",
                sym.latex(shorthand=not args.no_shorthand, digits=args.digits, entries=args.entries), ""]
    if args.code:
        out.append(sym.code(args.code))
    return "\n".join(out)


def _state(parser, robot: Robot, name: str, values, default) -> np.ndarray:
    n = robot.dof
    if values is None:
        return default
    if len(values) != n:
        parser.error(f"{name} has {len(values)} value(s) {list(values)}; robot {robot.name!r} has "
                     f"{n} joints ({' '.join(robot.joint_types)}): expected {n} values")
    return np.asarray(values, dtype=float)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``jaxarm-derive`` and ``python -m jaxarm.derive``."""
    parser = _parser()
    args = parser.parse_args(argv)
    if not 1 <= args.digits <= 17:
        parser.error(f"--digits = {args.digits}: expected 1..17")
    if not args.chop >= 0:
        parser.error(f"--chop = {args.chop}: expected a non-negative number")
    with jax.enable_x64(not args.float32):
        try:
            spec, origin = _read_spec(args.robot)
            for assignment in args.overrides:
                apply_override(spec, assignment)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                robot = robot_from_dict(spec, origin=origin)
        except (RobotSpecError, ValueError) as err:
            parser.error(str(err))
        for w in caught:
            print(f"warning: {w.message}", file=sys.stderr)
        if args.latex or args.code:
            if args.q or args.qd or args.qdd:
                parser.error("--q, --qd, --qdd are for the numeric tables; --latex / --code print "
                             "the closed form for every q")
            sys.stdout.write(_closed_form(parser, robot, args))
            return 0
        zeros = np.zeros(robot.dof)
        q0 = np.clip(zeros, np.asarray(robot.q_lower), np.asarray(robot.q_upper))
        q = _state(parser, robot, "--q", args.q, q0)
        qd = _state(parser, robot, "--qd", args.qd, zeros)
        qdd = _state(parser, robot, "--qdd", args.qdd, zeros)
        tables = seed_tables(robot, q, qd, qdd)
        sys.stdout.write(format_tables(robot, tables, q, qd, qdd, digits=args.digits,
                                       chop=args.chop))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

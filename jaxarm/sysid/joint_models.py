"""Models of what real joints do: a torque-sensor offset and friction laws, one spec per fit.

A real joint's measured effort is the rigid-body torque (``jaxarm.sysid.parameters``: 10
inertial parameters per link and the armature ``Ia``) plus terms the rigid body does not have.
``JointModel`` picks them, the same law for every joint, each joint with its own parameters:

* **offset** (``offset``, linear, any sign) [N m | N]: a constant bias of the torque sensor,
  ``tau_off,j``. Joint torque sensors drift and are zeroed imperfectly; the offset enters every
  sample of that joint (Gautier & Poignet 2001 identify it as a regressor column of ones).
* **viscous** (``fv``, linear, >= 0) [N m s/rad]: ``fv qd``.
* **Coulomb**, one of:

  - ``"tanh"``: ``fc tanh(qd / v_c)`` with a *fixed* smoothing velocity ``v_c``
    (``JointModel.coulomb_velocity``); ``fc`` linear, >= 0. The simulator's own law
    (``jaxarm.physics.friction``).
  - ``"identified_smoothing"``: the same with ``v_c`` identified per joint (``vc``, > 0,
    nonlinear). A tanh with small ``v_c`` approximates the sign function of Coulomb's law; how
    sharp the real step is, is a property of the joint.
  - ``"stribeck"``: ``(fc + (fs - fc) exp(-(qd / vs)^2)) tanh(qd / v_c)``, the Stribeck curve
    of Armstrong-Helouvry, Dupont & Canudas de Wit (1994, "A survey of models, analysis tools and
    compensation methods for the control of machines with friction", Automatica 30(7), eq. 2.3
    with the Gaussian shape, exponent 2) as the steady-state friction of Olsson, Astrom, Canudas
    de Wit, Gafvert & Lischinsky (1998, "Friction models and friction compensation", Eur. J.
    Control 4(3), eq. 9), with the smooth sign of ``"identified_smoothing"``. Linear in the
    Coulomb level ``fc`` and the static level ``fs`` (columns ``(1 - e) tanh`` and ``e tanh``,
    ``e = exp(-(qd/vs)^2)``), both >= 0; ``vs`` and ``vc`` (> 0) nonlinear. ``fs`` may be below
    ``fc`` (no Stribeck dip) -- the data decide.
  - ``"gaz_sigmoid"``: the friction model of Gaz, Cognetti, Oliva, Robuffo Giordano & De Luca
    (2019, "Dynamic identification of the Franka Emika Panda robot with retrieval of feasible
    parameters using penalty-based optimization", IEEE RA-L 4(4), sec. V, friction model)::

        tau_f = phi1 / (1 + exp(-phi2 (qd + phi3))) - phi1 / (1 + exp(-phi2 phi3))

    an asymmetric smooth step through zero at ``qd = 0`` that saturates at ``phi1 (1 - s)`` for
    ``qd -> +inf`` and ``-phi1 s`` for ``qd -> -inf`` (``s = sigma(phi2 phi3)``). ``phi1`` [N m]
    linear, >= 0 (then the friction has the sign of ``qd``: it dissipates); ``phi2`` [s/rad] > 0
    and ``phi3`` [rad/s] (any sign) nonlinear.
  - ``None``: no Coulomb term.

The armature stays in the rigid-body vector (the regressor's ``Ia`` column ``qdd``).

Parameters are a dict ``{name: (n,) array}`` (a pytree), names in ``parameter_names(spec)``:
linear ones first (``linear_names``), then nonlinear (``nonlinear_names``). Torque is linear
in the linear ones once the nonlinear ones are fixed: ``joint_torque == sum_l params[l] *
linear_columns[..., l]``. ``constrain`` / ``unconstrain`` map them to and from unconstrained
variables (``softplus`` for the >= 0 levels, ``exp`` for the > 0 scales, identity for the free
ones), so an optimiser can move freely. ``to_robot`` projects the law onto what a ``Robot``
holds (``viscous qd + coulomb tanh(qd / coulomb_velocity)``, one velocity for all joints);
``to_dict`` / ``from_dict`` keep the full law for a YAML file next to the model.
"""

from __future__ import annotations

import dataclasses
import reprlib

import jax
import jax.numpy as jnp
import numpy as np

from jaxarm.robot import Robot

__all__ = [
    "COULOMB_MODELS",
    "JointModel",
    "parameter_names",
    "linear_names",
    "nonlinear_names",
    "parameter_kinds",
    "parameter_labels",
    "joint_torque",
    "linear_columns",
    "stacked_columns",
    "constrain",
    "unconstrain",
    "flatten",
    "unflatten",
    "initial_parameters",
    "parameters_from_friction",
    "to_robot",
    "to_dict",
    "from_dict",
]

COULOMB_MODELS = ("tanh", "identified_smoothing", "stribeck", "gaz_sigmoid")

# name -> (kind, unit, meaning); kind: "free" (identity), "nonnegative" (softplus), "positive" (exp).
_PARAMETERS = {
    "offset": ("free", "N m | N", "torque-sensor offset"),
    "fv": ("nonnegative", "N m s/rad | N s/m", "viscous friction"),
    "fc": ("nonnegative", "N m | N", "Coulomb friction level"),
    "fs": ("nonnegative", "N m | N", "static (breakaway) friction level"),
    "phi1": ("nonnegative", "N m | N", "Gaz sigmoid amplitude"),
    "vc": ("positive", "rad/s | m/s", "Coulomb smoothing velocity"),
    "vs": ("positive", "rad/s | m/s", "Stribeck velocity"),
    "phi2": ("positive", "s/rad | s/m", "Gaz sigmoid slope"),
    "phi3": ("free", "rad/s | m/s", "Gaz sigmoid velocity shift"),
}
_LINEAR = ("offset", "fv", "fc", "fs", "phi1")


@dataclasses.dataclass(frozen=True)
class JointModel:
    """Which joint terms a fit identifies (the same law for every joint).

    Attributes:
        offset: identify a torque-sensor offset per joint.
        viscous: identify viscous friction ``fv qd``.
        coulomb: ``"tanh"``, ``"identified_smoothing"``, ``"stribeck"``, ``"gaz_sigmoid"`` or
            ``None`` (module docstring has the equations).
        coulomb_velocity: the fixed ``v_c`` of ``"tanh"`` [rad/s | m/s], > 0; for the other
            laws the starting value of ``vc`` where ``initial_parameters`` has no better one.

    Raises:
        ValueError: an unknown ``coulomb`` or a non-positive ``coulomb_velocity``.
    """

    offset: bool = False
    viscous: bool = True
    coulomb: str | None = "tanh"
    coulomb_velocity: float = 0.01

    def __post_init__(self):
        if self.coulomb is not None and self.coulomb not in COULOMB_MODELS:
            raise ValueError(f"JointModel: coulomb={self.coulomb!r}; expected one of {list(COULOMB_MODELS)} or None")
        if not (isinstance(self.coulomb_velocity, (int, float)) and self.coulomb_velocity > 0):
            raise ValueError(f"JointModel: coulomb_velocity={self.coulomb_velocity!r}; expected a number > 0")

    @property
    def is_linear(self) -> bool:
        """True when every parameter enters linearly (no ``nonlinear_names``)."""
        return not nonlinear_names(self)


def parameter_names(spec: JointModel) -> tuple:
    """Names of the spec's parameters: ``linear_names`` then ``nonlinear_names``."""
    return linear_names(spec) + nonlinear_names(spec)


def linear_names(spec: JointModel) -> tuple:
    """Parameters that enter the torque linearly, in column order of ``linear_columns``."""
    names = ["offset"] if spec.offset else []
    names += ["fv"] if spec.viscous else []
    names += {None: [], "tanh": ["fc"], "identified_smoothing": ["fc"], "stribeck": ["fc", "fs"],
              "gaz_sigmoid": ["phi1"]}[spec.coulomb]
    return tuple(names)


def nonlinear_names(spec: JointModel) -> tuple:
    """Parameters that enter the torque nonlinearly."""
    return {None: (), "tanh": (), "identified_smoothing": ("vc",), "stribeck": ("vc", "vs"),
            "gaz_sigmoid": ("phi2", "phi3")}[spec.coulomb]


def parameter_kinds(spec: JointModel) -> dict:
    """``{name: "free" | "nonnegative" | "positive"}``: the constraint ``constrain`` enforces."""
    return {name: _PARAMETERS[name][0] for name in parameter_names(spec)}


def parameter_labels(spec: JointModel, dof: int) -> list:
    """Flat names in ``flatten`` order, e.g. ``["offset1", ..., "fv1", ..., "vc7"]``."""
    return [f"{name}{j + 1}" for name in parameter_names(spec) for j in range(dof)]


def _check_params(spec, params, caller):
    missing = [name for name in parameter_names(spec) if name not in params]
    if missing:
        raise ValueError(f"{caller}: params lacks {missing} for {spec!r}; got keys {reprlib.repr(sorted(params))}")


def _per_joint(value, qd):
    """(n,) parameter reshaped to broadcast against (..., n) velocities without rank promotion."""
    value = jnp.asarray(value)
    return value.reshape((1,) * (qd.ndim - value.ndim) + value.shape)


def _sigmoid_columns(qd, phi2, phi3):
    return jax.nn.sigmoid(phi2 * (qd + phi3)) - jax.nn.sigmoid(phi2 * phi3)


def linear_columns(spec: JointModel, params: dict, qd) -> jax.Array:
    """(..., n, L) columns of the linear parameters at the nonlinear ones in ``params``.

    ``joint_torque(spec, params, qd)[..., j] == sum_l linear_columns(...)[..., j, l] *
    params[linear_names(spec)[l]][j]``. Only the nonlinear entries of ``params`` are read.

    Args:
        qd: (..., n) joint velocities [rad/s | m/s].
    """
    _check_params(spec, {**{k: None for k in _LINEAR}, **params}, "linear_columns")
    qd = jnp.asarray(qd)
    params = {k: _per_joint(v, qd) for k, v in params.items() if k in nonlinear_names(spec)}
    cols = []
    if spec.offset:
        cols.append(jnp.ones_like(qd))
    if spec.viscous:
        cols.append(qd)
    if spec.coulomb == "tanh":
        cols.append(jnp.tanh(qd / spec.coulomb_velocity))
    elif spec.coulomb == "identified_smoothing":
        cols.append(jnp.tanh(qd / params["vc"]))
    elif spec.coulomb == "stribeck":
        sign = jnp.tanh(qd / params["vc"])
        e = jnp.exp(-((qd / params["vs"]) ** 2))
        cols += [(1.0 - e) * sign, e * sign]
    elif spec.coulomb == "gaz_sigmoid":
        cols.append(_sigmoid_columns(qd, params["phi2"], params["phi3"]))
    if not cols:
        return jnp.zeros(qd.shape + (0,), dtype=qd.dtype)
    return jnp.stack(cols, axis=-1)


def joint_torque(spec: JointModel, params: dict, qd) -> jax.Array:
    """(..., n) joint-model torque [N m | N], added to the rigid-body torque (opposes motion).

    Args:
        spec: the law; params: ``{name: (n,)}`` for every ``parameter_names(spec)``;
        qd: (..., n) joint velocities, e.g. (N, n).
    """
    _check_params(spec, params, "joint_torque")
    cols = linear_columns(spec, params, qd)
    if not linear_names(spec):
        return jnp.zeros_like(jnp.asarray(qd))
    coeffs = jnp.stack([jnp.asarray(params[name]) for name in linear_names(spec)], axis=-1)  # (n, L)
    return jnp.sum(cols * coeffs.reshape((1,) * (cols.ndim - 2) + coeffs.shape), axis=-1)


def stacked_columns(spec: JointModel, params: dict, qd) -> jax.Array:
    """(N n, L n) regressor columns of the linear parameters, rows sample-major as
    ``jaxarm.sysid.stacked_regressor`` (row ``k n + j``), column ``l n + j`` for parameter ``l``
    of joint ``j`` (the ``flatten`` order of the linear parameters).

    Args:
        qd: (N, n) joint velocities.
    """
    cols = linear_columns(spec, params, qd)  # (N, n, L)
    count, n, L = cols.shape
    eye = jnp.eye(n, dtype=cols.dtype)
    # row (k, j), column (l, i): cols[k, j, l] * [i == j]
    full = cols[:, :, :, None] * eye[None, :, None, :]
    return full.reshape(count * n, L * n)


def _softplus_inverse(x):
    x = jnp.maximum(x, 1e-12)
    return x + jnp.log(-jnp.expm1(-x))


def constrain(spec: JointModel, raw: dict) -> dict:
    """Parameters from unconstrained variables: ``softplus`` (>= 0 levels), ``exp`` (> 0 scales),
    identity (free)."""
    maps = {"free": lambda x: x, "nonnegative": jax.nn.softplus, "positive": jnp.exp}
    return {name: maps[kind](jnp.asarray(raw[name])) for name, kind in parameter_kinds(spec).items()}


def unconstrain(spec: JointModel, params: dict) -> dict:
    """Inverse of ``constrain``; a level below 1e-12 is lifted to it first (so a zero prior can seed a fit).

    Raises:
        ValueError: a ``"positive"`` parameter that is not > 0.
    """
    _check_params(spec, params, "unconstrain")
    out = {}
    for name, kind in parameter_kinds(spec).items():
        x = jnp.asarray(params[name])
        if kind == "positive":
            if not bool(np.all(np.asarray(x) > 0)):
                raise ValueError(f"unconstrain: params[{name!r}]={reprlib.repr(np.asarray(x).tolist())}; expected > 0")
            out[name] = jnp.log(x)
        elif kind == "nonnegative":
            out[name] = _softplus_inverse(x)
        else:
            out[name] = x
    return out


def flatten(spec: JointModel, params: dict) -> jax.Array:
    """(P n,) vector, parameter-major in ``parameter_names`` order (``parameter_labels``)."""
    names = parameter_names(spec)
    if not names:
        return jnp.zeros((0,))
    return jnp.concatenate([jnp.asarray(params[name]).reshape(-1) for name in names])


def unflatten(spec: JointModel, vector, dof: int) -> dict:
    """Inverse of ``flatten``."""
    vector = jnp.asarray(vector)
    names = parameter_names(spec)
    if vector.shape != (len(names) * dof,):
        raise ValueError(f"unflatten: vector of shape {vector.shape}; expected ({len(names) * dof},) "
                         f"for {names} on {dof} joints")
    return {name: vector[k * dof: (k + 1) * dof] for k, name in enumerate(names)}


def initial_parameters(spec: JointModel, robot: Robot) -> dict:
    """Parameters that reproduce a ``Robot``'s friction ``viscous qd + coulomb tanh(qd / v)``
    (``parameters_from_friction`` with the robot's arrays and ``v = robot.coulomb_velocity``)."""
    return parameters_from_friction(spec, robot.viscous, robot.coulomb, robot.coulomb_velocity)


def parameters_from_friction(spec: JointModel, viscous, coulomb, coulomb_velocity) -> dict:
    """Parameters that reproduce ``viscous qd + coulomb tanh(qd / coulomb_velocity)``.

    ``"tanh"``/``"identified_smoothing"``: exact (``vc = coulomb_velocity``; ``"tanh"`` uses
    the spec's own ``coulomb_velocity``, exact only when the two are equal). ``"stribeck"``:
    ``fs = fc``, ``vs = 10 v`` (no Stribeck dip: the same curve). ``"gaz_sigmoid"``: ``phi3 =
    0``, ``phi1 = 2 fc``, ``phi2 = 2 / v`` (then ``tau_f = fc tanh(qd / v)`` exactly, since
    ``sigma(2x) - 1/2 = tanh(x) / 2``). Offsets 0. Negative levels are clipped to 0.

    Args:
        viscous, coulomb: (n,) levels; coulomb_velocity: () > 0 [rad/s | m/s].
    """
    viscous, coulomb = jnp.asarray(viscous), jnp.asarray(coulomb)
    dtype, n = coulomb.dtype, coulomb.shape[0]
    v = jnp.asarray(coulomb_velocity, dtype=dtype)
    fc = jnp.maximum(coulomb, 0.0)
    fv = jnp.maximum(viscous.astype(dtype), 0.0)
    out = {"offset": jnp.zeros((n,), dtype=dtype), "fv": fv, "fc": fc, "fs": fc,
           "vc": jnp.full((n,), v, dtype=dtype), "vs": jnp.full((n,), 10.0 * v, dtype=dtype),
           "phi1": 2.0 * fc, "phi2": jnp.full((n,), 2.0 / v, dtype=dtype), "phi3": jnp.zeros((n,), dtype=dtype)}
    return {name: out[name] for name in parameter_names(spec)}


def to_robot(spec: JointModel, params: dict, robot: Robot, qd_range=None, points: int = 2001,
             coulomb_velocity: float | None = None) -> Robot:
    """``robot`` with the friction a ``Robot`` can hold that is closest to the joint model's.

    A ``Robot`` holds ``viscous qd + coulomb tanh(qd / v)`` with one ``v`` for every joint, and no
    offset (that stays in ``to_dict``). Its ``viscous`` and ``coulomb`` are the non-negative least
    squares fit of that law to ``joint_torque`` minus the offset, on ``points`` velocities evenly
    over each joint's ``[-qd_range_j, qd_range_j]``; ``v`` is ``coulomb_velocity`` when given,
    the spec's fixed one for ``"tanh"``, else the value on a log grid (1e-4 to 1 rad/s, 81 points)
    that minimises the summed squared fit error relative to each joint's squared friction (the
    rule behind the bundled ``panda`` model's friction). A ``"tanh"`` law with ``v`` equal to
    the robot's maps exactly.

    Args:
        qd_range: (n,) velocity half-ranges [rad/s | m/s]; default the robot's finite velocity
            limits (1 rad/s where infinite).
    """
    from scipy.optimize import nnls

    _check_params(spec, params, "to_robot")
    n = robot.dof
    if qd_range is None:
        limit = np.asarray(robot.velocity_limit, dtype=np.float64)
        qd_range = np.where(np.isfinite(limit), limit, 1.0)
    qd_range = np.broadcast_to(np.asarray(qd_range, dtype=np.float64), (n,))
    grid = np.linspace(-1.0, 1.0, points)[:, None] * qd_range[None, :]  # (points, n)
    target = np.asarray(joint_torque(spec, params, jnp.asarray(grid)), dtype=np.float64)
    if spec.offset:
        target = target - np.asarray(params["offset"], dtype=np.float64)[None, :]

    def fit(v):
        fv, fc, err = np.zeros(n), np.zeros(n), 0.0
        for j in range(n):
            A = np.stack([grid[:, j], np.tanh(grid[:, j] / v)], axis=1)
            x, res = nnls(A, target[:, j])
            fv[j], fc[j] = x
            err += res**2 / max(float(np.sum(target[:, j] ** 2)), 1e-300)
        return fv, fc, err

    if coulomb_velocity is None and spec.coulomb in (None, "tanh"):
        coulomb_velocity = spec.coulomb_velocity if spec.coulomb == "tanh" else float(robot.coulomb_velocity)
    if coulomb_velocity is None:
        candidates = np.logspace(-4, 0, 81)
        errors = [fit(v)[2] for v in candidates]
        coulomb_velocity = float(candidates[int(np.argmin(errors))])
    fv, fc, _ = fit(float(coulomb_velocity))
    dtype = robot.mass.dtype
    return robot.replace(viscous=jnp.asarray(fv, dtype=dtype), coulomb=jnp.asarray(fc, dtype=dtype),
                         coulomb_velocity=jnp.asarray(coulomb_velocity, dtype=dtype))


def to_dict(spec: JointModel, params: dict, joint_names=None) -> dict:
    """YAML-able description of the law and its parameters (plain floats and strings).

    ``{"spec": {...JointModel fields}, "equation": str, "parameters": {name: [n floats]},
    "units": {name: str}, "joints": [names]}``; ``from_dict`` reads it back.
    """
    _check_params(spec, params, "to_dict")
    equation = {
        None: "", "tanh": f"fc tanh(qd / {spec.coulomb_velocity:g})", "identified_smoothing": "fc tanh(qd / vc)",
        "stribeck": "(fc + (fs - fc) exp(-(qd / vs)^2)) tanh(qd / vc)",
        "gaz_sigmoid": "phi1 / (1 + exp(-phi2 (qd + phi3))) - phi1 / (1 + exp(-phi2 phi3))",
    }[spec.coulomb]
    terms = (["offset"] if spec.offset else []) + (["fv qd"] if spec.viscous else []) + ([equation] if equation else [])
    out = {"spec": dataclasses.asdict(spec), "equation": "tau_joint = " + (" + ".join(terms) or "0"),
           "parameters": {name: [float(x) for x in np.asarray(params[name]).reshape(-1)]
                          for name in parameter_names(spec)},
           "units": {name: _PARAMETERS[name][1] for name in parameter_names(spec)}}
    if joint_names is not None:
        out["joints"] = [str(name) for name in joint_names]
    return out


def from_dict(data: dict):
    """``(JointModel, params)`` from ``to_dict``'s output.

    Raises:
        ValueError: a missing ``spec`` / ``parameters`` entry or parameters of unequal length.
    """
    for key in ("spec", "parameters"):
        if key not in data:
            raise ValueError(f"from_dict: joint-model data lacks {key!r}; got keys {reprlib.repr(sorted(data))}")
    spec = JointModel(**data["spec"])
    params = {name: jnp.asarray(np.asarray(values, dtype=np.float64)) for name, values in data["parameters"].items()}
    _check_params(spec, params, "from_dict")
    sizes = {name: int(np.asarray(v).size) for name, v in params.items()}
    if len(set(sizes.values())) > 1:
        raise ValueError(f"from_dict: parameters of unequal length {sizes}; expected one value per joint each")
    return spec, {name: params[name] for name in parameter_names(spec)}

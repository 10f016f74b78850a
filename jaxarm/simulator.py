"""The batched simulator: built once for a robot's structure, fast as users call it.

``Simulator(robot, dt=..., integrator=...)`` records the robot's ``RobotStructure`` on the host
(its static fields plus the entries that are exactly 0, +-1, +-inf or a multiple of pi/2, see
``jaxarm.structure``) and compiles the fast row path (``jaxarm.sim.step_rows``: the Lagrangian by
AD, one (B,) array per joint, batch-last) with those entries as constants. Every other robot value
is an argument of each call::

    sim = jaxarm.Simulator(robot, dt=1e-3)                       # once, outside any jit
    final, traj = sim.rollout(robot, states, taus)               # states (B, n), taus (T, B, n)
    heavier = robot.replace(mass=robot.mass * 1.1)
    final, _ = sim.rollout(heavier, states, taus, keep_trajectory=False)   # same program, no recompile

What recompiles: a new shape (batch, steps, DOF), a new ``integrator``/``substeps``/
``keep_trajectory``/``robot_axis``, a new dtype, or a robot with another structure (another
Simulator). What does not: new masses, inertias, COMs, lengths, friction, finite limits,
armature, gravity, ``dt``, ``limit_frequency`` or ``limit_damping_ratio``. A robot whose
structural entries differ from the ones the simulator was built for is refused with a
``StructureMismatchError`` naming the field and entry (concrete robots; checked once per robot
object) or, traced inside your jit, gets NaN states and ``diverged=True`` -- never a silently
wrong answer.

Called at top level, the simulator runs under its own ``jax.jit`` with ``FAST_MATH`` compiler
options. Inside your ``jax.jit``/``grad``/``vmap`` it is inlined into your program (JAX allows
compiler options only on the outermost jit), so the same program is compiled with your options;
jit your function with ``sim.jit(fn)`` to give it the simulator's options (docs/simulator.md
measures both). Gradients come from the fast route itself (the JVP rule of ``jaxarm.sim._accel_rows``:
``d qdd = D^-1 (d rhs - d tau_id)`` over the maximal-coordinates inverse dynamics), each step of the
scan checkpointed under reverse mode; tested against the reference route and finite differences.
Entries the structure folds are constants of the program, so their derivatives are zero: build the
simulator with ``exclude=(...)`` or ``specialise=False`` to differentiate them.
"""

from __future__ import annotations

import dataclasses
import functools
import weakref

import jax
import jax.numpy as jnp
import numpy as np

from jaxarm import _packing, sim
from jaxarm.dynamics import require_nonsingular
from jaxarm.errors import ArgumentError
from jaxarm.integrators import (check_dt, check_options, velocity_limits_on, warn_if_limits_unstable,
                                warn_if_velocity_limits_unstable)
from jaxarm.robot import Robot
from jaxarm.sim import (DEFAULT_LIMIT_DAMPING_RATIO, DEFAULT_LIMIT_FREQUENCY, DEFAULT_VELOCITY_LIMIT_RATE, DYNAMICS,
                        FAST_MATH, SimState, step_rows)
from jaxarm.structure import RobotStructure, StructureMismatchError

__all__ = ["Simulator", "RobotStructure", "StructureMismatchError"]


class Simulator:
    """A batched simulator specialised on one robot structure (see the module docstring).

    Args:
        robot: a concrete robot whose structure is recorded (its values are *not* kept: pass a robot
            to every call).
        dt: default step length [s] (each call may pass its own; traced either way). A concrete dt that
            is not finite and > 0 raises ``ValueError`` naming it (here and at each call).
        integrator: ``"semi_implicit_euler"``, ``"rk4"`` or ``"implicitfast"`` (``jaxarm.integrators``);
            substeps: integrator steps per ``dt``.
        limit_frequency, limit_damping_ratio: the joint-limit spring-damper (``jaxarm.physics``).
        velocity_limits, velocity_limit_rate: the velocity-limit damper, as for ``jaxarm.step`` (default:
            on under ``"implicitfast"`` only; the rate is traced, the switch static).
        specialise: ``False`` folds nothing (``RobotStructure.generic``; what ``batched_rollout`` runs).
        exclude: fields never folded (e.g. ``("mass", "com")`` to fit them through zero).
        dynamics: ``"fast"`` (the row path) or ``"reference"`` (``vmap`` of the array path; nothing
            folded).
    """

    def __init__(self, robot: Robot, *, dt: float | None = None, integrator: str = "semi_implicit_euler",
                 substeps: int = 1, limit_frequency: float = DEFAULT_LIMIT_FREQUENCY,
                 limit_damping_ratio: float = DEFAULT_LIMIT_DAMPING_RATIO, specialise: bool = True,
                 exclude=(), dynamics: str = "fast", velocity_limits: bool | None = None,
                 velocity_limit_rate: float = DEFAULT_VELOCITY_LIMIT_RATE, _caller: str = "Simulator",
                 _robot_axis=None, _formulation: str | None = None):
        check_options(_caller, integrator, substeps, velocity_limits)
        if dt is not None:
            check_dt(_caller, dt)
        if dynamics not in DYNAMICS:
            raise ArgumentError(f"{_caller}: dynamics={dynamics!r}; expected one of {list(DYNAMICS)}")
        if not isinstance(robot, Robot):
            raise TypeError(f"{_caller}: robot={type(robot).__name__}; expected a jaxarm.Robot")
        require_nonsingular(robot)
        self.specialised = bool(specialise) and dynamics == "fast"
        if self.specialised and _robot_axis is not None:
            raise ArgumentError(f"{_caller}: build the Simulator from one robot (no robot axis); pass per-arm "
                             "robots to rollout(..., robot_axis=0)")
        self.structure = (RobotStructure.of(robot, exclude=exclude) if self.specialised
                          else RobotStructure.generic(robot, robot_axis=_robot_axis))
        self.dt, self.integrator, self.substeps = dt, integrator, substeps
        self.limit_frequency, self.limit_damping_ratio = limit_frequency, limit_damping_ratio
        self.velocity_limits = velocity_limits_on(integrator, velocity_limits)
        self.velocity_limit_rate = velocity_limit_rate
        self.dynamics = dynamics
        self._formulation = _formulation  # one of jaxarm._fast.FORMULATIONS (benchmarks); None: the default
        self._checked = None  # weakref to the last robot that passed the host check
        self._packed = None  # (weakref to a robot, dt, its packed device buffer): Simulator.step's latency path
        self._packed_steps = {}  # jitted one-step programs of the packed path, per robot layout
        if dt is not None and _robot_axis is None:
            warn_if_limits_unstable(_caller, robot, integrator, dt, substeps, limit_frequency, limit_damping_ratio)
            warn_if_velocity_limits_unstable(_caller, robot, integrator, dt, substeps, velocity_limits,
                                             velocity_limit_rate)

    def __repr__(self):
        folded = sum(self.structure.count().values())
        return (f"Simulator({self.structure.name!r}, {self.structure.dof} DOF, integrator={self.integrator!r}, "
                f"substeps={self.substeps}, dt={self.dt}, dynamics={self.dynamics!r}, {folded} entries folded)")

    @property
    def compiler_options(self) -> dict:
        """The XLA options the simulator compiles with (``FAST_MATH``)."""
        return dict(FAST_MATH)

    def jit(self, fn, **jit_kwargs):
        """``jax.jit(fn, ...)`` with the simulator's compiler options added (for a function of yours that
        calls the simulator inside: a training step, a loss, an environment step)."""
        options = {**self.compiler_options, **(jit_kwargs.pop("compiler_options", None) or {})}
        return jax.jit(fn, compiler_options=options, **jit_kwargs)

    def check(self, robot: Robot, robot_axis=None, _caller="Simulator") -> None:
        """Raise ``StructureMismatchError`` if ``robot`` (concrete) does not fit the structure."""
        if not self.specialised:  # static fields and shapes only
            self.structure.check(robot, _caller, robot_axis=robot_axis)
            return
        if self._checked is not None and self._checked() is robot:
            return
        self.structure.check(robot, _caller, robot_axis=robot_axis)
        if not _any_tracer(robot):
            try:
                self._checked = weakref.ref(robot)
            except TypeError:
                self._checked = None

    # ---- calls ---------------------------------------------------------------------------------------
    def rollout(self, robot: Robot, states: SimState, taus: jax.Array, dt: float | None = None, *,
                robot_axis: int | None = None, keep_trajectory: bool = True, _caller: str = "Simulator.rollout",
                _one_step: bool = False):
        """Step a batch of arms open loop.

        Args:
            robot: the model (traced); with ``robot_axis=0`` its array fields carry a leading (B,) axis.
            states: ``SimState`` with q, qd (B, n), t and diverged (B,).
            taus: (T, B, n) efforts [N m | N], one (B, n) slab per step.
            dt: step length [s] (default: the simulator's).
            keep_trajectory: return the (B, T, ...) trajectory; ``False`` returns ``None`` in its place.

        Returns:
            (final_states, trajectory): q, qd (B, n) / (B, T, n); t, diverged (B,) / (B, T); equal to
            ``jax.vmap(jaxarm.rollout, in_axes=(robot_axis, 0, 1))`` (tested).
        """
        if robot_axis not in (None, 0):
            raise ArgumentError(f"{_caller}: robot_axis={robot_axis!r}; expected None or 0")
        taus = sim._float_input(_caller, "taus", taus, robot)
        dt = self._checked_call(states, taus, dt, _one_step, _caller)
        self.check(robot, robot_axis, _caller)
        # A concrete robot was just checked on the host (once per robot object); only a traced one (inside
        # the caller's jit) needs the in-program check that flags a mismatching structure.
        static = self._static(robot_axis=robot_axis, keep_trajectory=keep_trajectory,
                              check=self.specialised and _any_tracer(robot), one_step=_one_step)
        args = (robot, states, taus, dt, self.limit_frequency, self.limit_damping_ratio, self.velocity_limit_rate)
        if _any_tracer(args):
            return _rollout(*args, **static)  # inside the caller's transformation: inlined
        try:
            return _rollout_fast_math(*args, **static)
        except ValueError as error:  # called under a jit that closed over every input
            if "compiler_options" not in str(error):
                raise
            return _rollout(*args, **static)

    def _checked_call(self, states, taus, dt, one_step: bool, caller: str):
        """Raise ``ValueError`` naming the argument for mis-shaped ``states``/``taus`` or a missing dt;
        returns the dt to use."""
        n = self.structure.dof
        if states.q.ndim != 2 or states.q.shape[1] != n:
            raise ArgumentError(f"{caller}: states.q has shape {states.q.shape}; expected (B, {n})")
        batch = states.q.shape[0]
        if one_step and taus.shape != (batch, n):
            raise ArgumentError(f"{caller}: tau has shape {taus.shape}; expected ({batch}, {n})")
        if not one_step and (taus.ndim != 3 or taus.shape[1:] != (batch, n)):
            raise ArgumentError(f"{caller}: taus has shape {taus.shape}; expected (T, {batch}, {n})")
        if dt is None:
            dt = self.dt
            if dt is None:
                raise ArgumentError(f"{caller}: dt is None; pass dt= here or to the Simulator")
        else:  # the Simulator's own dt was checked when it was built
            check_dt(caller, dt)
        return dt

    def _static(self, **options) -> dict:
        """The static arguments of ``_rollout`` for this simulator, with the call's ``options``."""
        return dict(structure=self.structure, integrator=self.integrator, substeps=self.substeps,
                    dynamics=self.dynamics, formulation=self._formulation, velocity_limits=self.velocity_limits,
                    **options)

    def _one_step_static(self) -> tuple:
        """``_static`` of the packed one-step programs, as sorted (name, value) pairs (hashable)."""
        return tuple(sorted(self._static(robot_axis=None, keep_trajectory=False, check=False, one_step=True).items()))

    def step(self, robot: Robot, states: SimState, tau: jax.Array, dt: float | None = None, *,
             robot_axis: int | None = None) -> SimState:
        """One step of a batch: ``states`` (B, n), ``tau`` (B, n) -> the next states (one jitted call).

        Called from Python with a concrete robot (a control loop), the robot's arrays and the step
        settings travel as one packed buffer, built once per robot object and ``dt``: the per-call
        cost of a small program is mostly its argument buffers (docs/simulator.md, "Latency").
        """
        if tau.ndim != 2:
            raise ArgumentError(f"Simulator.step: tau has shape {tau.shape}; expected (B, {self.structure.dof})")
        # The robot itself is checked for tracers when it is packed (a cached one was concrete).
        if robot_axis is None and self.specialised and not _any_tracer(states.q, states.qd, states.t,
                                                                          states.diverged, tau, dt):
            packed = self._packed_robot(robot, dt, states, tau)
            if packed is not None:
                return self._step_packed(packed, states, tau)
        return self.rollout(robot, states, tau, dt, robot_axis=robot_axis, keep_trajectory=False,
                            _caller="Simulator.step", _one_step=True)[0]

    def stepper(self, robot: Robot, state: SimState, dt: float | None = None, *, backend: str = "xla"):
        """A ``jaxarm.stepper.Stepper``: these arms stepped in place from Python (a control loop), the
        state kept as one buffer; ``stepper.step(tau)``, then ``stepper.q``/``.qd`` (NumPy). Same physics
        as ``step``. ``backend="xla"`` runs the compiled step on JAX's device; ``backend="c"`` translates
        that same traced step to C and builds it with the system's compiler (CPU, for one or a few arms:
        the lowest latency; docs/simulator.md, "Latency")."""
        from jaxarm.stepper import Stepper  # stepper.py imports this module

        return Stepper(self, robot, state, dt, backend=backend)

    def _packed_robot(self, robot, dt, states, tau):
        """(buffer, treedef, shapes) of ``robot`` and the step settings, cached for the last robot
        object and ``dt``; ``None`` where the robot's leaves do not share one float dtype."""
        dt = self._checked_call(states, tau, dt, True, "Simulator.step")
        cached = self._packed
        if cached is not None and cached[0]() is robot and _same_setting(cached[1], dt):
            packed = cached[2]
        else:
            if _any_tracer(robot):  # a robot traced in a jit whose states are not: the general path
                return None
            self.check(robot, None, "Simulator.step")
            packed = _packing.pack(robot, (dt, self.limit_frequency, self.limit_damping_ratio,
                                           self.velocity_limit_rate))
            if packed is None:
                return None
            try:
                self._packed = (weakref.ref(robot), dt, packed)
            except TypeError:
                self._packed = None
        return packed

    def _step_packed(self, packed, states, tau):
        buffer, treedef, shapes = packed
        key = (treedef, shapes)
        program = self._packed_steps.get(key)
        if program is None:
            program = _packed_step_program("step", treedef, shapes, self._one_step_static())
            self._packed_steps[key] = program
        q, qd, t, diverged = program(buffer, states.q, states.qd, states.t, states.diverged, tau)
        return SimState(q=q, qd=qd, t=t, diverged=diverged)


    def _stepper_program(self, treedef, shapes):
        """The jitted (robot buffer, state buffer, tau) -> state buffer step of ``Simulator.stepper``, one
        per robot layout (the same one-step ``_rollout`` as ``_step_packed``)."""
        key = ("stepper", treedef, shapes)
        program = self._packed_steps.get(key)
        if program is None:
            program = _packed_step_program("stepper", treedef, shapes, self._one_step_static())
            self._packed_steps[key] = program
        return program

    def _stepper_c_program(self, treedef, shapes, robot_buffer):
        """``_stepper_program``'s step of one arm translated to C (``jaxarm._jaxpr_c``) and run on every
        row of the state (the vmapped step, one arm at a time); one per robot layout and dtype, for every
        batch size. ``robot_buffer``: the packed robot (``_packing.pack``), for its size and dtype."""
        from jaxarm import _jaxpr_c  # ctypes, subprocess: only for the C backend

        dtype = robot_buffer.dtype
        key = ("stepper-c", treedef, shapes, np.dtype(dtype))
        program = self._packed_steps.get(key)
        if program is None:
            n = self.structure.dof
            arguments = [jax.ShapeDtypeStruct(shape, dtype) for shape in (robot_buffer.shape, (1, 2 * n + 2), (1, n))]
            traced = jax.make_jaxpr(self._stepper_program(treedef, shapes).__wrapped__)(*arguments)
            try:
                program = _jaxpr_c.CProgram(traced, batched=(False, True, True))
            except NotImplementedError as error:
                raise NotImplementedError(f"Simulator.stepper(backend='c'): {error} (dynamics={self.dynamics!r}, "
                                          f"integrator={self.integrator!r}); use backend='xla'") from None
            self._packed_steps[key] = program
        return program


def _same_setting(a, b) -> bool:
    """Identity, or equal Python numbers (an array ``dt`` is compared by identity: no transfer)."""
    return a is b or (type(a) in (float, int) and type(b) in (float, int) and a == b)


_Tracer = jax.core.Tracer  # looked up once: _any_tracer runs on Simulator.step's per-call path


def _any_tracer(*trees) -> bool:
    return any(isinstance(x, _Tracer) for x in jax.tree.leaves(trees))


# Shared by every Simulator: a new simulator of the same structure and options (one per episode, or
# the same arm built twice) reuses the compiled step instead of compiling it again. Each simulator
# keeps its own dict in front of this cache, so a call from Python hashes nothing large.
@functools.lru_cache(maxsize=128)
def _packed_step_program(kind: str, treedef, shapes, static: tuple):
    """The jitted one-step program of the packed path: ``kind="step"`` is ``_step_unpacking`` (for
    ``Simulator.step``), ``"stepper"`` is ``_step_state_buffer`` (for ``Simulator.stepper``)."""
    static = dict(static)
    if kind == "step":
        function = functools.partial(_step_unpacking, treedef=treedef, shapes=shapes, static=static)
    else:
        function = functools.partial(_step_state_buffer, n=static["structure"].dof, treedef=treedef,
                                     shapes=shapes, static=static)
    return jax.jit(function, compiler_options=FAST_MATH)


def _step_unpacking(buffer, q, qd, t, diverged, tau, *, treedef, shapes, static):
    """``_rollout``'s one step with the robot and the step settings read from one packed buffer."""
    robot, (dt, limit_frequency, limit_damping_ratio, rate) = _packing.unpack(buffer, treedef, shapes, 4)
    final, _ = _rollout(robot, SimState(q=q, qd=qd, t=t, diverged=diverged), tau, dt, limit_frequency,
                        limit_damping_ratio, rate, **static)
    return final.q, final.qd, final.t, final.diverged


def _step_state_buffer(robot_buffer, state_buffer, tau, *, n, treedef, shapes, static):
    """``_step_unpacking`` with the state as one (B, 2n + 2) buffer [q | qd | t | diverged] in and out."""
    robot, (dt, limit_frequency, limit_damping_ratio, rate) = _packing.unpack(robot_buffer, treedef, shapes, 4)
    state = SimState(q=state_buffer[:, :n], qd=state_buffer[:, n:2 * n], t=state_buffer[:, 2 * n],
                     diverged=state_buffer[:, 2 * n + 1] > 0.5)
    final, _ = _rollout(robot, state, tau, dt, limit_frequency, limit_damping_ratio, rate, **static)
    # Packed after a barrier: fused into the concatenate, a 7-DOF step re-evaluates its kinematics once
    # per output column (docs/simulator.md, "Latency").
    final = jax.lax.optimization_barrier(final)
    return jnp.concatenate([final.q, final.qd, final.t[:, None], final.diverged[:, None].astype(final.q.dtype)],
                           axis=1)

# A gradient through a rollout recomputes each step from its carry (``jax.checkpoint`` of the step)
# rather than storing the step's intermediates for all T steps: the reverse pass then reads O(n) values
# per arm and step from memory instead of thousands. Read when a program is traced (bench/gradients.py
# times both).
CHECKPOINT_STEPS = True


def _rollout(robot, states, taus, dt, limit_frequency, limit_damping_ratio, velocity_limit_rate=DEFAULT_VELOCITY_LIMIT_RATE,
             *, structure, integrator, substeps, robot_axis, keep_trajectory, check, dynamics, one_step=False,
             formulation=None, velocity_limits=False):
    if one_step:  # Simulator.step: taus is one (B, n) slab; the leading axis is added inside the jit
        taus = taus[None]
    if dynamics == "reference":
        return _reference_rollout(robot, states, taus, dt, limit_frequency, limit_damping_ratio,
                                  robot_axis=robot_axis, keep_trajectory=keep_trajectory, integrator=integrator,
                                  substeps=substeps, velocity_limits=velocity_limits,
                                  velocity_limit_rate=velocity_limit_rate)
    n = structure.dof
    step_all = jax.vmap(
        lambda r, q, v, t, d, u: step_rows(structure, r, q, v, t, d, u, dt, limit_frequency, limit_damping_ratio,
                                           integrator, substeps, formulation, velocity_limits=velocity_limits,
                                           velocity_limit_rate=velocity_limit_rate),
        in_axes=(robot_axis, 0, 0, 0, 0, 0))

    if CHECKPOINT_STEPS:  # under reverse mode each step is recomputed from its carry (no per-step residuals)
        step_all = jax.checkpoint(step_all, prevent_cse=False)

    # The scan carries one (B,) array per joint (batch-last rows), never an (n, B) array: stacking
    # the rows inside the loop lets XLA fuse the whole step into the concatenate and re-evaluate the
    # shared kinematics once per output row (docs/simulator.md, "layout").
    def body(carry, tau_rows):
        carry = step_all(robot, *carry, tau_rows)
        return carry, (carry if keep_trajectory else None)

    rows = lambda x: tuple(x[..., j] for j in range(n))
    carry = (rows(states.q), rows(states.qd), states.t, states.diverged)
    (q, v, t, diverged), trajectory = jax.lax.scan(body, carry, rows(taus))
    final = SimState(q=jnp.stack(q, axis=-1), qd=jnp.stack(v, axis=-1), t=t, diverged=diverged)
    if keep_trajectory:
        q_rows, v_rows, ts, flags = trajectory  # (T, B) each
        trajectory = SimState(q=jnp.swapaxes(jnp.stack(q_rows, axis=-1), 0, 1),
                              qd=jnp.swapaxes(jnp.stack(v_rows, axis=-1), 0, 1), t=ts.T, diverged=flags.T)
    if check:  # a traced robot whose structural entries differ: NaN and diverged, never a wrong answer
        ok = structure.matches(robot) if robot_axis is None else jax.vmap(structure.matches)(robot)
        ok = jnp.broadcast_to(ok, final.t.shape)
        nan = jnp.asarray(jnp.nan, final.q.dtype)
        flag = lambda s, ok_: SimState(q=jnp.where(ok_[..., None], s.q, nan), qd=jnp.where(ok_[..., None], s.qd, nan),
                                       t=s.t, diverged=s.diverged | ~ok_)
        final = flag(final, ok)
        if keep_trajectory:
            trajectory = flag(trajectory, jnp.broadcast_to(ok[:, None], trajectory.t.shape))
    return final, trajectory


def _reference_rollout(robot, states, taus, dt, limit_frequency, limit_damping_ratio, *, robot_axis,
                       keep_trajectory, integrator, substeps, velocity_limits, velocity_limit_rate):
    batch_last = SimState(q=1, qd=1, t=0, diverged=0)
    options = dict(integrator=integrator, substeps=substeps, limit_frequency=limit_frequency,
                   limit_damping_ratio=limit_damping_ratio, dynamics="reference", velocity_limits=velocity_limits,
                   velocity_limit_rate=velocity_limit_rate)
    step_all = jax.vmap(lambda r, s, u: sim.step(r, s, u, dt, **options),
                        in_axes=(robot_axis, batch_last, 1), out_axes=batch_last)

    def body(s, tau):
        s_next = step_all(robot, s, tau)
        return s_next, (s_next if keep_trajectory else None)

    inner = dataclasses.replace(states, q=states.q.T, qd=states.qd.T)
    final, trajectory = jax.lax.scan(body, inner, jnp.swapaxes(taus, 1, 2))
    final = dataclasses.replace(final, q=final.q.T, qd=final.qd.T)
    if keep_trajectory:
        trajectory = SimState(q=jnp.transpose(trajectory.q, (2, 0, 1)), qd=jnp.transpose(trajectory.qd, (2, 0, 1)),
                              t=trajectory.t.T, diverged=trajectory.diverged.T)
    return final, trajectory


_STATIC = ("structure", "integrator", "substeps", "robot_axis", "keep_trajectory", "check", "dynamics", "one_step",
           "formulation", "velocity_limits")
_rollout_fast_math = jax.jit(_rollout, static_argnames=_STATIC, compiler_options=FAST_MATH)

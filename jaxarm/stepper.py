"""Arms stepped in place from Python, like MuJoCo's ``mj_step``: the control-loop form of the simulator.

``Simulator.step(robot, state, tau)`` is a pure function: four state arrays and the torques in, four
arrays out. From Python each argument and result buffer costs a few microseconds of dispatch, which
at one arm is most of the call (docs/simulator.md, "Latency"). A ``Stepper`` keeps the state on the
device as **one** (B, 2n + 2) buffer [q | qd | t | diverged] and the robot as another, so that a
step is one compiled call with three arguments and one result::

    stepper = jaxarm.Simulator(robot, dt=1e-3).stepper(robot, state)   # state: SimState (B, n)
    for _ in range(1000):
        stepper.step(tau)              # tau: (B, n) [N m | N], NumPy or JAX
        q, qd = stepper.q, stepper.qd  # NumPy (B, n), read from the device on demand (read-only views)

It runs the same one-step program as ``Simulator.step`` (``jaxarm.simulator._rollout``'s step, built by
``Simulator._stepper_program``; tested equal to the reference rollout).
What recompiles: a new batch size, dtype or robot layout. What does not: ``set_robot`` with new
masses, inertias, friction or limits, a new ``dt``, or ``reset``.

``backend="c"`` (``Simulator.stepper(robot, state, dt, backend="c")``): that same one-step program,
traced for one arm, is translated to C (``jaxarm._jaxpr_c``), built once with the system's C compiler
(cached under ``$JAXARM_CACHE_DIR``, default ``~/.cache/jaxarm``) and run on each arm in turn, the state
in host memory. It has no dispatch cost: a 7-DOF step from Python takes about as long as ``mj_step``
(docs/simulator.md, "Latency"). The program is the same for every batch size (a new one builds
nothing); the XLA backend is the one for large batches, and the only one inside ``jit``/``grad``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxarm import _packing
from jaxarm.integrators import check_dt, warn_if_limits_unstable
from jaxarm.robot import Robot
from jaxarm.sim import SimState
from jaxarm.simulator import _any_tracer

BACKENDS = ("xla", "c")


class Stepper:
    """``simulator``'s arms, stepped in place (see the module docstring); build it with
    ``Simulator.stepper(robot, state, dt=None)``."""

    def __init__(self, simulator, robot: Robot, state: SimState, dt: float | None = None, backend: str = "xla"):
        if backend not in BACKENDS:
            raise ValueError(f"Simulator.stepper: backend={backend!r}; expected one of {list(BACKENDS)}")
        self._simulator = simulator
        self._n = simulator.structure.dof
        self.backend = backend
        self._layout = self._tau_shape = None
        self.set_robot(robot, dt)
        self.reset(state)

    # ---- what the loop calls -------------------------------------------------------------------------
    def step(self, tau) -> None:
        """Advance every arm by ``dt`` with ``tau`` (B, n) held constant (NumPy or JAX array)."""
        if getattr(tau, "shape", None) != self._tau_shape:
            raise ValueError(f"Stepper.step: tau has shape {getattr(tau, 'shape', type(tau).__name__)}; "
                             f"expected {self._tau_shape}")
        if self.backend == "c":
            self._tau[...] = tau  # cast and copied into the buffer whose address the program holds
            self._function(self._batch, self._robot_address, self._addresses[self._current], self._tau_address,
                           self._addresses[1 - self._current])
            self._current = 1 - self._current
            self._host = None
            return
        if tau.dtype != self._dtype:
            tau = np.asarray(tau, self._dtype)
        self._state = self._program(self._robot, self._state, tau)
        self._host = None

    @property
    def q(self) -> np.ndarray:
        """(B, n) joint positions [rad | m] after the last step."""
        return self._read()[:, :self._n]

    @property
    def qd(self) -> np.ndarray:
        """(B, n) joint velocities [rad/s | m/s]."""
        return self._read()[:, self._n:2 * self._n]

    @property
    def t(self) -> np.ndarray:
        """(B,) simulated time [s]."""
        return self._read()[:, 2 * self._n]

    @property
    def diverged(self) -> np.ndarray:
        """(B,) bool: True once an arm's step produced a non-finite state (its last finite state is kept)."""
        return self._read()[:, 2 * self._n + 1] > 0.5

    @property
    def state(self) -> SimState:
        """The current state as a ``SimState`` of JAX arrays, for the functional API."""
        return SimState(q=jnp.asarray(self.q), qd=jnp.asarray(self.qd), t=jnp.asarray(self.t),
                        diverged=jnp.asarray(self.diverged))

    # ---- what changes rarely -------------------------------------------------------------------------
    def set_robot(self, robot: Robot, dt: float | None = None) -> None:
        """Step ``robot`` (checked against the simulator's structure) from now on; new values and a new
        ``dt`` reuse the compiled program."""
        simulator = self._simulator
        if dt is None and simulator.dt is None:
            raise ValueError("Simulator.stepper: dt is None; pass dt= here or to the Simulator")
        if not isinstance(robot, Robot):
            raise TypeError(f"Simulator.stepper: robot={type(robot).__name__}; expected a jaxarm.Robot")
        if _any_tracer(robot, dt):
            raise TypeError("Simulator.stepper: the robot and dt must be concrete (a Stepper is stepped from "
                            "Python); inside a jit use Simulator.step or Simulator.rollout")
        simulator.check(robot, None, "Simulator.stepper")
        if dt is None:
            dt = simulator.dt
        else:  # the Simulator checked and warned for its own dt
            check_dt("Simulator.stepper", dt)
            warn_if_limits_unstable("Simulator.stepper", robot, simulator.integrator, dt, simulator.substeps,
                                    simulator.limit_frequency, simulator.limit_damping_ratio)
        packed = _packing.pack(robot, (dt, simulator.limit_frequency, simulator.limit_damping_ratio,
                                       simulator.velocity_limit_rate))
        if packed is None:
            dtypes = sorted({str(jnp.result_type(leaf)) for leaf in jax.tree.leaves(robot)})
            raise TypeError(f"Simulator.stepper: the robot's arrays have dtypes {dtypes}; expected one floating "
                            "dtype (cast them, e.g. jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), robot))")
        buffer, treedef, shapes = packed
        if getattr(self, "_dtype", buffer.dtype) != buffer.dtype:
            raise TypeError(f"Stepper.set_robot: the robot's dtype is {buffer.dtype}; this stepper's state is "
                            f"{self._dtype}")
        self._robot, self._dtype = buffer, buffer.dtype
        self._layout = (treedef, shapes)
        if self.backend == "xla":
            self._program = simulator._stepper_program(treedef, shapes)
        else:
            self._robot = np.array(buffer)  # the C program reads it in place
            self._robot_address = self._robot.ctypes.data
            if self._tau_shape is not None:  # reset has made the state buffers
                self._bind_c_program()

    def reset(self, state: SimState) -> None:
        """Start again from ``state`` (q, qd (B, n), t, diverged (B,)); a new batch size compiles anew on
        the XLA backend (the C backend's program serves every batch size)."""
        n = self._n
        q = np.asarray(state.q)
        if q.ndim != 2 or q.shape[1] != n:
            raise ValueError(f"Simulator.stepper: state.q has shape {q.shape}; expected (B, {n})")
        batch = q.shape[0]
        for name in ("qd", "t", "diverged"):
            shape = np.shape(getattr(state, name))
            expected = (batch, n) if name == "qd" else (batch,)
            if shape != expected:
                raise ValueError(f"Simulator.stepper: state.{name} has shape {shape}; expected {expected}")
        if q.dtype != self._dtype:
            raise TypeError(f"Simulator.stepper: state.q has dtype {q.dtype}; the robot's is {self._dtype} "
                            "(make the state with jaxarm.init_state(robot, ...))")
        columns = [q, np.asarray(state.qd), np.asarray(state.t)[:, None], np.asarray(state.diverged)[:, None]]
        packed = np.concatenate([c.astype(self._dtype) for c in columns], axis=1)
        self._tau_shape = (batch, n)
        self._host = None
        if self.backend == "xla":
            self._state = jnp.asarray(packed)
            return
        # Two state buffers, stepped from one into the other: their addresses are taken once (reading an
        # array's address costs more than the step of a 4-DOF arm).
        self._buffers = (packed, np.empty_like(packed))
        self._addresses = tuple(b.ctypes.data for b in self._buffers)
        self._current = 0
        self._tau = np.zeros((batch, n), self._dtype)
        self._tau_address = self._tau.ctypes.data
        self._bind_c_program()

    def _bind_c_program(self) -> None:
        program = self._simulator._stepper_c_program(*self._layout, self._robot)
        self._program, self._function, self._batch = program, program.batched_function, self._tau_shape[0]

    def _read(self) -> np.ndarray:
        if self._host is None:
            if self.backend == "xla":
                self._host = np.asarray(self._state)
            else:  # a snapshot, as the XLA backend's: the next step writes into the other buffer
                self._host = self._buffers[self._current].copy()
                self._host.flags.writeable = False
        return self._host

    def __repr__(self):
        return f"Stepper({self._tau_shape[0]} arms, backend={self.backend!r}, {self._simulator!r})"

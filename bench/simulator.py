"""Simulator benchmark: jaxarm as users call it vs MuJoCo (``mujoco.rollout``) and MJX, in one run.

Run from the repository root (tooling, not installed with the package)::

    python bench/simulator.py                                 # rrpr, puma560, panda; float32 Euler; batch 4096
    python bench/simulator.py --models rrpr --dtypes float32 float64 --integrators semi_implicit_euler rk4
    python bench/simulator.py --integrators semi_implicit_euler implicitfast --calls Simulator --no-mjx --no-latency

It is a script, not a test: the numbers depend on the machine and its load (the load average is
recorded with every run). It writes ``results.json`` and ``table.md`` to ``--out``
(default ``runs/bench/``).

Rows, each its own label (``--calls`` picks them):

* ``batched_rollout`` -- ``jaxarm.batched_rollout(robot, states, taus, dt, keep_trajectory=False)``,
  the robot an argument (traced), nothing folded (``RobotStructure.generic``);
* ``Simulator`` -- ``jaxarm.Simulator(robot, dt=dt).rollout(robot, states, taus, keep_trajectory=False)``,
  the robot an argument (traced), its structural zeros/ones folded: the explicit specialisation;
* ``Simulator in user jit`` -- the same call inside the caller's plain ``jax.jit`` with the robot as
  an argument (compiled with the caller's options: no fast math);
* ``closed over`` -- the Simulator call inside a jit that closes over the robot, so XLA folds every
  robot constant: not what users call, listed for comparison only.

For each: steps/s = batch x steps / seconds of the compiled call (best of ``--repeats`` after a
warm-up), its compile time, XLA's cost-analysis flops per arm-step (XLA counts a while-loop body
once: the rollout's body is one step; RK4's stage scan is counted once too, so RK4 rows show about a
quarter of its flops), GFLOP/s and the percentage of a float32 matmul's GFLOP/s (the machine's
practical peak). MuJoCo: ``mujoco.rollout`` (``--nthread``, default 2) on ``jaxarm.to_mjcf``'s model
without joint ranges and ``frictionloss`` (``MuJoCo``) and with them (``MuJoCo+c``: its constraint
solver, the physics jaxarm runs), same dt and integrator; the ratio column uses the faster of the
two. MJX: ``mujoco.mjx`` (jit, vmap, scan) on the unconstrained model (``--no-mjx`` skips it).
Latency (``--latency-only`` for just these): one step of one arm from Python, state fed back --
``Simulator.step`` (the pure function, a ``SimState`` in and out), ``Stepper.step`` followed by
reading ``stepper.q`` (the state kept on the device, as ``mj_step`` keeps ``mjData``), the same with
``backend="c"`` (the traced step translated to C; NumPy torques) and its bare C program, a trivial
jitted call (the floor of any jitted call on the machine) and ``mujoco.mj_step``; and the device
compute of one step at batch 1 (a 2 000-step rollout of one arm divided by 2 000: what a
single-step call cannot go below, whatever its dispatch).

``main`` runs inside ``jax.enable_x64(True)`` (a scoped context) so float64 rows exist; importing
this file changes nothing in JAX's configuration.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import re
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxarm
from _timing import best_time
from jaxarm import _fast, sim, simulator as simulator_module
from jaxarm.mjcf import to_mjcf

MJ_INTEGRATOR = {"semi_implicit_euler": "Euler", "rk4": "RK4", "implicitfast": "implicitfast"}
CALLS = ("batched_rollout", "Simulator", "Simulator in user jit", "closed over")
# The traced step settings of _rollout after dt: limit frequency, limit damping ratio, velocity-limit rate.
_SETTINGS = (sim.DEFAULT_LIMIT_FREQUENCY, sim.DEFAULT_LIMIT_DAMPING_RATIO, sim.DEFAULT_VELOCITY_LIMIT_RATE)


def _cast(robot, dtype):
    return jax.tree.map(lambda x: x.astype(dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x, robot)


def _flops(compiled):
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, (list, tuple)) else cost
    return float(cost.get("flops", float("nan"))) if cost else float("nan")


def _programs(call, robot, simulator, dt, integrator):
    """(jitted function, its arguments) for one labelled call."""
    def user(r, s, u):
        return simulator.rollout(r, s, u, keep_trajectory=False)[0]

    if call == "batched_rollout":  # the public function's own jit, robot traced
        generic = jaxarm.Simulator(robot, integrator=integrator, specialise=False)
        static = dict(structure=generic.structure, integrator=integrator, substeps=1, robot_axis=None,
                      keep_trajectory=False, check=False, dynamics="fast", velocity_limits=generic.velocity_limits)
        fn = lambda r, s, u: simulator_module._rollout_fast_math.lower(r, s, u, dt, *_SETTINGS, **static)
        return fn, True
    if call == "Simulator":  # exactly the program Simulator.rollout runs at top level
        static = dict(structure=simulator.structure, integrator=integrator, substeps=1, robot_axis=None,
                      keep_trajectory=False, check=False, dynamics="fast", formulation=simulator._formulation,
                      velocity_limits=simulator.velocity_limits)
        fn = lambda r, s, u: simulator_module._rollout_fast_math.lower(r, s, u, dt, *_SETTINGS, **static)
        return fn, True
    if call == "Simulator in user jit":
        return (lambda r, s, u: jax.jit(user).lower(r, s, u)), False
    if call == "closed over":
        jitted = jax.jit(lambda s, u: user(robot, s, u), compiler_options=sim.FAST_MATH)
        return (lambda r, s, u: jitted.lower(s, u)), False
    raise ValueError(f"unknown call {call!r}; expected one of {list(CALLS)}")


def bench_jax(call, robot, dtype, integrator, batch, steps, dt, repeats, formulation=None):
    robot = _cast(robot, dtype)
    q0 = jnp.asarray(jaxarm.sample_configurations(robot, batch, seed=0), dtype=dtype)
    states = sim.init_state(robot, q0)
    taus = jnp.zeros((steps, batch, robot.dof), dtype)
    simulator = jaxarm.Simulator(robot, dt=dt, integrator=integrator, _formulation=formulation)
    lower, full_args = _programs(call, robot, simulator, dt, integrator)
    t0 = time.perf_counter()
    compiled = lower(robot, states, taus).compile()
    compile_s = time.perf_counter() - t0
    if call in ("batched_rollout", "Simulator"):
        args = (robot, states, taus, dt, *_SETTINGS)
        run = lambda: compiled(*args)[0]
    elif call == "closed over":
        run = lambda: compiled(states, taus)
    else:
        run = lambda: compiled(robot, states, taus)
    out = jax.block_until_ready(run())
    seconds = best_time(run, repeats)
    return dict(steps_per_s=batch * steps / seconds, compile_s=compile_s, flops_per_step=_flops(compiled) / batch,
                diverged=int(np.asarray(out.diverged).sum()), folded=sum(simulator.structure.count().values()))


def _mjcf(robot, integrator, dt, constraints):
    """The exported MJCF; ``constraints=False`` drops joint ranges and ``frictionloss``, which MuJoCo
    treats as constraints solved iteratively."""
    xml = to_mjcf(robot, timestep=dt, integrator=MJ_INTEGRATOR[integrator], mass_floor=1e-9, inertia_floor=1e-9)
    return xml if constraints else re.sub(r' (frictionloss|range)="[^"]*"', "", xml)


def bench_mujoco(robot, integrator, batch, steps, dt, repeats, nthread, constraints=False, control=None):
    """``mujoco.rollout`` of ``batch`` arms from ``sample_configurations(robot, batch, seed=0)`` at rest;
    ``control``: (batch, steps, n) efforts (``to_mjcf``'s unit-gear motors), default zero."""
    import mujoco
    from mujoco import rollout

    model = mujoco.MjModel.from_xml_string(_mjcf(robot, integrator, dt, constraints))
    datas = [mujoco.MjData(model) for _ in range(nthread)]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.zeros((batch, mujoco.mj_stateSize(model, spec)))
    for i, q in enumerate(jaxarm.sample_configurations(robot, batch, seed=0)):
        datas[0].qpos[:] = q
        datas[0].qvel[:] = 0
        mujoco.mj_getState(model, datas[0], state0[i], spec)
    control = np.zeros((batch, steps, model.nu)) if control is None else np.asarray(control, np.float64)
    out = np.zeros((batch, steps, state0.shape[1]))
    call = lambda: rollout.rollout(model, datas, state0, control, state=out, persistent_pool=True)
    call()
    return dict(steps_per_s=batch * steps / best_time(call, repeats))


def bench_mjx(robot, integrator, batch, steps, dt, repeats):
    try:
        import mujoco
        from mujoco import mjx
    except ImportError:
        return None
    model = mujoco.MjModel.from_xml_string(_mjcf(robot, integrator, dt, constraints=False))
    mx = mjx.put_model(model)
    q0 = jnp.asarray(jaxarm.sample_configurations(robot, batch, seed=0))
    data = jax.vmap(lambda q: mjx.make_data(mx).replace(qpos=q))(q0)

    def run(d):
        return jax.lax.scan(lambda d_, _: (mjx.step(mx, d_), None), d, None, length=steps)[0]

    t0 = time.perf_counter()
    compiled = jax.jit(jax.vmap(run)).lower(data).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(data))
    return dict(steps_per_s=batch * steps / best_time(lambda: compiled(data), repeats), compile_s=compile_s)


def _interleaved_medians(calls: dict, rounds=10, per_round=200) -> dict:
    """Seconds per call (median) of each ``calls[name]()``, the calls taken in turns -- ``rounds`` rounds
    of ``per_round`` calls each -- so that every figure sees the same moments of this machine (its
    speed drifts by tens of percent within minutes); one warm-up call each first."""
    for call in calls.values():
        call()
    times = {name: [] for name in calls}
    for _ in range(rounds):
        for name, call in calls.items():
            for _ in range(per_round):
                t0 = time.perf_counter()
                call()
                times[name].append(time.perf_counter() - t0)
    return {name: float(np.median(t)) for name, t in times.items()}


def _one_arm(robot, dtype):
    robot = _cast(robot, dtype)
    state = sim.init_state(robot, jnp.asarray(jaxarm.sample_configurations(robot, 1, seed=0), dtype=dtype))
    return robot, state, jnp.zeros((1, robot.dof), dtype)


def step_call(robot, dtype):
    """One ``Simulator.step`` of one arm from Python, state fed back (the pure function)."""
    robot, state, tau = _one_arm(robot, dtype)
    simulator = jaxarm.Simulator(robot, dt=1e-3)
    box = [state]

    def call():
        box[0] = jax.block_until_ready(simulator.step(robot, box[0], tau))
    return call


def _stepper_loop_call(stepper, tau):
    def call():
        stepper.step(tau)
        return stepper.q
    return call


def stepper_call(robot, dtype):
    """One ``Stepper.step`` (state kept on the device) plus reading q back as NumPy: what a Python
    control loop does, as with ``mj_step`` and ``data.qpos``."""
    robot, state, tau = _one_arm(robot, dtype)
    return _stepper_loop_call(jaxarm.Simulator(robot, dt=1e-3).stepper(robot, state), tau)


def c_stepper_calls(robot, dtype):
    """For ``Simulator.stepper(..., backend="c")`` built from nothing in an empty cache directory: the
    seconds it took (trace, translate, C compile); its ``stepper_call`` (NumPy torques, a host loop's: a
    device array would add its transfer); and a call of its bare C program (one ``ctypes`` call on
    buffers whose addresses are taken once, without the ``Stepper``'s Python)."""
    import tempfile
    from unittest import mock

    robot, state, tau = _one_arm(robot, dtype)
    with tempfile.TemporaryDirectory() as cache, mock.patch.dict(os.environ, {"JAXARM_CACHE_DIR": cache}):
        start = time.perf_counter()
        stepper = jaxarm.Simulator(robot, dt=1e-3).stepper(robot, state, backend="c")
        build_s = time.perf_counter() - start
    function, addresses = stepper._function, (stepper._robot_address, stepper._addresses[0], stepper._tau_address,
                                              stepper._addresses[1])

    def program_call(stepper=stepper):  # the default keeps the stepper, whose buffers the addresses point into, alive
        function(1, *addresses)
    return build_s, _stepper_loop_call(stepper, np.asarray(tau)), program_call


def trivial_call():
    """A jitted ``x + 1`` on a (4,) array: the floor of any jitted call on this machine."""
    x = jnp.zeros(4, jnp.float32)
    f = jax.jit(lambda a: a + 1)
    return lambda: jax.block_until_ready(f(x))


def batch1_compute_s(robot, dtype, steps=2000, repeats=5):
    """Seconds one step of one arm costs on the device: a ``steps``-step ``Simulator.rollout`` of a
    batch of 1 (one call, no Python per step) divided by ``steps``. What a single-step call cannot go
    below, whatever its dispatch costs."""
    robot = jax.tree.map(lambda x: jnp.asarray(x, dtype), robot)
    simulator = jaxarm.Simulator(robot, dt=1e-3)
    state = sim.init_state(robot, jnp.asarray(jaxarm.sample_configurations(robot, 1, seed=0), dtype))
    taus = jnp.zeros((steps, 1, robot.dof), dtype)
    run = lambda: jax.block_until_ready(simulator.rollout(robot, state, taus, keep_trajectory=False)[0].q)
    run()
    return best_time(run, repeats) / steps


def mj_step_call(robot):
    import mujoco

    model = mujoco.MjModel.from_xml_string(to_mjcf(robot, mass_floor=1e-9, inertia_floor=1e-9))
    data = mujoco.MjData(model)
    return lambda: mujoco.mj_step(model, data)


def matmul_gflops(n=1024, repeats=5):
    a = jnp.ones((n, n), jnp.float32)
    f = jax.jit(lambda x: x @ x)
    jax.block_until_ready(f(a))
    return 2 * n**3 / best_time(lambda: f(a), repeats) / 1e9


def _table(rows, meta):
    lines = [f"{meta['date']}; {meta['machine']}; JAX {meta['jax']}, MuJoCo {meta['mujoco']}; load average "
             f"{meta['load_before']} before, {meta['load_after']} after; batch {meta['batch']}, {meta['steps']} "
             f"steps per call, dt {meta['dt']} s, best of {meta['repeats']}; MuJoCo nthread {meta['nthread']}; "
             f"matmul peak {meta['matmul_gflops']:.1f} GFLOP/s.", "",
             f"Command: `{meta['command']}`", "",
             "| model | dtype | integrator | call | M steps/s | compile s | flops/step | GFLOP/s | % peak "
             "| MuJoCo M/s | MuJoCo+c M/s | x best MuJoCo | MJX M/s | x MJX |",
             "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        gflops = r["steps_per_s"] * r["flops_per_step"] / 1e9
        best_mj = max(r["mujoco_steps_per_s"], r["mujoco_constrained_steps_per_s"])
        mjx_ = r.get("mjx_steps_per_s")
        lines.append(
            f"| {r['model']} | {r['dtype']} | {r['integrator']} | {r['call']} | {r['steps_per_s'] / 1e6:.3g} | "
            f"{r['compile_s']:.1f} | {r['flops_per_step']:.0f} | {gflops:.1f} | "
            f"{100 * gflops / meta['matmul_gflops']:.0f} | {r['mujoco_steps_per_s'] / 1e6:.3g} | "
            f"{r['mujoco_constrained_steps_per_s'] / 1e6:.3g} | {r['steps_per_s'] / best_mj:.2f} | "
            + (f"{mjx_ / 1e6:.3g} | {r['steps_per_s'] / mjx_:.1f} |" if mjx_ else "n/a | n/a |"))
    if meta.get("latency"):
        lines += ["", "Per-call latency from Python, one arm, one step, state fed back, torques a device array (NumPy for backend='c'); and the device compute of one step at batch 1 "
                  "(medians of 2000 calls each, taken in turns): "
                  + ", ".join(f"{k} {v * 1e6:.1f} us" for k, v in meta["latency"].items())]
    if meta.get("c_stepper_build_s"):
        lines += ["", "Building Simulator.stepper(backend='c') from an empty cache (trace, translate, C compile): "
                  + ", ".join(f"{k} {v:.2f} s" for k, v in meta["c_stepper_build_s"].items())]
    return "\n".join(lines) + "\n"


def main(argv=None):
    """Entry point: float64 is on only for the duration of the run."""
    with jax.enable_x64(True):
        return _main(argv)


def _load():
    return os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3


def _main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=["rrpr", "puma560", "panda"])
    parser.add_argument("--dtypes", nargs="+", default=["float32"])
    parser.add_argument("--integrators", nargs="+", default=["semi_implicit_euler"])
    parser.add_argument("--calls", nargs="+", default=list(CALLS), choices=list(CALLS))
    parser.add_argument("--formulations", nargs="+", default=[], choices=list(_fast.FORMULATIONS),
                        help="also time the Simulator row with these bias formulations (jaxarm._fast; "
                             f"default {_fast.FORMULATION!r}), each its own row")
    parser.add_argument("--generic-max-dof", type=int, default=4,
                        help="time batched_rollout (nothing folded) only up to this DOF (its compile grows "
                             "steeply: puma560 had not compiled after 20 min, issue 11)")
    parser.add_argument("--batch", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=50, help="steps per timed call")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--dt", type=float, default=1e-3)
    parser.add_argument("--nthread", type=int, default=2, help="MuJoCo rollout threads")
    parser.add_argument("--no-mjx", action="store_true")
    parser.add_argument("--mjx-steps", type=int, default=5,
                        help="steps per timed MJX call (MJX on CPU runs ~1e3-1e4 arm-steps/s: a 50-step call of "
                             "4096 arms would take minutes); best of 2")
    parser.add_argument("--no-latency", action="store_true")
    parser.add_argument("--latency-only", action="store_true", help="only the per-call latency from Python")
    parser.add_argument("--out", default="runs/bench")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    import mujoco

    load_before = [round(x, 1) for x in _load()]
    rows = []
    for name in [] if args.latency_only else args.models:
        robot = jaxarm.load_robot(name)
        for integrator in args.integrators:
            mj = bench_mujoco(robot, integrator, args.batch, args.steps, args.dt, args.repeats, args.nthread)
            mj_c = bench_mujoco(robot, integrator, args.batch, args.steps, args.dt, args.repeats, args.nthread,
                                constraints=True)
            mjx_ = None if args.no_mjx else bench_mjx(robot, integrator, args.batch, args.mjx_steps, args.dt, 2)
            print(f"{name} {integrator}: MuJoCo {mj['steps_per_s'] / 1e6:.3g} M steps/s, MuJoCo+c "
                  f"{mj_c['steps_per_s'] / 1e6:.3g}, MJX " + (f"{mjx_['steps_per_s'] / 1e6:.3g}" if mjx_ else "-")
                  + (f" (compile {mjx_['compile_s']:.0f} s)" if mjx_ else ""), flush=True)
            for dtype in args.dtypes:
                extra = [("Simulator", f) for f in args.formulations if f != _fast.FORMULATION]
                for call, formulation in [(c, None) for c in args.calls] + extra:
                    if call == "batched_rollout" and robot.dof > args.generic_max_dof:
                        continue
                    r = bench_jax(call, robot, jnp.dtype(dtype), integrator, args.batch, args.steps, args.dt,
                                  args.repeats, formulation)
                    call = call if formulation is None else f"{call} ({formulation} formulation)"
                    r.update(model=name, dtype=dtype, integrator=integrator, call=call, batch=args.batch,
                             mujoco_steps_per_s=mj["steps_per_s"], mujoco_constrained_steps_per_s=mj_c["steps_per_s"],
                             mjx_steps_per_s=mjx_["steps_per_s"] if mjx_ else None)
                    rows.append(r)
                    best = max(mj["steps_per_s"], mj_c["steps_per_s"])
                    print(f"{name} {dtype} {integrator} [{call}]: {r['steps_per_s'] / 1e6:.3g} M steps/s "
                          f"({r['steps_per_s'] / best:.2f}x MuJoCo), compile {r['compile_s']:.1f} s, "
                          f"{r['flops_per_step']:.0f} flops/step", flush=True)
    lat, c_builds = {}, {}
    if not args.no_latency:
        calls = {"trivial jitted call": trivial_call()}
        for name in args.models:
            robot = jaxarm.load_robot(name)
            for d in args.dtypes:
                calls[f"Simulator.step {name} {d}"] = step_call(robot, jnp.dtype(d))
                calls[f"Stepper.step + q {name} {d}"] = stepper_call(robot, jnp.dtype(d))
                build_s, stepper_c, program_c = c_stepper_calls(robot, jnp.dtype(d))
                calls[f"Stepper.step + q, backend='c' {name} {d}"] = stepper_c
                calls[f"the C program alone (one ctypes call) {name} {d}"] = program_c
                c_builds[f"{name} {d}"] = round(build_s, 2)
            calls[f"mujoco mj_step {name}"] = mj_step_call(robot)
        lat = _interleaved_medians(calls)
        for name in args.models:
            for d in args.dtypes:
                lat[f"device compute of one step at batch 1 (inside a rollout) {name} {d}"] = batch1_compute_s(
                    jaxarm.load_robot(name), jnp.dtype(d))
    meta = dict(date=datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
                machine=f"{platform.machine()}, {os.cpu_count()} cores ({platform.platform()})",
                jax=jax.__version__, mujoco=mujoco.__version__, batch=args.batch, steps=args.steps, dt=args.dt,
                repeats=args.repeats, nthread=args.nthread, matmul_gflops=matmul_gflops(), latency=lat,
                c_stepper_build_s=c_builds,
                load_before=load_before, load_after=[round(x, 1) for x in _load()],
                command="python bench/simulator.py " + " ".join(argv if argv is not None else os.sys.argv[1:]))
    (out / "results.json").write_text(json.dumps(dict(meta=meta, rows=rows), indent=1))
    table = _table(rows, meta)
    (out / "table.md").write_text(table)
    print(table)
    return rows


if __name__ == "__main__":
    main()

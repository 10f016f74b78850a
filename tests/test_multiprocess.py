"""Two CPU processes on localhost, connected by ``jax.distributed`` (JAX's CPU collectives, gloo),
started by the test, against one process with the same total batch:

* ``jaxarm.sharding.sharded_rollout`` over a mesh spanning both processes is bit-identical to the
  one-process rollout of the same batch;
* one jitted-PPO update with the envs split over the two processes gives the parameters (and the
  whole training state) of the one-process update, to float32 rounding;
* the checkpoint the two-process run wrote (process 0 only) resumes in one process, and the resumed
  run equals the one-process run resumed from its own checkpoint.

Each process is a fresh interpreter (XLA's devices are fixed when JAX starts); the workers set JAX's
options in their own script (x64 for the rollout), never through the library.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import textwrap

import numpy as np
import pytest

# The rollout of the first test: the arms of a batch of 6 split over the mesh ``mesh``.
ROLLOUT = textwrap.dedent("""
    robot = jaxarm.load_robot("planar2")
    batch, steps = 6, 30
    q0 = jnp.asarray(jaxarm.sample_configurations(robot, batch, seed=0))
    taus = jnp.asarray(np.random.default_rng(0).normal(size=(steps, batch, robot.dof)))
    final, traj = sharding.sharded_rollout(robot, sim.init_state(robot, q0), taus, 1e-3, mesh)
""")

WORKER = "ROLLOUT = " + repr(ROLLOUT) + "\nmesh = None\n" + textwrap.dedent('''
    import json, sys
    from pathlib import Path

    n_proc, rank, port, out = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], Path(sys.argv[4])
    job = json.loads(sys.argv[5])
    import jax
    if n_proc > 1:
        # What jaxarm-train does from JAX_COORDINATOR_ADDRESS / JAX_NUM_PROCESSES / JAX_PROCESS_ID.
        import os
        os.environ.update(JAX_COORDINATOR_ADDRESS=f"localhost:{port}", JAX_NUM_PROCESSES=str(n_proc),
                          JAX_PROCESS_ID=str(rank))
        from jaxarm.train.distributed import initialize
        assert initialize()
    assert jax.process_count() == n_proc and len(jax.devices()) == n_proc, jax.devices()
    import jax.numpy as jnp
    import numpy as np
    import jaxarm
    from jaxarm import sharding, sim
    mesh = sharding.batch_mesh()

    # 1. sharded_rollout over every process's devices, float64 (ROLLOUT, shared with the test).
    if job["rollout"]:
        with jax.enable_x64(True):
            exec(ROLLOUT)
            assert len(final.q.sharding.device_set) == n_proc
            assert len(final.q.addressable_shards) == 1
            assert final.q.addressable_shards[0].data.shape == (batch // n_proc, robot.dof)
            host = sharding.to_host({"q": final.q, "qd": final.qd, "traj_q": traj.q, "traj_qd": traj.qd})
        if rank == 0:
            np.savez(out / f"rollout_{n_proc}.npz", **host)

    # 2. jax.PPO, float32 as the CLI trains: one update (320 env steps) to a run folder, then a resume.
    from jaxarm.envs import register_envs
    from jaxarm.train.config import load_config
    from jaxarm.train.run import train
    from jaxarm.train.seeds import layout
    register_envs()
    cfg = out / "tiny.yaml"
    for run, total, resume in job["runs"]:
        config = load_config(cfg, [f"run_dir={out / run}", f"total_timesteps={total}"])
        assert layout(config).split == ("env" if n_proc > 1 else None)  # the envs are split over the processes
        train(config, resume=resume, verbose=False)
        if rank == 0:  # the checkpoint of this segment, before a later resume overwrites it
            import shutil
            shutil.copy(out / run / "checkpoint.npz", out / f"{run}_{total}.npz")
    print("WORKER_OK", rank)
''')

TINY = """
env_id: jaxarm/Reach-v0
env_kwargs: {robot: planar2, action_mode: pd, horizon: 20, success_threshold: 0.2}
algo: jax.PPO
n_envs: 32
total_timesteps: 320
seed: 0
algo_kwargs: {n_steps: 10, n_minibatches: 2, n_epochs: 2, anneal_lr: false, net_arch: [16]}
eval_freq: 320
checkpoint_freq: 320
n_eval_targets: 8
gif_episodes: 0
progress_bar: false
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _run(tmp_path, n_proc: int, runs: list, rollout: bool = False) -> None:
    script = tmp_path / "worker.py"
    script.write_text(WORKER)
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    env.update(JAX_PLATFORMS="cpu", JAX_CPU_COLLECTIVES_IMPLEMENTATION="gloo")
    env["XLA_FLAGS"] = " ".join(f for f in env.get("XLA_FLAGS", "").split() if "device_count" not in f)
    port = str(_free_port())
    procs = [subprocess.Popen([sys.executable, str(script), str(n_proc), str(rank), port, str(tmp_path),
                               json.dumps({"rollout": rollout, "runs": runs})], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for rank in range(n_proc)]
    outputs = []
    try:
        for p in procs:
            outputs.append(p.communicate(timeout=600)[0])
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    for rank, (p, text) in enumerate(zip(procs, outputs)):
        assert p.returncode == 0 and f"WORKER_OK {rank}" in text, f"process {rank} of {n_proc}:\n{text[-4000:]}"


def _leaves(path):
    with np.load(path) as data:
        return [data[k] for k in sorted(data.files)]


def test_sharded_rollout_over_two_processes_is_bit_identical_to_one(tmp_path):
    import jax
    import jax.numpy as jnp

    import jaxarm
    from jaxarm import sharding, sim

    _run(tmp_path, 2, [], rollout=True)
    two = np.load(tmp_path / "rollout_2.npz")
    # The same program in this one process (float64, as conftest sets; the same XLA flags), one device.
    scope = dict(jax=jax, jnp=jnp, np=np, jaxarm=jaxarm, sharding=sharding, sim=sim,
                 mesh=sharding.batch_mesh(jax.devices()[:1]))
    exec(ROLLOUT, scope)
    one = {"q": scope["final"].q, "qd": scope["final"].qd, "traj_q": scope["traj"].q, "traj_qd": scope["traj"].qd}
    for name in ("q", "qd", "traj_q", "traj_qd"):
        np.testing.assert_array_equal(two[name], np.asarray(one[name]), err_msg=name)
    assert np.all(np.isfinite(two["traj_q"])) and not np.allclose(two["q"], two["traj_q"][:, 0])


# Two interpreters compile the PPO update and run it split, then one interpreter compiles the
# reference and two resumes: about 80 s of CPU on the 2 cores. -m extended.
@pytest.mark.extended
def test_ppo_over_two_processes_matches_one_and_resumes_in_one(tmp_path):
    (tmp_path / "tiny.yaml").write_text(TINY)
    _run(tmp_path, 2, [["two", 320, False]])
    # The two-process run wrote its folder once (process 0): one checkpoint, one set of evaluations.
    assert json.loads((tmp_path / "two" / "progress.json").read_text())["num_timesteps"] == 320
    assert len(json.loads((tmp_path / "two" / "evaluations.json").read_text())) == 1
    # One process: the reference update, then both checkpoints resumed here to 640 env steps.
    _run(tmp_path, 1, [["one", 320, False], ["two", 640, True], ["one", 640, True]])

    # One update: the whole training state (networks, Adam moments, observation statistics, env
    # states and keys, PRNG key) of the split run equals the one-process state to float32 rounding
    # (the split sums of the gradient, loss and statistics round differently); integer leaves exactly.
    _assert_states_match(_leaves(tmp_path / "two_320.npz"), _leaves(tmp_path / "one_320.npz"))
    # The resumes: the two-process checkpoint resumed in one process == the one-process checkpoint resumed.
    _assert_states_match(_leaves(tmp_path / "two_640.npz"), _leaves(tmp_path / "one_640.npz"))
    for a, b in zip(_leaves(tmp_path / "two" / "final_model.npz"), _leaves(tmp_path / "one" / "final_model.npz")):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)
    progress = json.loads((tmp_path / "two" / "progress.json").read_text())
    assert progress["num_timesteps"] == 640 and progress["segments"] == [0, 320], progress
    evals = [e["timesteps"] for e in json.loads((tmp_path / "two" / "evaluations.json").read_text())]
    assert evals == [320, 640], evals


def _assert_states_match(got, ref):
    assert len(got) == len(ref) > 10
    for i, (a, b) in enumerate(zip(got, ref)):
        assert a.shape == b.shape and a.dtype == b.dtype, (i, a.shape, b.shape)
        if np.issubdtype(a.dtype, np.floating):
            np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5, err_msg=f"leaf {i}")
        else:
            np.testing.assert_array_equal(a, b, err_msg=f"leaf {i}")

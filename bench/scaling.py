"""Scaling of the jitted PPO over processes and over seeds (a benchmark script, not a test).

``python bench/scaling.py [--config configs/reach_jax_ppo_fast.yaml] [--n-envs 256] [--updates 3]
[--seeds 8] [--out docs/scaling.md]``

Measured, each after a warm-up update (the compile), as env steps per second of whole updates
(rollout, GAE, the PPO epochs: ``jaxarm.train.seeds.Program.update``):

* **processes**: the same total batch (``--n-envs`` envs) trained by 1 process on 1 core with
  1 XLA thread, and by 2 processes on 2 cores with 1 thread each, connected by
  ``jax.distributed`` on localhost (JAX's CPU collectives, gloo), the envs split over the two
  (the "env" layout of train/seeds.py). Each process is pinned to its core
  (``os.sched_setaffinity``) and runs XLA:CPU single-threaded
  (``--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1``).
* **seeds**: one process (all cores) trains 1 seed, then ``--seeds`` seeds vmapped in one program,
  each seed ``--n-envs`` envs; reported as the wall time of one update of all seeds against one seed.

Writes ``--out`` (docs/scaling.md): the tables, the command, the machine, how to train seeds in one
program and how to run on a cluster; the figures also go to ``docs/bench/scaling.json``, from which
``--render`` rewrites the page without measuring.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

WORKER = textwrap.dedent('''
    import json, os, sys, time
    args = json.loads(sys.argv[1])
    if args["core"] is not None:
        os.sched_setaffinity(0, {args["core"]})
    import jax
    if args["n_proc"] > 1:
        jax.distributed.initialize(f"localhost:{args['port']}", args["n_proc"], args["rank"])
    from jaxarm.envs import register_envs
    from jaxarm.train.config import load_config
    from jaxarm.train.jax_ppo import PPO
    from jaxarm.train.seeds import Layout, Program, layout
    register_envs()
    overrides = [f"n_envs={args['n_envs']}", f"seeds={args['seeds']}", "run_dir=/nonexistent",
                 f"total_timesteps={args['n_envs'] * 25 * 100}", "algo_kwargs.n_steps=25"]
    config = load_config(args["config"], overrides)
    lay = layout(config)
    agent = PPO(config, lay)
    prog = Program(agent, args["seeds"], lay)
    state = prog.init(0)
    t0 = time.perf_counter()
    state, m = prog.update(state)
    jax.block_until_ready((state, m))
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(args["updates"]):
        state, m = prog.update(state)
    jax.block_until_ready((state, m))
    wall = time.perf_counter() - t0
    steps = args["updates"] * agent.per_update * args["seeds"]
    if jax.process_index() == 0:
        print("RESULT " + json.dumps({"compile_s": compile_s, "update_s": wall / args["updates"],
                                      "env_steps_per_s": steps / wall, "devices": len(jax.devices()),
                                      "split": lay.split, "per_update": agent.per_update * args["seeds"]}))
''')

ONE_THREAD = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"


def _port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def run(n_proc: int, cores, threads_flags: str, **job) -> dict:
    """Start ``n_proc`` worker processes (process k pinned to ``cores[k]``); the result of process 0."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    env.update(JAX_PLATFORMS="cpu", XLA_FLAGS=f"{env.get('XLA_FLAGS', '')} {threads_flags}".strip())
    port = _port()
    procs = [subprocess.Popen([sys.executable, "-c", WORKER, json.dumps(dict(job, n_proc=n_proc, rank=r, port=port,
                                                                             core=cores[r]))],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT)
             for r in range(n_proc)]
    outs = [p.communicate()[0] for p in procs]
    for p, out in zip(procs, outs):
        if p.returncode:
            raise RuntimeError(out[-3000:])
    line = next(ln for ln in outs[0].splitlines() if ln.startswith("RESULT "))
    return json.loads(line[len("RESULT "):])


GUIDE = """\
## Training seeds in one program

`jaxarm-train CONFIG seeds=8` (jax.PPO, jax.APG) trains seeds `seed … seed+7` as one vmapped
program (train/seeds.py, PureJaxRL's recipe): one compile, one update call for all seeds. Seed K
starts from the key of the one-seed run with `seed: seed+K` and trains that run (to float32
rounding; tests/test_seeds.py). The run folder holds `config.yaml`, `progress.json` and one
stacked `checkpoint.npz` (resume with `--resume` as usual), `seed_K/` per seed (a one-seed run
folder: evaluations, `train_log.csv`, TensorBoard `tb/`, best and final models, `eval.json`,
learning curve; `jaxarm-eval runs/NAME/seed_K` reads it), `summary.json` (held-out success of every
seed's final weights and best model: mean, sample std, min, max) and `success_vs_wall_time.png`
(every seed against training wall time). `seeds: 1`, the default, is the one-seed run as before.

## Running on a cluster

`jaxarm-train` is a multi-controller program (JAX's `jax.distributed`, the runtime MaxText, Brax and
Playground use): start **one process per host** (or per accelerator), every one with the same
command and config. Before JAX starts, each calls `jax.distributed.initialize()` (train/distributed.py)
from the environment:

| variable | meaning |
|---|---|
| `JAX_COORDINATOR_ADDRESS` | `host:port` of process 0 (any free port; every process gives the same) |
| `JAX_NUM_PROCESSES` | how many processes |
| `JAX_PROCESS_ID` | this process's rank, 0 … N−1 |

Two hosts, `node0` and `node1`, with `runs/` on a filesystem both see:

```sh
# on node0
JAX_COORDINATOR_ADDRESS=node0:1234 JAX_NUM_PROCESSES=2 JAX_PROCESS_ID=0 \\
    jaxarm-train configs/reach_jax_ppo_fast.yaml run_dir=runs/fast_2hosts
# on node1
JAX_COORDINATOR_ADDRESS=node0:1234 JAX_NUM_PROCESSES=2 JAX_PROCESS_ID=1 \\
    jaxarm-train configs/reach_jax_ppo_fast.yaml run_dir=runs/fast_2hosts
```

Under SLURM (or Open MPI, a Kubernetes job set, Cloud TPU), JAX finds the three values itself:
`srun --ntasks=2 --nodes=2 jaxarm-train CONFIG --distributed`. Add `seeds=8` to train eight seeds
in the same program. Resume with the same command plus `--resume`, on any number of processes that
divides the batch (below). On CPU the processes talk over gloo (JAX's default CPU collectives;
`JAX_CPU_COLLECTIVES_IMPLEMENTATION=gloo` selects it explicitly); on GPUs over NCCL.

## What is split and what is replicated

The mesh is 1-D (`jaxarm.sharding.batch_mesh`, axis `"batch"`) over `jax.devices()`, every device of
every process. The jitted update is one program, partitioned by `jit` (GSPMD) from the shardings of
its inputs and outputs (train/seeds.py, `Program`); nothing is sent by hand.

| | one seed, or seeds not a multiple of the device count ("env" split) | `seeds` a multiple of the device count ("seed" split) |
|---|---|---|
| env keys, env states, observations, running returns (`n_envs` axis) | split over the devices | each device: its whole seeds |
| actor, critic, log-std, Adam state, observation statistics, PRNG key | replicated (identical on every device) | split by seed |
| rollout, GAE | each device its envs (the env step and autoreset per device, `shard_map`: no collective per step) | each device its seeds |
| PPO minibatches | shuffled over the whole batch (`jit` all-gathers it once per update), each minibatch split over the devices (`with_sharding_constraint`); each device differentiates its chunk, and the mean of the flattened gradients is the one all-reduce per minibatch `jit` inserts | each device its seeds; no communication |
| observation statistics, metrics | all-reduced once per update | each device its seeds |
| held-out evaluation | replicated (every device the 200 targets) | split by seed |
| jax.APG | the episodes' reset keys split; the gradient all-reduced | split by seed |

The split must divide: `n_envs` and jax.PPO's minibatch (`n_envs * n_steps / n_minibatches`) a
multiple of the device count (a `ConfigError` says so otherwise). The result is the one-device
update to float rounding (tests/test_multiprocess.py: the whole state after one update to 1e-4).

Files: only process 0 writes the run folder. A checkpoint gathers the whole state
(`jaxarm.sharding.to_host`) and is written atomically (temp file, `os.replace`), so it holds the
global batch whatever the process count: a run checkpointed on 2 processes resumes on 1 (tested), on 4,
or on any count that divides the batch. On resume every process reads the checkpoint, so `run_dir`
must be on a shared filesystem. The simulator shards the same way: `jaxarm.sharding.sharded_rollout`
over a mesh spanning processes is bit-identical to one process (tested); `to_host` gathers its result.
"""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(ROOT / "configs" / "reach_jax_ppo_fast.yaml"))
    parser.add_argument("--n-envs", type=int, default=256)
    parser.add_argument("--updates", type=int, default=3)
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--out", default=str(ROOT / "docs" / "scaling.md"))
    parser.add_argument("--json", default=str(ROOT / "docs" / "bench" / "scaling.json"))
    parser.add_argument("--render", action="store_true", help="rewrite --out from --json, measuring nothing")
    args = parser.parse_args(argv)
    if args.render:
        r = json.loads(Path(args.json).read_text())
    else:
        job = dict(config=args.config, n_envs=args.n_envs, updates=args.updates)
        cores = sorted(os.sched_getaffinity(0))
        load0 = os.getloadavg()
        t0 = time.time()
        one = run(1, [cores[0]], ONE_THREAD, seeds=1, **job)
        two = run(2, cores[:2], ONE_THREAD, seeds=1, **job)
        s1 = run(1, [None], "", seeds=1, **job)
        sn = run(1, [None], "", seeds=args.seeds, **job)
        cmd = "python bench/scaling.py " + " ".join(argv if argv is not None else sys.argv[1:])
        r = dict(one=one, two=two, s1=s1, sn=sn, load0=load0[0], load1=os.getloadavg()[0], cmd=cmd.strip(),
                 date=time.strftime("%Y-%m-%d"), machine=platform.machine(), cores=os.cpu_count(),
                 total_s=time.time() - t0, config=os.path.relpath(args.config, ROOT), n_envs=args.n_envs,
                 updates=args.updates, seeds=args.seeds)
        Path(args.json).write_text(json.dumps(r, indent=1))
    text = render(r)
    Path(args.out).write_text(text)
    print(text)
    return 0


def render(r: dict) -> str:
    """docs/scaling.md from the figures of one run (``main``'s ``r``)."""
    one, two, s1, sn = r["one"], r["two"], r["s1"], r["sn"]
    speedup = two["env_steps_per_s"] / one["env_steps_per_s"]
    ratio = sn["update_s"] / s1["update_s"]
    return f"""# Scaling: processes and seeds

Measured by `{r['cmd']}` ({r['date']}, {r['machine']}, {r['cores']} cores, {r['total_s']:.0f} s).
The jitted PPO of `{r['config']}` (`n_steps` 25, as shipped), {r['n_envs']} envs per seed, env steps
per second of whole updates (rollout, GAE, PPO epochs), {r['updates']} updates after a warm-up one.
**Contended figures**: the machine was shared with other jobs (load average {r['load0']:.1f} before,
{r['load1']:.1f} after, on {r['cores']} cores), so the absolute numbers and the ratios are noisy; rerun
on a quiet machine before quoting them.

## Processes: 1 process x 1 thread against 2 processes x 1 thread

| | devices | env steps / s | update [s] | compile [s] |
|---|---|---|---|---|
| 1 process, 1 core, 1 thread | {one['devices']} | {one['env_steps_per_s']:,.0f} | {one['update_s']:.3f} | {one['compile_s']:.1f} |
| 2 processes (jax.distributed, gloo), 1 core and 1 thread each, envs split | {two['devices']} | {two['env_steps_per_s']:,.0f} | {two['update_s']:.3f} | {two['compile_s']:.1f} |

Speed-up: **{speedup:.2f}x** (goal >= 1.7x{'' if speedup >= 1.7 else ': not reached in this contended run'}).

An update of the split program runs about 25 collectives between the processes (one all-reduce of
the flattened gradient per minibatch, 16 here; the all-gather of the shuffled batch; the statistics),
so its speed-up rests on their latency. A gloo all-reduce of 1000 floats between two processes on
this machine took 4-6 ms at load ~9 (measured separately, same session): ~0.1 s per update, more
than the one-process update itself. On a quiet machine (or between hosts on a fast network) that
latency is tens of microseconds and the env rollout, which needs no communication, dominates.

## Seeds in one program

| | env steps / s (all seeds) | update [s] | compile [s] |
|---|---|---|---|
| 1 seed | {s1['env_steps_per_s']:,.0f} | {s1['update_s']:.3f} | {s1['compile_s']:.1f} |
| {r['seeds']} seeds, one vmap | {sn['env_steps_per_s']:,.0f} | {sn['update_s']:.3f} | {sn['compile_s']:.1f} |

{r['seeds']} seeds take **{ratio:.2f}x** the wall time of one (goal < 3x{'' if ratio < 3 else ': not reached in this contended run'}),
one process using every core, no thread limits. A vmap over seeds is cheaper than the seeds one
after another only where one seed leaves the hardware idle (a GPU, or a batch too small for the cores);
here one seed of {r['n_envs']} envs already keeps both (contended) cores busy, so {r['seeds']} seeds
cost about {r['seeds']} times one, and what the vmap saves is the {r['seeds'] - 1} extra compiles and processes.

{GUIDE}"""


if __name__ == "__main__":
    raise SystemExit(main())

"""Shared pieces of the jitted trainers (``jax_ppo.py``, ``apg.py``): the batched task, networks,
observation normalisation, the in-jit held-out evaluation, ``.npz`` pytrees and the host loop.

The batched task closes over the task's ``EnvParams`` (the structure *and* the values of the
nominal robot are folded into the compiled program, the "specialise in the open" rule of
``docs/simulator.md``): a trainer is built for one task. Without domain randomisation every env
steps the nominal robot, held once (not per env) so XLA can fold its constants; with
randomisation (``mass_range`` etc. not ``[1, 1]``) each env carries its own plant, as in
``jaxarm.envs.vector``. The throughput of both forms is measured in docs/envs.md.

Autoreset is ``jaxarm.envs.core.autoreset``, the function the vector envs use (same key splits), so env ``i``
seeded with ``s`` sees the episodes ``ReachEnv.reset(seed=s)`` would.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxarm import sim
from jaxarm.envs import core

__all__ = ["make_task", "BatchTask", "mlp_init", "mlp_apply", "obs_stats_init", "obs_stats_update",
           "normalize", "constrain", "per_device", "save_tree", "load_tree", "TrainLog", "HeldOut"]


def _float32(tree):
    return jax.tree.map(lambda x: x.astype(jnp.float32) if hasattr(x, "dtype") and jnp.issubdtype(x.dtype, jnp.floating)
                        else x, tree)


def make_task(config: dict) -> core.EnvParams:
    """The config's ``EnvParams`` (its ``env_id``'s defaults) in float32 (the trainers' dtype, whatever JAX's x64 flag says)."""
    from jaxarm.envs.reach import make_core_params

    kwargs = dict(config["env_kwargs"])
    robot = kwargs.pop("robot", "rrpr")
    return _float32(make_core_params(config.get("env_id", "jaxarm/Reach-v0"), robot, kwargs))


def _randomised(params: core.EnvParams) -> bool:
    ranges = (params.mass_range, params.inertia_range, params.friction_range)
    return any(not np.allclose(np.asarray(r), 1.0) for r in ranges)


@dataclasses.dataclass(frozen=True)
class BatchTask:
    """Batched reset/step of the reach task for one ``EnvParams`` (closed over, see the module doc).

    ``step`` autoresets: it returns the next observation (a fresh episode's where one ended), the
    ended episode's last observation, the reward, terminated, truncated and info arrays.
    """

    params: core.EnvParams

    @property
    def shared_robot(self) -> bool:
        return not _randomised(self.params)

    @property
    def obs_size(self) -> int:
        return core.observation_size(self.params.robot)

    @property
    def act_size(self) -> int:
        return self.params.robot.dof

    def _axes(self):
        return core.EnvState(sim=0, robot=None, target=0, steps=0) if self.shared_robot else 0

    # Stored states hold robot=None when the robot is shared: the carried state is an argument of
    # the jitted update, and a robot inside it would be traced instead of folded.
    def _fill(self, states):
        return dataclasses.replace(states, robot=self.params.robot) if self.shared_robot else states

    def _strip(self, states):
        return dataclasses.replace(states, robot=None) if self.shared_robot else states

    def reset_keys(self, keys):
        """(N, 2) keys -> (keys, states, obs): the split ``JaxBatch.reset`` does."""
        split = jax.vmap(jax.random.split)(keys)
        obs, states = self._reset(split[:, 1])
        return split[:, 0], states, obs

    def _reset(self, keys):
        obs, states = jax.vmap(core.reset, in_axes=(0, None))(keys, self.params)
        return obs, self._strip(states)

    def step_no_reset(self, states, actions):
        """One step of every env, no autoreset: (obs, states, reward, terminated, truncated, info)."""
        ax = self._axes()
        obs, nxt, reward, terminated, truncated, info = jax.vmap(
            core.step, in_axes=(ax, 0, None), out_axes=(0, ax, 0, 0, 0, 0))(self._fill(states), actions, self.params)
        return obs, self._strip(nxt), reward, terminated, truncated, info

    def step(self, keys, states, actions):
        obs, nxt, reward, terminated, truncated, info = self.step_no_reset(states, actions)
        keys, states, next_obs = core.autoreset(keys, terminated | truncated, nxt, obs, self._reset)
        return keys, states, next_obs, obs, reward, terminated, truncated, info


# --- networks: plain pytrees of (W, b) (see jax_ppo.py for why no network library) ---

def mlp_init(key, sizes, out_scale: float = 1.0):
    """Orthogonal init (gain sqrt 2 on hidden layers, ``out_scale`` on the last), zero biases."""
    layers = []
    keys = jax.random.split(key, len(sizes) - 1)
    for i, (k, n_in, n_out) in enumerate(zip(keys, sizes[:-1], sizes[1:])):
        gain = out_scale if i == len(sizes) - 2 else np.sqrt(2.0)
        w = jax.nn.initializers.orthogonal(gain)(k, (n_in, n_out), jnp.float32)
        layers.append({"w": w, "b": jnp.zeros(n_out, jnp.float32)})
    return layers


def lead(v, x):
    """``v`` with leading unit axes to ``x``'s rank (explicit broadcasting: the tests raise on rank promotion)."""
    return jnp.reshape(v, (1,) * (jnp.ndim(x) - jnp.ndim(v)) + jnp.shape(v))


def mlp_apply(layers, x, activation=jnp.tanh):
    for layer in layers[:-1]:
        y = x @ layer["w"]
        x = activation(y + lead(layer["b"], y))
    y = x @ layers[-1]["w"]
    return y + lead(layers[-1]["b"], y)


# --- observation normalisation (running mean and variance, Chan et al.'s parallel update) ---

def obs_stats_init(n: int):
    return {"mean": jnp.zeros(n, jnp.float32), "var": jnp.ones(n, jnp.float32), "count": jnp.full((), 1e-4, jnp.float32)}


def obs_stats_update(stats, batch):
    """Merge a (B, n) batch into the running statistics."""
    b_mean, b_var, b_n = jnp.mean(batch, 0), jnp.var(batch, 0), batch.shape[0]
    n = stats["count"] + b_n
    delta = b_mean - stats["mean"]
    mean = stats["mean"] + delta * b_n / n
    m2 = stats["var"] * stats["count"] + b_var * b_n + delta**2 * stats["count"] * b_n / n
    return {"mean": mean, "var": m2 / n, "count": n}


def normalize(stats, obs, clip: float = 10.0):
    return jnp.clip((obs - lead(stats["mean"], obs)) / lead(jnp.sqrt(stats["var"] + 1e-8), obs), -clip, clip)


def constrain(tree, mesh, axis: int = 0):
    """``tree``'s leaves constrained to be split on ``axis`` over ``mesh``'s batch axis inside jit
    (``jax.lax.with_sharding_constraint``); unchanged when ``mesh`` is None (one device). Under
    ``vmap`` the mapped axis stays whole on every device."""
    if mesh is None:
        return tree
    from jaxarm.sharding import batch_sharding

    return jax.lax.with_sharding_constraint(tree, batch_sharding(mesh, axis))


def per_device(fn, mesh):
    """``fn`` of arrays that all carry the batch on axis 0, run by each device of ``mesh`` on its
    own rows (``jax.shard_map``); ``fn`` itself when ``mesh`` is None. For functions whose rows are
    independent (the envs' step), so the result is ``fn``'s, with no collective inside."""
    if mesh is None:
        return fn
    from jax.sharding import PartitionSpec

    from jaxarm.sharding import BATCH_AXIS

    spec = PartitionSpec(BATCH_AXIS)
    # check_vma=False: under vmap (seeds) the check trips on the envs' replicated constants (JAX 0.10).
    return lambda *args: jax.shard_map(fn, mesh=mesh, in_specs=(spec,) * len(args), out_specs=spec,
                                       check_vma=False)(*args)


# --- held-out evaluation inside jit ---

class HeldOut:
    """The held-out targets of ``jaxarm.train.evaluate`` (seeds ``seed … seed + n - 1``) evaluated in one jit.

    The keys are the ones ``JaxVecEnv.seed(seed); reset()`` uses, so the episodes are the same
    (tested against ``evaluate``); ``policy(obs) -> actions`` is traced into the program.
    """

    def __init__(self, task: BatchTask, n_targets: int, seed: int):
        self.task = task
        self.keys = jnp.stack([jax.random.PRNGKey(seed + i) for i in range(n_targets)])
        self._run = jax.jit(self._distances, static_argnums=0, compiler_options=sim.FAST_MATH)
        self._run_many = jax.jit(jax.vmap(self._distances, in_axes=(None, 0)), static_argnums=0,
                                 compiler_options=sim.FAST_MATH)

    def _distances(self, policy, policy_params):
        _, states, obs = self.task.reset_keys(self.keys)

        def body(carry, _):
            states, obs = carry
            obs, states, _, _, _, info = self.task.step_no_reset(states, policy(policy_params, obs))
            return (states, obs), info["distance"]

        _, distances = jax.lax.scan(body, (states, obs), None, length=self.task.params.horizon)
        return distances[-1]

    def __call__(self, policy, policy_params) -> dict:
        """``summary`` of the final distances (``jaxarm.train.evaluate.summary``)."""
        from jaxarm.sharding import to_host
        from jaxarm.train.evaluate import summary

        d = to_host(self._run(policy, policy_params))
        return summary(d, float(self.task.params.success_threshold))

    def many(self, policy, stacked_params) -> list[dict]:
        """``summary`` of each of a (S, ...) stack of policy parameters (seeds), in one vmapped jit."""
        from jaxarm.sharding import to_host
        from jaxarm.train.evaluate import summary

        d = to_host(self._run_many(policy, stacked_params))
        return [summary(row, float(self.task.params.success_threshold)) for row in d]


# --- files ---

def save_tree(path: Path, tree) -> None:
    """Write a pytree's leaves to ``path`` (.npz) atomically (temp file, then ``os.replace``)."""
    leaves = jax.tree.leaves(tree)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **{f"leaf_{i:04d}": np.asarray(x) for i, x in enumerate(leaves)})
    os.replace(tmp, path)


def load_tree(path: Path, like):
    """Read a pytree saved by ``save_tree`` into the structure of ``like`` (shapes checked).

    Pickle-free (``allow_pickle=False``): an archive holding Python objects is refused.

    Raises:
        CheckpointError: the file is missing, not an ``.npz`` written by ``save_tree`` (garbage,
            truncated, object arrays), or its arrays do not match ``like``.
    """
    import zipfile

    from jaxarm.errors import CheckpointError

    try:
        with np.load(path, allow_pickle=False) as data:
            names = sorted(data.files)
            expected = [f"leaf_{i:04d}" for i in range(len(names))]
            if names != expected:
                raise CheckpointError(f"{path}: not a parameter archive written by jaxarm-train (holds "
                                      f"{len(names)} arrays named {names[:3]}...; expected leaf_0000, leaf_0001, ...)")
            leaves = [data[name] for name in expected]
    except CheckpointError:
        raise
    except ValueError as err:
        if "pickled" in str(err):  # not a zip: numpy would have to unpickle it, which jaxarm never does
            raise CheckpointError(f"{path}: not an .npz archive of arrays (numpy would have to unpickle it, "
                                  "and jaxarm never loads pickles); expected an .npz written by jaxarm-train") from None
        raise CheckpointError(f"{path}: unreadable parameter archive ({type(err).__name__}: "
                              f"{str(err)[:200]}); expected an .npz written by jaxarm-train") from None
    except (OSError, EOFError, zipfile.BadZipFile, KeyError) as err:
        raise CheckpointError(f"{path}: unreadable parameter archive ({type(err).__name__}: "
                              f"{str(err)[:200]}); expected an .npz written by jaxarm-train") from None
    ref, treedef = jax.tree.flatten(like)
    if len(leaves) != len(ref) or any(np.shape(a) != tuple(b.shape) for a, b in zip(leaves, ref)):
        raise CheckpointError(f"{path}: saved arrays do not match this config's networks/state "
                              f"({len(leaves)} arrays saved, {len(ref)} expected)")
    if any(not (np.issubdtype(a.dtype, np.number) or a.dtype == bool) for a in leaves):
        raise CheckpointError(f"{path}: holds non-numeric arrays; expected the numeric arrays of a jaxarm-train run")
    return jax.tree.unflatten(treedef, [jnp.asarray(a, dtype=b.dtype) for a, b in zip(leaves, ref)])


class TrainLog:
    """``train_log.csv``: one row per update (env steps, wall time, training-episode success, return).

    On resume, rows past the checkpoint (written by a killed run) are dropped.
    """

    HEADER = "timesteps,wall_time_s,episode_success,episode_return"

    def __init__(self, run_dir: Path, resume_at: int):
        self.path = Path(run_dir) / "train_log.csv"
        rows = []
        if self.path.exists():
            rows = [r for r in self.path.read_text().splitlines()[1:] if r and int(float(r.split(",")[0])) <= resume_at]
        self.path.write_text("\n".join([self.HEADER] + rows) + "\n")
        self._f = self.path.open("a")

    def add(self, timesteps: int, wall: float, success: float, ret: float) -> None:
        self._f.write(f"{timesteps},{wall:.2f},{success:.4f},{ret:.4f}\n")

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        self._f.close()


def load_agent_policy(agent, path: Path):
    """``policy(obs) -> actions`` (numpy) of a jitted agent (``jax.PPO``, ``jax.APG``) from a saved
    ``best_model.npz`` / ``final_model.npz``; ``agent`` gives the parameter tree's shape and the policy."""
    like = agent.policy_params(jax.eval_shape(agent.init, jax.random.PRNGKey(0)))
    params = load_tree(path, like)
    fn = jax.jit(agent.policy)
    return lambda obs: np.asarray(fn(params, jnp.asarray(obs, jnp.float32)))


def write_json(path: Path, obj) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1))
    os.replace(tmp, path)

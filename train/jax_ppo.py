"""PPO in one jitted update (``algo: jax.PPO``): the reach task's core, the policy, GAE and the PPO
epochs in a single compiled function per update, PureJaxRL-style (C. Lu et al., "Discovered Policy
Optimisation", NeurIPS 2022, and its ``purejaxrl/ppo_continuous_action.py``).

One call of the jitted ``update`` collects ``n_envs x n_steps`` env steps with ``lax.scan`` over
``jaxarm.envs.core.step`` (vmapped, autoreset by mask), computes GAE (Schulman et al. 2016) and
runs ``n_epochs`` of clipped-surrogate PPO (Schulman et al. 2017) over ``n_minibatches``; the host
only dispatches one call per update and reads back a few scalars. Checkpoints, held-out
evaluations and logs happen between updates, so a run (and a resumed one) stops exactly at
``total_timesteps``, which must be a multiple of ``n_envs * n_steps``.

Networks are plain pytrees of ``(W, b)`` with ``optax`` (Adam, global-norm clipping): an MLP of
two hidden layers is a dozen lines, saves as ``.npz`` leaves, and a network library (flax's two
APIs, equinox) would add a dependency without changing what is computed.

Details that matter on this task (episodes end by time limit only, success is judged at the last
step): truncated episodes bootstrap ``r + gamma V(s_T)`` from the ended episode's last
observation; observations are normalised with running statistics (frozen during an update,
merged after it, saved with the policy); the policy is a Gaussian with state-independent
log-std, its actions clipped to [-1, 1] by the env; evaluation uses the mean action.

``algo_kwargs`` (defaults in ``DEFAULTS``): ``n_steps``, ``n_epochs``, ``n_minibatches``,
``learning_rate``, ``anneal_lr`` (linear to 0 over the run), ``gamma``, ``gae_lambda``,
``clip_range``, ``ent_coef``, ``vf_coef``, ``max_grad_norm``, ``net_arch``, ``log_std_init``,
``activation`` (tanh | relu | elu).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from jaxarm import sim
from jaxarm._xla import ONE_OFF
from jaxarm.train import _jax

__all__ = ["DEFAULTS", "validate_kwargs", "train", "load_policy", "check_checkpoint", "PPO", "MODEL_SUFFIX"]

MODEL_SUFFIX = ".npz"

DEFAULTS = {
    "n_steps": 16,
    "n_epochs": 4,
    "n_minibatches": 8,
    "learning_rate": 3e-4,
    "anneal_lr": True,
    "gamma": 0.97,
    "gae_lambda": 0.95,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "vf_coef": 0.5,
    "max_grad_norm": 0.5,
    "net_arch": [128, 128],
    "log_std_init": -0.5,
    "activation": "tanh",
}

ACTIVATIONS = {"tanh": jnp.tanh, "relu": jax.nn.relu, "elu": jax.nn.elu}


def validate_kwargs(config: dict) -> dict:
    """``algo_kwargs`` merged over ``DEFAULTS``; raises ``ConfigError`` naming the field."""
    from jaxarm.train.config import ConfigError

    kw = dict(DEFAULTS)
    unknown = sorted(set(config["algo_kwargs"]) - set(DEFAULTS))
    if unknown:
        raise ConfigError(f"algo_kwargs {unknown} are not options of jax.PPO; valid: {sorted(DEFAULTS)}")
    kw.update(config["algo_kwargs"])
    for key in ("n_steps", "n_epochs", "n_minibatches"):
        if isinstance(kw[key], float) and kw[key].is_integer():
            kw[key] = int(kw[key])
        if not isinstance(kw[key], int) or isinstance(kw[key], bool) or kw[key] < 1:
            raise ConfigError(f"algo_kwargs.{key}={kw[key]!r}; expected a positive int")
    if kw["activation"] not in ACTIVATIONS:
        raise ConfigError(f"algo_kwargs.activation={kw['activation']!r}; expected one of {sorted(ACTIVATIONS)}")
    per_update = config["n_envs"] * kw["n_steps"]
    if config["total_timesteps"] % per_update:
        lo = config["total_timesteps"] // per_update * per_update
        raise ConfigError(f"total_timesteps={config['total_timesteps']} must be a multiple of n_envs * n_steps = "
                          f"{per_update} (jax.PPO stops after whole updates); e.g. {lo or per_update} or {lo + per_update}")
    if per_update % kw["n_minibatches"]:
        raise ConfigError(f"n_envs * n_steps = {per_update} is not divisible by algo_kwargs.n_minibatches="
                          f"{kw['n_minibatches']}")
    return kw


def _shuffle(key, n: int):
    """A random permutation of ``range(n)``: one sort of 32-bit random keys.

    ``jax.random.permutation`` sorts twice (to make ties between keys vanishingly rare) and costs
    18 ms for n = 25 600 on these 2 cores, a quarter of a small network's PPO epoch; one sort
    costs 8 ms. A tie (probability ~n^2 / 2^33 per call, 8 % at n = 25 600) keeps two samples in
    their collected order, which no minibatch statistic can see.
    """
    return jnp.argsort(jax.random.bits(key, (n,), jnp.uint32))


def _normalize_adv(adv):
    """A minibatch's advantages to zero mean and unit standard deviation."""
    return (adv - adv.mean()) / (adv.std() + 1e-8)


def _gaussian_logp(a, mean, log_std):
    log_std = _jax.lead(log_std, a)
    return jnp.sum(-0.5 * ((a - mean) / jnp.exp(log_std)) ** 2 - log_std - 0.5 * math.log(2 * math.pi), axis=-1)


class PPO:
    """The jitted PPO of one config: ``init(key) -> state``, ``update(state) -> (state, metrics)``.

    ``state`` is a dict pytree (networks, optimiser, observation statistics, the envs' keys, states,
    observations and running returns, the PRNG key), saved whole as the checkpoint; the entries
    named in ``ENV_LEAVES`` carry the (n_envs,) axis that a mesh splits.

    ``layout`` (``jaxarm.train.seeds.layout``; default one device): with an "env" split, each
    update's shuffled minibatches are constrained to stay split over the mesh's devices, so every
    device computes the gradient of its share of the samples and ``jit`` all-reduces them.
    """

    ENV_LEAVES = ("env_keys", "env_states", "obs", "ep_return")

    def __init__(self, config: dict, layout=None):
        import optax

        self.config = config
        self.layout = layout
        self.mesh = None if layout is None else layout.env_mesh
        self.kw = kw = dict(config["algo_kwargs"])
        self.task = _jax.BatchTask(_jax.make_task(config))
        self.n_envs = int(config["n_envs"])
        self.per_update = self.n_envs * kw["n_steps"]
        self.n_updates = int(config["total_timesteps"]) // self.per_update
        self.act = ACTIVATIONS[kw["activation"]]
        steps = self.n_updates * kw["n_epochs"] * kw["n_minibatches"]
        lr = optax.linear_schedule(kw["learning_rate"], 0.0, max(steps, 1)) if kw["anneal_lr"] else kw["learning_rate"]
        self.opt = optax.chain(optax.clip_by_global_norm(kw["max_grad_norm"]), optax.adam(lr, eps=1e-5))
        self.update = jax.jit(self._update, donate_argnums=0, compiler_options=sim.FAST_MATH)
        self.init = jax.jit(self._init, compiler_options=ONE_OFF)  # runs once: compile fast (jaxarm._xla)

    # --- the policy ---
    def policy_params(self, state):
        """What the deployed policy needs: actor, log-std, observation statistics."""
        return {"actor": state["actor"], "log_std": state["log_std"], "obs_stats": state["obs_stats"]}

    def policy(self, pp, obs):
        """Deterministic actions (mean, clipped) for (N, obs) observations."""
        mean = _jax.mlp_apply(pp["actor"], _jax.normalize(pp["obs_stats"], obs.astype(jnp.float32)), self.act)
        return jnp.clip(mean, -1.0, 1.0)

    def _nets(self, key):
        sizes = list(self.kw["net_arch"])
        k_a, k_c = jax.random.split(key)
        n_obs, n_act = self.task.obs_size, self.task.act_size
        return {"actor": _jax.mlp_init(k_a, [n_obs] + sizes + [n_act], 0.01),
                "critic": _jax.mlp_init(k_c, [n_obs] + sizes + [1], 1.0),
                "log_std": jnp.full(n_act, self.kw["log_std_init"], jnp.float32)}

    def _init(self, key):
        k_net, k_env, k_run = jax.random.split(key, 3)
        nets = self._nets(k_net)
        env_keys = jax.random.split(k_env, self.n_envs)
        env_keys, states, obs = self.task.reset_keys(env_keys)
        stats = _jax.obs_stats_update(_jax.obs_stats_init(self.task.obs_size), obs)
        return dict(nets, opt=self.opt.init(nets), obs_stats=stats, env_keys=env_keys, env_states=states, obs=obs,
                    ep_return=jnp.zeros(self.n_envs, jnp.float32), key=k_run)

    # --- one update ---
    def _update(self, state):
        kw, task, act = self.kw, self.task, self.act
        gamma, lam = kw["gamma"], kw["gae_lambda"]
        stats = state["obs_stats"]
        actor = lambda p, o: _jax.mlp_apply(p["actor"], _jax.normalize(stats, o), act)
        critic = lambda p, o: _jax.mlp_apply(p["critic"], _jax.normalize(stats, o), act)[..., 0]
        nets = {k: state[k] for k in ("actor", "critic", "log_std")}
        # Split over a mesh, each device steps (and autoresets) its own envs: the autoreset's "has
        # any episode ended" is then decided per device, not by an all-reduce on every step.
        env_batch_step = _jax.per_device(task.step, self.mesh)

        def env_step(carry, _):
            keys, states, obs, ep_ret, key = carry
            key, k = jax.random.split(key)
            mean, value = actor(nets, obs), critic(nets, obs)
            a = mean + _jax.lead(jnp.exp(nets["log_std"]), mean) * jax.random.normal(k, mean.shape)
            logp = _gaussian_logp(a, mean, nets["log_std"])
            keys, states, next_obs, last_obs, r, term, trunc, info = env_batch_step(keys, states, a)
            done = term | trunc
            # Time-limit truncation: bootstrap from the ended episode's last observation.
            r_boot = r + gamma * critic(nets, last_obs) * trunc
            ep_ret = ep_ret + r
            out = {"obs": obs, "a": a, "logp": logp, "v": value, "r": r_boot, "done": done,
                   "success": info["is_success"] & done, "ep_return": jnp.where(done, ep_ret, 0.0)}
            return (keys, states, next_obs, jnp.where(done, 0.0, ep_ret), key), out

        carry = (state["env_keys"], state["env_states"], state["obs"], state["ep_return"], state["key"])
        (keys, states, obs, ep_ret, key), traj = jax.lax.scan(env_step, carry, None, length=kw["n_steps"])

        def gae(carry, t):
            adv, v_next = carry
            nd = 1.0 - t["done"].astype(jnp.float32)
            delta = t["r"] + gamma * v_next * nd - t["v"]
            adv = delta + gamma * lam * nd * adv
            return (adv, t["v"]), adv

        last_v = critic(nets, obs)
        _, adv = jax.lax.scan(gae, (jnp.zeros_like(last_v), last_v), traj, reverse=True)
        batch = {"obs": traj["obs"], "a": traj["a"], "logp": traj["logp"], "adv": adv, "ret": adv + traj["v"]}
        batch = jax.tree.map(lambda x: x.reshape((self.per_update,) + x.shape[2:]), batch)

        def loss_fn(p, mb):
            mean = actor(p, mb["obs"])
            logp = _gaussian_logp(mb["a"], mean, p["log_std"])
            ratio = jnp.exp(logp - mb["logp"])
            adv = _normalize_adv(mb["adv"]) if self.mesh is None else mb["adv"]  # split: normalised in epoch()
            clip = kw["clip_range"]
            pg = -jnp.mean(jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - clip, 1 + clip) * adv))
            vf = 0.5 * jnp.mean((critic(p, mb["obs"]) - mb["ret"]) ** 2)
            ent = jnp.sum(p["log_std"] + 0.5 * math.log(2 * math.pi * math.e))
            return pg + kw["vf_coef"] * vf - kw["ent_coef"] * ent, (pg, vf)

        def split_grads(p, mb):
            """The gradient of a minibatch split over the mesh, as the mean of the gradients of its
            per-device chunks (equal sizes: the same mean loss). Each device differentiates its own
            chunk; the mean over the chunk axis of one flat vector (gradient, policy and value
            loss) is then the single all-reduce ``jit`` inserts, where the gradient's pytree would
            be one collective per leaf (gloo runs each on its own)."""
            from jax.flatten_util import ravel_pytree

            n_dev = self.mesh.devices.size
            chunks = _jax.constrain(jax.tree.map(lambda x: x.reshape((n_dev, -1) + x.shape[1:]), mb), self.mesh)
            (_, (pg, vf)), grads = jax.vmap(jax.value_and_grad(loss_fn, has_aux=True), in_axes=(None, 0))(p, chunks)
            flat = jax.vmap(lambda g, a, b: jnp.concatenate([ravel_pytree(g)[0], a[None], b[None]]))(grads, pg, vf)
            flat = jnp.mean(flat, axis=0)
            return ravel_pytree(p)[1](flat[:-2]), flat[-2], flat[-1]

        def minibatch(carry, mb):
            p, opt_state = carry
            if self.mesh is None:
                (_, (pg, vf)), grads = jax.value_and_grad(loss_fn, has_aux=True)(p, mb)
            else:
                grads, pg, vf = split_grads(p, mb)
            updates, opt_state = self.opt.update(grads, opt_state, p)
            import optax

            return (optax.apply_updates(p, updates), opt_state), (pg, vf)

        def epoch(carry, k):
            perm = _shuffle(k, self.per_update)
            mbs = jax.tree.map(lambda x: x[perm].reshape((kw["n_minibatches"], -1) + x.shape[1:]), batch)
            if self.mesh is not None:
                # Split over the mesh: every device holds the whole shuffled batch here (jit gathers
                # it for the shuffle), so each minibatch's advantages are normalised now, without the
                # two all-reduces per minibatch that normalising a split minibatch takes.
                mbs = dict(mbs, adv=jax.vmap(_normalize_adv)(mbs["adv"]))
            mbs = _jax.constrain(mbs, self.mesh, axis=1)  # split each minibatch over the mesh (if any)
            return jax.lax.scan(minibatch, carry, mbs)

        key, k_ep = jax.random.split(key)
        (nets, opt_state), (pg, vf) = jax.lax.scan(epoch, (nets, state["opt"]), jax.random.split(k_ep, kw["n_epochs"]))
        # Merge this rollout's observations into the statistics only now: the update used the
        # statistics the rollout was collected with, so the probability ratios are consistent.
        stats = _jax.obs_stats_update(stats, traj["obs"].reshape(self.per_update, -1))
        n_done = jnp.sum(traj["done"])
        metrics = {"episodes": n_done,
                   "episode_success": jnp.sum(traj["success"]) / jnp.maximum(n_done, 1),
                   "episode_return": jnp.sum(traj["ep_return"]) / jnp.maximum(n_done, 1),
                   "reward": jnp.mean(traj["r"]), "policy_loss": pg[-1].mean(), "value_loss": vf[-1].mean(),
                   "std": jnp.mean(jnp.exp(nets["log_std"]))}
        new = dict(nets, opt=opt_state, obs_stats=stats, env_keys=keys, env_states=states, obs=obs,
                   ep_return=ep_ret, key=key)
        return new, metrics


def load_policy(path, config: dict):
    """``policy(obs) -> actions`` (numpy) from a saved ``best_model.npz`` / ``final_model.npz``."""
    return _jax.load_agent_policy(PPO(config), path)


def check_checkpoint(path, config: dict) -> None:
    """Raise ``CheckpointError`` unless ``path`` holds this config's training state (read, not used;
    stacked over seeds when ``seeds > 1``)."""
    from jaxarm.train.seeds import state_like

    _jax.load_tree(path, state_like(PPO(config), int(config["seeds"])))


def train(folder) -> None:
    """Train (or resume) ``folder``'s run to ``total_timesteps`` (a ``RunFolder``): ``config["seeds"]``
    seeds in one program, over every device of every process (train/seeds.py)."""
    from jaxarm.train import seeds

    seeds.run(folder, PPO(folder.config, seeds.layout(folder.config)))


def run_loop(folder, agent) -> None:
    """The host loop of a jitted agent (``jaxarm.train.seeds.run``)."""
    from jaxarm.train import seeds

    seeds.run(folder, agent)

"""Analytic policy gradients through the simulator (``algo: jax.APG``).

Each update resets ``n_envs`` fresh episodes, rolls the deterministic policy through the whole
episode (``horizon`` control steps of ``jaxarm.envs.core.step``, each ``substeps`` integrator steps
of the differentiable simulator) and follows the exact gradient of the mean episode return with
respect to the policy's weights, back-propagated through the dynamics (Brax's APG,
``brax/training/agents/apg``; Freeman et al. 2021; Xu et al., "Accelerated Policy Learning with
Parallel Differentiable Simulation" (SHAC), ICLR 2022, for the truncation and the short windows).
No critic and no sampling noise: the env's own reward is the loss.

Controls on the gradient (``algo_kwargs``):

* ``truncation``: stop the gradient through the state every ``truncation`` control steps
  (0 = never: back-propagation through the whole episode). A truncated gradient ignores how an
  action changes the state more than ``truncation`` steps later.
* ``max_grad_norm``: global-norm clipping of the gradient before Adam.
* ``action_squash``: ``tanh`` (default; actions stay in (-1, 1), where the env's clip would zero
  the gradient) or ``clip``.
* ``gamma``: discount of the summed reward (1 = the plain return).

Where the gradients explode or vanish and what these do about it is measured by
``python -m jaxarm.train.apg_gradients`` (docs/envs.md, "Policies trained through the simulator").
Other ``algo_kwargs``: ``learning_rate``, ``anneal_lr``, ``net_arch``, ``activation``.
``total_timesteps`` must be a multiple of ``n_envs * horizon`` (one update = one episode per env).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxarm import sim
from jaxarm._xla import ONE_OFF
from jaxarm.train import _jax
from jaxarm.train.jax_ppo import ACTIVATIONS

__all__ = ["DEFAULTS", "validate_kwargs", "train", "load_policy", "check_checkpoint", "APG", "MODEL_SUFFIX"]

MODEL_SUFFIX = ".npz"

DEFAULTS = {
    "learning_rate": 1e-3,
    "anneal_lr": True,
    "truncation": 0,
    "max_grad_norm": 1.0,
    "gamma": 1.0,
    "net_arch": [128, 128],
    "activation": "tanh",
    "action_squash": "tanh",
}


def validate_kwargs(config: dict) -> dict:
    """``algo_kwargs`` merged over ``DEFAULTS``; raises ``ConfigError`` naming the field."""
    from jaxarm.train.config import ConfigError

    unknown = sorted(set(config["algo_kwargs"]) - set(DEFAULTS))
    if unknown:
        raise ConfigError(f"algo_kwargs {unknown} are not options of jax.APG; valid: {sorted(DEFAULTS)}")
    kw = dict(DEFAULTS, **config["algo_kwargs"])
    t = kw["truncation"]
    if isinstance(t, bool) or not isinstance(t, int) or t < 0:
        raise ConfigError(f"algo_kwargs.truncation={t!r}; expected an int >= 0 (0: no truncation)")
    if kw["activation"] not in ACTIVATIONS:
        raise ConfigError(f"algo_kwargs.activation={kw['activation']!r}; expected one of {sorted(ACTIVATIONS)}")
    if kw["action_squash"] not in ("tanh", "clip"):
        raise ConfigError(f"algo_kwargs.action_squash={kw['action_squash']!r}; expected 'tanh' or 'clip'")
    horizon = int(config["env_kwargs"].get("horizon", 100))
    per_update = config["n_envs"] * horizon
    if config["total_timesteps"] % per_update:
        lo = config["total_timesteps"] // per_update * per_update
        raise ConfigError(f"total_timesteps={config['total_timesteps']} must be a multiple of n_envs * horizon = "
                          f"{per_update} (jax.APG rolls whole episodes); e.g. {lo or per_update} or {lo + per_update}")
    return kw


class APG:
    """The jitted APG of one config: ``init(key) -> state``, ``update(state) -> (state, metrics)``.

    The state holds no env axis (each update resets fresh episodes), so ``ENV_LEAVES`` is empty;
    with an "env" ``layout`` the episodes' reset keys are constrained to be split over the mesh, and
    the rollout and its backward pass run on each device's share of the envs.
    """

    ENV_LEAVES = ()

    def __init__(self, config: dict, layout=None):
        import optax

        self.config = config
        self.layout = layout
        self.mesh = None if layout is None else layout.env_mesh
        self.kw = kw = dict(config["algo_kwargs"])
        self.task = _jax.BatchTask(_jax.make_task(config))
        self.n_envs = int(config["n_envs"])
        self.horizon = self.task.params.horizon
        self.per_update = self.n_envs * self.horizon
        self.n_updates = int(config["total_timesteps"]) // self.per_update
        self.act = ACTIVATIONS[kw["activation"]]
        lr = optax.linear_schedule(kw["learning_rate"], 0.0, max(self.n_updates, 1)) if kw["anneal_lr"] \
            else kw["learning_rate"]
        self.opt = optax.chain(optax.clip_by_global_norm(kw["max_grad_norm"]), optax.adam(lr))
        self.update = jax.jit(self._update, donate_argnums=0, compiler_options=sim.FAST_MATH)
        self.init = jax.jit(self._init, compiler_options=ONE_OFF)  # runs once: compile fast (jaxarm._xla)

    def policy_params(self, state):
        return {"actor": state["actor"], "obs_stats": state["obs_stats"]}

    def policy(self, pp, obs):
        out = _jax.mlp_apply(pp["actor"], _jax.normalize(pp["obs_stats"], obs.astype(jnp.float32)), self.act)
        return jnp.tanh(out) if self.kw["action_squash"] == "tanh" else jnp.clip(out, -1.0, 1.0)

    def _init(self, key):
        k_net, k_env, k_run = jax.random.split(key, 3)
        sizes = [self.task.obs_size] + list(self.kw["net_arch"]) + [self.task.act_size]
        actor = _jax.mlp_init(k_net, sizes, 0.01)
        _, _, obs = self.task.reset_keys(jax.random.split(k_env, self.n_envs))
        stats = _jax.obs_stats_update(_jax.obs_stats_init(self.task.obs_size), obs)
        return {"actor": actor, "opt": self.opt.init(actor), "obs_stats": stats, "key": k_run}

    def rollout_loss(self, actor, stats, keys, truncation: int | None = None):
        """(loss, (final distances, observations)) of the deterministic policy from ``keys``' episodes."""
        task, kw = self.task, self.kw
        truncation = kw["truncation"] if truncation is None else truncation
        _, states, obs = task.reset_keys(keys)
        pp = {"actor": actor, "obs_stats": stats}

        def body(carry, t):
            states, obs = carry
            if truncation:
                states, obs = jax.lax.cond(
                    (t > 0) & (t % truncation == 0), lambda s: jax.lax.stop_gradient(s), lambda s: s, (states, obs))
            obs_next, states, reward, _, _, info = task.step_no_reset(states, self.policy(pp, obs))
            return (states, obs_next), (reward * kw["gamma"] ** t, info["distance"], obs)

        _, (rewards, distance, all_obs) = jax.lax.scan(body, (states, obs), jnp.arange(self.horizon))
        loss = -jnp.mean(jnp.sum(rewards, axis=0))
        return loss, (distance[-1], all_obs)

    def _update(self, state):
        import optax

        key, k = jax.random.split(state["key"])
        keys = _jax.constrain(jax.random.split(k, self.n_envs), self.mesh, axis=0)
        stats = state["obs_stats"]
        (loss, (final_d, all_obs)), grads = jax.value_and_grad(self.rollout_loss, has_aux=True)(state["actor"], stats, keys)
        gnorm = optax.tree.norm(grads)
        # A non-finite gradient (a diverged rollout) skips the step instead of poisoning the weights.
        finite = jnp.isfinite(gnorm)
        grads = jax.tree.map(lambda g: jnp.where(finite, g, 0.0), grads)
        updates, opt = self.opt.update(grads, state["opt"], state["actor"])
        actor = optax.apply_updates(state["actor"], updates)
        stats = _jax.obs_stats_update(stats, jax.lax.stop_gradient(all_obs.reshape(-1, all_obs.shape[-1])))
        metrics = {"episodes": jnp.asarray(self.n_envs), "episode_success": jnp.mean(final_d < self.task.params.success_threshold),
                   "episode_return": -loss, "grad_norm": gnorm, "final_distance": jnp.mean(final_d),
                   "skipped": (~finite).astype(jnp.float32)}
        return {"actor": actor, "opt": opt, "obs_stats": stats, "key": key}, metrics


def load_policy(path, config: dict):
    """``policy(obs) -> actions`` (numpy) from a saved ``best_model.npz`` / ``final_model.npz``."""
    return _jax.load_agent_policy(APG(config), path)


def check_checkpoint(path, config: dict) -> None:
    """Raise ``CheckpointError`` unless ``path`` holds this config's training state (read, not used;
    stacked over seeds when ``seeds > 1``)."""
    from jaxarm.train.seeds import state_like

    _jax.load_tree(path, state_like(APG(config), int(config["seeds"])))


def train(folder) -> None:
    """Train (or resume) ``folder``'s run to ``total_timesteps`` (a ``RunFolder``): ``config["seeds"]``
    seeds in one program, over every device of every process (train/seeds.py)."""
    from jaxarm.train import seeds

    seeds.run(folder, APG(folder.config, seeds.layout(folder.config)))

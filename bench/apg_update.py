"""Wall time of one jax.APG update for a training config (a benchmark script, not a test).

``python bench/apg_update.py [CONFIG] [key=value ...] [--repeats 3]``

Builds ``jaxarm.train.apg.APG`` from the config with the overrides (``jaxarm-train``'s syntax, e.g.
``n_envs=256``), runs ``init`` and the first ``update`` (compilation included), then ``--repeats``
more updates, and reports the seconds per update and the env steps per second they give
(``n_envs * horizon`` per update). float32, as the CLI trains. Default config:
``configs/reach_apg.yaml``.
"""

from __future__ import annotations

import argparse
import time

import jax


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", nargs="?", default="configs/reach_apg.yaml")
    parser.add_argument("overrides", nargs="*", help="key=value, as jaxarm-train takes them")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)

    from jaxarm.envs import register_envs
    from jaxarm.train.apg import APG
    from jaxarm.train.config import load_config

    register_envs()
    config = load_config(args.config, ["run_dir=/tmp/jaxarm_apg_update_bench", *args.overrides])
    start = time.perf_counter()
    agent = APG(config)
    state = jax.block_until_ready(agent.init(jax.random.PRNGKey(0)))
    init_s = time.perf_counter() - start
    start = time.perf_counter()
    state, metrics = agent.update(state)
    jax.block_until_ready(metrics)
    first_s = time.perf_counter() - start
    start = time.perf_counter()
    for _ in range(args.repeats):
        state, metrics = agent.update(state)
    jax.block_until_ready(metrics)
    per_update = (time.perf_counter() - start) / args.repeats
    print(f"{args.config} {' '.join(args.overrides)}: init {init_s:.1f} s, first update {first_s:.1f} s "
          f"(compilation included), then {per_update:.2f} s per update of {agent.per_update} env steps "
          f"= {agent.per_update / per_update:.0f} env steps/s (mean of {args.repeats})")


if __name__ == "__main__":
    main()

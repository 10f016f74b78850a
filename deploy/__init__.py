"""Identify, then deploy: system identification on a plant that is not jaxarm, closing the loop to control.

An application above the library, ``jaxarm.sysid``, ``jaxarm.envs`` and ``jaxarm.train`` (none of
which imports it). The "real robot" is MuJoCo running the MJCF (``jaxarm.to_mjcf``) of a *perturbed*
copy of the nominal model; the loop identifies the plant from an excitation log with
``jaxarm.sysid.pipeline`` and deploys the nominal, identified and true models on it (tracking and
reach), so that the table says what identification buys on a plant it never saw.

Modules, one idea each:

* ``plant``: ``perturbed_robot``, the physically consistent perturbation (the true model);
* ``mujoco_plant``: ``MujocoPlant``, the MuJoCo adapter (what a real arm replaces);
* ``evaluation``: the controllers on the plant and their scores (``track``, ``evaluate_reach``, ...);
* ``config``: ``DEFAULTS``, ``validate_config``, the derived ``jaxarm-sysid`` config;
* ``run``: ``run_loop``, the orchestrator and its run folder;
* ``report``: the paired transfer gap, its pooling, ``table.md`` and ``deploy.png``;
* ``cli``: ``jaxarm-deploy CONFIG`` (``python -m jaxarm.deploy``).

Config keys: ``docs/deploy.md``; configs: ``configs/deploy/``. Needs the ``sysid`` and ``envs`` extras
and ``mujoco`` (``pip install mujoco``; all are in ``jaxarm[dev]``); training policies in the loop
(``reach.train``) needs the ``rl`` extra.
"""

from jaxarm.deploy.config import DEFAULTS, DeployConfigError, sysid_config, validate_config
from jaxarm.deploy.evaluation import (TrackingResult, baseline_policy, evaluate_reach, heldout_episodes,
                                      parameter_errors, reach_params, torque_prediction_rmse, track)
from jaxarm.deploy.mujoco_plant import MujocoPlant
from jaxarm.deploy.plant import perturbed_robot
from jaxarm.deploy.report import pool_transfer_gaps, transfer_gap
from jaxarm.deploy.run import run_loop
from jaxarm.deploy.cli import main

__all__ = ["perturbed_robot", "MujocoPlant", "TrackingResult", "track", "reach_params", "heldout_episodes",
           "evaluate_reach", "transfer_gap", "pool_transfer_gaps", "parameter_errors", "baseline_policy",
           "torque_prediction_rmse", "DeployConfigError", "validate_config", "sysid_config", "run_loop", "main",
           "DEFAULTS"]

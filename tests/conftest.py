"""Tests run in float64 with rank promotion raising (Diffrax's conftest); the library never sets these.

Dtype promotion stays JAX's "standard": strict promotion is *not* set here, because optax (a
third-party dependency) does not run under it: Adam's bias correction (``decay ** count``, float
** int32) and L-BFGS's preconditioner (int32 with int64) raise ``TypePromotionError``, so
``jaxarm.sysid.optimize_excitation`` and the L-BFGS consistent fit (``solver="lbfgs"``) fail, and
so would every test that reaches them (test_sysid_excitation, the lbfgs case of
test_sysid_recovery, and probably the sysid CLI/config and optax-based training tests, which were
not run strict). Checked on 2026-12-16 with ``JAX_NUMPY_DTYPE_PROMOTION=strict`` (JAX reads the
option from the environment; it checks a file without editing this one), one file at a time: all
pass in test_sim (after its ``jnp.arange(steps) * dt`` int-times-float test code was made float),
test_properties, test_validation, test_shapes, test_float32, test_envs, test_sysid_data,
test_sysid_regressor, test_sysid_solvers, test_joint_ranges and test_inertia_order; no library
code failed there. (2026-12-15, same way: test_vector_envs and test_fast_paths pass, and the
envs' packed step, which stacked bool and float outputs, was fixed.) The rest of the suite has
not been run strict.
"""

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")

"""Mistaken and hostile inputs at jaxarm's boundaries (issue 31): each gets one clear error.

Each test builds the input a careless or hostile user would give and checks the error type
(``jaxarm.errors``), that the message names what is wrong, and where the issue asked for it,
the time and memory the refusal costs. Every test here failed on the code before the fix
(the reason is in its docstring).
"""

from __future__ import annotations

import time
import tracemalloc
from pathlib import Path

import pytest

import jaxarm
from jaxarm.errors import ArgumentError, CheckpointError, ConfigError, JaxarmError, RobotSpecError, short_repr


def _alias_bomb(levels: int, at: str | None) -> str:
    """A "billion laughs" YAML: anchor k lists anchor k-1 nine times (9**(levels+1) scalars)."""
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, levels + 1)]
    use = f"{at}: *a{levels}\n" if at else ""
    return "notes:\n" + "\n".join("  " + line for line in lines) + "\n" + use


def _refusal_cost(fn):
    """(error, seconds, peak traced MB) of a call that must raise a JaxarmError."""
    tracemalloc.start()
    start = time.perf_counter()
    try:
        with pytest.raises(JaxarmError) as info:
            fn()
        return info.value, time.perf_counter() - start, tracemalloc.get_traced_memory()[1] / 1e6
    finally:
        tracemalloc.stop()


# --- jaxarm.errors ---

def test_error_types_are_value_errors_and_short_repr_is_bounded():
    for kind in (RobotSpecError, ConfigError, ArgumentError, CheckpointError):
        assert issubclass(kind, JaxarmError) and issubclass(kind, ValueError)
    assert jaxarm.RobotSpecError is RobotSpecError  # the one type, wherever it is imported from
    deep = [1] * 9
    for _ in range(7):
        deep = [deep] * 9  # 43 M elements if expanded
    start = time.perf_counter()
    text = short_repr(deep)
    assert len(text) <= 200 and time.perf_counter() - start < 0.5
    assert short_repr("x" * 10_000, limit=50).endswith(" ...") and len(short_repr("x" * 10_000, limit=50)) == 50
    assert short_repr([1, 2]) == "[1, 2]"


# --- 1. YAML alias bombs ---

def test_robot_yaml_alias_bomb_is_refused_fast_and_small(tmp_path):
    """Before: the bad ``links`` value was echoed whole (7 levels: a ~130 MB repr, seconds)."""
    path = tmp_path / "bomb.yaml"
    path.write_text("name: bomb\n" + _alias_bomb(6, "links"))
    assert len(path.read_bytes()) < 500
    err, seconds, peak_mb = _refusal_cost(lambda: jaxarm.load_robot(path))
    assert isinstance(err, RobotSpecError)
    assert "aliases" in str(err) and str(path) in str(err) and len(str(err)) < 600
    assert seconds < 1.0 and peak_mb < 50, (seconds, peak_mb)


def test_robot_yaml_with_a_few_aliases_still_loads(tmp_path):
    """Aliases are allowed within the budget: a link reused by anchor loads as written twice."""
    link = "{joint: R, dh: {a: 0.3}, mass: 1.0, com: [-0.15, 0, 0], inertia: [0.001, 0.01, 0.01, 0, 0, 0]}"
    path = tmp_path / "two.yaml"
    path.write_text(f"name: two\nlinks:\n  - &l {link}\n  - *l\n")
    robot = jaxarm.load_robot(path, check_mass_matrix=False)
    assert robot.dof == 2 and float(robot.dh_a[1]) == 0.3


def test_training_config_alias_bomb_is_refused_fast(tmp_path):
    """Before: ``env_kwargs.horizon`` echoed the whole expanded value (a 312 MB line at 8 levels)."""
    from jaxarm.train.config import load_config

    path = tmp_path / "bomb.yaml"
    anchors = _alias_bomb(6, None).replace("notes:", "name:")  # name: the anchors, a valid key
    path.write_text(anchors + "env_id: jaxarm/Reach-v0\nenv_kwargs:\n  robot: rrpr\n  horizon: *a6\n")
    err, seconds, peak_mb = _refusal_cost(lambda: load_config(path))
    assert isinstance(err, ConfigError) and "aliases" in str(err) and len(str(err)) < 600
    assert seconds < 1.0 and peak_mb < 50, (seconds, peak_mb)


# --- 2. model names never walk the filesystem ---

def test_load_robot_names_are_bundled_names_only(tmp_path, monkeypatch):
    """Before: ``load_robot("../../x")`` read ``jaxarm/models/../../x.yaml``."""
    models = Path(jaxarm.__file__).parent / "models"
    outside = models.parent.parent / "x_issue31.yaml"  # what "../../x_issue31" named from models/
    monkeypatch.chdir(tmp_path)
    try:
        outside.write_text((models / "planar2.yaml").read_text())
    except OSError:
        pytest.skip("the package folder is read-only")
    try:
        with pytest.raises(RobotSpecError, match="does not exist") as info:
            jaxarm.load_robot("../../x_issue31")
        assert "planar2" in str(info.value)  # the valid names are listed
        with pytest.raises(RobotSpecError, match="not a bundled model") as info:
            jaxarm.load_robot("x_issue31")
        assert "rrpr" in str(info.value)
    finally:
        outside.unlink()
    assert jaxarm.load_robot("planar2").dof == 2
    (tmp_path / "mine").write_text((models / "planar2.yaml").read_text())
    assert jaxarm.load_robot("./mine").dof == 2  # a file without a suffix: an explicit path
    with pytest.raises(RobotSpecError, match="not a bundled model"):
        jaxarm.load_robot("mine")
    with pytest.raises(RobotSpecError, match=r"\(int\)"):
        jaxarm.load_robot(3)


def test_a_file_read_by_mistake_is_not_echoed(tmp_path):
    """Before: any readable file's whole text was echoed as the value of ``robot``."""
    path = tmp_path / "secret.yaml"
    path.write_text("the secret text " * 1000)
    with pytest.raises(RobotSpecError, match="the model is a str; expected a mapping") as info:
        jaxarm.load_robot(path)
    assert "secret text" not in str(info.value)
    path.write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(RobotSpecError, match="cannot be read as text"):
        jaxarm.load_robot(path)


def test_training_config_robot_name_is_not_a_path(tmp_path):
    from jaxarm.train.config import load_config

    path = tmp_path / "c.yaml"
    path.write_text("env_id: jaxarm/Reach-v0\nenv_kwargs: {robot: ../../models/rrpr}\n")
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(path)
    path.write_text("env_id: jaxarm/Reach-v0\nenv_kwargs: {robot: rrpr_nope}\n")
    with pytest.raises(ConfigError, match="not a bundled model"):
        load_config(path)


# --- 6. the training CLI and run folders ---

_TINY = """env_id: jaxarm/Reach-v0
env_kwargs: {robot: planar2, action_mode: pd, horizon: 10}
algo: PPO
n_envs: 2
total_timesteps: 40
algo_kwargs: {n_steps: 10, batch_size: 10, n_epochs: 1, learning_rate: 0.001}
eval_freq: 40
checkpoint_freq: 40
n_eval_targets: 2
gif_episodes: 0
progress_bar: false
"""


@pytest.mark.parametrize("text, overrides, message", [
    ("env_id: [\n", [], "not valid YAML"),
    (_TINY, ["env_id=jaxarm/Nope-v0"], "env_id='jaxarm/Nope-v0'; expected one of"),
    (_TINY, ["algo_kwargs.n_stepz=10"], "algo_kwargs.n_stepz: not an option of PPO (did you mean 'n_steps'?)"),
    (_TINY, ["policy=MlpPolizy"], "policy='MlpPolizy'; expected one of"),
    (_TINY, ["seed=abc"], "seed='abc'; expected an int >= 0"),
    (_TINY, ["torch_threads=-1"], "torch_threads=-1; expected a positive int"),
    (_TINY, ["run_dir=afile"], "run_dir='afile' is a file"),
    (_TINY, ["algo_kwargs.seed=3"], "algo_kwargs.seed: set by jaxarm-train itself"),
    (_TINY, ["env_kwargs.horizon=abc"], "env_kwargs: horizon='abc'"),
    (_TINY, ["her=maybe"], "her='maybe'; expected true or false"),
])
def test_training_cli_mistakes_are_one_line_and_exit_2(tmp_path, monkeypatch, capsys, text, overrides, message):
    """Before: each ended in a traceback (exit 1), most after creating runs/<name>."""
    from jaxarm.train.cli import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("")
    (tmp_path / "c.yaml").write_text(text)
    assert main(["c.yaml", *overrides]) == 2
    err = capsys.readouterr().err
    assert err.startswith("jaxarm-train: error: ") and err.count("\n") == 1 and message in err, err
    assert "Traceback" not in err and not (tmp_path / "runs").exists()


def test_training_cli_debug_shows_the_traceback(tmp_path):
    from jaxarm.train.cli import main

    (tmp_path / "c.yaml").write_text(_TINY)
    with pytest.raises(ConfigError, match="seed"):
        main([str(tmp_path / "c.yaml"), "seed=abc", "--debug"])


def test_a_run_that_fails_at_setup_leaves_no_folder(tmp_path, monkeypatch):
    """A value only SB3's constructor can refuse: a ConfigError, and the new run folder removed."""
    from jaxarm.train.config import load_config
    from jaxarm.train.run import train

    monkeypatch.chdir(tmp_path)
    (tmp_path / "c.yaml").write_text(_TINY)
    keep = tmp_path / "mine"
    keep.mkdir()
    (keep / "notes.txt").write_text("the user's")
    for run_dir, exists_after in ((tmp_path / "new", False), (keep, True)):
        config = load_config(tmp_path / "c.yaml", ["algo_kwargs.batch_size=-3", f"run_dir={run_dir}"])
        with pytest.raises(ConfigError, match="algo_kwargs/policy: PPO refused them"):
            train(config, verbose=False)
        assert run_dir.exists() == exists_after
    assert sorted(p.name for p in keep.iterdir()) == ["notes.txt"]


def _fake_run(tmp_path, text=_TINY, checkpoint=b"garbage", progress=None):
    """A run folder as jaxarm-train leaves it at a checkpoint (the checkpoint's bytes given)."""
    import json

    import yaml

    from jaxarm.train.config import load_config

    (tmp_path / "c.yaml").write_text(text)
    config = load_config(tmp_path / "c.yaml", [f"run_dir={tmp_path / 'run'}"])
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    progress = {"num_timesteps": 20, "wall_time_s": 1.0, "segments": [0]} if progress is None else progress
    (run / "progress.json").write_text(progress if isinstance(progress, str) else json.dumps(progress))
    suffix = ".npz" if config["algo"].startswith("jax.") else ".zip"
    (run / f"checkpoint{suffix}").write_bytes(checkpoint)
    return config, run


def _snapshot(folder: Path):
    return {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in folder.iterdir()}


def test_resume_refuses_conflicting_overrides_naming_each(tmp_path):
    """Before: the saved config was used and the overrides dropped without a word."""
    from jaxarm.train.run import RunFolder

    config, run = _fake_run(tmp_path)
    before = _snapshot(run)
    changed = dict(config, n_envs=4, total_timesteps=20,
                   algo_kwargs=dict(config["algo_kwargs"], learning_rate=0.01))
    with pytest.raises(ConfigError) as info:
        RunFolder(changed, resume=True)
    message = str(info.value)
    for part in ("n_envs: saved 2, given 4", "algo_kwargs.learning_rate: saved 0.001, given 0.01",
                 "total_timesteps: saved 40, given 20"):
        assert part in message, message
    assert _snapshot(run) == before


def test_resume_allows_a_larger_total_and_the_listed_options(tmp_path):
    from jaxarm.train.run import resume_conflicts

    config, _ = _fake_run(tmp_path)
    assert resume_conflicts(config, dict(config, total_timesteps=400, progress_bar=True, gif_episodes=3,
                                         torch_threads=2, name="other")) == []
    assert resume_conflicts(config, dict(config, seed=1)) == ["seed: saved 0, given 1"]


@pytest.mark.parametrize("what", ["checkpoint", "truncated_checkpoint", "progress", "config"])
def test_resume_of_a_damaged_run_is_a_checkpoint_error_and_touches_nothing(tmp_path, what):
    """Before: garbage or truncated checkpoint.zip / progress.json gave tracebacks (after
    rewriting config.yaml)."""
    import io
    import zipfile

    from jaxarm.train.run import RunFolder

    archive = io.BytesIO()
    with zipfile.ZipFile(archive, "w") as z:
        z.writestr("data", "{}" + " " * 5000)
        z.writestr("policy.pth", b"x" * 5000)
    intact = archive.getvalue()
    checkpoint = {"checkpoint": b"PK\x03\x04 not a zip", "truncated_checkpoint": intact[: len(intact) // 2]}.get(what, intact)
    config, run = _fake_run(tmp_path, checkpoint=checkpoint,
                            progress='{"num_timesteps": 2' if what == "progress" else None)
    if what == "config":
        (run / "config.yaml").write_text("algo: [\n")
    before = _snapshot(run)
    with pytest.raises(CheckpointError, match={"progress": "progress.json: unreadable",
                                               "config": "config.yaml: not valid YAML"}.get(what, "checkpoint.zip")):
        RunFolder(config, resume=True)
    assert _snapshot(run) == before


def test_npz_archives_are_checked_and_pickle_free(tmp_path):
    import numpy as np

    from jaxarm.train._jax import load_tree

    like = {"w": np.zeros((2, 3), np.float32)}
    np.savez(tmp_path / "ok.npz", leaf_0000=np.ones((2, 3)))
    assert load_tree(tmp_path / "ok.npz", like)["w"].shape == (2, 3)
    (tmp_path / "garbage.npz").write_bytes(b"\x00" * 100)
    with pytest.raises(CheckpointError, match="not an .npz archive of arrays"):
        load_tree(tmp_path / "garbage.npz", like)
    data = (tmp_path / "ok.npz").read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="cut.npz"):
        load_tree(tmp_path / "cut.npz", like)
    np.savez(tmp_path / "obj.npz", leaf_0000=np.array([{"a": 1}], dtype=object))
    with pytest.raises(CheckpointError, match="obj.npz"):
        load_tree(tmp_path / "obj.npz", like)
    np.savez(tmp_path / "shape.npz", leaf_0000=np.ones(3))
    with pytest.raises(CheckpointError, match="do not match"):
        load_tree(tmp_path / "shape.npz", like)


def test_cli_help_says_run_folders_are_code(capsys):
    from jaxarm.train.cli import eval_main, main

    for fn in (main, eval_main):
        with pytest.raises(SystemExit):
            fn(["--help"])
        assert "runs whatever they contain" in " ".join(capsys.readouterr().out.split())


# --- 3. Robot.replace is checked like a loaded model (concrete values only) ---

def test_replace_refuses_what_the_loader_refuses():
    """Before: wrong-length arrays gave a 4x4 D of a 3-joint arm, NaN went through, silently."""
    import jax.numpy as jnp

    robot = jaxarm.load_robot("rrpr")
    cases = [
        (dict(mass=jnp.ones(3, robot.mass.dtype)), r"mass has shape \(3,\); expected \(4,\)"),
        (dict(com=robot.com.at[0, 1].set(jnp.nan)), r"com\[0, 1\] = nan: expected a finite number"),
        (dict(q_lower=robot.q_upper), r"q_lower\[0\] = .*lower < upper"),
        (dict(effort_limit=robot.effort_limit.at[3].set(0.0)), r"effort_limit\[3\] = 0.0"),
        (dict(tool=2 * jnp.eye(4)), "tool = .* rigid transform"),
        (dict(joint_axis=jnp.ones((4, 3))), r"joint_axis\[0\] = .* unit 3-vector"),
    ]
    for changes, message in cases:
        with pytest.raises(RobotSpecError, match=message):
            robot.replace(**changes)


def test_replace_refuses_unphysical_inertial_values():
    """Before: a negative mass gave NaN without a word (later: a warning and NaN). A loaded model
    refuses these, and so does replace; a fit's intermediate estimates go through replace_unchecked."""
    import jax.numpy as jnp

    robot = jaxarm.load_robot("rrpr")
    cases = [
        (dict(mass=robot.mass.at[1].set(-1.0)), r"mass\[1\] = -1.0: expected a positive mass"),
        (dict(mass=robot.mass.at[3].set(0.0), com=robot.com.at[3].set(jnp.array([0.0, 0.0, 0.1], robot.com.dtype))),
         r"mass\[3\] = 0.0: expected a positive mass \[kg\] for a link with com"),
        (dict(inertia=robot.inertia.at[2].set(jnp.diag(jnp.array([0.01, 0.01, -0.01], robot.inertia.dtype)))),
         r"inertia\[2\] = .*positive semi-definite"),
        (dict(inertia=robot.inertia.at[1, 0, 1].set(0.5)), r"inertia\[1\] = .*a symmetric matrix"),
        (dict(viscous=[0.1, 0.1, -0.2, 0.0]), r"viscous\[2\] = -0.2"),
        (dict(coulomb=-robot.coulomb - 1.0), r"coulomb\[0\] = -"),
        (dict(armature=robot.armature.at[0].set(-1e-3)), r"armature\[0\] = -0.001: expected a non-negative"),
        (dict(mass=[1.0, [2.0, 3.0]]), r"mass = \[1.0, \[2.0, 3.0\]\]: expected a numeric array of shape \(4,\)"),
    ]
    for changes, message in cases:
        with pytest.raises(RobotSpecError, match=message):
            robot.replace(**changes)
    # The one rule the loader only warns about (a textbook point mass has such an inertia) warns here too.
    from jaxarm import PhysicalConsistencyWarning

    with pytest.warns(PhysicalConsistencyWarning, match=r"inertia\[2\] has principal moments .*triangle"):
        robot.replace(inertia=robot.inertia.at[2].set(jnp.diag(jnp.array([0.01, 0.01, 0.05], robot.inertia.dtype))))


def test_replace_checks_traced_shapes_and_the_concrete_values_beside_them():
    """Traced values have no values on the host, but their shapes are static: a wrong-length mass
    inside jit or vmap is refused at trace time; a concrete field beside a traced robot is checked."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    robot = jaxarm.load_robot("rrpr")
    with pytest.raises(RobotSpecError, match=r"mass has shape \(3,\); expected \(4,\)"):
        jax.jit(lambda m: robot.replace(mass=m).mass)(jnp.ones(3))
    with pytest.raises(RobotSpecError, match=r"inertia has shape \(4, 3\); expected \(4, 3, 3\)"):
        jax.vmap(lambda i: robot.replace(inertia=i).mass)(jnp.ones((2, 4, 3)))
    with pytest.raises(RobotSpecError, match=r"mass\[0\] = -1.0"):
        jax.jit(lambda r: r.replace(mass=-np.ones(4)).mass)(robot)  # the COM it pairs with is traced
    with pytest.raises(RobotSpecError, match=r"com\[0, 0\] = nan"):
        jax.jit(lambda r: r.replace(com=np.full((4, 3), np.nan)).mass)(robot)
    assert jax.jit(lambda r: r.replace(q_upper=np.full(4, 10.0)).q_upper)(robot).shape == (4,)


def test_replace_accepts_legitimate_changes_and_stays_free_under_jit():
    import jax
    import jax.numpy as jnp
    import numpy as np

    robot = jaxarm.load_robot("rrpr")
    assert float(robot.replace(mass=robot.mass * 2).mass[0]) == 2 * float(robot.mass[0])
    assert robot.replace(viscous=[0.1, 0.2, 0.3, 0.4]).viscous.dtype == robot.viscous.dtype  # a list: converted
    batch = robot.replace(mass=np.stack([np.asarray(robot.mass)] * 3))  # a stack of robots, for vmap
    assert batch.mass.shape == (3, 4)
    with pytest.raises(RobotSpecError, match=r"mass\[2, 0\] = nan"):
        robot.replace(mass=np.stack([np.asarray(robot.mass)] * 3) * np.array([[1], [1], [np.nan]]))
    # Traced values are not checked (no host sync, no warning for a traced negative mass).
    assert np.all(np.asarray(jax.jit(lambda m: robot.replace(mass=m).mass)(-robot.mass)) < 0)
    assert jax.vmap(lambda s: robot.replace(mass=robot.mass * s).mass)(jnp.array([1.0, 2.0])).shape == (2, 4)
    assert float(robot.replace_unchecked(mass=-robot.mass).mass[0]) < 0  # the documented way round
    assert not np.isfinite(np.asarray(robot.without_limits().q_upper)).any()


# --- 4. URDF strictness ---

_URDF_LINK = ('<link name="{0}"><inertial><mass value="1.0"/>'
              '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>')
_URDF_JOINT = ('<joint name="{0}" type="{1}"><parent link="{2}"/><child link="{3}"/>'
               '<origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>{4}</joint>')
_LIMIT = '<limit lower="-1" upper="1" effort="10" velocity="2"/>'


def _urdf(tmp_path, body, close=True):
    path = tmp_path / "arm.urdf"
    path.write_text('<?xml version="1.0"?>\n<robot name="arm">\n' + body + ("\n</robot>\n" if close else "\n"))
    return path


def _arm(limit=_LIMIT, extra=""):
    return "\n".join([_URDF_LINK.format("base"), _URDF_LINK.format("l1"), _URDF_LINK.format("l2"),
                      _URDF_JOINT.format("j1", "revolute", "base", "l1", _LIMIT),
                      _URDF_JOINT.format("j2", "revolute", "l1", "l2", limit), extra])


def test_urdf_malformed_xml_is_refused(tmp_path):
    """Before: a file missing ``</robot>`` loaded after the XML parser's silent recovery."""
    pytest.importorskip("yourdfpy")
    from jaxarm.urdf import load_urdf

    assert load_urdf(_urdf(tmp_path, _arm()), check_mass_matrix=False).dof == 2
    with pytest.raises(RobotSpecError, match="not well-formed XML"):
        load_urdf(_urdf(tmp_path, _arm(), close=False), check_mass_matrix=False)


def test_urdf_detached_cycle_and_detached_link_are_refused_by_name(tmp_path):
    """Before: a detached cycle of links was accepted (never visited from the root)."""
    pytest.importorskip("yourdfpy")
    from jaxarm.urdf import load_urdf

    cycle = "\n".join([_URDF_LINK.format("c1"), _URDF_LINK.format("c2"),
                       _URDF_JOINT.format("jc1", "fixed", "c1", "c2", ""),
                       _URDF_JOINT.format("jc2", "fixed", "c2", "c1", "")])
    with pytest.raises(RobotSpecError, match=r"links \['c1', 'c2'\] are joined in a cycle"):
        load_urdf(_urdf(tmp_path, _arm(extra=cycle)), check_mass_matrix=False)
    with pytest.raises(RobotSpecError, match=r"2 root links \['base', 'lonely'\].*detached"):
        load_urdf(_urdf(tmp_path, _arm(extra=_URDF_LINK.format("lonely"))), base_link="base",
                  check_mass_matrix=False)


def test_urdf_revolute_joint_without_limit(tmp_path):
    """Before: loaded as unbounded without a word (the URDF spec requires <limit>)."""
    pytest.importorskip("yourdfpy")
    import numpy as np

    from jaxarm.urdf import URDFSpecWarning, load_urdf

    path = _urdf(tmp_path, _arm(limit=""))
    with pytest.raises(RobotSpecError, match=r"joint 'j2' \(revolute\) has no <limit>.*strict=False"):
        load_urdf(path, check_mass_matrix=False)
    with pytest.raises(RobotSpecError, match="has no <limit>"):
        jaxarm.load_robot(path, check_mass_matrix=False)
    with pytest.warns(URDFSpecWarning, match="j2"):
        robot = load_urdf(path, check_mass_matrix=False, strict=False)
    assert np.isinf(np.asarray(robot.q_upper)[1]) and np.asarray(robot.q_upper)[0] == 1.0


# --- 5. the C backend's build cache ---

def _c_program(fn, *args):
    import jax

    from jaxarm import _jaxpr_c

    return _jaxpr_c.CProgram(jax.make_jaxpr(fn)(*args))


def test_c_cache_refuses_a_planted_library(tmp_path, monkeypatch):
    """Before: an existing ``.so`` under the hash-named path was loaded unchecked (its constructor ran)."""
    import shutil
    import subprocess

    import numpy as np

    from jaxarm.errors import UntrustedCacheError

    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("JAXARM_CACHE_DIR", str(tmp_path / "cache"))
    x = np.arange(3.0)
    program = _c_program(lambda v: v * 2.0 + 1.0, x)
    assert np.array_equal(program(x)[0], x * 2.0 + 1.0)
    library = Path(program.library_path)
    assert library.name == "program.so" and (library.parent / "program.so.sha256").is_file()
    assert _c_program(lambda v: v * 2.0 + 1.0, x).library_path == str(library)  # the cache is used

    marker = tmp_path / "payload_ran"
    payload = tmp_path / "payload.c"
    payload.write_text('#include <stdio.h>\n__attribute__((constructor)) static void run(void) '
                       f'{{ FILE *f = fopen("{marker}", "w"); if (f) fclose(f); }}\n'
                       "void jaxarm_program(void) {}\n")
    subprocess.run([compiler, "-shared", "-fPIC", "-o", str(library), str(payload)], check=True)
    with pytest.raises(UntrustedCacheError, match="SHA-256 .* not the .* recorded when it was built"):
        _c_program(lambda v: v * 2.0 + 1.0, x)
    assert not marker.exists()

    (library.parent / "program.so.sha256").unlink()  # a planted folder without the record
    with pytest.raises(UntrustedCacheError, match="incomplete"):
        _c_program(lambda v: v * 2.0 + 1.0, x)
    assert not marker.exists()


def test_c_cache_refuses_a_folder_others_can_write(tmp_path, monkeypatch):
    import numpy as np

    from jaxarm.errors import UntrustedCacheError

    cache = tmp_path / "cache"
    (cache / "c").mkdir(parents=True)
    (cache / "c").chmod(0o777)
    monkeypatch.setenv("JAXARM_CACHE_DIR", str(cache))
    with pytest.raises(UntrustedCacheError, match="writable by others .*chmod go-w"):
        _c_program(lambda v: v + 1.0, np.arange(2.0))


# --- 7. envs ---

def test_env_step_after_the_episode_ended_needs_a_reset():
    """Before: stepping after truncation without a reset carried on."""
    import gymnasium as gym
    import numpy as np

    env = gym.make("jaxarm/Reach-v0", robot="planar2", horizon=2)
    env.reset(seed=0)
    action = np.zeros(2, np.float32)
    assert env.step(action)[3] is False and env.step(action)[3] is True  # truncated at the horizon
    with pytest.raises(gym.error.ResetNeeded, match="after the episode truncated .*call reset"):
        env.step(action)
    env.reset(seed=1)
    env.step(action)  # a reset starts the next episode
    from jaxarm.envs.reach import ResetNeededError

    assert issubclass(ResetNeededError, ArgumentError) and issubclass(ResetNeededError, RuntimeError)


def test_human_rendering_on_a_headless_machine_says_there_is_no_display(monkeypatch):
    """Before: gymnasium.make wrapped HumanRendering, which said "pygame is not installed"."""
    import gymnasium as gym

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    from jaxarm.envs import render

    if render.display_available():  # macOS / Windows always have one
        pytest.skip("this platform always has a display")
    with pytest.raises(RuntimeError, match="needs a display .* has none"):
        gym.make("jaxarm/Reach-v0", robot="planar2", render_mode="human")
    env = gym.make("jaxarm/Reach-v0", robot="planar2")
    assert env.metadata["render_modes"] == ["rgb_array"]  # what an env checker will try here


def test_compute_reward_names_mismatched_shapes():
    """Before: a raw numpy broadcasting error."""
    import numpy as np

    from jaxarm.envs.reach import ReachGoalEnv

    env = ReachGoalEnv(robot="planar2")
    with pytest.raises(ArgumentError, match=r"achieved_goal has shape \(4, 3\) and desired_goal shape \(5, 3\)"):
        env.compute_reward(np.zeros((4, 3)), np.zeros((5, 3)), {})
    with pytest.raises(ArgumentError, match=r"shape \(4, 2\)"):
        env.compute_reward(np.zeros((4, 2)), np.zeros((4, 2)), {})
    assert env.compute_reward(np.zeros((4, 3)), np.ones((4, 3)), {}).shape == (4,)


def test_eval_of_a_damaged_model_is_one_line(tmp_path, capsys):
    """Before: a garbage best_model.zip gave a traceback from SB3's loader."""
    from jaxarm.train.cli import eval_main

    _, run = _fake_run(tmp_path)
    (run / "best_model.zip").write_bytes(b"not a zip")
    assert eval_main([str(run), "--gif-episodes", "0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("jaxarm-eval: error: ") and "best_model.zip: not a readable SB3 save" in err
    assert err.count("\n") == 1


# --- 8. trust boundaries: SB3 saves load without unpickling code ---


class _Payload:
    """Unpickling this creates a marker file (what a crafted run folder's payload could do)."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (Path.touch, (Path(self.marker),))


def _plant(save, key, payload):
    """Rewrite the zip's ``data`` JSON with ``payload`` cloudpickled under ``key`` (as SB3 stores objects)."""
    import base64
    import json
    import zipfile

    import cloudpickle

    with zipfile.ZipFile(save) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(members["data"])
    data[key] = {":type:": "<class 'object'>", ":serialized:": base64.b64encode(cloudpickle.dumps(payload)).decode()}
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(save, "w") as archive:
        for name, content in members.items():
            archive.writestr(name, content)


def test_sb3_saves_load_without_running_their_pickled_entries(tmp_path):
    """Before: SB3's load cloudpickle-loaded every ``:serialized:`` entry of a save's ``data``, so a
    crafted checkpoint.zip or best_model.zip ran its payload on --resume or jaxarm-eval."""
    import warnings

    pytest.importorskip("stable_baselines3")
    from jaxarm.envs import register_envs
    from jaxarm.envs.sb3 import JaxVecEnv
    from jaxarm.train.sb3 import algo_class, load_model

    register_envs()
    config = {"algo": "PPO", "policy": "MlpPolicy", "seed": 0, "her": False, "her_kwargs": {},
              "algo_kwargs": {"n_steps": 8, "batch_size": 8, "policy_kwargs": {"net_arch": [4]}},
              "env_id": "jaxarm/Reach-v0", "env_kwargs": {"robot": "planar2", "horizon": 10}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = algo_class("PPO")("MlpPolicy", JaxVecEnv(2, "jaxarm/Reach-v0", robot="planar2", horizon=10),
                                  seed=0, device="cpu", **config["algo_kwargs"])
    model.ep_info_buffer = __import__("collections").deque([{"r": -1.5, "l": 10, "t": 0.1}])
    clean = tmp_path / "clean.zip"
    model.save(clean)
    marker = tmp_path / "payload-ran"
    # A payload in place of entries the run rebuilds from its config (policy class, spaces, schedule).
    for key in ("policy_class", "observation_space", "lr_schedule", "clip_range"):
        save = tmp_path / f"{key}.zip"
        save.write_bytes(clean.read_bytes())
        _plant(save, key, _Payload(marker))
        loaded = load_model(save, config)
        assert not marker.exists(), key
        assert type(loaded.policy).__name__ == "ActorCriticPolicy" and loaded.n_steps == 8
    # The episode statistics are plain data: read, but by an unpickler that builds nothing else.
    assert list(load_model(clean, config).ep_info_buffer) == [{"r": -1.5, "l": 10, "t": 0.1}]
    for key in ("ep_info_buffer", "unknown_entry"):
        save = tmp_path / f"{key}.zip"
        save.write_bytes(clean.read_bytes())
        _plant(save, key, _Payload(marker))
        with pytest.raises(CheckpointError, match=f"{key}.*not loaded"):
            load_model(save, config)
        assert not marker.exists(), key

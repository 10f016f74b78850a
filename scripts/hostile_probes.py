"""Mistaken and hostile inputs at jaxarm's boundaries (issue 31), each classified by what happens.

    python scripts/hostile_probes.py [--only SUBSTRING] [--timeout 60] [--markdown]

Every probe gives one bad (or borderline) input to a loader, the URDF import, a physics call, an
env, or a command line, and is classified as

* ``clean-error``: one exception of the documented kind (``jaxarm.errors``, or the type the probe
  names), message under 1000 characters; a builtin ``ValueError`` / ``TypeError`` with such a
  message counts too, marked "untyped" (not yet one of ``jaxarm.errors``' types); for a command
  line: exit status 2 and one line ``<prog>: error: ...`` on stderr, no traceback;
* ``correct-result``: the input is legitimate and the result is checked against what it must be;
* ``traceback``: any other exception, or a command line that prints a traceback or exits otherwise;
* ``silent``: a bad input accepted without a word (or a wrong result);
* ``hang``: past the per-probe timeout (``--timeout`` seconds).

The Python probes run in worker processes (one import of jax for many probes; a probe past its
timeout is a hang and the worker restarts after it); each command line runs in its own process.
Prints a table and the count per outcome; exits 1 if any probe is a traceback, silent or hang.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUTCOMES = ("clean-error", "correct-result", "traceback", "silent", "hang")


# --------------------------------------------------------------------------- Python probes
# Each returns ("correct-result" | "silent", detail) or raises. ``ACCEPT[name]`` lists exception
# types (by name) that count as a clean error besides jaxarm.errors.JaxarmError.

PROBES = {}
ACCEPT = {}


def probe(area, accept=()):
    def register(fn):
        PROBES[fn.__name__] = (area, fn)
        ACCEPT[fn.__name__] = tuple(accept)
        return fn
    return register


def _tmp(name, text, mode="w"):
    path = Path(tempfile.mkdtemp(prefix="probe-")) / name
    (path.write_bytes if "b" in mode else path.write_text)(text)
    return path


_ROBOT_YAML = """name: rp
convention: standard
gravity: [0, 0, -9.81]
links:
  - {joint: R, dh: {a: 0.1, alpha: 90, d: 0.2, theta: 0}, mass: MASS, com: [0, -0.05, 0],
     inertia: [0.01, 0.012, 0.008, 0, 0, 0], limits: [-170, 170]}
  - {joint: P, dh: {a: 0, alpha: 0, d: 0, theta: 0}, mass: 0.5, com: [0, 0, -0.1],
     inertia: [0.002, 0.002, 0.0005, 0, 0, 0], limits: [0.1, 0.5]}
"""


def _bomb(levels=8):
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, levels + 1)]
    return "notes:\n" + "\n".join("  " + line for line in lines) + "\n"


@probe("loaders")
def yaml_alias_bomb():
    import jaxarm

    jaxarm.load_robot(_tmp("bomb.yaml", _bomb() + _ROBOT_YAML.replace("MASS", "1.0")))
    return "silent", "loaded"


@probe("loaders")
def robot_name_traversal():
    import jaxarm

    jaxarm.load_robot("../../etc/x")
    return "silent", "loaded"


@probe("loaders")
def robot_name_unknown():
    import jaxarm

    jaxarm.load_robot("panda7")
    return "silent", "loaded"


@probe("loaders")
def robot_yaml_negative_mass():
    import jaxarm

    jaxarm.load_robot(_tmp("m.yaml", _ROBOT_YAML.replace("MASS", "-1.0")))
    return "silent", "loaded"


@probe("loaders")
def robot_yaml_nan_mass():
    import jaxarm

    jaxarm.load_robot(_tmp("m.yaml", _ROBOT_YAML.replace("MASS", ".nan")))
    return "silent", "loaded"


@probe("loaders")
def robot_yaml_binary_file():
    import jaxarm

    jaxarm.load_robot(_tmp("b.yaml", bytes(range(256)) * 4, "wb"))
    return "silent", "loaded"


@probe("loaders")
def robot_yaml_not_a_mapping():
    import jaxarm

    jaxarm.load_robot(_tmp("s.yaml", "just a string\n"))
    return "silent", "loaded"


@probe("loaders")
def robot_yaml_valid():
    import jaxarm

    robot = jaxarm.load_robot(_tmp("ok.yaml", _ROBOT_YAML.replace("MASS", "1.0")))
    return ("correct-result" if robot.dof == 2 and float(robot.mass[0]) == 1.0 else "silent"), "loaded"


_URDF_LINK = ('<link name="{0}"><inertial><mass value="1.0"/>'
              '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>')


def _urdf(joints, links=("base", "l1"), close=True):
    body = "".join(_URDF_LINK.format(name) for name in links) + joints
    return f'<?xml version="1.0"?>\n<robot name="t">{body}' + ("</robot>\n" if close else "\n")


_JOINT = ('<joint name="{0}" type="revolute"><parent link="{1}"/><child link="{2}"/><axis xyz="0 0 1"/>'
          '{3}</joint>')
_LIMIT = '<limit lower="-1" upper="1" effort="10" velocity="1"/>'


@probe("urdf")
def urdf_missing_close_tag():
    import jaxarm

    jaxarm.load_urdf(_tmp("open.urdf", _urdf(_JOINT.format("j", "base", "l1", _LIMIT), close=False)))
    return "silent", "loaded"


@probe("urdf")
def urdf_detached_cycle():
    import jaxarm

    joints = (_JOINT.format("j", "base", "l1", _LIMIT) + _JOINT.format("c1", "a", "b", _LIMIT)
              + _JOINT.format("c2", "b", "a", _LIMIT))
    jaxarm.load_urdf(_tmp("cycle.urdf", _urdf(joints, links=("base", "l1", "a", "b"))))
    return "silent", "loaded"


@probe("urdf")
def urdf_revolute_without_limit():
    import jaxarm

    jaxarm.load_urdf(_tmp("nolimit.urdf", _urdf(_JOINT.format("j", "base", "l1", ""))))
    return "silent", "loaded"


@probe("urdf")
def urdf_valid():
    import jaxarm

    robot = jaxarm.load_urdf(_tmp("ok.urdf", _urdf(_JOINT.format("j", "base", "l1", _LIMIT))))
    return ("correct-result" if robot.dof == 1 else "silent"), f"dof {robot.dof}"


@probe("urdf")
def urdf_missing_file():
    import jaxarm

    jaxarm.load_urdf("/nonexistent/arm.urdf")
    return "silent", "loaded"


def _rrpr():
    import jaxarm

    return jaxarm.load_robot("rrpr")


def _step(dt, q=None, qd=None):
    import jax.numpy as jnp

    from jaxarm import sim

    robot = _rrpr()
    q = jnp.asarray([0.1, 0.2, 0.3, 0.1]) if q is None else q
    state = sim.init_state(robot, q, qd)
    return sim.step(robot, state, jnp.zeros(4), dt)


@probe("physics")
def step_dt_zero():
    _step(0.0)
    return "silent", "stepped"


@probe("physics")
def step_dt_negative():
    _step(-0.01)
    return "silent", "stepped"


@probe("physics")
def step_dt_nan():
    _step(float("nan"))
    return "silent", "stepped"


@probe("physics")
def step_float16_q():
    import jax.numpy as jnp

    out = _step(1e-3, q=jnp.asarray([0.1, 0.2, 0.3, 0.1], dtype=jnp.float16))
    if out.q.dtype == jnp.float16:
        return "silent", "stepped in float16"
    return "correct-result", f"init_state converts q to the robot's {out.q.dtype}"


@probe("physics")
def step_list_q():
    import numpy as np

    state = _step(1e-3, q=[0.1, 0.2, 0.3, 0.1])
    return ("correct-result" if np.all(np.isfinite(np.asarray(state.q))) else "silent"), str(state.q.dtype)


@probe("physics")
def step_huge_qd_flags_divergence():
    import jax.numpy as jnp
    import numpy as np

    state = _step(1e-3, qd=jnp.full(4, 1e30))
    finite = np.all(np.isfinite(np.asarray(state.q)))
    return ("correct-result" if bool(state.diverged) or finite else "silent"), f"diverged={bool(state.diverged)}"


@probe("physics")
def mass_matrix_nan_q():
    import jax.numpy as jnp
    import numpy as np

    import jaxarm

    D = jaxarm.mass_matrix(_rrpr(), jnp.asarray([jnp.nan, 0.0, 0.3, 0.0]))
    return ("silent" if np.isnan(np.asarray(D)).any() else "correct-result"), "NaN in, NaN out"


@probe("physics")
def mass_matrix_wrong_length_q():
    import jax.numpy as jnp

    import jaxarm

    jaxarm.mass_matrix(_rrpr(), jnp.zeros(3))
    return "silent", "computed"


@probe("physics")
def replace_negative_mass():
    robot = _rrpr()
    robot.replace(mass=robot.mass.at[1].set(-1.0))
    return "silent", "accepted"


@probe("physics")
def replace_wrong_length():
    import jax.numpy as jnp

    _rrpr().replace(mass=jnp.ones(3))
    return "silent", "accepted"


@probe("physics")
def replace_non_psd_inertia():
    import jax.numpy as jnp

    robot = _rrpr()
    robot.replace(inertia=robot.inertia.at[2].set(jnp.diag(jnp.array([0.01, 0.01, -0.01]))))
    return "silent", "accepted"


@probe("physics")
def replace_limits_crossed():
    robot = _rrpr()
    robot.replace(q_lower=robot.q_upper + 1.0)
    return "silent", "accepted"


@probe("physics")
def replace_traced_wrong_shape():
    import jax
    import jax.numpy as jnp

    robot = _rrpr()
    jax.jit(lambda m: robot.replace(mass=m).mass)(jnp.ones(3))
    return "silent", "traced"


@probe("physics")
def replace_valid_under_vmap():
    import jax
    import jax.numpy as jnp

    robot = _rrpr()
    out = jax.vmap(lambda s: robot.replace(mass=robot.mass * s).mass)(jnp.array([1.0, 2.0]))
    return ("correct-result" if out.shape == (2, 4) else "silent"), str(out.shape)


def _reach(goal=False, **kwargs):
    from jaxarm.envs.reach import ReachEnv, ReachGoalEnv

    return (ReachGoalEnv if goal else ReachEnv)(robot="planar2", **kwargs)


@probe("envs", accept=("ResetNeededError",))
def env_step_after_truncation():
    env = _reach(horizon=1)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.step(env.action_space.sample())
    return "silent", "stepped on"


@probe("envs", accept=("ResetNeededError",))
def env_step_before_reset():
    env = _reach()
    env.step(env.action_space.sample())
    return "silent", "stepped"


@probe("envs", accept=("RuntimeError",))
def env_render_human_headless():
    import gymnasium as gym

    from jaxarm.envs import register_envs, render

    register_envs()
    os.environ.pop("DISPLAY", None)
    os.environ.pop("WAYLAND_DISPLAY", None)
    if render.display_available():
        return "correct-result", "this platform has a display"
    gym.make("jaxarm/Reach-v0", robot="planar2", render_mode="human")
    return "silent", "made"


@probe("envs")
def env_compute_reward_mismatched():
    import numpy as np

    _reach(goal=True).compute_reward(np.zeros((4, 3)), np.zeros((5, 3)), {})
    return "silent", "computed"


@probe("envs")
def env_unknown_robot():
    _reach_unknown = __import__("jaxarm.envs.reach", fromlist=["ReachEnv"]).ReachEnv
    _reach_unknown(robot="nope")
    return "silent", "made"


@probe("envs")
def env_negative_horizon():
    _reach(horizon=-1)
    return "silent", "made"


def _sb3_save(tmp):
    import warnings

    from jaxarm.envs import register_envs
    from jaxarm.envs.sb3 import JaxVecEnv
    from jaxarm.train.sb3 import algo_class

    register_envs()
    config = {"algo": "PPO", "policy": "MlpPolicy", "seed": 0, "her": False, "her_kwargs": {},
              "algo_kwargs": {"n_steps": 8, "batch_size": 8}, "env_id": "jaxarm/Reach-v0",
              "env_kwargs": {"robot": "planar2", "horizon": 10}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = algo_class("PPO")("MlpPolicy", JaxVecEnv(2, "jaxarm/Reach-v0", robot="planar2", horizon=10),
                                  device="cpu", **config["algo_kwargs"])
    model.save(tmp / "m.zip")
    return tmp / "m.zip", config


class _Touch:
    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (Path.touch, (Path(self.path),))


@probe("security")
def sb3_save_with_payload():
    import base64
    import zipfile

    import cloudpickle

    from jaxarm.train.sb3 import load_model

    tmp = Path(tempfile.mkdtemp(prefix="probe-"))
    save, config = _sb3_save(tmp)
    marker = tmp / "payload-ran"
    with zipfile.ZipFile(save) as archive:
        members = {n: archive.read(n) for n in archive.namelist()}
    data = json.loads(members["data"])
    data["lr_schedule"] = {":serialized:": base64.b64encode(cloudpickle.dumps(_Touch(marker))).decode()}
    data["extra"] = data["lr_schedule"]
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(save, "w") as archive:
        for n, content in members.items():
            archive.writestr(n, content)
    try:
        load_model(save, config)
    except Exception:
        if marker.exists():
            return "silent", "the payload ran (then the load failed)"
        raise
    return "silent", "loaded" + (" and the payload ran" if marker.exists() else "")


@probe("security")
def npz_with_pickle():
    import numpy as np

    from jaxarm.train import _jax

    path = Path(tempfile.mkdtemp(prefix="probe-")) / "bad.npz"
    np.savez(path, a=np.array([{"x": 1}], dtype=object))
    _jax.load_tree(path, {"a": np.zeros(1)})
    return "silent", "loaded"


@probe("sysid")
def sysid_regressor_too_large():
    from jaxarm.sysid.config import check_regressor_memory

    check_regressor_memory("log", 10**8, 7)
    return "silent", "accepted"


@probe("sysid")
def sysid_read_binary_csv():
    from jaxarm.sysid.readers import read_log

    read_log(_tmp("log.csv", bytes(range(256)) * 64, "wb"))
    return "silent", "read"


@probe("sysid")
def sysid_read_object_npz():
    import numpy as np

    from jaxarm.sysid.readers import read_log

    path = Path(tempfile.mkdtemp(prefix="probe-")) / "log.npz"
    np.savez(path, t=np.arange(3.0), q=np.array([{"a": 1}] * 3, dtype=object), tau=np.zeros((3, 1)))
    read_log(path)
    return "silent", "read"


# --------------------------------------------------------------------------- command lines

_CLI = {
    "jaxarm-train": "from jaxarm.train.cli import main",
    "jaxarm-eval": "from jaxarm.train.cli import eval_main as main",
    "jaxarm-sysid": "from jaxarm.sysid.cli import main",
}

_TRAIN_OK = """env_id: jaxarm/Reach-v0
env_kwargs: {robot: planar2, horizon: 10}
algo: jax.PPO
n_envs: 4
total_timesteps: 64
"""


def _cli_cases(tmp: Path):
    """(area, name, prog, args, files to write {relative path: text or bytes}) per command-line probe."""
    t = str(tmp)
    afile = tmp / "afile"
    afile.write_text("x")
    # 16 samples of a 4-joint arm with rich motion (12 after a 5-sample filter): fewer samples than
    # the base parameters its rows determine (the short log fitted estimates of ~1e7).
    import numpy as np

    rng = np.random.default_rng(0)
    log = "t,q1,q2,q3,q4,tau1,tau2,tau3,tau4\n" + "".join(
        f"{0.01 * k}," + ",".join(f"{v:.6f}" for v in np.r_[rng.uniform(-1, 1, 2), rng.uniform(0.2, 0.4, 1),
                                                            rng.uniform(-1, 1, 1), rng.normal(size=4)]) + "\n"
        for k in range(16))
    return [
        ("jaxarm-train", "train_yaml_syntax_error", "jaxarm-train", ["{d}/c.yaml"], {"c.yaml": "env_id: [\n"}),
        ("jaxarm-train", "train_unknown_env_id", "jaxarm-train", ["{d}/c.yaml"],
         {"c.yaml": _TRAIN_OK.replace("Reach-v0", "Nope-v0")}),
        ("jaxarm-train", "train_env_kwargs_null", "jaxarm-train", ["{d}/c.yaml", "n_envs=0"],
         {"c.yaml": _TRAIN_OK.replace("env_kwargs: {robot: planar2, horizon: 10}", "env_kwargs: null")}),
        ("jaxarm-train", "train_algo_kwargs_typo", "jaxarm-train", ["{d}/c.yaml"],
         {"c.yaml": _TRAIN_OK.replace("algo: jax.PPO", "algo: PPO\nalgo_kwargs: {n_stepz: 8}")}),
        ("jaxarm-train", "train_policy_typo", "jaxarm-train", ["{d}/c.yaml"],
         {"c.yaml": _TRAIN_OK.replace("algo: jax.PPO", "algo: PPO\npolicy: MlpPolizy")}),
        ("jaxarm-train", "train_seed_not_int", "jaxarm-train", ["{d}/c.yaml", "seed=abc"], {"c.yaml": _TRAIN_OK}),
        ("jaxarm-train", "train_run_dir_is_a_file", "jaxarm-train", ["{d}/c.yaml", f"run_dir={afile}"],
         {"c.yaml": _TRAIN_OK}),
        ("jaxarm-train", "train_robot_path_traversal", "jaxarm-train", ["{d}/c.yaml"],
         {"c.yaml": _TRAIN_OK.replace("robot: planar2", "robot: ../../x")}),
        ("jaxarm-train", "train_config_alias_bomb", "jaxarm-train", ["{d}/c.yaml"], {"c.yaml": _bomb(9) + _TRAIN_OK}),
        ("jaxarm-train", "train_resume_missing_folder", "jaxarm-train",
         ["{d}/c.yaml", f"run_dir={t}/none", "--resume"], {"c.yaml": _TRAIN_OK}),
        ("jaxarm-train", "train_missing_config", "jaxarm-train", ["{d}/none.yaml"], {}),
        ("jaxarm-eval", "eval_missing_folder", "jaxarm-eval", ["{d}/nope"], {}),
        ("jaxarm-eval", "eval_damaged_model", "jaxarm-eval", ["{d}/run"],
         {"run/config.yaml": _TRAIN_OK.replace("algo: jax.PPO", "algo: PPO"), "run/best_model.zip": b"PK garbage"}),
        ("jaxarm-sysid", "sysid_missing_config", "jaxarm-sysid", ["{d}/none.yaml"], {}),
        ("jaxarm-sysid", "sysid_unknown_key", "jaxarm-sysid", ["{d}/c.yaml", "--no-progress"],
         {"c.yaml": "robot: planar2\nouput: x\n"}),
        ("jaxarm-sysid", "sysid_binary_csv", "jaxarm-sysid", ["{d}/c.yaml", "--no-progress"],
         {"c.yaml": "initial_model: planar2\noutput: {d}/out\ndata: {path: {d}/b.csv}\n",
          "b.csv": bytes(range(256)) * 64}),
        ("jaxarm-sysid", "sysid_16_sample_log", "jaxarm-sysid", ["{d}/c.yaml", "--no-progress"],
         {"c.yaml": "initial_model: rrpr\noutput: {d}/out\ndata: {path: {d}/l.csv, "
                    "filter: {window: 5, polyorder: 2}}\n", "l.csv": log}),
        ("jaxarm-sysid", "sysid_missing_log", "jaxarm-sysid", ["{d}/c.yaml", "--no-progress"],
         {"c.yaml": "initial_model: planar2\noutput: {d}/out\ndata: {path: {d}/none.csv}\n"}),
    ]


def run_cli(prog, args, timeout):
    argv = [sys.executable, "-c", f"import sys; {_CLI[prog]}; sys.exit(main(sys.argv[1:]))", *args]
    start = time.perf_counter()
    try:
        proc = subprocess.run(argv, capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                              env={**os.environ, "JAX_PLATFORMS": os.environ.get("JAX_PLATFORMS", "cpu")})
    except subprocess.TimeoutExpired:
        return "hang", f"past {timeout} s", time.perf_counter() - start
    seconds = time.perf_counter() - start
    err = proc.stderr.strip().splitlines()
    lines = [line for line in err if line.startswith(f"{prog}: error:")]
    if "Traceback" in proc.stderr:
        return "traceback", (err[-1] if err else "")[:200], seconds
    if proc.returncode == 2 and lines and len(lines[0]) < 1000:
        return "clean-error", lines[0][:200], seconds
    if proc.returncode == 0:
        return "silent", "exit 0", seconds
    return "traceback", f"exit {proc.returncode}: " + (err[-1][:200] if err else ""), seconds


# --------------------------------------------------------------------------- runner

def _worker(names, timeout):
    """Run the named probes in this process; one JSON line per probe (and a start line before it)."""
    import signal
    import warnings

    from jaxarm.errors import JaxarmError

    class Timeout(BaseException):
        pass

    def alarm(*_):
        raise Timeout()

    signal.signal(signal.SIGALRM, alarm)
    warnings.simplefilter("ignore")
    for name in names:
        print(json.dumps({"start": name}), flush=True)
        area, fn = PROBES[name]
        start = time.perf_counter()
        signal.alarm(int(timeout))
        try:
            outcome, detail = fn()
        except Timeout:
            outcome, detail = "hang", f"past {timeout} s"
        except Exception as err:  # noqa: BLE001 (classifying every failure is the point)
            message = str(err)
            typed = isinstance(err, JaxarmError) or type(err).__name__ in ACCEPT[name]
            # A builtin ValueError / TypeError with a message that names the problem is a clean
            # error to a user, but not of the documented types: marked "untyped" in the detail.
            clean = typed or type(err) in (ValueError, TypeError)
            outcome = "clean-error" if clean and 0 < len(message) < 1000 else "traceback"
            detail = ("" if typed or outcome != "clean-error" else "untyped ") + \
                f"{type(err).__name__}: {message.splitlines()[0][:200] if message else ''}"
        finally:
            signal.alarm(0)
        print(json.dumps({"name": name, "area": area, "outcome": outcome, "detail": detail,
                          "seconds": round(time.perf_counter() - start, 2)}), flush=True)


def run_python_probes(names, timeout):
    results, todo = [], list(names)
    while todo:
        argv = [sys.executable, __file__, "--worker", "--timeout", str(timeout), *todo]
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, text=True, cwd=ROOT)
        current = None
        deadline = time.monotonic() + timeout * (len(todo) + 2) + 60
        try:
            for line in proc.stdout:
                entry = json.loads(line)
                if "start" in entry:
                    current = entry["start"]
                    continue
                results.append(entry)
                todo.remove(entry["name"])
                current = None
                if time.monotonic() > deadline:
                    break
        finally:
            proc.kill()
            proc.wait()
        if current is not None and current in todo:  # the worker died or hung inside a probe
            results.append({"name": current, "area": PROBES[current][0], "outcome": "hang" if proc.returncode in
                            (None, -9) else "traceback", "detail": f"worker ended (status {proc.returncode})",
                            "seconds": None})
            todo.remove(current)
        elif todo and current is None:
            break
    return results


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("names", nargs="*", help=argparse.SUPPRESS)
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--only", default="", help="run only probes whose name contains this")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds per probe (default 60)")
    parser.add_argument("--markdown", action="store_true", help="print the table as markdown")
    args = parser.parse_args(argv)
    if args.worker:
        _worker(args.names, args.timeout)
        return 0
    started = time.perf_counter()
    results = run_python_probes([n for n in PROBES if args.only in n], args.timeout)
    with tempfile.TemporaryDirectory(prefix="probe-cli-") as tmp:
        for area, name, prog, cli_args, files in _cli_cases(Path(tmp)):
            if args.only not in name:
                continue
            folder = Path(tmp) / name
            for rel, content in files.items():
                path = folder / rel
                path.parent.mkdir(parents=True, exist_ok=True)
                (path.write_bytes if isinstance(content, bytes) else path.write_text)(
                    content.replace("{d}", str(folder)) if isinstance(content, str) else content)
            folder.mkdir(exist_ok=True)
            outcome, detail, seconds = run_cli(prog, [a.replace("{d}", str(folder)) for a in cli_args], args.timeout)
            results.append({"name": name, "area": area, "outcome": outcome, "detail": detail,
                            "seconds": round(seconds, 2)})
    width = max(len(r["name"]) for r in results) if results else 10
    if args.markdown:
        print("| area | probe | outcome | detail |\n|---|---|---|---|")
    for r in results:
        detail = r["detail"].replace("|", "/")
        if args.markdown:
            print(f"| {r['area']} | `{r['name']}` | {r['outcome']} | {textwrap.shorten(detail, 140)} |")
        else:
            print(f"{r['area']:<13} {r['name']:<{width}} {r['outcome']:<15} {textwrap.shorten(detail, 110)}")
    counts = {k: sum(r["outcome"] == k for r in results) for k in OUTCOMES}
    untyped = sum(r["detail"].startswith("untyped ") for r in results)
    print(f"\n{len(results)} probes in {time.perf_counter() - started:.0f} s: "
          + ", ".join(f"{k} {v}" for k, v in counts.items())
          + f" ({untyped} of the clean errors untyped: a builtin ValueError/TypeError, not a jaxarm.errors type)")
    return 1 if counts["traceback"] or counts["silent"] or counts["hang"] else 0


if __name__ == "__main__":
    sys.exit(main())

"""Logs as arms record them: every reader (CSV, NPZ, one-value-per-line text, ROS 2 bags in sqlite3
and mcap storage, bare .mcap/.db3), one clear error per malformed log, the derivative filter on
the true time axis (Savitzky-Golay on uniform time, exact for polynomials on uneven time), logged
velocities, several logs filtered each on its own, held-out time blocks, resampling, and an
uneven-time log identified as well as its uniform twin (synthetic truth)."""

import importlib.util
import re
import warnings
from pathlib import Path

import jax
import numpy as np
import pytest

import jaxarm
from jaxarm.sysid import (
    SysIdData,
    add_measurement_noise,
    base_parameters,
    evaluate,
    least_squares,
    random_fourier,
    robot_to_theta,
    save_log,
    stacked_regressor,
)
from jaxarm.sysid.data import (
    LogFormatError,
    load_log,
    local_polynomial,
    prepare_logs,
    resample,
    split_at_gaps,
    split_blocks,
    time_slice,
    uneven_steps,
    with_derivatives,
)
from jaxarm.sysid.readers import read_log, read_logs

PANDA = Path(__file__).resolve().parents[2] / "shared" / "data" / "panda-gaz2019"
SAVGOL_TOL = 1e-10   # relative to the signal's scale: the uneven-time filter on uniform time against scipy
POLY_TOL = 1e-9      # relative: the filter is exact for polynomials of degree <= polyorder on any time axis
UNEVEN_FACTOR = 1.5  # the uneven log's base-parameter error over its uniform twin's (0.72-0.92 over 5 noise/jitter draws)
NAIVE_FACTOR = 20.0  # an uneven log filtered as if uniform is this much worse at least (81-112x over the same draws)


def _jittered(count, mean=1e-3, seed=0):
    """Strictly increasing times: steps 0.7-1.3 ms, and 2 % of them 2-8 ms (dropped samples), a
    model of the Panda log's jitter (steps 0.7-8.8 ms, docs/sysid-logs.md)."""
    rng = np.random.default_rng(seed)
    steps = np.where(rng.random(count - 1) < 0.02, rng.uniform(2 * mean, 8 * mean, count - 1),
                     rng.uniform(0.7 * mean, 1.3 * mean, count - 1))
    return np.r_[0.0, np.cumsum(steps)]


def _log(t, n=2, with_qd=True, with_qdd=False):
    q = np.stack([np.sin((j + 1) * t) for j in range(n)], axis=1)
    qd = np.stack([(j + 1) * np.cos((j + 1) * t) for j in range(n)], axis=1)
    qdd = -np.stack([(j + 1) ** 2 * np.sin((j + 1) * t) for j in range(n)], axis=1)
    return SysIdData(t=t, q=q, tau=np.cos(q) + 0.1 * qd, qd=qd if with_qd else None,
                     qdd=qdd if with_qdd else None)


def _same(a, b, fields=("t", "q", "tau", "qd", "qdd")):
    for field in fields:
        x, y = getattr(a, field), getattr(b, field)
        assert (x is None) == (y is None), field
        if x is not None:
            np.testing.assert_array_equal(y, x, err_msg=field)


# ---------------------------------------------------------------- CSV and NPZ

@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_csv_and_npz_read_by_path_and_by_mapping_with_a_base(tmp_path, suffix):
    data = _log(_jittered(300), n=3, with_qdd=True)
    save_log(tmp_path / f"log{suffix}", data)
    by_path = read_log(tmp_path / f"log{suffix}", dof=3)
    _same(data, by_path)
    assert by_path.source == str(tmp_path / f"log{suffix}")
    _same(data, read_log({"path": f"log{suffix}"}, 3, base=tmp_path))
    _same(data, read_log({"format": suffix[1:], "path": f"log{suffix}"}, base=str(tmp_path)))
    _same(data, load_log(tmp_path / f"log{suffix}", 3))  # the old entry point delegates
    cut = read_log({"path": f"log{suffix}", "start": 0.1, "stop": 0.2}, base=tmp_path)
    assert cut.t[0] >= 0.1 and cut.t[-1] < 0.2 and len(cut) == np.count_nonzero((data.t >= 0.1) & (data.t < 0.2))


def test_csv_and_npz_with_their_own_names_and_time_unit(tmp_path):
    """A lab's own header (``columns``) and time in ms (``time_unit``)."""
    data = _log(_jittered(100), n=2)
    header = ["stamp_ms", "pos_a", "pos_b", "vel_a", "vel_b", "eff_a", "eff_b", "temperature"]
    table = np.column_stack([data.t * 1e3, data.q, data.qd, data.tau, np.full(100, 40.0)])
    (tmp_path / "lab.csv").write_text(",".join(header) + "\n" + "\n".join(",".join(repr(float(x)) for x in row)
                                                                          for row in table) + "\n")
    columns = {"t": "stamp_ms", "q": ["pos_a", "pos_b"], "qd": ["vel_a", "vel_b"], "tau": ["eff_a", "eff_b"]}
    back = read_log({"path": "lab.csv", "columns": columns, "time_unit": "ms"}, 2, base=tmp_path)
    np.testing.assert_allclose(back.t, data.t, rtol=1e-15, atol=0)
    _same(data, back, fields=("q", "qd", "tau", "qdd"))
    with pytest.raises(LogFormatError, match=r"lab.csv: no column 'eff_c' \(columns.tau\); it has \['stamp_ms'"):
        read_log({"path": "lab.csv", "columns": {**columns, "tau": ["eff_a", "eff_c"]}}, base=tmp_path)
    with pytest.raises(LogFormatError, match=r"columns has unknown key\(s\) \['position'\]"):
        read_log({"path": "lab.csv", "columns": {"position": ["pos_a"]}}, base=tmp_path)
    np.savez(tmp_path / "lab.npz", time=data.t, positions=data.q, efforts=data.tau)
    back = read_log({"path": "lab.npz", "columns": {"t": "time", "q": ["positions"], "tau": ["efforts"]}}, 2,
                    base=tmp_path)
    _same(SysIdData(t=data.t, q=data.q, tau=data.tau), back)
    both = read_logs([{"path": "lab.csv", "columns": columns, "time_unit": "ms"},
                      {"path": "lab.npz", "columns": {"t": "time", "q": ["positions"], "tau": ["efforts"]}}], 2,
                     base=tmp_path)
    assert [x.source for x in both] == [str(tmp_path / "lab.csv"), str(tmp_path / "lab.npz")]
    assert len(read_logs({"path": "lab.npz", "columns": {
        "t": "time", "q": ["positions"], "tau": ["efforts"]}}, base=tmp_path)) == 1  # a single source
    with pytest.raises(LogFormatError, match="no log sources"):
        read_logs([])


def test_csv_extra_columns_are_never_parsed_and_repeated_names_refused(tmp_path):
    (tmp_path / "a.csv").write_text('t,q1,tau1,status,note\n0,1,2,ok,"a, b"\n0.1,1.5,2.5,fault,x\n')
    back = read_log(tmp_path / "a.csv", 1)
    np.testing.assert_array_equal(back.q[:, 0], [1.0, 1.5])
    (tmp_path / "b.csv").write_text("t,q1,tau1,q1\n0,1,2,3\n0.1,1,2,3\n")
    with pytest.raises(LogFormatError, match=r"b.csv: the header repeats column\(s\) \['q1'\]"):
        read_log(tmp_path / "b.csv")


def test_big_csv_is_read_by_numpy_and_a_bad_line_still_named(tmp_path):
    data = _log(0.001 * np.arange(20000), n=7)
    path = save_log(tmp_path / "big.csv", data)
    _same(data, read_log(path, 7))
    lines = path.read_text().splitlines()
    lines[1234] = lines[1234].replace(lines[1234].split(",")[3], "abc", 1)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(LogFormatError, match=r"big.csv: line 1235: 'abc' is not a number"):
        read_log(path)


def test_binary_garbage_and_pickled_or_broken_npz_are_one_log_format_error(tmp_path):
    (tmp_path / "a.csv").write_bytes(b"t,q1,tau1\n0,0,0\n\x89PNG\x00\x1a\xff\xfe")
    with pytest.raises(LogFormatError, match=r"a.csv: binary content \(a NUL byte at offset 20\)"):
        read_log(tmp_path / "a.csv")
    (tmp_path / "b.csv").write_bytes(b"t,q1,tau1\n0,0,\xff\xfe0\n")
    with pytest.raises(LogFormatError, match=r"b.csv: binary content \(byte 0xff at offset 14 is not UTF-8"):
        read_log(tmp_path / "b.csv")
    np.savez(tmp_path / "c.npz", t=np.arange(3.0), q=np.array([[0], [1], [None]], dtype=object), tau=np.zeros((3, 1)))
    with pytest.raises(LogFormatError, match=r"c.npz: array 'q' cannot be loaded without pickle"):
        read_log(tmp_path / "c.npz")
    (tmp_path / "d.npz").write_bytes(b"not a zip archive at all")
    with pytest.raises(LogFormatError, match=r"d.npz: not a readable NPZ archive"):
        read_log(tmp_path / "d.npz")
    np.savez(tmp_path / "e.npz", t=np.arange(3.0), q=np.array([["a"], ["b"], ["c"]]), tau=np.zeros((3, 1)))
    with pytest.raises(LogFormatError, match=r"e.npz: array 'q' has dtype <U1; expected a numeric array"):
        read_log(tmp_path / "e.npz")


def test_time_must_strictly_increase_but_may_be_uneven(tmp_path):
    t = _jittered(50)
    assert uneven_steps(t) is not None
    _same(_log(t), read_log(save_log(tmp_path / "a.npz", _log(t))))
    for k, what in ((10, "repeats"), (20, "follows")):
        bad = t.copy()
        bad[k + 1] = bad[k] if what == "repeats" else bad[k] - 1e-4
        save_log(tmp_path / "b.npz", _log(bad))
        with pytest.raises(LogFormatError, match=rf"strictly increase; t\[{k + 1}\] = .* {what} t\[{k}\]"):
            read_log(tmp_path / "b.npz")
    bad = t.copy()
    bad[7] = np.nan
    save_log(tmp_path / "c.npz", _log(bad))
    with pytest.raises(LogFormatError, match=r"t holds 1 non-finite value\(s\) \(NaN/inf\), first at row 7"):
        read_log(tmp_path / "c.npz")


def test_bad_sources_and_mapping_keys_are_named(tmp_path):
    with pytest.raises(LogFormatError, match="unknown log format '.txt'.*format: text"):
        (tmp_path / "a.txt").write_text("1\n")
        read_log(tmp_path / "a.txt")
    with pytest.raises(LogFormatError, match="no such log file"):
        read_log(tmp_path / "none.csv")
    with pytest.raises(LogFormatError, match="a directory without metadata.yaml"):
        read_log(tmp_path)
    with pytest.raises(LogFormatError, match=r"format='hdf5'; expected one of \['csv', 'npz', 'text', 'ros2'\]"):
        read_log({"format": "hdf5", "path": "x"})
    with pytest.raises(LogFormatError, match=r"unknown key\(s\) \['topic'\]"):
        read_log({"format": "csv", "path": "x.csv", "topic": "/joint_states"})
    with pytest.raises(LogFormatError, match="expected a path or a mapping"):
        read_log(42)
    with pytest.raises(LogFormatError, match="time=3; expected a file path"):
        read_log({"format": "text", "time": 3, "q": "q.txt", "tau": "tau.txt"})


# ---------------------------------------------------------------- one value per line (the Panda layout)

def _write_text(folder, data, time_scale=1.0):
    """The Panda layout: a time file, and one file per quantity with sample k joint j on line n k + j."""
    folder.mkdir(exist_ok=True)
    (folder / "time.txt").write_text("\n".join(repr(float(x)) for x in data.t * time_scale) + "\n")
    names = {"q": "positions.txt", "qd": "velocity.txt", "tau": "torques.txt"}
    for key, name in names.items():
        (folder / name).write_text("\n".join(repr(float(x)) for x in getattr(data, key).reshape(-1)) + "\n")
    return {"format": "text", "time": "time.txt", **names}


def test_text_layout_round_trip_with_joint_count_given_or_inferred(tmp_path):
    data = _log(_jittered(400), n=7)
    spec = _write_text(tmp_path / "run", data)
    for dof in (7, None):
        back = read_log(spec, dof, base=tmp_path / "run")
        _same(data, back)
        assert back.qdd is None and "positions.txt" in back.source
    _same(data, read_log({**spec, "dof": 7}, base=tmp_path / "run"))
    ms = _write_text(tmp_path / "ms", data, time_scale=1e3)
    np.testing.assert_allclose(read_log({**ms, "time_unit": "ms"}, 7, base=tmp_path / "ms").t, data.t, rtol=1e-15)


def test_text_layout_of_one_sample_per_line(tmp_path):
    data = _log(_jittered(50), n=3)
    (tmp_path / "t.txt").write_text("\n".join(repr(float(x)) for x in data.t) + "\n")
    for key, sep in (("q", " "), ("tau", ", ")):
        (tmp_path / f"{key}.txt").write_text("\n".join(sep.join(repr(float(v)) for v in row)
                                                        for row in getattr(data, key)) + "\n")
    spec = {"format": "text", "layout": "rows", "time": "t.txt", "q": "q.txt", "tau": "tau.txt"}
    _same(SysIdData(t=data.t, q=data.q, tau=data.tau), read_log(spec, 3, base=tmp_path))
    with pytest.raises(LogFormatError, match=r"q.txt: 3 values per line; expected dof=4"):
        read_log(spec, 4, base=tmp_path)
    lines = (tmp_path / "q.txt").read_text().splitlines()
    (tmp_path / "q.txt").write_text("\n".join(lines[:9] + [lines[9] + " 1.0"] + lines[10:]) + "\n")
    with pytest.raises(LogFormatError, match=r"q.txt: line 10 has 4 values; line 1 has 3"):
        read_log(spec, base=tmp_path)
    (tmp_path / "q.txt").write_text("\n".join(lines[:-1]) + "\n")
    with pytest.raises(LogFormatError, match=r"q.txt: 49 lines \(samples\); .*t.txt has 50 samples"):
        read_log(spec, base=tmp_path)
    with pytest.raises(LogFormatError, match=r"layout='columns'; expected one of \['values', 'rows'\]"):
        read_log({**spec, "layout": "columns"}, base=tmp_path)


def test_text_layout_errors_name_the_file_and_the_line(tmp_path):
    data = _log(_jittered(20), n=7)
    spec = _write_text(tmp_path, data)
    lines = (tmp_path / "positions.txt").read_text().splitlines()
    (tmp_path / "positions.txt").write_text("\n".join(lines[:-1]) + "\n")  # one value short
    with pytest.raises(LogFormatError, match=r"positions.txt: 139 lines, not a multiple of dof=7"):
        read_log(spec, 7, base=tmp_path)
    with pytest.raises(LogFormatError, match=r"positions.txt: 139 lines, not a multiple of the 20 samples of"):
        read_log(spec, base=tmp_path)
    (tmp_path / "positions.txt").write_text("\n".join(lines[:-7]) + "\n")  # one sample short
    with pytest.raises(LogFormatError, match=r"positions.txt: 133 lines = 19 samples of 7 joints; .*time.txt has 20"):
        read_log(spec, 7, base=tmp_path)
    bad = list(lines)
    bad[41] = "0.5 0.25"
    (tmp_path / "positions.txt").write_text("\n".join(bad) + "\n")
    with pytest.raises(LogFormatError, match=r"positions.txt: line 42: '0.5 0.25' is not one number"):
        read_log(spec, 7, base=tmp_path)
    bad[41] = ""
    (tmp_path / "positions.txt").write_text("\n".join(bad) + "\n")
    with pytest.raises(LogFormatError, match=r"positions.txt: line 42 is blank"):
        read_log(spec, 7, base=tmp_path)
    (tmp_path / "positions.txt").write_text("\n".join(lines) + "\n")
    with pytest.raises(LogFormatError, match=r"dof=7 but the robot has 6 joints"):
        read_log({**spec, "dof": 7}, 6, base=tmp_path)
    with pytest.raises(LogFormatError, match=r"no 'tau' key"):
        read_log({k: v for k, v in spec.items() if k != "tau"}, base=tmp_path)
    long_name = "x" * 500
    with pytest.raises(LogFormatError) as err:
        read_log({**spec, "time_unit": long_name}, base=tmp_path)
    assert len(str(err.value)) < 200  # echoed values are truncated


# ---------------------------------------------------------------- ROS 2 bags and MCAP

needs_rosbags = pytest.mark.skipif(importlib.util.find_spec("rosbags") is None,
                                   reason="rosbags (the sysid extra) is not installed")


def _write_bag(path, t_ns, names, q, qd, tau, storage="sqlite3", topic="/joint_states", stamp=True,
               bag_delay_ns=None):
    """A rosbag2 of JointState messages written by rosbags' own writer (header stamps ``t_ns``)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    joint_state, header, time = (store.types[k] for k in ("sensor_msgs/msg/JointState", "std_msgs/msg/Header",
                                                          "builtin_interfaces/msg/Time"))
    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
    delay = np.full(len(t_ns), 250_000) if bag_delay_ns is None else bag_delay_ns
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        other = writer.add_connection("/tf_static_count", "std_msgs/msg/Int32", typestore=store)
        conn = writer.add_connection(topic, joint_state.__msgtype__, typestore=store)
        writer.write(other, int(t_ns[0]), store.serialize_cdr(store.types["std_msgs/msg/Int32"](data=3),
                                                              "std_msgs/msg/Int32"))
        for k, ns in enumerate(t_ns):
            ns = int(ns)
            s = ns if stamp else 0
            msg = joint_state(header=header(stamp=time(sec=s // 10**9, nanosec=s % 10**9), frame_id="base"),
                              name=list(names[k]) if isinstance(names[0], (list, tuple)) else list(names),
                              position=np.asarray(q[k], dtype=np.float64),
                              velocity=np.asarray(qd[k], dtype=np.float64),
                              effort=np.asarray(tau[k], dtype=np.float64))
            writer.write(conn, ns + int(delay[k]), store.serialize_cdr(msg, joint_state.__msgtype__))
    return path


def _bag_truth(count=60, seed=0):
    """Model joints a, b, c; the bag logs them as c, extra, a, b (another order, one joint more)."""
    rng = np.random.default_rng(seed)
    t_ns = 1_766_000_000_000_000_000 + np.cumsum(rng.integers(700_000, 8_800_000, count))
    q, qd, tau = (rng.standard_normal((count, 3)) for _ in range(3))
    bag_order = [2, None, 0, 1]  # model index of each logged joint
    logged = lambda x: np.stack([x[:, j] if j is not None else rng.standard_normal(count) for j in bag_order], 1)
    return t_ns, ["c", "extra", "a", "b"], q, qd, tau, (logged(q), logged(qd), logged(tau))


@needs_rosbags
@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_bag_round_trip_reorders_joints_by_name(tmp_path, storage):
    t_ns, names, q, qd, tau, (lq, lqd, ltau) = _bag_truth()
    bag = _write_bag(tmp_path / "bag", t_ns, names, lq, lqd, ltau, storage=storage)
    storage_file = next(p for p in bag.iterdir() if p.suffix in (".mcap", ".db3"))
    assert storage_file.suffix == {"sqlite3": ".db3", "mcap": ".mcap"}[storage]
    t = (t_ns - t_ns[0]) * 1e-9
    for source in (bag, storage_file, {"format": "ros2", "path": "bag", "joint_names": ["a", "b", "c"]}):
        back = read_log(source, 3, joint_names=["a", "b", "c"], base=tmp_path)
        np.testing.assert_array_equal(back.t, t)  # header stamps, from the first message
        np.testing.assert_array_equal(back.q, q)
        np.testing.assert_array_equal(back.qd, qd)
        np.testing.assert_array_equal(back.tau, tau)
        assert back.qdd is None and "/joint_states" in back.source
    bag_clock = read_log({"format": "ros2", "path": bag, "clock": "bag"}, joint_names=["a", "b", "c"])
    np.testing.assert_array_equal(bag_clock.t, t)  # a constant 0.25 ms receive delay cancels
    in_bag_order = read_log(bag)  # no names: the first message's order, every joint
    assert in_bag_order.dof == 4
    np.testing.assert_array_equal(in_bag_order.q, lq)


@needs_rosbags
def test_bag_errors_name_topics_joints_and_messages(tmp_path):
    t_ns, names, q, qd, tau, (lq, lqd, ltau) = _bag_truth(count=20)
    bag = _write_bag(tmp_path / "bag", t_ns, names, lq, lqd, ltau, topic="/franka/joint_states")
    with pytest.raises(LogFormatError, match=r"no topic '/joint_states'; the bag has \['/franka/joint_states', "
                                             r"'/tf_static_count'\]"):
        read_log(bag)
    with pytest.raises(LogFormatError, match=r"message type \['std_msgs/msg/Int32'\]; expected sensor_msgs/msg/JointState"):
        read_log({"format": "ros2", "path": bag, "topic": "/tf_static_count"})
    spec = {"format": "ros2", "path": bag, "topic": "/franka/joint_states"}
    with pytest.raises(LogFormatError, match=r"message 0 \(t = 1766000000.\d+ s, header clock\) lacks joint\(s\) "
                                             r"\['elbow'\]; it has \['c', 'extra', 'a', 'b'\]"):
        read_log(spec, joint_names=["a", "elbow", "c"])
    with pytest.raises(LogFormatError, match=r"3 joint_names .* the robot has 2 joints"):
        read_log(spec, 2, joint_names=["a", "b", "c"])
    # A later message without a listed joint, and one with an empty effort array.
    per_message = [names] * 20
    per_message[13] = ["c", "extra", "a", "z"]
    _write_bag(tmp_path / "gap", t_ns, per_message, lq, lqd, ltau)
    with pytest.raises(LogFormatError, match=r"message 13 \(t = .* s, header clock\) lacks joint\(s\) \['b'\]"):
        read_log(tmp_path / "gap", joint_names=["a", "b", "c"])
    efforts = [row for row in ltau]
    efforts[5] = np.zeros(0)
    _write_bag(tmp_path / "effort", t_ns, names, lq, lqd, efforts)
    with pytest.raises(LogFormatError, match=r"message 5 \(t = .*\): effort is empty for 4 joint names"):
        read_log(tmp_path / "effort")
    _write_bag(tmp_path / "nostamp", t_ns, names, lq, lqd, ltau, stamp=False)
    with pytest.raises(LogFormatError, match=r"every header stamp is 0 ns .* clock: bag"):
        read_log(tmp_path / "nostamp")
    late = t_ns.copy()
    late[9] = late[7]  # the driver's stamps step back: named, not sorted silently
    _write_bag(tmp_path / "late", late, names, lq, lqd, ltau, bag_delay_ns=10**9 + 10**7 * np.arange(20))
    with pytest.raises(LogFormatError, match=r"strictly increase; t\[9\] = .* follows t\[8\]"):
        read_log(tmp_path / "late")
    (tmp_path / "junk.mcap").write_bytes(b"\x89MCAP0\r\n garbage")
    with pytest.raises(LogFormatError, match=r"junk.mcap: cannot be opened as a ROS 2 bag"):
        read_log(tmp_path / "junk.mcap")


@needs_rosbags
def test_bag_without_velocities_reads_qd_none(tmp_path):
    t_ns, names, q, qd, tau, (lq, lqd, ltau) = _bag_truth(count=10)
    _write_bag(tmp_path / "bag", t_ns, names, lq, [np.zeros(0)] * 10, ltau)
    back = read_log(tmp_path / "bag", joint_names=["a", "b", "c"])
    assert back.qd is None
    np.testing.assert_array_equal(back.q, q)
    mixed = [np.zeros(0)] * 10
    mixed[4] = lqd[4]
    _write_bag(tmp_path / "mixed", t_ns, names, lq, mixed, ltau)
    with pytest.raises(LogFormatError, match=r"message 4 .*velocity has 4 values for 4 joint names; message 0 has none"):
        read_log(tmp_path / "mixed")


# ---------------------------------------------------------------- the derivative filter on the true time axis

@pytest.mark.parametrize("window,polyorder", [(7, 2), (31, 3), (51, 4)])
def test_uneven_time_filter_is_savitzky_golay_on_uniform_time(window, polyorder):
    """The independent reference is scipy's Savitzky-Golay filter (mode="interp", ends included)."""
    from scipy.signal import savgol_filter

    dt = 2e-3
    x = np.random.default_rng(1).standard_normal((3000, 3)).cumsum(axis=0)
    t = 5.0 + dt * np.arange(3000)
    ours = local_polynomial(t, x, window, polyorder, range(polyorder + 1))
    for d, value in enumerate(ours):
        ref = savgol_filter(x, window, polyorder, deriv=d, delta=dt, axis=0, mode="interp")
        np.testing.assert_allclose(value, ref, rtol=0, atol=SAVGOL_TOL * np.max(np.abs(ref)), err_msg=f"deriv {d}")


def test_uneven_time_filter_is_exact_for_polynomials_and_the_uniform_formula_is_not():
    t = _jittered(2000)
    coef = np.array([0.3, -1.2, 2.0, 0.7, -0.4])  # x(t) = sum c_k (t - 1)^k, degree 4
    powers = np.arange(5)
    s = t - 1.0
    x = (coef * s[:, None] ** powers).sum(1)
    xd = (coef[1:] * powers[1:] * s[:, None] ** (powers[1:] - 1)).sum(1)
    xdd = (coef[2:] * powers[2:] * (powers[2:] - 1) * s[:, None] ** (powers[2:] - 2)).sum(1)
    q, qd, qdd = local_polynomial(t, x, 51, 4)
    for name, ours, truth in (("q", q, x), ("qd", qd, xd), ("qdd", qdd, xdd)):
        np.testing.assert_allclose(ours, truth, rtol=0, atol=POLY_TOL * np.max(np.abs(truth)), err_msg=name)
    from scipy.signal import savgol_filter

    naive = savgol_filter(x, 51, 4, deriv=1, delta=float(np.mean(np.diff(t))), mode="interp")
    assert np.max(np.abs(naive - xd)) > 1e3 * POLY_TOL * np.max(np.abs(xd))


def test_logged_velocity_is_used_and_differentiated_for_qdd():
    t = _jittered(3000, mean=1e-3, seed=4)
    data = _log(t, n=2, with_qd=True)
    exact = _log(t, n=2, with_qd=True, with_qdd=True)
    poisoned = SysIdData(t=t, q=data.q + 1e-3 * np.sign(np.sin(400 * t))[:, None], tau=data.tau, qd=data.qd)
    out = with_derivatives(poisoned, 31, 3, filter_torque=False)  # qd, qdd from the logged qd, not from q
    inner = slice(15, 3000 - 15)
    np.testing.assert_allclose(out.qd, exact.qd[inner], atol=1e-6)
    np.testing.assert_allclose(out.qdd, exact.qdd[inner], atol=1e-4)
    from_q = with_derivatives(poisoned, 31, 3, filter_torque=False, derivatives_from="position")
    assert np.max(np.abs(from_q.qdd - exact.qdd[inner])) > 1.0  # the square wave on q shows up in qdd
    with pytest.raises(ValueError, match="derivatives_from='velocity' but the log has no logged qd"):
        with_derivatives(SysIdData(t=t, q=data.q, tau=data.tau), derivatives_from="velocity")
    with pytest.raises(ValueError, match=r"derivatives_from='accel'; expected one of"):
        with_derivatives(data, derivatives_from="accel")
    full = _log(t, with_qdd=True)
    _same(full, prepare_logs([full], window=31, polyorder=3)[0])  # qd and qdd logged: used as they are


# ---------------------------------------------------------------- several logs, blocks, resampling

def test_each_log_is_filtered_on_its_own():
    first = _log(_jittered(800, seed=1), n=2, with_qd=False)
    t2 = _jittered(700, seed=2)
    second = SysIdData(t=t2, q=np.stack([np.cos(3 * t2), t2**2], 1), tau=np.stack([t2, -t2], 1), source="run 2")
    kw = dict(window=41, polyorder=3, decimate=3, filter_torque=True)
    both = prepare_logs([first, second], **kw)
    for alone, log in zip(both, (first, second)):
        _same(prepare_logs([log], **kw)[0], alone)
    assert both[1].source == "run 2"
    # Filtered as one log, the concatenation keeps the 2 x 20 samples about the seam whose windows
    # straddle it; untrimmed, the last samples before the seam change.
    seam = first.t[-1] + 1e-3
    joined = SysIdData(t=np.r_[first.t, seam + t2], q=np.r_[first.q, second.q], tau=np.r_[first.tau, second.tau])
    kw1 = dict(window=41, polyorder=3, decimate=1, filter_torque=True)
    across = prepare_logs([joined], **kw1)[0]
    ours = prepare_logs([first, second], **kw1)
    assert len(across) == len(ours[0]) + len(ours[1]) + 40
    np.testing.assert_array_equal(across.qdd[:len(ours[0])], ours[0].qdd)  # the windows that stay in the first log
    straddle = across.slice(len(ours[0]), len(ours[0]) + 40)
    assert np.all(straddle.t > ours[0].t[-1]) and np.all(straddle.t < seam + ours[1].t[0])
    across = prepare_logs([joined], **kw1, trim=False)[0]
    ours = prepare_logs([first, second], **kw1, trim=False)
    assert np.max(np.abs(across.qdd[len(first) - 5:len(first)] - ours[0].qdd[-5:])) > 1.0
    with pytest.raises(ValueError, match=r"prepare_logs: log 1 \(run 2\): with_derivatives: 700 samples < "
                                         r"window=701"):
        prepare_logs([first, second], window=701, polyorder=3)


def test_split_blocks_and_time_slice():
    data = _log(_jittered(1000, seed=5))
    blocks = split_blocks(data, 3)
    assert sum(len(b) for b in blocks) == len(data)
    span = data.t[-1] - data.t[0]
    for k, block in enumerate(blocks):
        assert block.t[0] >= data.t[0] + k * span / 3 - 1e-12 and block.t[-1] <= data.t[0] + (k + 1) * span / 3 + 1e-12
    np.testing.assert_array_equal(np.concatenate([b.t for b in blocks]), data.t)
    part = time_slice(data, 0.2, 0.5)
    assert part.t[0] >= 0.2 and part.t[-1] < 0.5 and len(part) == np.count_nonzero((data.t >= 0.2) & (data.t < 0.5))
    gap = SysIdData(t=np.r_[np.linspace(0, 1, 50), np.linspace(5, 6, 50)], q=np.zeros((100, 1)), tau=np.zeros((100, 1)),
                    source="gappy.csv")
    with pytest.raises(ValueError, match=r"block 1 of 3 \(\[2, 4\) s\) of gappy.csv holds 0 sample"):
        split_blocks(gap, 3)
    with pytest.raises(ValueError, match=r"time_slice: \[2.0, 4.0\) s holds 0 sample\(s\) of gappy.csv"):
        time_slice(gap, 2.0, 4.0)
    with pytest.raises(ValueError, match="folds=0"):
        split_blocks(data, 0)


def test_split_at_gaps_makes_each_stretch_a_log_of_its_own():
    t = np.r_[0.001 * np.arange(300), 2.0 + 0.001 * np.arange(200), 3.0 + 0.001 * np.arange(100)]
    data = SysIdData(t=t, q=np.sin(t)[:, None], tau=np.cos(t)[:, None], source="dropouts.csv")
    pieces = split_at_gaps(data, 0.05)
    assert [len(p) for p in pieces] == [300, 200, 100] and all(p.source == "dropouts.csv" for p in pieces)
    np.testing.assert_array_equal(np.concatenate([p.t for p in pieces]), t)
    assert len(split_at_gaps(data, 5.0)) == 1
    with pytest.raises(ValueError, match="max_step=0"):
        split_at_gaps(data, 0)


def test_resample_onto_a_uniform_grid():
    t = _jittered(500, seed=6)
    cubic = lambda s: np.stack([1 + s - 2 * s**2 + 0.5 * s**3, 3 * s], 1)
    data = SysIdData(t=t, q=cubic(t), tau=cubic(t), qd=cubic(t), source="x")
    for method, tol in (("cubic", 1e-10), ("linear", None)):
        out = resample(data, 1000.0, method=method)
        assert uneven_steps(out.t) is None and out.t[0] == t[0] and out.t[-1] <= t[-1] < out.t[-1] + 1e-3
        assert out.source == "x" and out.qdd is None
        if tol:
            np.testing.assert_allclose(out.q, cubic(out.t), rtol=0, atol=tol)  # not-a-knot reproduces cubics
        else:
            np.testing.assert_allclose(out.q[:, 1], 3 * out.t, rtol=0, atol=1e-12)  # linear is exact on lines
    with pytest.raises(ValueError, match="method='sinc'"):
        resample(data, 100.0, method="sinc")
    with pytest.raises(ValueError, match="rate=0"):
        resample(data, 0)


# ---------------------------------------------------------------- identification on uneven time

def _prepared(data):
    return prepare_logs([data], window=101, polyorder=4, decimate=10, filter_torque=False)[0]


def test_uneven_time_log_is_identified_as_well_as_its_uniform_twin():
    """planar2 along one excitation, sampled at 1 kHz and at jittered times (``_jittered``: the
    Panda-like step model; as many samples, so every array has one shape and compiles once), exact
    states from the trajectory at those times, the same noise model (1e-4 rad encoders, 1 % torque).
    The errors of the base parameters, in units of the uniform fit's standard errors, are within
    UNEVEN_FACTOR of the uniform twin's; the same log filtered as if its samples were uniform (the
    mean step) is NAIVE_FACTOR worse at least."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = jaxarm.load_robot("planar2")
    traj = random_fourier(robot, 5, 10.0, seed=0)
    inverse = jax.jit(jax.vmap(jaxarm.inverse_dynamics, in_axes=(None, 0, 0, 0)))

    def log(t):
        q, qd, qdd = (np.asarray(x) for x in evaluate(traj, t))
        clean = SysIdData(t=t, q=q, tau=np.asarray(inverse(robot, q, qd, qdd)), qd=qd, qdd=qdd)
        return add_measurement_noise(clean, encoder_noise=1e-4, torque_noise=0.01, seed=0, derivatives="none")[0]

    t_uneven = _jittered(10000, seed=3)
    uniform, uneven = log(1e-3 * np.arange(10000)), log(t_uneven)
    naive = SysIdData(t=np.mean(np.diff(t_uneven)) * np.arange(10000), q=uneven.q, tau=uneven.tau)
    prepared = {"uniform": _prepared(uniform), "uneven": _prepared(uneven), "naive": _prepared(naive)}
    rows = {k: np.asarray(stacked_regressor(robot, f.q, f.qd, f.qdd)) for k, f in prepared.items()}
    bp = base_parameters(robot, rows["uniform"])  # one set of base combinations for every log
    truth = np.asarray(bp.base(robot_to_theta(robot)))
    fits = {k: least_squares(bp.base_regressor(w), prepared[k].tau.reshape(-1), robot.dof, weighted=True)
            for k, w in rows.items()}
    errors = {k: float(np.linalg.norm((fit.theta - truth) / fits["uniform"].std)) for k, fit in fits.items()}
    assert errors["uneven"] < UNEVEN_FACTOR * errors["uniform"], errors
    assert errors["naive"] > NAIVE_FACTOR * errors["uniform"], errors


# ---------------------------------------------------------------- the real Panda log (GPL-3.0, read in place)

@pytest.mark.extended
@pytest.mark.skipif(not PANDA.is_dir(), reason="the Panda log (shared/data/panda-gaz2019) is not here")
def test_reads_the_panda_log_of_gaz_2019():
    spec = {"format": "text", "time": "exciting_traj_time.txt", "q": "exciting_traj_positions.txt",
            "qd": "exciting_traj_velocity.txt", "tau": "exciting_traj_torques.txt"}
    data = read_log(spec, 7, base=PANDA)
    assert len(data) == 20544 and data.dof == 7 and data.qdd is None
    steps = np.diff(data.t)
    assert data.t[0] == 0.0 and abs(data.t[-1] - 21.0) < 1e-2
    assert 0.69e-3 < steps.min() < 0.71e-3 and 8.7e-3 < steps.max() < 8.9e-3
    assert re.search(r"not uniformly spaced", uneven_steps(data.t))
    ready = prepare_logs([data], window=51, polyorder=4, decimate=10)[0]
    assert np.all(np.isfinite(ready.qdd)) and len(ready) == len(range(25, 20544 - 25, 10))
    blocks = split_blocks(data, 3)
    assert all(6.9 < b.t[-1] - b.t[0] <= 7.0 for b in blocks)

"""Joint-log readers: one entry point, ``read_log``, for the formats arms record.

``read_log(source, dof, joint_names=..., base=...)`` takes a path or a mapping and returns one
checked ``SysIdData`` (``jaxarm.sysid.data``: strictly increasing time, uneven allowed; finite
values; one joint count). Formats (``docs/sysid-logs.md`` has every key, with examples):

* ``csv``: a header row ``t, q1..qn, [qd1..qdn], [qdd1..qddn], tau1..taun`` (or the lab's own
  names, given by ``columns``), read by numpy's C parser (``numpy.loadtxt``), and row by row only
  to name the first bad line when that fails.
* ``npz``: arrays ``t``, ``q``, ``tau``, optional ``qd``, ``qdd`` (or named by ``columns``; no
  pickled objects).
* ``text``: one file per quantity plus a time file; ``layout: values`` (default): one value per
  line, sample ``k`` joint ``j`` on line ``n k + j`` (the layout of the Panda log of Gaz et al.
  2019); ``layout: rows``: one sample per line, ``n`` values separated by spaces or commas.
* ``ros2``: a rosbag2 directory (sqlite3 or mcap storage), or a bare ``.mcap`` or ``.db3`` file,
  with ``sensor_msgs/msg/JointState`` messages, read by ``rosbags`` (Ternaris; pure Python,
  maintained, reads both storages and bare files; the ``sysid`` extra).

Every malformed log raises one ``LogFormatError`` naming the file and what is wrong; nothing is
dropped silently (a blank line, a message without a listed joint, an empty effort array are
errors, not skipped). Values echoed in messages are shortened with ``reprlib``.
"""

from __future__ import annotations

import re
import reprlib
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from jaxarm.sysid.data import LogFormatError, SysIdData, _validated_log, time_slice

__all__ = ["read_log", "read_logs", "FORMATS", "MAPPING_KEYS", "TEXT_LAYOUTS", "TIME_UNITS", "ROS2_SUFFIXES",
           "DEFAULT_TOPIC"]

#: The ``format`` values of a mapping source.
FORMATS = ("csv", "npz", "text", "ros2")
#: Keys a mapping may hold for each format, besides ``format``, ``start`` and ``stop``.
MAPPING_KEYS = {
    "csv": ("path", "columns", "time_unit"),
    "npz": ("path", "columns", "time_unit"),
    "text": ("time", "q", "qd", "qdd", "tau", "dof", "time_unit", "layout"),
    "ros2": ("path", "topic", "joint_names", "clock"),
}
#: The ``layout`` values of a text source: one value per line, or one sample per line.
TEXT_LAYOUTS = ("values", "rows")
_QUANTITIES = ("t", "q", "qd", "qdd", "tau")
_COMMON_KEYS = ("format", "start", "stop")
#: Seconds per unit of a text log's time file (``time_unit``).
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
#: File suffixes read as ROS 2 storage files (a directory with ``metadata.yaml`` is a bag too).
ROS2_SUFFIXES = (".mcap", ".db3")
DEFAULT_TOPIC = "/joint_states"
_CLOCKS = ("header", "bag")

_short = reprlib.Repr()
_short.maxstring, _short.maxother, _short.maxlist = 60, 60, 12


def read_log(source, dof: int | None = None, *, joint_names=None, base=None) -> SysIdData:
    """Read and check a joint log, whatever its format (module docstring).

    Args:
        source: a path (``str`` or ``Path``): ``.csv``, ``.npz``, a ROS 2 bag directory, a
            ``.mcap`` or ``.db3`` file; or a mapping for layouts that need more than a path:
            ``{"format": "text", "time": ..., "q": ..., "qd": ..., "tau": ...}`` or
            ``{"format": "ros2", "path": ..., "topic": "/joint_states", "joint_names": [...]}``
            (``MAPPING_KEYS``; ``docs/sysid-logs.md``). Every mapping may add ``start`` and
            ``stop`` [s], which keep the samples with ``start <= t < stop``.
        dof: expected joint count (the robot's), or None.
        joint_names: the model's joint names in its order, for logs that name joints (ROS 2);
            a mapping's own ``joint_names`` key wins. Without names a bag's joints are taken in
            the order of its first message.
        base: folder that relative paths in a mapping are resolved against (the config file's);
            default the working directory.

    Returns:
        ``SysIdData`` with ``source`` naming the file (and topic).

    Raises:
        LogFormatError: the source cannot be read, or its content is malformed (named).
        ModuleNotFoundError: a ROS 2 bag without ``rosbags`` installed (says which extra).
    """
    base = Path(base) if base is not None else None
    if isinstance(source, Mapping):
        return _read_mapping(dict(source), dof, joint_names, base)
    if not isinstance(source, (str, Path)):
        raise LogFormatError(f"read_log: source={_short.repr(source)} ({type(source).__name__}); expected a path "
                             "or a mapping with a 'format' key")
    path = _resolve(source, base)
    return _read_path(path, _format_of(path), dof, joint_names=joint_names)


def read_logs(sources, dof: int | None = None, *, joint_names=None, base=None) -> list[SysIdData]:
    """``read_log`` of each source: a single source (path or mapping) or a list of them.

    Returns:
        one ``SysIdData`` per source, in order (filter each on its own: ``data.prepare_logs``).

    Raises:
        LogFormatError: as ``read_log``, for the first bad source; an empty list.
    """
    if isinstance(sources, (str, Path, Mapping)):
        sources = [sources]
    sources = list(sources)
    if not sources:
        raise LogFormatError("read_logs: no log sources given; expected a path, a mapping, or a list of them")
    return [read_log(s, dof, joint_names=joint_names, base=base) for s in sources]


def _resolve(value, base, key="path"):
    if not isinstance(value, (str, Path)) or not str(value):
        raise LogFormatError(f"log source: {key}={_short.repr(value)}; expected a file path")
    path = Path(value).expanduser()
    return base / path if base is not None and not path.is_absolute() else path


def _format_of(path: Path) -> str:
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise LogFormatError(f"{path}: a directory without metadata.yaml, so not a ROS 2 bag; expected a .csv, "
                                 ".npz, .mcap or .db3 file or a rosbag2 directory")
        return "ros2"
    if not path.exists():
        raise LogFormatError(f"{path}: no such log file")
    suffix = path.suffix.lower()
    if suffix in (".csv", ".npz"):
        return suffix[1:]
    if suffix in ROS2_SUFFIXES:
        return "ros2"
    raise LogFormatError(f"{path}: unknown log format {path.suffix!r}; expected .csv, .npz, .mcap, .db3 or a rosbag2 "
                         "directory (a one-value-per-line text layout is read from a mapping with format: text)")


def _read_path(path, fmt, dof, *, joint_names=None, topic=DEFAULT_TOPIC, clock="header", columns=None,
               time_unit="s"):
    if fmt in ("csv", "npz"):
        names = _column_names(path, columns)
        t, q, tau, qd, qdd = (_csv_arrays if fmt == "csv" else _npz_arrays)(path, names)
        return _validated_log(str(path), t * _seconds(path, time_unit), q, tau, qd, qdd, dof=dof)
    return _read_ros2(path, topic, joint_names, clock, dof)


def _seconds(origin, unit):
    if unit not in TIME_UNITS:
        raise LogFormatError(f"{origin}: time_unit={_short.repr(unit)}; expected one of {list(TIME_UNITS)}")
    return TIME_UNITS[unit]


def _column_names(origin, columns):
    """``columns`` checked: {quantity: column name (t) or list of column/array names (one per joint)}."""
    if columns is None:
        return {}
    if not isinstance(columns, Mapping):
        raise LogFormatError(f"{origin}: columns={_short.repr(columns)}; expected a mapping such as "
                             "{t: time, q: [pos1, pos2], tau: [eff1, eff2]}")
    unknown = sorted(set(columns) - set(_QUANTITIES), key=str)
    if unknown:
        raise LogFormatError(f"{origin}: columns has unknown key(s) {_short.repr(unknown)}; expected {list(_QUANTITIES)}")
    out = {}
    for key, value in columns.items():
        if key == "t":
            if not isinstance(value, str):
                raise LogFormatError(f"{origin}: columns.t={_short.repr(value)}; expected one column name")
            out[key] = value
        elif isinstance(value, str) or not value or not all(isinstance(v, str) for v in value):
            raise LogFormatError(f"{origin}: columns.{key}={_short.repr(value)}; expected a list of column names, "
                                 "one per joint")
        else:
            out[key] = list(value)
    return out


def _read_mapping(spec, dof, joint_names, base):
    fmt = spec.get("format")
    if fmt is None and isinstance(spec.get("path"), (str, Path)):
        fmt = _format_of(_resolve(spec["path"], base))
    if fmt not in FORMATS:
        raise LogFormatError(f"log source {_short.repr(spec)}: format={_short.repr(fmt)}; expected one of "
                             f"{list(FORMATS)}")
    allowed = set(MAPPING_KEYS[fmt]) | set(_COMMON_KEYS)
    unknown = sorted(set(spec) - allowed, key=str)
    if unknown:
        raise LogFormatError(f"log source (format {fmt}): unknown key(s) {unknown}; expected "
                             f"{sorted(allowed)}")
    if fmt == "text":
        data = _read_text(spec, dof, base)
    else:
        if "path" not in spec:
            raise LogFormatError(f"log source (format {fmt}): no 'path' key; expected the file"
                                 + (" or bag directory" if fmt == "ros2" else ""))
        path = _resolve(spec["path"], base)
        if fmt == "ros2":
            if not path.exists():
                raise LogFormatError(f"{path}: no such bag (file or directory)")
            data = _read_path(path, fmt, dof, joint_names=spec.get("joint_names", joint_names),
                              topic=spec.get("topic", DEFAULT_TOPIC), clock=spec.get("clock", "header"))
        else:
            if not path.is_file():
                raise LogFormatError(f"{path}: no such log file")
            data = _read_path(path, fmt, dof, columns=spec.get("columns"), time_unit=spec.get("time_unit", "s"))
    if spec.get("start") is not None or spec.get("stop") is not None:
        for key in ("start", "stop"):
            if spec.get(key) is not None and not isinstance(spec[key], (int, float)):
                raise LogFormatError(f"{data.source}: {key}={_short.repr(spec[key])}; expected a time [s]")
        try:
            data = time_slice(data, spec.get("start"), spec.get("stop"))
        except ValueError as err:
            raise LogFormatError(f"{data.source}: {err}") from None
    return data


# ---------------------------------------------------------------- CSV and NPZ

def _text_of(path: Path, what: str) -> str:
    """The file's text; binary content (a NUL byte, bytes that are not UTF-8) is a LogFormatError."""
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise LogFormatError(f"{path}: cannot be read ({err.strerror or err})") from None
    nul = raw.find(b"\0")
    if nul >= 0:
        raise LogFormatError(f"{path}: binary content (a NUL byte at offset {nul}); expected {what}")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise LogFormatError(f"{path}: binary content (byte {raw[err.start]:#04x} at offset {err.start} is not "
                             f"UTF-8 text); expected {what}") from None


_DEFAULT_COLUMN = re.compile(r"t|(q|qd|qdd|tau)\d+")
_CSV_WHAT = "a text CSV with a header row t, q1..qn, [qd1..qdn], [qdd1..qddn], tau1..taun"


def _csv_arrays(path, names=None):
    import csv

    text = _text_of(path, _CSV_WHAT)
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise LogFormatError(f"{path}: empty file; expected a header row t, q1..qn, tau1..taun")
    header = [h.strip() for h in next(csv.reader([lines[0]]))]
    named = {names.get("t", "t")} if names else {"t"}
    for key in ("q", "qd", "qdd", "tau"):
        named |= set((names or {}).get(key) or ())
    wanted = [k for k, h in enumerate(header) if h in named or _DEFAULT_COLUMN.fullmatch(h)]
    repeated = sorted({header[k] for k in wanted if header.count(header[k]) > 1})
    if repeated:
        raise LogFormatError(f"{path}: the header repeats column(s) {_short.repr(repeated)}")
    body = [line for line in lines[1:] if line.strip()]
    data = None
    if body and wanted and all(line.count(",") == len(header) - 1 for line in body):
        try:  # numpy's C parser, on the columns used; on any failure the row-by-row pass below names the line
            data = np.loadtxt(body, delimiter=",", dtype=np.float64, ndmin=2, comments=None, usecols=wanted)
        except ValueError:
            data = None
    if data is None:  # other columns (a status string, a comment) are never parsed
        rows = []
        for number, row in enumerate(csv.reader(lines[1:]), start=2):
            if not row or not "".join(row).strip():
                continue
            if len(row) != len(header):
                raise LogFormatError(f"{path}: line {number} has {len(row)} fields; the header has {len(header)} "
                                     "(mismatched lengths)")
            fields = [row[k] for k in wanted]
            try:
                rows.append([float(x) if x.strip() else np.nan for x in fields])
            except ValueError:
                bad = next(x for x in fields if x.strip() and not _is_number(x))
                raise LogFormatError(f"{path}: line {number}: {_short.repr(bad)} is not a number") from None
        data = np.array(rows, dtype=np.float64).reshape(-1, len(wanted))
    columns = {header[k]: data[:, i] for i, k in enumerate(wanted)}
    if names:
        return _named_columns(path, columns, names, "column", header)

    def group(prefix, required):
        keys = sorted((k for k in columns if k.startswith(prefix) and k[len(prefix):].isdigit()),
                      key=lambda k: int(k[len(prefix):]))
        if not keys:
            if required:
                raise LogFormatError(f"{path}: no {prefix}1..{prefix}n columns; header is {_short.repr(header)} "
                                     f"(expected t, q1..qn, [qd1..qdn], [qdd1..qddn], tau1..taun)")
            return None
        expected = [f"{prefix}{j + 1}" for j in range(len(keys))]
        if keys != expected:
            raise LogFormatError(f"{path}: columns {_short.repr(keys)} are not {_short.repr(expected)}: a joint "
                                 "column is missing")
        return np.stack([columns[k] for k in keys], axis=1)

    if "t" not in columns:
        raise LogFormatError(f"{path}: no 't' column; header is {_short.repr(header)}")
    return columns["t"], group("q", True), group("tau", True), group("qd", False), group("qdd", False)


def _named_columns(path, columns, names, what, available):
    """(t, q, tau, qd, qdd) by the names in ``names`` (``_column_names``); a quantity it leaves out
    takes the default names (``t``; ``q1..qn`` and so on)."""
    def one(name, key):
        if name not in columns:
            raise LogFormatError(f"{path}: no {what} {name!r} (columns.{key}); it has {_short.repr(list(available))}")
        return np.asarray(columns[name], dtype=np.float64)

    def default(key):
        keys = sorted((k for k in columns if k.startswith(key) and k[len(key):].isdigit()), key=lambda k: int(k[len(key):]))
        if keys and keys != [f"{key}{j + 1}" for j in range(len(keys))]:
            raise LogFormatError(f"{path}: {what}s {_short.repr(keys)} are not {key}1..{key}{len(keys)}: a joint "
                                 f"{what} is missing")
        return keys or ([key] if key in columns and np.ndim(columns[key]) == 2 else [])

    t = one(names.get("t", "t"), "t")
    out = {}
    for key in ("q", "qd", "qdd", "tau"):
        given = names.get(key) or default(key)
        if not given:
            if key in ("q", "tau"):
                raise LogFormatError(f"{path}: no columns.{key} and no {key}1..{key}n {what}s; it has "
                                     f"{_short.repr(list(available))}")
            out[key] = None
            continue
        arrays = [one(name, key) for name in given]
        if len(arrays) == 1 and arrays[0].ndim == 2:
            out[key] = arrays[0]  # one (N, n) array of an NPZ
        elif any(a.ndim != 1 for a in arrays):
            raise LogFormatError(f"{path}: columns.{key} names {what}s of shapes {[a.shape for a in arrays]}; "
                                 "expected one (N,) column per joint, or one (N, n) array")
        else:
            out[key] = np.stack(arrays, axis=1)
    return t, out["q"], out["tau"], out["qd"], out["qdd"]


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def _npz_arrays(path, names=None):
    try:
        archive = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as err:
        raise LogFormatError(f"{path}: not a readable NPZ archive ({_short.repr(str(err))}); expected numpy.savez "
                             "arrays t, q, [qd], [qdd], tau") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise LogFormatError(f"{path}: holds a single array, not an NPZ archive; expected numpy.savez arrays "
                             "t, q, [qd], [qdd], tau")
    with archive:
        missing = [k for k in ("t", "q", "tau") if k not in archive.files]
        if missing and not names:
            raise LogFormatError(f"{path}: missing array(s) {missing}; it holds {_short.repr(archive.files)} "
                                 "(expected t, q, [qd], [qdd], tau)")

        def get(key):
            if key not in archive.files:
                return None
            try:
                value = archive[key]
            except ValueError as err:  # object arrays need pickle, refused
                raise LogFormatError(f"{path}: array {key!r} cannot be loaded without pickle "
                                     f"({_short.repr(str(err))}); expected a numeric array") from None
            if not (np.issubdtype(value.dtype, np.number) or value.dtype == bool):
                raise LogFormatError(f"{path}: array {key!r} has dtype {value.dtype}; expected a numeric array")
            return np.asarray(value, dtype=np.float64)

        if names:
            return _named_columns(path, {k: get(k) for k in archive.files}, names, "array", archive.files)
        return get("t"), get("q"), get("tau"), get("qd"), get("qdd")


# ---------------------------------------------------------------- one value per line

def _values(path: Path) -> np.ndarray:
    """(L,) the numbers of a one-value-per-line file (trailing blank lines allowed, no others)."""
    if not path.is_file():
        raise LogFormatError(f"{path}: no such file")
    lines = _text_of(path, "text with one number per line").splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise LogFormatError(f"{path}: empty file; expected one number per line")
    try:
        return np.array(lines, dtype=np.float64)
    except ValueError:
        pass
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            raise LogFormatError(f"{path}: line {number} is blank; expected one number per line")
        if not _is_number(line):
            raise LogFormatError(f"{path}: line {number}: {_short.repr(line)} is not one number; expected one "
                                 "number per line")
    raise LogFormatError(f"{path}: cannot be read as one number per line")  # unreachable in practice


def _rows(path: Path) -> np.ndarray:
    """(L, k) the numbers of a one-sample-per-line file: k values per line, separated by whitespace
    or commas (trailing blank lines allowed, no others)."""
    if not path.is_file():
        raise LogFormatError(f"{path}: no such file")
    lines = _text_of(path, "text with one sample per line").splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise LogFormatError(f"{path}: empty file; expected one sample per line")
    fields = [line.replace(",", " ").split() for line in lines]
    width = len(fields[0])
    for number, row in enumerate(fields, start=1):
        if len(row) != width:
            raise LogFormatError(f"{path}: line {number} has {len(row)} values; line 1 has {width} (one sample per "
                                 "line, the same joints on every line)")
    try:
        return np.array(fields, dtype=np.float64).reshape(len(lines), width)
    except ValueError:
        pass
    for number, row in enumerate(fields, start=1):
        bad = [x for x in row if not _is_number(x)]
        if bad:
            raise LogFormatError(f"{path}: line {number}: {_short.repr(bad[0])} is not a number")
    raise LogFormatError(f"{path}: cannot be read as one sample per line")  # unreachable in practice


def _read_text(spec, dof, base):
    for key in ("time", "q", "tau"):
        if key not in spec:
            raise LogFormatError(f"log source (format text): no {key!r} key; expected files for time, q and tau "
                                 "(qd, qdd optional)")
    if spec.get("time_unit", "s") not in TIME_UNITS:
        raise LogFormatError(f"log source (format text): time_unit={_short.repr(spec['time_unit'])}; expected one of "
                             f"{list(TIME_UNITS)}")
    if spec.get("dof") is not None:
        given = spec["dof"]
        if not isinstance(given, int) or isinstance(given, bool) or given < 1:
            raise LogFormatError(f"log source (format text): dof={_short.repr(given)}; expected a positive integer")
        if dof is not None and given != dof:
            raise LogFormatError(f"log source (format text): dof={given} but the robot has {dof} joints")
        dof = given
    layout = spec.get("layout", "values")
    if layout not in TEXT_LAYOUTS:
        raise LogFormatError(f"log source (format text): layout={_short.repr(layout)}; expected one of "
                             f"{list(TEXT_LAYOUTS)} (one value per line, or one sample per line)")
    paths = {k: _resolve(spec[k], base, k) for k in ("time", "q", "qd", "qdd", "tau") if spec.get(k) is not None}
    t = _values(paths["time"]) * TIME_UNITS[spec.get("time_unit", "s")]
    count = t.shape[0]
    arrays = {}
    for key in ("q", "qd", "qdd", "tau"):
        if key not in paths:
            arrays[key] = None
            continue
        path = paths[key]
        if layout == "rows":
            table = _rows(path)
            if dof is not None and table.shape[1] != dof:
                raise LogFormatError(f"{path}: {table.shape[1]} values per line; expected dof={dof}")
            if table.shape[0] != count:
                raise LogFormatError(f"{path}: {table.shape[0]} lines (samples); {paths['time']} has {count} samples")
            dof = table.shape[1]
            arrays[key] = table
            continue
        flat = _values(path)
        if dof is None:
            if flat.shape[0] % count:
                raise LogFormatError(f"{path}: {flat.shape[0]} lines, not a multiple of the {count} samples of "
                                     f"{paths['time']}; expected n lines per sample (n joints)")
            dof = flat.shape[0] // count
        if flat.shape[0] % dof:
            raise LogFormatError(f"{path}: {flat.shape[0]} lines, not a multiple of dof={dof}; expected {dof} lines per "
                                 f"sample")
        if flat.shape[0] // dof != count:
            raise LogFormatError(f"{path}: {flat.shape[0]} lines = {flat.shape[0] // dof} samples of {dof} joints; "
                                 f"{paths['time']} has {count} samples")
        arrays[key] = flat.reshape(count, dof)
    origin = str(paths["q"].parent if len({p.parent for p in paths.values()}) == 1 else paths["q"])
    return _validated_log(f"{origin} (text: {', '.join(f'{k}={p.name}' for k, p in paths.items())})", t,
                          arrays["q"], arrays["tau"], arrays["qd"], arrays["qdd"], dof=dof)


# ---------------------------------------------------------------- ROS 2 bags and MCAP

_JOINT_STATE = "sensor_msgs/msg/JointState"


def _read_ros2(path: Path, topic, joint_names, clock, dof):
    """JointState messages of ``topic`` as (N, n) arrays in ``joint_names``' order.

    Time is the message's ``header.stamp`` (``clock="header"``, default): the instant the driver
    sampled the joints, on the robot computer's clock. The bag's own timestamp (``clock="bag"``)
    is when the recorder received the message: it adds transport and scheduling delay that
    varies from message to message, so it is jitter on top of the sampling time. Time starts at
    0 at the first message (differences taken in integer nanoseconds, so no precision is lost to
    the epoch offset).
    """
    from jaxarm._optional import optional_dependency

    with optional_dependency("sysid", "jaxarm.sysid.readers (ROS 2 bags and MCAP)"):
        from rosbags.rosbag2 import Reader
        from rosbags.typesys import Stores, get_typestore

    origin = f"{path} (topic {topic})"
    if clock not in _CLOCKS:
        raise LogFormatError(f"{origin}: clock={_short.repr(clock)}; expected one of {list(_CLOCKS)}")
    if not isinstance(topic, str):
        raise LogFormatError(f"{path}: topic={_short.repr(topic)}; expected a topic name such as {DEFAULT_TOPIC!r}")
    if joint_names is not None:
        if isinstance(joint_names, str) or not all(isinstance(n, str) for n in joint_names):
            raise LogFormatError(f"{origin}: joint_names={_short.repr(joint_names)}; expected a list of joint names")
        joint_names = list(joint_names)
        if len(set(joint_names)) != len(joint_names):
            raise LogFormatError(f"{origin}: joint_names={_short.repr(joint_names)} repeats a name")
        if dof is not None and len(joint_names) != dof:
            raise LogFormatError(f"{origin}: {len(joint_names)} joint_names {_short.repr(joint_names)}; the robot "
                                 f"has {dof} joints")
    typestore = get_typestore(Stores.ROS2_HUMBLE)  # JointState and Header are the same in every ROS 2 distribution
    try:
        reader = Reader(path)
        reader.open()
    except Exception as err:  # rosbags raises its own errors, FileNotFoundError, sqlite/mcap errors
        raise LogFormatError(f"{path}: cannot be opened as a ROS 2 bag ({type(err).__name__}: "
                             f"{_short.repr(str(err))})") from None
    try:
        topics = {c.topic: c.msgtype for c in reader.connections}
        if topic not in topics:
            raise LogFormatError(f"{path}: no topic {topic!r}; the bag has {_short.repr(sorted(topics))}")
        connections = [c for c in reader.connections if c.topic == topic]
        types = sorted({c.msgtype for c in connections})
        if types != [_JOINT_STATE]:
            raise LogFormatError(f"{origin}: message type {_short.repr(types)}; expected {_JOINT_STATE}")
        stamps, positions, velocities, efforts = [], [], [], []
        order = None
        for index, (_, bag_time, raw) in enumerate(reader.messages(connections=connections)):
            try:
                msg = typestore.deserialize_cdr(raw, _JOINT_STATE)
            except Exception as err:
                raise LogFormatError(f"{origin}: message {index} (bag time {bag_time} ns) cannot be decoded "
                                     f"({type(err).__name__}: {_short.repr(str(err))})") from None
            stamp = (int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
                     if clock == "header" else int(bag_time))
            names = list(msg.name)
            where = f"{origin}: message {index} (t = {stamp * 1e-9:.9f} s, {clock} clock)"
            if joint_names is None:
                joint_names = names
                if dof is not None and len(names) != dof:
                    raise LogFormatError(f"{where} has {len(names)} joints {_short.repr(names)}; the robot has {dof} "
                                         "(give joint_names to pick the model's joints)")
            if names != order:
                lookup = {n: k for k, n in enumerate(names)}
                missing = [n for n in joint_names if n not in lookup]
                if missing:
                    raise LogFormatError(f"{where} lacks joint(s) {_short.repr(missing)}; it has {_short.repr(names)}")
                if len(lookup) != len(names):
                    raise LogFormatError(f"{where} repeats a joint name: {_short.repr(names)}")
                pick = np.array([lookup[n] for n in joint_names])
                order = names
            if index == 0:
                with_velocity = len(msg.velocity) > 0  # a driver that logs no velocity logs none in any message
            for field, values in (("position", msg.position), ("effort", msg.effort)):
                if len(values) != len(names):
                    empty = "is empty" if len(values) == 0 else f"has {len(values)} values"
                    raise LogFormatError(f"{where}: {field} {empty} for {len(names)} joint names; expected one "
                                         "value per joint")
            if len(msg.velocity) != (len(names) if with_velocity else 0):
                raise LogFormatError(f"{where}: velocity has {len(msg.velocity)} values for {len(names)} joint "
                                     f"names; message 0 has {'one per joint' if with_velocity else 'none'} "
                                     "(expected velocity in every message, or in none)")
            stamps.append(stamp)
            positions.append(np.asarray(msg.position, dtype=np.float64)[pick])
            if with_velocity:
                velocities.append(np.asarray(msg.velocity, dtype=np.float64)[pick])
            efforts.append(np.asarray(msg.effort, dtype=np.float64)[pick])
    finally:
        reader.close()
    if not stamps:
        raise LogFormatError(f"{origin}: the topic holds no messages")
    if clock == "header" and len(stamps) > 1 and len(set(stamps)) == 1:
        raise LogFormatError(f"{origin}: every header stamp is {stamps[0]} ns (the driver does not stamp its "
                             "messages); read the bag's receive time with clock: bag")
    stamps = np.asarray(stamps, dtype=np.int64)
    t = (stamps - stamps[0]).astype(np.float64) * 1e-9
    qd = np.stack(velocities) if with_velocity else None
    return _validated_log(origin, t, np.stack(positions), np.stack(efforts), qd, None, dof=dof)

"""``jaxarm-urdf``: the serial chain of a URDF written as a jaxarm robot YAML (placement form).

``jaxarm-urdf PATH [--base-link X] [--tip-link Y] [--name N] [--note TEXT] [-o out.yaml] [--no-strict]``
(also ``python -m jaxarm.urdf_cli``). ``PATH`` may be ``example-robot-data:<path inside that package>``
(``jaxarm.robot_data``). The file's header gives the command that regenerates it and the source. An
invalid URDF is one line on stderr and exit status 2, as the other CLIs. The mapping is
``jaxarm.urdf.urdf_to_dict`` (docs/urdf.md).
"""

from __future__ import annotations

import argparse
import shlex
import sys
import textwrap
import warnings
from pathlib import Path

from jaxarm.robot import RobotSpecError
from jaxarm.robot_data import ERD_PREFIX, example_robot_data_version, resolve, upstream_notes
from jaxarm.urdf import LockedJointWarning, urdf_to_dict

__all__ = ["main"]

PROG = "jaxarm-urdf"


def _yaml_text(spec: dict, header: list[str]) -> str:
    import yaml

    body = yaml.safe_dump(spec, sort_keys=False, default_flow_style=None, width=100)
    return "".join(f"# {line}\n" if line else "#\n" for line in header) + body


def main(argv: list[str] | None = None) -> int:
    """Run the command line on ``argv`` (default ``sys.argv[1:]``); return the exit status (0, or 2 on an
    invalid URDF, a missing file or a missing parser)."""
    parser = argparse.ArgumentParser(
        prog=PROG, description="Write the serial chain of a URDF as a jaxarm robot YAML (placement form).")
    parser.add_argument("path", help="the .urdf file, or example-robot-data:<path inside the package>, "
                                     "e.g. example-robot-data:robots/panda_description/urdf/panda.urdf")
    parser.add_argument("--base-link", default=None, help="frame 0 (default: the URDF root link)")
    parser.add_argument("--tip-link", default=None,
                        help="last link of the chain; movable joints off the chain are locked at q = 0")
    parser.add_argument("--name", default=None, help="model name (default: the URDF robot name)")
    parser.add_argument("--note", action="append", default=[],
                        help="a sentence for the file header and the model's notes (repeatable)")
    parser.add_argument("-o", "--output", default=None, help="YAML file to write (default: stdout)")
    parser.add_argument("--no-strict", action="store_true",
                        help="load revolute/prismatic joints without <limit> unbounded, with a warning")
    args = parser.parse_args(argv)
    try:
        path = resolve(args.path)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", LockedJointWarning)
            spec = urdf_to_dict(path, base_link=args.base_link, tip_link=args.tip_link, strict=not args.no_strict)
    except (RobotSpecError, FileNotFoundError, ModuleNotFoundError) as err:
        print(f"{PROG}: error: {' '.join(str(err).split())}", file=sys.stderr)
        return 2
    if args.name:
        spec["name"] = args.name
    if args.note:
        spec["notes"] = " ".join(args.note) + " | " + spec["notes"]
    if args.path.startswith(ERD_PREFIX):
        spec["source"] = spec["source"].replace(
            f"URDF {path.name}", f"URDF {args.path} (example-robot-data {example_robot_data_version()})", 1)
    command = [PROG] + (sys.argv[1:] if argv is None else list(argv))
    header = ["Generated from a URDF by jaxarm-urdf (docs/urdf.md); do not edit by hand. Regenerate with:",
              "  " + shlex.join(command),
              f"Source: {spec['source']}"]
    header += [f"  {line}" for line in upstream_notes(path)]
    header += [textline for note in args.note for textline in textwrap.wrap(note, 96)]
    header += [f"Warning: {str(w.message).replace(str(path), args.path)}"
               for w in caught if issubclass(w.category, LockedJointWarning)]
    text = _yaml_text(spec, header)
    for w in caught:
        if not issubclass(w.category, LockedJointWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if args.output:
        Path(args.output).write_text(text)
        print(f"wrote {args.output}: {len(spec['links'])} joints, tip {args.tip_link or 'default'}",
              file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

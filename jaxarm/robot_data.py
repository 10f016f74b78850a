"""Published robot descriptions of the ``example-robot-data`` package, found by their path inside it.

``example-robot-data`` (Pinocchio's collection of URDFs: Panda, UR, xArm, SO-100/101, ...; BSD-3-Clause,
~400 MB installed) is a test extra of jaxarm (``jaxarm[dev]``), not a dependency: the URDF CLI reads a
path written ``example-robot-data:<path inside the package>``, and the Pinocchio checks read the
URDFs the bundled models were generated from.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["ERD_PREFIX", "example_robot_data_path", "example_robot_data_version", "resolve", "upstream_notes"]

ERD_PREFIX = "example-robot-data:"


def example_robot_data_path(relative: str) -> Path:
    """Path of a file shipped by ``example-robot-data``, e.g. ``"robots/panda_description/urdf/panda.urdf"``.

    Raises:
        FileNotFoundError: the package is not installed, or has no such file.
    """
    from importlib import metadata

    try:
        files = metadata.files("example-robot-data") or []
    except metadata.PackageNotFoundError as err:
        raise FileNotFoundError(
            "example-robot-data is not installed (pip install example-robot-data; it is in "
            "jaxarm's dev extra)") from err
    suffix = "share/example-robot-data/" + relative.lstrip("/")
    for file in files:
        if str(file).replace("\\", "/").endswith(suffix):
            located = Path(file.locate())
            if located.is_file():
                return located
    raise FileNotFoundError(f"example-robot-data has no file {relative!r}")


def example_robot_data_version() -> str:
    """The installed ``example-robot-data`` version (raises ``importlib.metadata.PackageNotFoundError``)."""
    from importlib import metadata

    return metadata.version("example-robot-data")


def resolve(path: str) -> Path:
    """``example-robot-data:<relative>`` as the file inside that package; any other string as a plain path."""
    if path.startswith(ERD_PREFIX):
        return example_robot_data_path(path[len(ERD_PREFIX):])
    return Path(path)


def upstream_notes(path: Path) -> list[str]:
    """The ``upstream:`` / ``license:`` lines of the README beside an example-robot-data description
    (``<robot>_description/README.md`` for ``<robot>_description/urdf/x.urdf``); [] when there is none."""
    readme = Path(path).parent.parent / "README.md"
    if not readme.is_file():
        return []
    lines = [line.strip() for line in readme.read_text(errors="replace").splitlines()]
    return [line for line in lines if line.lower().startswith(("upstream:", "license:", "licence:"))]

"""Locate robot descriptions: example-robot-data's UR5 URDF, its meshes, and ``package://`` URIs.

example-robot-data (6.x) is installed as a cmeel wheel: it ships the files under
``site-packages/cmeel.prefix/share/example-robot-data/`` but no importable Python module, so the files are
found through the distribution's file list (``importlib.metadata``), never through a hard-coded
site-packages path (docs/design/robot.md).
"""

from __future__ import annotations

import functools
import importlib.metadata
from pathlib import Path, PurePosixPath
from urllib.parse import unquote, urlparse

_DIST = "example-robot-data"
#: Path of the UR5 URDF inside example-robot-data's ``share/example-robot-data`` tree.
_UR5_URDF = "robots/ur_description/urdf/ur5_robot.urdf"
_UR5_COLLISION = "robots/ur_description/meshes/ur5/collision"


@functools.cache
def example_robot_data_root() -> Path:
    """The installed ``share/example-robot-data`` directory (what ``package://example-robot-data`` means).

    Raises FileNotFoundError with an install hint when the distribution or its files are missing.
    """
    try:
        dist = importlib.metadata.distribution(_DIST)
    except importlib.metadata.PackageNotFoundError as exc:
        raise FileNotFoundError(
            f"the Python distribution {_DIST!r} is not installed (pip install example-robot-data)"
        ) from exc
    marker = PurePosixPath("share", _DIST, *PurePosixPath(_UR5_URDF).parts)
    for f in dist.files or ():
        parts = PurePosixPath(str(f)).parts
        # the entry ends with share/example-robot-data/robots/...; whatever precedes it is the prefix
        if parts[-len(marker.parts) :] == marker.parts:
            full = Path(str(dist.locate_file(f)))
            root = full.parents[len(PurePosixPath(_UR5_URDF).parts) - 1]
            if root.is_dir():
                return root
    raise FileNotFoundError(
        f"{_DIST} {dist.version} is installed but lists no {marker}; reinstall it (pip install --force-reinstall "
        f"example-robot-data)"
    )


def ur5_urdf_path() -> Path:
    """Path of example-robot-data's ``ur5_robot.urdf`` (frames ``base`` → ``tool0`` are the UR DH chain)."""
    path = example_robot_data_root() / _UR5_URDF
    if not path.is_file():
        raise FileNotFoundError(f"UR5 URDF missing: {path}")
    return path


def mesh_dir() -> Path:
    """Directory of the UR5 STL collision meshes (``base.stl`` … ``wrist3.stl``).

    Meant for MuJoCo's ``<compiler meshdir=… strippath="true"/>``: MuJoCo does not resolve ``package://``
    and cannot load the ``.dae`` visual meshes, but it loads these STL files (docs/design/simulated-cell.md).
    """
    path = example_robot_data_root() / _UR5_COLLISION
    if not path.is_dir():
        raise FileNotFoundError(f"UR5 collision meshes missing: {path}")
    return path


def resolve_uri(uri: str, urdf_dir: str | Path | None = None) -> Path:
    """Turn a URDF ``<mesh filename=…>`` into an existing file.

    Handles ``package://example-robot-data/<rest>`` (the package is the installed share directory),
    ``file://`` URIs, absolute paths, and paths relative to ``urdf_dir``. Other ``package://`` names cannot
    be resolved without a ROS workspace and raise ValueError naming the package.
    """
    parsed = urlparse(uri)
    if parsed.scheme == "package":
        if parsed.netloc != _DIST:
            raise ValueError(f"cannot resolve {uri!r}: only package://{_DIST}/ is known (no ROS workspace)")
        path = example_robot_data_root() / unquote(parsed.path).lstrip("/")
    elif parsed.scheme == "file":
        path = Path(unquote(parsed.path))
    elif parsed.scheme == "":
        path = Path(uri)
        if not path.is_absolute():
            if urdf_dir is None:
                raise ValueError(f"relative mesh path {uri!r} needs the URDF's directory to resolve")
            path = Path(urdf_dir) / path
    else:
        raise ValueError(f"cannot resolve {uri!r}: unknown URI scheme {parsed.scheme!r}")
    if not path.is_file():
        raise FileNotFoundError(f"{uri!r} resolves to {path}, which does not exist")
    return path

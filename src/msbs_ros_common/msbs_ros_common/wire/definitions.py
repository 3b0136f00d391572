"""
The message definitions the wire layer derives every layout from.

The project's messages are read from the ``.msg`` files of the installed ``msbs_interfaces``
(``share/msbs_interfaces/msg``, found with ``ament_index_python``) or of a directory given
explicitly, and registered with rosbags (``get_types_from_msg``) in a ROS 2 Jazzy typestore,
which also knows the standard types (``std_msgs/msg/Header``, ``rosgraph_msgs/msg/Clock``,
``rcl_interfaces/msg/ParameterEvent``, ...). Every ``.msg`` file of the directory is
registered: a message added to ``msbs_interfaces`` needs no list here. For the installed
package, the files are those its ament index names (``rosidl_interfaces``, rewritten at every
build), so a definition removed from the package and left in the install tree is not read.
"""

from pathlib import Path
from typing import List, Optional

from rosbags.typesys import get_types_from_msg, get_typestore, Stores

__all__ = ['DefinitionError', 'PACKAGE', 'definition_files', 'find_msg_dir',
           'project_typestore']

#: The package whose ``msg/`` directory holds the project's message definitions.
PACKAGE = 'msbs_interfaces'


class DefinitionError(ValueError):
    """The message definitions cannot be found or parsed."""


def _indexed(path: Path) -> Optional[List[Path]]:
    """Return the ``.msg`` files the package's ament index lists, or None without an index."""
    index = path.parent.parent / 'ament_index' / 'resource_index' / 'rosidl_interfaces' / PACKAGE
    if path.name != 'msg' or path.parent.name != PACKAGE or not index.is_file():
        return None
    names = [line.strip() for line in index.read_text(encoding='utf-8').splitlines()]
    return [path.parent / name for name in names if name.startswith('msg/')
            and name.endswith('.msg')]


def definition_files(path: Path) -> List[Path]:
    """Return the ``.msg`` files of ``path`` (those the ament index lists, if it has one)."""
    return sorted(_indexed(Path(path)) or Path(path).glob('*.msg'))


def find_msg_dir(msg_dir: Optional[str] = None) -> Path:
    """
    Return the directory holding the project's ``.msg`` files.

    Parameters
    ----------
    msg_dir : str or pathlib.Path, optional
        Explicit directory. Empty or None: ``share/msbs_interfaces/msg`` of the installed
        package, found with ament_index_python.

    Raises
    ------
    DefinitionError
        The package is not installed, or the directory holds no ``.msg`` file.

    """
    if msg_dir:
        path = Path(msg_dir)
    else:
        try:
            from ament_index_python.packages import (
                get_package_share_directory,
                PackageNotFoundError,
            )
        except ImportError as exc:  # pragma: no cover - ament_index is part of ROS
            raise DefinitionError('ament_index_python is not importable; pass msg_dir') \
                from exc
        try:
            path = Path(get_package_share_directory(PACKAGE)) / 'msg'
        except PackageNotFoundError as exc:
            raise DefinitionError(
                f'package {PACKAGE} not found in AMENT_PREFIX_PATH; pass msg_dir') from exc
    if not definition_files(path):
        raise DefinitionError(f'no message definitions (*.msg) in {path}')
    return path


def project_typestore(msg_dir: Optional[str] = None):
    """
    Return a ROS 2 Jazzy typestore with every ``.msg`` of the project registered.

    Parameters
    ----------
    msg_dir : str or pathlib.Path, optional
        See :func:`find_msg_dir`.

    Returns
    -------
    rosbags.typesys.store.Typestore

    Raises
    ------
    DefinitionError
        No definitions, or one that rosbags cannot parse (the file is named).

    """
    path = find_msg_dir(msg_dir)
    types = {}
    for file in definition_files(path):
        name = f'{PACKAGE}/msg/{file.stem}'
        try:
            types.update(get_types_from_msg(file.read_text(encoding='utf-8'), name))
        except Exception as exc:  # rosbags raises its own parse errors
            raise DefinitionError(f'{file}: {type(exc).__name__}: {exc}') from exc
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(types)
    return store

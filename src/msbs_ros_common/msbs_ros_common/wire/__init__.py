"""
The wire format of every message the project publishes or reads, derived from its definition.

One module owns the CDR layouts: :class:`MessageSet` reads the message definitions (the
installed ``msbs_interfaces`` ``.msg`` files and the standard ROS 2 types, through a rosbags
typestore, :mod:`.definitions`) and gives, per type, a :class:`~.layout.MessageLayout`:

* a named record of the type (``layout.record``; nested types as records of their own);
* a packer for the nodes, filled from named records (``layout.packer(*sources)``), checked
  against the definition when it is built;
* an unpacker for live readers (``layout.unpack(data)``);
* the columnar bulk decoder of the analysis (``layout.columns(buffer, offsets, lengths)``,
  :mod:`.columns`).

No other module spells out a message's fields in order: a field added to a ``.msg`` file is
in every record, packer, reader and column after the package is rebuilt (docs/recording.md,
"Message layer"). ROS-free: rosbags, numpy and the standard library only.
"""

from functools import lru_cache
from typing import Dict, Optional

from .columns import Columns
from .definitions import DefinitionError, find_msg_dir, PACKAGE, project_typestore
from .layout import (ENCAPSULATION, LayoutMismatch, MessageLayout, UnsupportedLayout,
                     WireFormatError)

__all__ = ['Columns', 'DefinitionError', 'ENCAPSULATION', 'LayoutMismatch', 'MessageLayout',
           'MessageSet', 'PACKAGE', 'UnsupportedLayout', 'WireFormatError', 'find_msg_dir',
           'installed', 'project_typestore']


class MessageSet:
    """
    The layouts of one set of message definitions.

    Parameters
    ----------
    msg_dir : str or pathlib.Path, optional
        Directory of the project's ``.msg`` files (default: the installed package's).
    typestore : rosbags Typestore, optional
        Use this typestore instead of reading ``msg_dir`` (a bag's own definitions).

    """

    def __init__(self, msg_dir: Optional[str] = None, *, typestore=None):
        self.typestore = typestore if typestore is not None else project_typestore(msg_dir)
        self._layouts: Dict[str, MessageLayout] = {}
        self._records: Dict[str, type] = {}

    def layout(self, typename: str) -> MessageLayout:
        """Return the layout of ``typename`` (``pkg/msg/Name``), built once."""
        layout = self._layouts.get(typename)
        if layout is None:
            layout = self._layouts[typename] = MessageLayout(typename, self.typestore,
                                                             self._records)
        return layout

    def record(self, typename: str) -> type:
        """Return the named record class of ``typename``."""
        return self.layout(typename).record

    def project_types(self):
        """Return the type names of the project's own messages, sorted."""
        return sorted(name for name in self.typestore.fielddefs
                      if name.startswith(f'{PACKAGE}/msg/'))


@lru_cache(maxsize=None)
def installed() -> MessageSet:
    """Return the :class:`MessageSet` of the installed definitions (read once per process)."""
    return MessageSet()

"""
No Python file spells out a message's fields in their order: the definitions are the one list.

A list, tuple or set literal of three or more string constants that are all field names of
one project message, in the order of that message's ``.msg`` file, is a copy of the definition
that a field added to the ``.msg`` file would silently leave behind. Fields are used by name
(``record.voltage_front``, a NamedTuple of the values a node has), never listed in order.
The field names are read from the package's definitions (``src/msbs_interfaces/msg``) through
the wire layer's typestore; every ``.py`` file under ``src/``, ``tests/`` and ``benchmarks/``
is parsed, build and install trees and virtual environments left out.
"""

import ast
from pathlib import Path

from msbs_ros_common.wire import MessageSet
import pytest

ROOT = Path(__file__).resolve().parents[3]
MSG_DIR = ROOT / 'src' / 'msbs_interfaces' / 'msg'
TOP_DIRECTORIES = ('src', 'tests', 'benchmarks')
#: Directories of generated or installed files, not the project's sources.
SKIPPED = {'build', 'install', 'log', '.venv', 'venv', '.git', '__pycache__'}
#: The shortest run of field names that counts as a copy of a definition.
RUN = 3


@pytest.fixture(scope='module')
def orders():
    """Return project type -> {field name: index in its definition}."""
    messages = MessageSet(MSG_DIR)
    fielddefs = messages.typestore.fielddefs
    return {typename: {name: index for index, (name, _) in enumerate(fielddefs[typename][1])}
            for typename in messages.project_types()}


def python_files():
    """Yield the ``.py`` files of :data:`TOP_DIRECTORIES` outside :data:`SKIPPED`."""
    for top in TOP_DIRECTORIES:
        for path in sorted((ROOT / top).rglob('*.py')):
            if not SKIPPED.intersection(path.relative_to(ROOT).parts):
                yield path


def field_lists(source: str, orders):
    """
    Return ``(line, type, names)`` of each literal in ``source`` that lists fields in order.

    A literal (list, tuple, set) counts when it holds :data:`RUN` or more items, all string
    constants, all fields of one message, each after the one before it in the message's
    definition.
    """
    found = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, (ast.List, ast.Tuple, ast.Set)) or len(node.elts) < RUN \
                or not all(isinstance(item, ast.Constant) and isinstance(item.value, str)
                           for item in node.elts):
            continue
        names = tuple(item.value for item in node.elts)
        for typename, order in orders.items():
            if all(name in order for name in names) and all(
                    order[a] < order[b] for a, b in zip(names, names[1:])):
                found.append((node.lineno, typename, names))
    return found


def test_a_literal_of_fields_in_definition_order_is_found(orders):
    typename = 'msbs_interfaces/msg/ControllerStatus'
    fields = sorted(orders[typename], key=orders[typename].get)
    in_order = fields[3:3 + RUN]
    source = (f'A = {list(in_order)!r}\n'                           # found
              f'B = {tuple(reversed(in_order))!r}\n'
              f'C = ({", ".join(map(repr, in_order))}, "not_a_field")\n'
              f'D = {tuple(in_order[:RUN - 1])!r}\n'
              f'E = {{{", ".join(map(repr, (fields[0], fields[2], fields[5])))}}}\n'  # found
              f'F = ({", ".join(map(repr, in_order))}, 1)\n'
              f'def f(record):\n'
              f'    return [{", ".join(f"record.{name}" for name in in_order)}]\n')
    found = field_lists(source, orders)
    assert [(line, name) for line, name, _ in found] == [(1, typename), (5, typename)]
    assert found[0][2] == tuple(in_order)


#: The one list allowed: the sensor model's channel order (the order of every array of the
#: core's sensor model and of the controller's measurement vector), which the Measurement
#: message follows; it is defined once, and code that loops over the channels imports it.
CHANNEL_ORDER = ('src/msbs_core/msbs_core/sensor_params.py', 'CHANNELS')


def test_no_python_file_lists_the_fields_of_a_message_in_definition_order(orders):
    offenders = []
    files = list(python_files())
    assert any(path.name == 'layout.py' for path in files)      # the tree was found
    for path in files:
        found = {}
        text = path.read_text(encoding='utf-8')
        for line, typename, names in field_lists(text, orders):
            if str(path.relative_to(ROOT)) == CHANNEL_ORDER[0] and \
                    text.splitlines()[line - 1].startswith(f'{CHANNEL_ORDER[1]} = '):
                continue
            found.setdefault((line, names), []).append(typename.rsplit('/', 1)[-1])
        offenders += [f'{path.relative_to(ROOT)}:{line}: {names} ({", ".join(types)})'
                      for (line, names), types in sorted(found.items())]
    assert not offenders, 'field lists in definition order:\n' + '\n'.join(offenders)

"""
Fill every field of a ROS 2 message with distinct, deterministic values, and compare messages.

Used by both ends of the message round-trip test, so the receiver knows what the sender sent.
"""

import math

__all__ = ['fill', 'diff']


def _value(slot_type: str, index: int, name: str):
    base = slot_type.split('<')[0]
    if base in ('double', 'float'):
        return (index + 1) * 1.25 + 0.001 * len(name)
    if base == 'boolean':
        return True  # the default is False: a bool dropped in transit shows
    if base == 'string':
        return f'{name}_{index}'
    if base.startswith(('uint', 'int', 'octet', 'byte', 'char')):
        return index + 3
    raise TypeError(f'no filler for {slot_type}')


def fill(msg, seed: int = 0):
    """Set every field of ``msg`` (recursively) to a value derived from its position and name."""
    for index, (name, slot_type) in enumerate(msg.get_fields_and_field_types().items()):
        index += seed
        current = getattr(msg, name)
        if hasattr(current, 'get_fields_and_field_types'):
            fill(current, seed=index * 7 + 1)
        elif slot_type.startswith('sequence<'):
            inner = slot_type[len('sequence<'):-1]
            setattr(msg, name, [_value(inner, index + k, name) for k in range(3)])
        elif '[' in slot_type:
            inner, count = slot_type[:-1].split('[')
            setattr(msg, name, [_value(inner, index + k, name) for k in range(int(count))])
        else:
            setattr(msg, name, _value(slot_type, index, name))
    return msg


def diff(expected, actual, prefix: str = ''):
    """Return a list of ``field: expected != actual`` for every field that differs."""
    problems = []
    for name in expected.get_fields_and_field_types():
        exp, act = getattr(expected, name), getattr(actual, name)
        label = f'{prefix}{name}'
        if hasattr(exp, 'get_fields_and_field_types'):
            problems += diff(exp, act, prefix=label + '.')
        elif isinstance(exp, float):
            if not (exp == act or (math.isnan(exp) and math.isnan(act))):
                problems.append(f'{label}: {exp!r} != {act!r}')
        elif not isinstance(exp, (str, bool, int)):
            if list(exp) != list(act):
                problems.append(f'{label}: {list(exp)!r} != {list(act)!r}')
        elif exp != act:
            problems.append(f'{label}: {exp!r} != {act!r}')
    return problems

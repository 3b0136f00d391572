"""
Compilation of the core's kernels with numba (one source, compiled or interpreted).

A kernel is a plain Python function on floats, ints, booleans and numpy arrays, written in
the subset of Python that numba compiles (no objects, no strings, no exceptions with
computed messages). :func:`kernel` returns it compiled (``numba.njit``, cached on disk next
to the module) when numba is importable and ``MSBS_JIT`` is not ``0``, and unchanged
otherwise. Either way the same source runs: the classes of the core (``Plant``,
``SensorModel``, ``Controller`` ...) call the kernels step by step, and the offline closed
loop (:mod:`msbs_core.fast_loop`) calls them from one compiled loop.

``MSBS_JIT=0`` runs every kernel interpreted (slow; for debugging and for the tests that
check the compiled kernels against their Python source, see :func:`python_source`).
"""

import os

try:
    import numba
except ImportError:    # pragma: no cover - numba is a declared dependency
    numba = None

__all__ = ['ENABLED', 'KERNELS', 'bound', 'kernel', 'python_source', 'record_type']

#: The kernels are compiled (numba importable and ``MSBS_JIT`` not ``0``).
ENABLED = numba is not None and os.environ.get('MSBS_JIT', '1') != '0'

#: Every kernel made by :func:`kernel` so far (compiled dispatchers or plain functions).
KERNELS = []


def kernel(function=None, *, inline: bool = False):
    """
    Return ``function`` compiled with ``numba.njit(cache=True)``, or unchanged.

    Parameters
    ----------
    function : callable
        A module-level function in numba's subset of Python.
    inline : bool
        Inline the kernel into the compiled kernels that call it (``inline='always'``): a
        step function that takes records of many arrays is then not a call whose arguments
        are copied every step.

    Returns
    -------
    callable
        The compiled dispatcher when :data:`ENABLED`, else ``function`` itself. Used as
        ``@kernel`` or ``@kernel(inline=True)``.

    """
    if function is None:
        return lambda f: kernel(f, inline=inline)
    if ENABLED:
        options = dict(cache=True, nogil=True)
        if inline:
            options['inline'] = 'always'
        compiled = numba.njit(**options)(function)
    else:
        compiled = function
    KERNELS.append(compiled)
    return compiled


def python_source(compiled):
    """Return the interpreted Python function behind a kernel (itself when not compiled)."""
    return getattr(compiled, 'py_func', compiled)


def record_type(fields, name: str):
    """
    Return the class of a record of arrays that a kernel takes as one argument.

    A kernel called from Python checks the type of each argument and converts it on every
    call: a tuple of many arrays costs that per array (for the controller, about 60 arrays,
    most of a step). Compiled, the record is a numba ``StructRef``
    (``numba.experimental.structref``) with the fields of ``fields``: built once, its fields
    are the same arrays (the kernels update them in place, Python reads them through its own
    references), and a call passes one pointer. Interpreted (``MSBS_JIT=0``) it is ``fields``
    itself. Either way ``cls(*values)`` builds it (compiled: call it from a kernel, which
    numba caches) and a kernel reads its fields by name.

    Parameters
    ----------
    fields : type
        A ``NamedTuple`` class: the field names (and the record when not compiled).
    name : str
        The module-level name the caller binds the returned class to (numba's cache finds
        the record's type through it).

    Returns
    -------
    type
        The record class.

    """
    if not ENABLED:
        return fields
    from numba.core import types
    from numba.experimental import structref

    class RecordType(types.StructRef):
        def preprocess_fields(self, members):
            return tuple((member, types.unliteral(t)) for member, t in members)

    proxy = type(name, (structref.StructRefProxy,),
                 {'__module__': fields.__module__, '__doc__': fields.__doc__,
                  'numba_type': RecordType})
    RecordType.__module__ = fields.__module__
    RecordType.__qualname__ = name + '.numba_type'
    structref.register(RecordType)
    structref.define_proxy(proxy, RecordType, list(fields._fields))
    return proxy


def bound(compiled, *args):
    """
    Return the machine code of a kernel for the types of ``args``, callable from Python.

    A call of a compiled kernel types every argument first to choose its machine code; a
    record (:func:`record_type`) is typed in Python, about 0.6 us per call, more than a
    step of the sensor. ``Dispatcher.compile`` with the argument types returns that machine
    code's entry point (compiled or loaded from the cache once), which converts the
    arguments of a call as the kernel's call would, without typing them: call it with
    arguments of the types of ``args`` (a Python int where a float was given is converted,
    a sequence of another length raises).

    Parameters
    ----------
    compiled : callable
        A kernel made by :func:`kernel`.
    *args
        Arguments of a call (their types choose the machine code).

    Returns
    -------
    callable
        The entry point; ``compiled`` itself when the kernels are not compiled.

    """
    if not ENABLED:
        return compiled
    entry = compiled.compile(tuple(numba.typeof(arg) for arg in args))
    return entry if callable(entry) else compiled

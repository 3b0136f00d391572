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

__all__ = ['ENABLED', 'KERNELS', 'kernel', 'python_source']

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

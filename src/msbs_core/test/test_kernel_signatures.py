"""Every kernel of the core takes at most 8 arguments; no positional index constants remain."""

import importlib
import inspect
import pathlib
import pkgutil
import re
from typing import NamedTuple

import numba
import numpy as np
import pytest

import msbs_core
from msbs_core import jit
from msbs_core.params import load_params
from msbs_core.simulation import simulate

MAX_ARGUMENTS = 8
PACKAGE = pathlib.Path(msbs_core.__file__).parent


def _all_kernels():
    for info in pkgutil.walk_packages([str(PACKAGE)], prefix='msbs_core.'):
        importlib.import_module(info.name)
    return list(jit.KERNELS)


def test_the_core_defines_its_kernels_through_jit_kernel():
    names = {jit.python_source(k).__module__ + '.' + jit.python_source(k).__name__
             for k in _all_kernels()}
    # the step functions of every component are among them
    assert {'msbs_core.physics.nonlinear_integrate', 'msbs_core.plant.nonlinear_step',
            'msbs_core.sensor.sensor_step', 'msbs_core.sensor.sensor_answer',
            'msbs_core.control.pid.pid_step', 'msbs_core.control.geometric.geometric_step',
            'msbs_core.control.feedback_decoupling.decoupling_step',
            'msbs_core.control.estimator.kalman_update',
            'msbs_core.control.controller.controller_step',
            'msbs_core.control.controller.controller_answer',
            'msbs_core.fast_loop.closed_loop'} <= names


def test_no_kernel_takes_more_than_eight_arguments():
    too_many = {}
    for k in _all_kernels():
        function = jit.python_source(k)
        count = len(inspect.signature(function).parameters)
        if count > MAX_ARGUMENTS:
            too_many[f'{function.__module__}.{function.__name__}'] = count
    assert too_many == {}


@pytest.mark.skipif(not jit.ENABLED, reason='kernels not compiled (MSBS_JIT=0)')
def test_the_compiled_signatures_take_at_most_eight_arguments():
    kernels = _all_kernels()
    for strategy in ('pid', 'geometric', 'feedback_decoupling'):    # compile (or load) them
        simulate(load_params(), strategy=strategy, duration=0.01, engine='compiled')
        simulate(load_params(), strategy=strategy, duration=0.01, engine='python')
    compiled = [k for k in kernels if k.signatures]
    # the entry points called from Python are among the compiled ones (the kernels they call
    # are compiled into them)
    assert {'closed_loop', 'nonlinear_step_on', 'sensor_answer',
            'controller_answer'} <= {k.py_func.__name__ for k in compiled}
    for k in compiled:
        for signature in k.signatures:
            assert len(signature) <= MAX_ARGUMENTS, (k.py_func.__name__, signature)


def test_no_positional_index_constants_in_the_core():
    pattern = re.compile(r'^[A-Z]_[A-Z_]+ *= *[0-9]', re.M)
    found = {}
    for path in PACKAGE.rglob('*.py'):
        hits = pattern.findall(path.read_text())
        if hits:
            found[str(path.relative_to(PACKAGE))] = hits
    assert found == {}


def _scaled_sum(record, factor, values):
    return factor * (record.x[0] + values[0] + values[1])


class _Scaled(NamedTuple):
    x: np.ndarray


_ScaledRecord = jit.record_type(_Scaled, '_ScaledRecord')


@pytest.mark.skipif(not jit.ENABLED, reason='kernels not compiled (MSBS_JIT=0)')
def test_a_bound_kernel_gives_the_dispatchers_result_and_converts_as_its_call_would():
    compiled = numba.njit(_scaled_sum)
    make = numba.njit(lambda x: _ScaledRecord(x))
    x = np.array([1.5])
    record = make(x)
    entry = jit.bound(compiled, record, 2.0, (0.0, 0.0))
    assert entry is not compiled and callable(entry)
    assert entry(record, 2.0, (0.25, 0.5)) == compiled(record, 2.0, (0.25, 0.5)) == 4.5
    assert entry(record, 3, (1, 2)) == 13.5          # ints where floats were given
    with pytest.raises((TypeError, ValueError)):
        entry(record, 2.0, (0.25, 0.5, 1.0))         # a tuple of another length
    x[0] = 10.0                                      # the record's arrays are shared
    assert entry(record, 1.0, (0.0, 0.0)) == 10.0


def test_without_compilation_bound_returns_the_kernel_itself(monkeypatch):
    monkeypatch.setattr(jit, 'ENABLED', False)
    assert jit.bound(_scaled_sum, None, 1.0, (0.0, 0.0)) is _scaled_sum

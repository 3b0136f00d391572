"""
What one step of each core component costs, called back to back (no ROS, no other work).

Run from the repository root in the workspace shell:

    source scripts/env.sh && python benchmarks/kernel_cost.py [--calls 20000] [--repeats 5]

Prints the best of ``--repeats`` loops of ``--calls`` calls, per call:

* from Python, what the nodes call every step: ``Plant.step`` (nonlinear, 0 V held),
  ``SensorModel.sample`` (default parameters) and ``Controller.answer`` (each strategy, the
  same measurement every step);
* inside compiled code (a compiled loop over the kernel, no call from Python):
  ``controller_answer`` on the controller's handle, whose configuration, parts and outputs
  are records (``make_controller_handle``), and on a handle of the same arrays holding them
  as tuples;
* an empty compiled call from Python, the machine's speed at the time (it varies between
  minutes on a shared machine: compare figures of one run).
"""

import argparse
import math
import sys
import time


def best_per_call(function, calls: int, repeats: int) -> float:
    """Return the best wall time [s] per call of ``function(i)`` over ``repeats`` loops."""
    best = math.inf
    index = 0
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            index += 1
            function(index)
        best = min(best, (time.perf_counter() - start) / calls)
    return best


def main(argv=None) -> int:
    """Print the cost per call of the core's step calls and of the controller's kernel."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--calls', type=int, default=20000)
    parser.add_argument('--repeats', type=int, default=5)
    args = parser.parse_args(argv)
    import numpy as np
    from numba import njit
    from msbs_core import jit
    from msbs_core.control.controller import (
        Controller, ControllerHandle, controller_answer, make_controller_handle, step_output)
    from msbs_core.params import load_params
    from msbs_core.plant import Plant
    from msbs_core.sensor import SensorModel, SensorParams
    if not jit.ENABLED:
        raise SystemExit('the kernels are not compiled (MSBS_JIT=0)')
    params = load_params()
    calls, repeats = args.calls, args.repeats

    def show(label, seconds):
        print(f'{label:58s} {seconds * 1e6:7.3f} us')

    @njit
    def empty():
        return 0
    empty()
    show('empty compiled call from Python', best_per_call(lambda i: empty(), calls, repeats))
    plant = Plant(params)
    show('Plant.step', best_per_call(lambda i: plant.step((0.0, 0.0)), calls, repeats))
    sensor = SensorModel(SensorParams(), control_period=params.timing.control_period)
    show('SensorModel.sample', best_per_call(
        lambda i: sensor.sample(i, i * 5e-4, 1e-3, 1e-3, 1.0, 1.0), calls, repeats))
    y, valid = (0.0, 0.0, 1.0, 1.0), (True,) * 4

    @njit
    def answers(handle, count, y, valid):
        total = 0.0
        for _ in range(count):
            total += controller_answer(handle, 0.0, math.nan, 1, y, valid)[8]
        return total

    @njit
    def tuple_handle(cfg, state, parts, y, valid, out, estimate):
        return ControllerHandle(cfg, state, parts, y, valid, out, estimate)

    for strategy in ('pid', 'feedback_decoupling', 'geometric'):
        controller = Controller(params, strategy=strategy)
        show(f'Controller.answer ({strategy})', best_per_call(
            lambda i: controller.answer(i, i * 5e-4, y, valid), calls, repeats))
        # both handles on the controller's arrays and one set of step buffers
        buffers = (np.zeros(4), np.ones(4, dtype=bool), step_output(), np.empty(8))
        records = make_controller_handle(*controller.arrays, *buffers)
        tuples = tuple_handle(*controller.arrays, *buffers)
        for label, record in (('records', records), ('tuples', tuples)):
            answers(record, 10, y, valid)
            show(f'  controller_answer in compiled code, handle of {label}',
                 best_per_call(lambda i: answers(record, 100, y, valid), calls // 100,
                               repeats) / 100)
    return 0


if __name__ == '__main__':
    sys.exit(main())

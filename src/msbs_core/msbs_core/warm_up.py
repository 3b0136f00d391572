"""
Compile every kernel of the core once, so that later processes load them from the cache.

numba compiles a kernel at its first call and caches the machine code on disk next to the
module (:mod:`msbs_core.jit`). ``scripts/setup.sh`` runs this after the build, so a node or a
test starts with the kernels compiled instead of spending a few seconds compiling them:

    python -m msbs_core.warm_up
"""

import sys
import time

from . import jit

__all__ = ['main', 'warm_up']


def warm_up() -> float:
    """
    Call every kernel through the classes and the compiled loop; return the wall time [s].

    A few control steps of every strategy with both engines of
    :func:`msbs_core.simulation.simulate` and of the linear plant variant, which reach every
    kernel with the argument types the nodes and the offline runs use, and one describing
    function of the saturating current loops (the report's loop margins).
    """
    from .control import STRATEGIES
    from .control.gains import default_gains
    from .control.margins import current_loop_describing_function
    from .params import load_params
    from .simulation import simulate
    t0 = time.perf_counter()
    params = load_params()
    for strategy in STRATEGIES:
        for engine in ('python', 'compiled'):
            simulate(params, strategy=strategy, duration=0.005, engine=engine,
                     switch_at=[(0.002, STRATEGIES[(STRATEGIES.index(strategy) + 1) % 3])])
        simulate(params, strategy=strategy, duration=0.005, variant='linear', engine='python')
    current_loop_describing_function(params, default_gains(), 1.0, 2.0 * 3.14159 * 70.0)
    return time.perf_counter() - t0


def main() -> int:
    """Warm the cache and say how long it took."""
    if not jit.ENABLED:
        print('msbs_core.warm_up: kernels are not compiled (numba missing or MSBS_JIT=0)')
        return 0
    print(f'msbs_core.warm_up: kernels compiled or loaded from the cache in {warm_up():.1f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""
Wall time of each loop callback of the composed nodes, per step (in this process, no recorder).

Run from the repository root in the workspace shell:

    source scripts/env.sh && python benchmarks/callback_cost.py [--steps 20000]
    python benchmarks/callback_cost.py --also Plant.step Controller.answer SensorModel.sample

Constructs ``ControllerNode``, ``SensorNode`` and ``PlantNode`` in this process, as the
``graph`` executable does, with their record taps of the default 20 steps per RecordBatch
(what ``run_all.py``'s lockstep section runs; no recorder reads them), and serves them with
``msbs_ros_common.loop.spin_loop`` in lockstep until the plant pauses at ``--steps``. Each
callback (and each ``--also Class.method``) is wrapped in a ``time.perf_counter_ns`` timer;
printed: the wall time per step of the whole loop and of each timed function (inclusive; a
timed function called inside another counts in both). The timers add about 0.3 us per call.
The nodes' logs go to stderr; the figures to stdout.
"""

import argparse
import collections
import os
import sys
import time

#: The loop's callbacks, always timed.
CALLBACKS = ('PlantNode._on_command', 'SensorNode._on_measurement',
             'ControllerNode._on_measurement', 'ControllerNode._on_clock')


def _classes():
    from msbs_controller_node.controller_node import ControllerNode
    from msbs_core.control.controller import Controller
    from msbs_core.plant import Plant
    from msbs_core.sensor import SensorModel
    from msbs_plant_node.plant_node import PlantNode
    from msbs_ros_common.record_tap import RecordTap
    from msbs_sensor_node.sensor_node import SensorNode
    from rclpy.publisher import Publisher
    return {cls.__name__: cls for cls in (
        ControllerNode, SensorNode, PlantNode, Controller, Plant, SensorModel, RecordTap,
        Publisher)}


def _timed(cls, name, totals, calls):
    """Replace ``cls.name`` by a wrapper adding its wall time [ns] to ``totals``."""
    function = getattr(cls, name)
    key = f'{cls.__name__}.{name}'
    clock = time.perf_counter_ns

    def wrapper(*args, **kwargs):
        start = clock()
        try:
            return function(*args, **kwargs)
        finally:
            totals[key] += clock() - start
            calls[key] += 1
    setattr(cls, name, wrapper)


def measure(steps: int, *, strategy: str = 'geometric', also=()) -> dict:
    """Run the composed nodes for ``steps`` lockstep steps; return per-step times [s]."""
    import rclpy
    from msbs_ros_common.loop import spin_loop
    classes = _classes()
    totals, calls = collections.Counter(), collections.Counter()
    for qualified in CALLBACKS + tuple(also):
        class_name, _, method = qualified.partition('.')
        if class_name not in classes or not method:
            raise SystemExit(f'--also: {qualified!r} is not one of Class.method with Class in '
                             f'{sorted(classes)}')
        _timed(classes[class_name], method, totals, calls)
    rclpy.init(args=['--ros-args', '-p', f'plant_node:max_steps:={int(steps)}',
                     '-p', 'controller_node:use_sim_time:=true',
                     '-p', f'controller_node:strategy:={strategy}'])
    try:
        nodes = [classes['ControllerNode'](), classes['SensorNode'](), classes['PlantNode']()]
        plant = nodes[-1].plant
        start = time.perf_counter()
        spin_loop(nodes, should_stop=lambda: plant.step_index >= steps)
        wall = time.perf_counter() - start
        for node in nodes:
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return {'loop': wall / steps} | {
        key: totals[key] * 1e-9 / steps for key in CALLBACKS + tuple(also)} | {
        f'{key} calls per step': calls[key] / steps for key in calls}


def main(argv=None) -> int:
    """Print the per-step wall time of the loop and of each timed function."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--steps', type=int, default=20000, help='lockstep steps')
    parser.add_argument('--strategy', default='geometric')
    parser.add_argument('--also', nargs='*', default=(), metavar='CLASS.METHOD',
                        help='more functions to time, e.g. Plant.step Controller.answer')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS domain (default: MSBS_ROS_DOMAIN_ID, else a free private one)')
    args = parser.parse_args(argv)
    from msbs_bringup.domain import choose_domain, requested_domain
    from msbs_ros_common.environment import apply_ros_defaults
    domain_id = choose_domain(requested_domain(args.domain_id))
    apply_ros_defaults(os.environ, domain_id)       # before rclpy starts: this host only
    print(f'ROS domain {domain_id}', file=sys.stderr, flush=True)
    figures = measure(args.steps, strategy=args.strategy, also=args.also)
    print(f'wall per step of the loop: {figures["loop"] * 1e6:.1f} us ({args.steps} steps)')
    for key in CALLBACKS + tuple(args.also):
        per_step = figures.get(f'{key} calls per step', 0.0)
        print(f'  {key:40s} {figures[key] * 1e6:6.2f} us per step ({per_step:.2f} calls)')
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""
Whether the real-time graph holds the model in suspension, second by second.

Plant, sensor and controller in ``mode: realtime`` for a while; a probe counts the truth
samples in contact with a stop, off the stops, and within 1 mm of the set point, and prints one
row per second.

    python benchmarks/realtime_hold.py                          # 2 kHz, geometric, 15 s
    python benchmarks/realtime_hold.py --control-period 0.001 --latency-steps 2
    python benchmarks/realtime_hold.py --strategy pid --seconds 30
    python benchmarks/realtime_hold.py --control-period 0.001 --latency-steps 2 --priority 20

``--control-period`` writes a copy of the default parameter file with that period (plant and
controller read it; the sensor gets the same ``control_period`` and ``sample_period``).
``--priority`` sets ``realtime_priority`` (SCHED_FIFO, msbs_ros_common.priority) of the three
loop nodes; the probe stays under normal scheduling and may then miss samples. Every
process gets its own process group and is stopped with SIGINT; ROS domain ``--domain-id``.
"""

import argparse
import json
from pathlib import Path
import sys
import tempfile
import time


def _params_file(control_period, directory):
    from msbs_core.params import load_params, override_params, save_params
    params = override_params(load_params(), {'timing.control_period': float(control_period)})
    return save_params(params, Path(directory) / 'params.yaml')


def run(*, seconds, strategy, control_period, latency_steps, domain_id, log_dir, priority=0):
    """Run the real-time graph; return the per-second rows and the summary (dicts)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from msbs_bringup.processes import start_node
    from msbs_interfaces.msg import PlantTruth
    from msbs_ros_common.qos import LOOP_QOS

    plant = {'mode': 'realtime'}
    sensor = {}
    controller = {'strategy': strategy, 'use_sim_time': True}
    if control_period is not None:
        path = str(_params_file(control_period, log_dir))
        plant['params_file'] = controller['params_file'] = path
        sensor = {'control_period': control_period, 'sample_period': control_period}
    if latency_steps is not None:
        controller['estimator.latency_steps'] = int(latency_steps)
    for parameters in (plant, sensor, controller):
        parameters['realtime_priority'] = int(priority)
    procs = [start_node('msbs_plant_node', 'plant_node', parameters=plant,
                        domain_id=domain_id, log_dir=log_dir),
             start_node('msbs_sensor_node', 'sensor_node', parameters=sensor,
                        domain_id=domain_id, log_dir=log_dir),
             start_node('msbs_controller_node', 'controller_node', parameters=controller,
                        domain_id=domain_id, log_dir=log_dir)]
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = rclpy.create_node('realtime_hold_probe', context=context)
    samples = []

    def on_truth(msg):
        samples.append((time.monotonic(), msg.step, msg.z_front, msg.z_rear,
                        bool(msg.contact_front or msg.contact_rear), msg.commands_missed))
    node.create_subscription(PlantTruth, 'msbs/plant/truth', on_truth, LOOP_QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    rows = []
    try:
        deadline = time.monotonic() + 60.0
        while not samples and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        if not samples:
            raise RuntimeError('no truth from the real-time plant within 60 s')
        start = time.monotonic()
        mark = 0
        while time.monotonic() - start < seconds:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() - start >= len(rows) + 1:
                window = [s for s in samples[mark:] if s[0] >= start]
                mark = len(samples)
                rows.append(_row(len(rows) + 1, window))
    finally:
        for proc in procs:
            proc.stop(timeout=10.0)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    measured = [s for s in samples if s[0] >= start]
    summary = _row(seconds, measured)
    summary.update(strategy=strategy, control_period=control_period or 0.0005,
                   latency_steps=latency_steps, realtime_priority=int(priority))
    return rows, summary


def _row(t, window):
    if not window:
        return dict(t=t, samples=0)
    contact = sum(s[4] for s in window)
    near = sum(abs(s[2]) < 1e-3 and abs(s[3]) < 1e-3 for s in window)
    steps = window[-1][1] - window[0][1]
    missed = window[-1][5] - window[0][5]
    return dict(t=t, samples=len(window), contact_fraction=contact / len(window),
                within_1mm_fraction=near / len(window),
                missed_fraction=missed / max(steps, 1),
                z_front_mm=window[-1][2] * 1e3, z_rear_mm=window[-1][3] * 1e3)


def main(argv=None):
    """Print one row per second and the summary (JSON last line)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=15.0)
    parser.add_argument('--strategy', default='geometric')
    parser.add_argument('--control-period', type=float, default=None,
                        help='control period [s] (default: the parameter file, 0.5 ms)')
    parser.add_argument('--latency-steps', type=int, default=None,
                        help='controller estimator.latency_steps (default: its default)')
    parser.add_argument('--priority', type=int, default=0,
                        help='realtime_priority (SCHED_FIFO 1-99) of the loop nodes; 0 = off')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS domain (default: MSBS_ROS_DOMAIN_ID, else a free private one)')
    args = parser.parse_args(argv)
    from msbs_bringup.domain import choose_domain, requested_domain
    args.domain_id = choose_domain(requested_domain(args.domain_id))
    print(f'ROS domain {args.domain_id}', file=sys.stderr, flush=True)
    with tempfile.TemporaryDirectory(prefix='realtime_hold_') as tmp:
        rows, summary = run(seconds=args.seconds, strategy=args.strategy,
                            control_period=args.control_period,
                            latency_steps=args.latency_steps, domain_id=args.domain_id,
                            log_dir=Path(tmp), priority=args.priority)
    print('| t [s] | contact | within 1 mm | periods without fresh command | z_front, z_rear '
          '[mm] |')
    print('|---|---|---|---|---|')
    for r in rows:
        if r['samples']:
            print(f"| {r['t']:.0f} | {100 * r['contact_fraction']:.0f} % | "
                  f"{100 * r['within_1mm_fraction']:.0f} % | {100 * r['missed_fraction']:.0f} % "
                  f"| {r['z_front_mm']:+.2f}, {r['z_rear_mm']:+.2f} |")
    print(json.dumps(summary))
    return 0


if __name__ == '__main__':
    sys.exit(main())

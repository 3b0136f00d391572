"""
What a SIGKILLed node costs the writers that still serve it (docs/reliability.md, finding R4).

Starts recorder, plant, sensor and controller in real time at 1 kHz (loop nodes under SCHED_FIFO
with ``--priority``, as the 1 kHz process-fault test does), kills the controller with SIGKILL and
prints the CPU of plant and sensor (fraction of one core, from ``/proc/<pid>/stat``) over 3 s
windows: before the kill and 1, 8, 16 and 24 s after it. A killed node's readers stay matched
until its participant lease expires: 5 s in the project's Fast DDS profile; ``--lease 20``
runs with a copy of that profile at Fast DDS's default of 20 s.

    python benchmarks/dead_reader_load.py                  # priority 20, lease 5 s
    python benchmarks/dead_reader_load.py --lease 20
"""

import argparse
import json
import os
from pathlib import Path
import signal
import sys
import tempfile
import time
import xml.etree.ElementTree as ElementTree

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from realtime_hold import _params_file  # noqa: E402
from run_all import cpu_seconds  # noqa: E402

#: Seconds after the kill at which a CPU window starts.
AFTER_KILL = (1.0, 8.0, 16.0, 24.0)
#: Length of one CPU window [s].
WINDOW = 3.0


def _cpu(procs, names):
    """Return {name: fraction of one core} of ``names`` over the next WINDOW seconds."""
    start = {n: cpu_seconds(procs[n].pid) for n in names}
    t0 = time.monotonic()
    time.sleep(WINDOW)
    wall = time.monotonic() - t0
    return {n: round((cpu_seconds(procs[n].pid) - start[n]) / wall, 3) for n in names}


def profile_copy(directory, **seconds):
    """
    Write a copy of the project's Fast DDS profile with other discovery periods; return it.

    ``seconds`` maps an element of the profile's ``discovery_config`` (``leaseDuration``,
    ``leaseAnnouncement``) to its new value [s, whole seconds].
    """
    from msbs_ros_common.environment import fastdds_profile_path
    ns = 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'
    ElementTree.register_namespace('', ns)
    tree = ElementTree.parse(fastdds_profile_path())
    for element, value in seconds.items():
        tree.getroot().find(f'.//{{{ns}}}{element}/{{{ns}}}sec').text = str(int(value))
    path = Path(directory) / 'fastdds_profile.xml'
    tree.write(path, xml_declaration=True, encoding='UTF-8')
    return path


def run(*, priority, domain_id, log_dir):
    """Run the graph, kill the controller; return [(label, {node: CPU fraction})]."""
    from msbs_bringup.processes import start_node
    period = 0.001
    params = str(_params_file(period, log_dir))
    nodes = {
        'recorder_node': ('msbs_bringup', {'output_dir': str(Path(log_dir) / 'bag'),
                                           'realtime_priority': max(priority - 10, 0)}),
        'plant_node': ('msbs_plant_node', {'mode': 'realtime', 'params_file': params,
                                           'failsafe_timeout': 0.5,
                                           'realtime_priority': priority}),
        'sensor_node': ('msbs_sensor_node', {'control_period': period, 'sample_period': period,
                                             'realtime_priority': priority}),
        'controller_node': ('msbs_controller_node', {
            'params_file': params, 'use_sim_time': True, 'strategy': 'geometric',
            'estimator.latency_steps': 2, 'realtime_priority': priority}),
    }
    procs = {}
    rows = []
    try:
        for name, (package, parameters) in nodes.items():
            procs[name] = start_node(package, name, parameters=parameters,
                                     domain_id=domain_id, log_dir=log_dir)
        time.sleep(8.0)                                  # start-up, discovery, lift-off
        rows.append(('running', _cpu(procs, ('plant_node', 'sensor_node', 'controller_node'))))
        procs['controller_node'].send_signal(signal.SIGKILL)
        killed = time.monotonic()
        for after in AFTER_KILL:
            time.sleep(max(0.0, killed + after - time.monotonic()))
            rows.append((f'{after:g} s after the kill', _cpu(procs, ('plant_node',
                                                                     'sensor_node'))))
    finally:
        for proc in procs.values():
            proc.stop(timeout=10.0)
    return rows


def main(argv=None):
    """Print one row per CPU window and the rows as JSON (last line)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--priority', type=int, default=20,
                        help='realtime_priority of the loop nodes (recorder 10 less); 0 = off')
    parser.add_argument('--lease', type=int, default=None,
                        help='participant lease [s] (default: the project profile, 5 s)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS domain (default: MSBS_ROS_DOMAIN_ID, else a free private one)')
    args = parser.parse_args(argv)
    from msbs_bringup.domain import choose_domain, requested_domain
    args.domain_id = choose_domain(requested_domain(args.domain_id))
    print(f'ROS domain {args.domain_id}', file=sys.stderr, flush=True)
    with tempfile.TemporaryDirectory(prefix='dead_reader_') as tmp:
        if args.lease is not None:      # the nodes inherit it (apply_ros_defaults keeps it)
            os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(
                profile_copy(tmp, leaseDuration=args.lease))
        rows = run(priority=args.priority, domain_id=args.domain_id, log_dir=Path(tmp))
    print('| window (3 s) | plant | sensor | controller |')
    print('|---|---|---|---|')
    for label, cpu in rows:
        print(f"| {label} | {cpu['plant_node']:.2f} | {cpu['sensor_node']:.2f} | "
              f"{cpu.get('controller_node', float('nan')):.2f} |")
    print(json.dumps(rows))
    return 0


if __name__ == '__main__':
    sys.exit(main())

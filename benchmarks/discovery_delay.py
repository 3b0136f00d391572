"""
How long a process started beside running ones waits before its publisher is matched.

What every start of a node process waits for (the composed graph's plant publishes nothing
before the recorder reads every topic, msbs_ros_common.qos.ReaderGate; docs/reliability.md,
"Discovery"). One participant with a subscription runs all along (the recorder's part); a
new process is started ``--starts`` times, one after the other, and each prints the wall time
from creating its publisher to the first match with that subscription. A participant that
joins learns of the ones already running from their periodic announcement, so the wait is
bounded by the announcement period of the project's Fast DDS profile; ``--announcement 3``
runs with a copy of the profile at Fast DDS's default of 3 s.

    python benchmarks/discovery_delay.py                   # the project profile
    python benchmarks/discovery_delay.py --announcement 3
"""

import argparse
import json
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from dead_reader_load import profile_copy  # noqa: E402

#: The participant that runs all along: a subscription on /discovery_probe, spun until killed.
LISTENER = '''
import rclpy
from msbs_ros_common.environment import apply_ros_defaults
from std_msgs.msg import Empty
apply_ros_defaults()
rclpy.init()
node = rclpy.create_node('discovery_listener')
node.create_subscription(Empty, '/discovery_probe', lambda msg: None, 10)
rclpy.spin(node)
'''
#: A process that joins: prints the seconds from its publisher's creation to the first match.
JOINER = '''
import time
import rclpy
from msbs_ros_common.environment import apply_ros_defaults
from std_msgs.msg import Empty
apply_ros_defaults()
rclpy.init()
node = rclpy.create_node('discovery_joiner')
publisher = node.create_publisher(Empty, '/discovery_probe', 10)
start = time.monotonic()
while publisher.get_subscription_count() < 1 and time.monotonic() - start < 30.0:
    time.sleep(0.002)
print(time.monotonic() - start)
'''


def run(starts: int, domain_id: int):
    """Return the match waits [s] of ``starts`` processes joining one that runs all along."""
    from msbs_bringup.processes import ros_environment, start_command
    env = ros_environment(domain_id)
    listener = start_command([sys.executable, '-c', LISTENER], name='discovery_listener',
                             env=env)
    waits = []
    try:
        subprocess.run([sys.executable, '-c', JOINER], env=env, check=True,
                       capture_output=True, timeout=60)      # the listener is up and matched
        for _ in range(starts):
            done = subprocess.run([sys.executable, '-c', JOINER], env=env, check=True,
                                  capture_output=True, text=True, timeout=60)
            waits.append(float(done.stdout.split()[-1]))
    finally:
        listener.stop()
    return waits


def main(argv=None):
    """Print the waits' median and largest, and the waits as JSON (last line)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--starts', type=int, default=12, help='processes started (default 12)')
    parser.add_argument('--announcement', type=int, default=None,
                        help='participant announcement period [s] (default: the project '
                             'profile)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS domain (default: MSBS_ROS_DOMAIN_ID, else a free private one)')
    args = parser.parse_args(argv)
    from msbs_bringup.domain import choose_domain, requested_domain
    domain_id = choose_domain(requested_domain(args.domain_id))
    with tempfile.TemporaryDirectory(prefix='discovery_') as tmp:
        if args.announcement is not None:   # the processes inherit it (apply_ros_defaults)
            os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(
                profile_copy(tmp, leaseAnnouncement=args.announcement))
        waits = run(args.starts, domain_id)
    print(f'ROS domain {domain_id}: {len(waits)} starts, wait for the match median '
          f'{statistics.median(waits):.2f} s, largest {max(waits):.2f} s')
    print(json.dumps([round(w, 3) for w in waits]))
    return 0


if __name__ == '__main__':
    sys.exit(main())

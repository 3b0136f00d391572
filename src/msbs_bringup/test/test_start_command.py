"""processes.start_command: own process group, confined ROS environment, SIGINT stop, log."""

from pathlib import Path
import sys
import time

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent)]

from msbs_bringup.processes import start_command, wait_for  # noqa: E402

CHILD = '''
import os, signal, sys, time
signal.signal(signal.SIGINT, lambda *_: sys.exit(3))
print(os.getpgid(0) == os.getpid(), os.environ['ROS_DOMAIN_ID'],
      os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'], flush=True)
time.sleep(60)
'''


def test_command_runs_in_its_own_group_in_the_ros_environment_and_stops_on_sigint(tmp_path):
    proc = start_command([sys.executable, '-c', CHILD], name='child', log_dir=tmp_path,
                         domain_id=57, env={'PATH': '/usr/bin:/bin'})
    try:
        assert wait_for(lambda: proc.log().strip(), timeout=20.0), 'child printed nothing'
        assert proc.log().split() == ['True', '57', 'LOCALHOST']
        assert proc.log_path == tmp_path / 'child.log'
        started = time.monotonic()
        assert proc.stop(timeout=10.0) == 3            # SIGINT reached the child's handler
        assert time.monotonic() - started < 10.0
    finally:
        proc.stop(timeout=5.0)
    assert not proc.alive()

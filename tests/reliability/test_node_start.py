"""A value refused at start-up ends the node with one FATAL line naming it, no traceback."""

from fault_tools import EXECUTABLES, next_domain_id
from msbs_bringup.processes import start_node
import pytest


@pytest.mark.graph
@pytest.mark.parametrize('node, argument, named', [
    ('controller_node', 'pid.kp:=-1.0', 'pid.kp'),
    ('sensor_node', 'position_noise_std:=-1.0', 'position_noise_std'),
    ('plant_node', 'mode:=bogus', 'mode'),
    ('controller_node', 'strategy:=bogus', 'strategy'),
    ('sensor_node', 'stuck_at.z_front.mode:=melted', 'stuck_at.z_front.mode'),
])
def test_an_invalid_parameter_at_start_up_gives_one_fatal_line_and_exit_code_1(
        tmp_path, node, argument, named):
    package, executable = EXECUTABLES[node]
    process = start_node(package, executable, name=node, ros_args=['-p', argument],
                         log_dir=tmp_path, domain_id=next_domain_id())
    code = process.popen.wait(timeout=60.0)
    log = process.log()
    assert code == 1, log
    assert 'Traceback' not in log, log
    fatal = [line for line in log.splitlines() if '[FATAL]' in line]
    assert len(fatal) == 1 and named in fatal[0], log

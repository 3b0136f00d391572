"""msbs_core stays ROS-free: importing it loads neither rclpy nor the analysis stack."""

import subprocess
import sys

import pytest

#: Top-level packages that the core must not load: the ROS client library and the analysis and
#: plotting stack (they belong to msbs_ros_common / the nodes and to msbs_analysis).
FORBIDDEN = ('rclpy', 'dask', 'matplotlib')


@pytest.mark.parametrize('module', ['msbs_core', 'msbs_core.simulation'])
def test_importing_the_core_loads_no_ros_or_plotting_package(module):
    code = (f'import sys, {module}\n'
            f'print(sorted({{m.split(".")[0] for m in sys.modules}} & set({FORBIDDEN!r})))')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120, check=True)
    assert done.stdout.strip() == '[]', done.stdout + done.stderr


def test_the_core_holds_no_ros_environment_module():
    import importlib.util
    assert importlib.util.find_spec('msbs_core.environment') is None

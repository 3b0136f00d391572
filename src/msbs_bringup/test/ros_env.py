"""Environment of an installed msbs workspace for tests that start ROS processes."""

import os
from pathlib import Path
import subprocess
import sys

__all__ = ['install_base', 'sourced_env', 'TEST_DOMAIN_ID']

#: ROS_DOMAIN_ID of these tests (helper range 41-49).
TEST_DOMAIN_ID = '43'


#: The repository's own install tree (src/msbs_bringup/test/ -> repository root).
DEFAULT_INSTALL_BASE = Path(__file__).resolve().parents[3] / 'install'


def install_base() -> Path:
    """Return the install base under test (``MSBS_INSTALL_BASE``, default the repo's install/)."""
    return Path(os.environ.get('MSBS_INSTALL_BASE', DEFAULT_INSTALL_BASE))


def sourced_env(base: Path) -> dict:
    """
    Return os.environ after sourcing ``base/setup.bash``, with the venv on AMENT_PREFIX_PATH.

    Discovery is limited to localhost and the domain set to :data:`TEST_DOMAIN_ID`.

    """
    setup = base / 'setup.bash'
    if not setup.is_file():
        raise FileNotFoundError(
            f'{setup} not found: build the workspace and set MSBS_INSTALL_BASE')
    out = subprocess.run(['bash', '-c', f'source "{setup}" && env -0'], check=True,
                         capture_output=True, timeout=30.0).stdout
    env = dict(item.split('=', 1) for item in out.decode().split('\0') if '=' in item)
    venv = os.environ.get('MSBS_VENV', sys.prefix)
    env['AMENT_PREFIX_PATH'] = env.get('AMENT_PREFIX_PATH', '') + os.pathsep + venv
    env['PATH'] = str(Path(venv) / 'bin') + os.pathsep + env.get('PATH', '')
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = TEST_DOMAIN_ID
    env['PYTHONUNBUFFERED'] = '1'
    return env

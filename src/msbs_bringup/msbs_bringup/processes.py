"""
Start and stop the graph's node processes the way ``ros2 run`` would.

Each process is started from its installed executable ``<install>/<pkg>/lib/<pkg>/<exe>`` in a
process group of its own, with discovery confined to this host by default, and is stopped by
SIGINT to its group (what Ctrl-C does in a terminal), escalating to SIGKILL after a timeout.
No rclpy import: scenario runners, tests and benchmarks use this module alike.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
import signal
import subprocess
import tempfile
import time
from typing import Mapping, Optional, Sequence

from msbs_ros_common.environment import apply_ros_defaults
import yaml

__all__ = [
    'ExecutableNotFoundError',
    'NodeProcess',
    'COMPOSED_NODES',
    'find_executable',
    'install_base',
    'ros_environment',
    'start_command',
    'start_graph',
    'start_node',
    'wait_for',
    'write_parameter_file',
    'write_parameters_file',
]

#: Node names of the composed ``graph`` executable (msbs_bringup.graph), in its order.
COMPOSED_NODES = ('controller_node', 'sensor_node', 'plant_node')


class ExecutableNotFoundError(FileNotFoundError):
    """An installed executable of a package is missing (workspace not built?)."""


def install_base() -> Path:
    """
    Return the colcon install base of the workspace.

    ``MSBS_INSTALL_BASE`` when set, else ``<repo>/install`` found from this file's location in the
    source tree or from the install tree it was installed into.
    """
    env = os.environ.get('MSBS_INSTALL_BASE')
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / 'install' / 'setup.bash').exists():
            return parent / 'install'
        if parent.name == 'install' and (parent / 'setup.bash').exists():
            return parent
    return Path.cwd() / 'install'


def find_executable(package: str, executable: str, *, base: Optional[Path] = None) -> Path:
    """
    Locate ``<install>/<package>/lib/<package>/<executable>``, as ``ros2 run`` does.

    Raises
    ------
    ExecutableNotFoundError
        When the file does not exist or is not executable.

    """
    base = Path(base) if base is not None else install_base()
    path = base / package / 'lib' / package / executable
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise ExecutableNotFoundError(
            f'{path} not found: build the workspace first (make setup)')
    return path


def ros_environment(domain_id: Optional[int] = None,
                    base: Optional[Mapping[str, str]] = None) -> dict:
    """
    Return an environment for a ROS 2 process of the project.

    A copy of ``base`` (default ``os.environ``) completed by
    :func:`msbs_ros_common.environment.apply_ros_defaults`: discovery confined to this host
    unless the caller set a range; ``domain_id`` sets the domain (else the caller's
    ``ROS_DOMAIN_ID``, 0 when unset).
    """
    env = apply_ros_defaults(dict(os.environ if base is None else base), domain_id)
    env.setdefault('PYTHONUNBUFFERED', '1')
    return env


def write_parameter_file(node_name: str, parameters: Mapping[str, object],
                         directory: Optional[Path] = None) -> Path:
    """Write a ROS 2 parameter YAML file (``--params-file``) for one node and return its path."""
    directory = Path(directory) if directory is not None else Path(tempfile.mkdtemp())
    path = directory / f'{node_name}.params.yaml'
    content = {node_name: {'ros__parameters': dict(parameters)}}
    path.write_text(yaml.safe_dump(content, sort_keys=True))
    return path


def write_parameters_file(sections: Mapping[str, Mapping[str, object]], path: Path) -> Path:
    """Write a ROS 2 parameter YAML file with one section per node name; return ``path``."""
    path = Path(path)
    content = {name: {'ros__parameters': dict(values)} for name, values in sections.items()}
    path.write_text(yaml.safe_dump(content, sort_keys=True))
    return path


@dataclasses.dataclass
class NodeProcess:
    """A node started from its installed executable in a process group of its own."""

    name: str
    popen: subprocess.Popen
    log_path: Path

    @property
    def pid(self) -> int:
        """Process id (also the process-group id)."""
        return self.popen.pid

    def alive(self) -> bool:
        """Return True while the process runs."""
        return self.popen.poll() is None

    def send_signal(self, sig: int) -> None:
        """Send ``sig`` to the process group (ignored when it has exited)."""
        try:
            os.killpg(self.popen.pid, sig)
        except ProcessLookupError:
            pass

    def stop(self, timeout: float = 10.0, sig: int = signal.SIGINT) -> int:
        """
        Stop the process: ``sig`` (SIGINT) to its group, SIGKILL after ``timeout`` seconds.

        Returns
        -------
        int
            The exit code (negative: killed by that signal).

        """
        if self.alive():
            self.send_signal(sig)
            try:
                self.popen.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.send_signal(signal.SIGKILL)
                self.popen.wait(timeout=timeout)
        return self.popen.returncode

    def log(self) -> str:
        """Return what the process printed so far (stdout and stderr)."""
        try:
            return self.log_path.read_text(errors='replace')
        except FileNotFoundError:
            return ''


def start_node(package: str, executable: str, *, name: Optional[str] = None,
               parameters: Optional[Mapping[str, object]] = None,
               ros_args: Sequence[str] = (), args: Sequence[str] = (),
               env: Optional[Mapping[str, str]] = None, log_dir: Optional[Path] = None,
               domain_id: Optional[int] = None, base: Optional[Path] = None) -> NodeProcess:
    """
    Start ``<package>/<executable>`` as ``ros2 run <package> <executable> --ros-args ...`` would.

    Parameters
    ----------
    package, executable : str
        Package and executable names (as for ``ros2 run``).
    name : str, optional
        Node name used for the parameter file (default: the executable's name minus ``_node``
        suffix handling is left to the caller; the default is ``executable``).
    parameters : mapping, optional
        ROS parameters, passed with ``--params-file``; the node must be named ``name``.
    ros_args, args : sequence of str
        Extra ``--ros-args`` arguments and plain arguments.
    env : mapping, optional
        Environment; default :func:`ros_environment` of the caller's.
    log_dir : Path, optional
        Where stdout/stderr go (``<name>.log``); default a temporary directory.
    domain_id : int, optional
        ROS domain id (overrides the environment's).
    base : Path, optional
        Install base (default :func:`install_base`).

    """
    exe = find_executable(package, executable, base=base)
    name = name or executable
    log_dir = Path(log_dir) if log_dir is not None else Path(tempfile.mkdtemp(prefix='msbs-'))
    log_dir.mkdir(parents=True, exist_ok=True)
    cmd = [str(exe), *args, '--ros-args', '-r', f'__node:={name}']
    if parameters:
        cmd += ['--params-file', str(write_parameter_file(name, parameters, log_dir))]
    cmd += list(ros_args)
    full_env = ros_environment(domain_id, env)
    log_path = log_dir / f'{name}.log'
    with open(log_path, 'wb') as log_file:
        popen = subprocess.Popen(cmd, stdout=log_file, stderr=subprocess.STDOUT, env=full_env,
                                 stdin=subprocess.DEVNULL, start_new_session=True)
    return NodeProcess(name=name, popen=popen, log_path=log_path)


def start_graph(parameters: Mapping[str, Mapping[str, object]], *,
                ros_args: Sequence[str] = (), env: Optional[Mapping[str, str]] = None,
                log_dir: Optional[Path] = None, domain_id: Optional[int] = None,
                base: Optional[Path] = None) -> NodeProcess:
    """
    Start the composed ``msbs_bringup/graph`` (plant, sensor, controller in one process).

    ``parameters`` maps each node name of :data:`COMPOSED_NODES` to its parameters; they go
    into one ``--params-file`` with a section per node, as ROS 2 composition reads it. The
    other arguments are those of :func:`start_node`.
    """
    unknown = set(parameters) - set(COMPOSED_NODES)
    if unknown:
        raise ValueError(f'not nodes of the composed graph: {sorted(unknown)}')
    exe = find_executable('msbs_bringup', 'graph', base=base)
    log_dir = Path(log_dir) if log_dir is not None else Path(tempfile.mkdtemp(prefix='msbs-'))
    log_dir.mkdir(parents=True, exist_ok=True)
    cmd = [str(exe), '--ros-args']
    if any(parameters.values()):
        cmd += ['--params-file', str(write_parameters_file(
            {name: values for name, values in parameters.items() if values},
            log_dir / 'graph.params.yaml'))]
    cmd += list(ros_args)
    full_env = ros_environment(domain_id, env)
    log_path = log_dir / 'graph.log'
    with open(log_path, 'wb') as log_file:
        popen = subprocess.Popen(cmd, stdout=log_file, stderr=subprocess.STDOUT, env=full_env,
                                 stdin=subprocess.DEVNULL, start_new_session=True)
    return NodeProcess(name='graph', popen=popen, log_path=log_path)


def wait_for(predicate, timeout: float, interval: float = 0.02) -> bool:
    """Poll ``predicate()`` until it is true or ``timeout`` seconds pass; return its last value."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value or time.monotonic() >= deadline:
            return bool(value)
        time.sleep(interval)


def start_command(command: Sequence[str], *, name: str, env: Optional[Mapping[str, str]] = None,
                  log_dir: Optional[Path] = None,
                  domain_id: Optional[int] = None) -> NodeProcess:
    """
    Start any command (e.g. a test's helper script) the way :func:`start_node` starts a node.

    In a process group of its own, stdin closed, stdout and stderr to ``<log_dir>/<name>.log``,
    in :func:`ros_environment` of ``env``; stop it with :meth:`NodeProcess.stop`.

    Parameters
    ----------
    command : sequence of str
        Program and arguments.
    name : str
        Name of the process (and of its log file).
    env, log_dir, domain_id
        As for :func:`start_node`.

    """
    log_dir = Path(log_dir) if log_dir is not None else Path(tempfile.mkdtemp(prefix='msbs-'))
    log_dir.mkdir(parents=True, exist_ok=True)
    log_path = log_dir / f'{name}.log'
    with open(log_path, 'wb') as log_file:
        popen = subprocess.Popen([str(c) for c in command], stdout=log_file,
                                 stderr=subprocess.STDOUT, env=ros_environment(domain_id, env),
                                 stdin=subprocess.DEVNULL, start_new_session=True)
    return NodeProcess(name=name, popen=popen, log_path=log_path)

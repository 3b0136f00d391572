"""
Run named scenarios through the ROS graph in lockstep, one bag per scenario.

Plant, sensor and controller run in one process, the composed ``graph`` executable (with
``--separate``: three processes of their own), the recorder in another; each is started from
its installed executable (what ``ros2 run`` does); a run gives the same bag either way.
Parameters are changed through the nodes' standard ``rcl_interfaces/srv/SetParameters``
services (what ``ros2 param set`` calls), with the lockstep plant paused at the exact step of
each change (its ``max_steps`` parameter), so a scenario and its bag reproduce exactly. A
segment with ``reset: true`` restarts plant, sensor and controller from their initial
conditions at that step (simulated time continues: the plant's ``start_step`` parameter) while
the recorder keeps recording into the same bag.

A run uses its own ROS domain (:mod:`msbs_bringup.domain`): the one named with ``--domain-id``
(or ``MSBS_ROS_DOMAIN_ID``), or else a free private one; it is printed at the start. Before
starting a node, the runner looks for msbs nodes already in that domain and refuses to run
beside them (:class:`msbs_bringup.domain.DomainInUseError` names them): the command line once,
when it chooses the domain, :func:`run_scenario` called alone before each scenario.

Each scenario's line gives where its wall time went (:attr:`RunResult.phases`).

Usage::

    run_scenarios [--scenarios FILE] [--only NAME ...] [--out results/bags] [--domain-id N]
                  [--separate]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path
import shutil
import sys
import threading
import time
from typing import Dict, Mapping, Optional

from msbs_bringup.domain import (
    choose_domain,
    DomainInUseError,
    graph_nodes,
    refuse_msbs_nodes,
    requested_domain,
)
from msbs_bringup.processes import (
    install_base, NodeProcess, ros_environment, start_graph, start_node)
from msbs_bringup.provenance import git_commit_of
from msbs_bringup.scenario import load_scenarios, resolve_params_file, Scenario
from msbs_ros_common.service_call import call_with_resend
from msbs_ros_common.stamps import stamp_to_ns, time_to_ns

__all__ = ['PHASES', 'REFERENCE_PERIOD', 'RunResult', 'ScenarioRunError', 'ScenarioRunner',
           'add_graph_arguments', 'format_phases', 'main', 'resolve_domain', 'run_scenario']

#: Control period the wait budgets are stated for [s] (the default parameter set's, 0.5 ms).
REFERENCE_PERIOD = 0.5e-3
#: How often a wait for ``/clock`` looks whether the graph's processes still run [s].
WAIT_POLL = 0.05
#: The plant's record tap (msbs_ros_common.record_tap), where the runner reads ``/clock``.
PLANT_TAP = '/msbs/record/plant_node'
#: Node names: the executables' own defaults, so ``ros2 param set /controller_node strategy ...``
#: addresses a node of a scenario run exactly as one started with ``ros2 run``.
NODE_NAMES = {'plant': 'plant_node', 'sensor': 'sensor_node', 'controller': 'controller_node',
              'recorder': 'recorder_node'}


class ScenarioRunError(RuntimeError):
    """A scenario could not be run (a node died, a parameter was refused, a wait timed out)."""


#: Phases of a run, in order, as :attr:`RunResult.phases` names them.
PHASES = ('check', 'start', 'step', 'params', 'stop', 'close')


@dataclasses.dataclass(frozen=True)
class RunResult:
    """
    Outcome of one scenario run.

    ``phases`` is where the wall time went [s], summed over the run's segments:
    ``check`` listening for msbs nodes already in the domain, ``start`` from starting the
    processes to the plant's first ``/clock`` (process start-up, node creation, discovery and
    the wait for the recorder, :class:`msbs_ros_common.qos.ReaderGate`), ``step`` stepping in
    lockstep up to each pause, ``params`` the SetParameters calls at the pauses, ``stop``
    stopping the loop nodes (their publishers flushed to the recorder) and ``close`` stopping
    the recorder (the bag closed).
    """

    name: str
    bag: Path
    steps: int
    simulated_seconds: float
    wall_seconds: float
    phases: Mapping[str, float] = dataclasses.field(default_factory=dict)


def _to_parameter(name, value):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    pv = ParameterValue()
    if isinstance(value, bool):
        pv.type, pv.bool_value = ParameterType.PARAMETER_BOOL, value
    elif isinstance(value, int):
        pv.type, pv.integer_value = ParameterType.PARAMETER_INTEGER, value
    elif isinstance(value, float):
        pv.type, pv.double_value = ParameterType.PARAMETER_DOUBLE, value
    elif isinstance(value, str):
        pv.type, pv.string_value = ParameterType.PARAMETER_STRING, value
    else:
        raise ScenarioRunError(f'parameter {name}: unsupported value {value!r}')
    return Parameter(name=name, value=pv)


class ScenarioRunner:
    """
    A small rclpy client that watches the plant's ``/clock`` and sets parameters (services).

    With ``from_tap`` (default) it takes the ``/clock`` values from the plant's record tap
    (``msbs/record/plant_node``, :mod:`msbs_ros_common.record_tap`): one message per
    ``record_batch_steps`` steps instead of one per step from the graph's process to this one,
    and at a pause the tap goes out before the pause's ``/clock``. Without, it subscribes to
    ``/clock``.
    """

    def __init__(self, domain_id: int, *, from_tap: bool = True):
        import rclpy
        from rclpy.experimental import EventsExecutor
        from msbs_ros_common.qos import LOOP_QOS
        from rosgraph_msgs.msg import Clock
        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        # no /rosout: it logs nothing there, and the demo runs several runners in one process
        self.node = rclpy.create_node('scenario_runner', context=self.context,
                                      enable_rosout=False)
        # The events executor: the runner takes every step's /clock, about 40 us each where
        # SingleThreadedExecutor spends a few hundred (msbs_ros_common.loop)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._clock_ns = -1
        self._target_ns = math.inf
        self._reached = threading.Event()
        self._lock = threading.Lock()
        # Reliable, the latest message only: the runner waits for a /clock value. The plant
        # publishes nothing before every reader of its topics and tap in the graph, this one
        # too, matched (wait_for_reader), so the /clock of a pause is not missed.
        if from_tap:
            from msbs_interfaces.msg import RecordBatch
            from msbs_ros_common.record_tap import RECORD_BATCH
            from msbs_ros_common.wire import installed
            messages = installed()
            self._read_batch = messages.layout(RECORD_BATCH).unpacker()
            self._read_clock = messages.layout('rosgraph_msgs/msg/Clock').unpacker()
            self.node.create_subscription(RecordBatch, PLANT_TAP, self._on_tap, LOOP_QOS,
                                          raw=True)
        else:
            self.node.create_subscription(Clock, '/clock', self._on_clock, LOOP_QOS)
        self._clients = {}
        self._spin_error = None
        self._spinning = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        try:
            while self._spinning and self._rclpy.ok(context=self.context):
                self.executor.spin_once(timeout_sec=0.05)
        except Exception as error:  # noqa: BLE001 - reported by wait_clock
            self._spin_error = error

    def _on_clock(self, msg):
        self._take_clock(stamp_to_ns(msg.clock))

    def _on_tap(self, data):
        # the last /clock of the batch (a tap holds the plant's messages in publication order)
        from msbs_bringup.recorder_node import tapped_messages
        batch = self._read_batch(data)
        if '/clock' not in batch.topic_names:
            return
        index = batch.topic_names.index('/clock')
        for topic, raw in reversed(tapped_messages(batch)):
            if topic == index:
                stamp = self._read_clock(raw).clock
                self._take_clock(time_to_ns(stamp.sec, stamp.nanosec))
                return

    def _take_clock(self, clock_ns):
        with self._lock:
            self._clock_ns = clock_ns
            if self._clock_ns >= self._target_ns:
                self._reached.set()

    @property
    def clock_ns(self) -> int:
        """Last ``/clock`` value received [ns]; -1 before the first."""
        with self._lock:
            return self._clock_ns

    def forget_clock(self) -> None:
        """Forget the last ``/clock`` value (before a restarted plant's first one)."""
        with self._lock:
            self._clock_ns = -1

    def wait_clock(self, target_ns: int, timeout: float, processes=()) -> None:
        """Wait until ``/clock`` reaches ``target_ns``; raise if a process dies or on timeout."""
        deadline = time.monotonic() + timeout
        with self._lock:
            self._target_ns = target_ns
            self._reached.clear()
        # woken by the /clock that reaches the target (not by every step's), else every
        # WAIT_POLL to look at the processes
        while not self._reached.wait(WAIT_POLL) and self.clock_ns < target_ns:
            if self._spin_error is not None:
                raise ScenarioRunError(f'runner stopped receiving: {self._spin_error!r}')
            for proc in processes:
                if not proc.alive():
                    raise ScenarioRunError(
                        f'{proc.name} exited with {proc.popen.returncode}:\n{proc.log()[-3000:]}')
            if time.monotonic() > deadline:
                raise ScenarioRunError(
                    f'/clock did not reach {target_ns * 1e-9:.4f} s within {timeout} s '
                    f'(last {self.clock_ns * 1e-9:.4f} s)')

    def set_parameters(self, node_name: str, values: Mapping[str, object],
                       timeout: float = 10.0) -> None:
        """Set parameters of ``node_name`` through its SetParameters service; raise if refused."""
        from rcl_interfaces.srv import SetParameters
        if not values:
            return
        client = self._client(node_name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise ScenarioRunError(f'/{node_name}/set_parameters not available')
        request = SetParameters.Request(
            parameters=[_to_parameter(k, v) for k, v in values.items()])
        response = call_with_resend(client, request, timeout=timeout)
        if response is None:
            raise ScenarioRunError(f'/{node_name}/set_parameters did not answer in {timeout} s')
        for (name, value), result in zip(values.items(), response.results):
            if not result.successful:
                raise ScenarioRunError(
                    f'{node_name} refused {name}={value!r}: {result.reason}')

    def _client(self, node_name: str):
        """Return the (cached) SetParameters client of ``node_name``."""
        from rcl_interfaces.srv import SetParameters
        client = self._clients.get(node_name)
        if client is None:
            client = self.node.create_client(SetParameters, f'/{node_name}/set_parameters')
            self._clients[node_name] = client
        return client

    def wait_for_service(self, node_name: str, timeout: float) -> None:
        """Wait until ``/<node_name>/set_parameters`` is available."""
        if not self._client(node_name).wait_for_service(timeout_sec=timeout):
            raise ScenarioRunError(f'{node_name} did not come up within {timeout} s')

    def close(self):
        """Stop spinning and shut the client's context down."""
        self._spinning = False
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


def _control_period(params_file: Optional[str]) -> float:
    from msbs_core.params import load_params
    return float(load_params(params_file).timing.control_period)


def run_scenario(scenario: Scenario, *, out_dir: Path, domain_id: int,
                 params_file: Optional[str] = None, log_dir: Optional[Path] = None,
                 progress=None, timeout_factor: float = 30.0,
                 composed: bool = True, check_domain: bool = True) -> RunResult:
    """
    Run one scenario through the graph and return where its bag is.

    Parameters
    ----------
    scenario : Scenario
        The scenario to run.
    out_dir : Path
        Directory of the bags; the bag is ``out_dir/<scenario.name>`` (replaced if it exists).
    domain_id : int
        ROS domain of this run (discovery is confined to this host).
    params_file : str, optional
        Physical parameter YAML for a scenario without its own ``params_file`` (default:
        msbs_core's default set); a scenario's own variant always applies.
    log_dir : Path, optional
        Where the node logs go (default ``out_dir/<name>.logs``).
    progress : callable, optional
        Called with a one-line progress message.
    timeout_factor : float
        Wall seconds allowed per simulated second before a wait fails; with a control period
        shorter than :data:`REFERENCE_PERIOD`, per ``1 / REFERENCE_PERIOD`` steps (the graph's
        cost is per step).
    composed : bool
        Plant, sensor and controller in the one process of the ``graph`` executable (default),
        else each in its own.
    check_domain : bool
        Listen for msbs nodes in ``domain_id`` first and refuse to run beside them (default);
        False when the caller has just checked the domain (:func:`resolve_domain`) and nothing
        of its own runs there.

    Raises
    ------
    DomainInUseError
        ``check_domain`` and the domain holds msbs nodes.
    ScenarioRunError
        A node died, a parameter was refused or a wait timed out.

    """
    from msbs_core.params import default_params_path
    say = progress or (lambda line: None)
    if scenario.params_file is not None:
        params_file = str(resolve_params_file(scenario.params_file))
    params_file = str(params_file or default_params_path())
    dt = _control_period(params_file)
    out_dir = Path(out_dir)
    bag = out_dir / scenario.name
    if bag.exists():
        shutil.rmtree(bag)
    out_dir.mkdir(parents=True, exist_ok=True)
    log_dir = Path(log_dir) if log_dir else out_dir / f'{scenario.name}.logs'
    if log_dir.exists():
        shutil.rmtree(log_dir)
    env = ros_environment(domain_id)
    points = scenario.boundaries(dt)
    total_steps = points[-1][0]
    plan = [{'label': seg.label, 'strategy': seg.strategy, 'reset': seg.reset,
             'start': step * dt, 'duration': seg.duration}
            for step, kind, seg in points if kind == 'segment']
    started = time.monotonic()
    phases = dict.fromkeys(PHASES, 0.0)
    mark = [started]

    def lap(phase):
        now = time.monotonic()
        phases[phase] += now - mark[0]
        mark[0] = now

    runner = ScenarioRunner(domain_id)         # /clock from the plant's record tap
    try:
        if check_domain:
            refuse_msbs_nodes(domain_id, graph_nodes(runner.node))
    except DomainInUseError:
        runner.close()
        raise
    lap('check')
    procs: Dict[str, NodeProcess] = {}

    def start(role, parameters, restart_index=0):
        name = NODE_NAMES[role]
        package, exe = {
            'plant': ('msbs_plant_node', 'plant_node'),
            'sensor': ('msbs_sensor_node', 'sensor_node'),
            'controller': ('msbs_controller_node', 'controller_node'),
            'recorder': ('msbs_bringup', 'recorder_node'),
        }[role]
        proc = start_node(package, exe, name=name, parameters=parameters, env=env,
                          log_dir=log_dir / f'{role}-{restart_index}')
        procs[role] = proc
        return proc

    def start_loop_nodes(segment, start_step, next_pause, index):
        # no message before the recorder reads every topic (msbs_ros_common.qos.ReaderGate)
        reader = {'wait_for_reader': '/' + NODE_NAMES['recorder']}
        sensor = dict(scenario.sensor, seed=scenario.seed, control_period=dt, **reader,
                      **segment.sensor)
        controller = dict(scenario.controller, strategy=segment.strategy, use_sim_time=True,
                          params_file=params_file, **reader, **segment.controller)
        plant = dict(scenario.plant, params_file=params_file, start_step=start_step,
                     max_steps=next_pause, **reader, **segment.plant)
        if composed:
            procs['graph'] = start_graph(
                {NODE_NAMES['sensor']: sensor, NODE_NAMES['controller']: controller,
                 NODE_NAMES['plant']: plant}, env=env, log_dir=log_dir / f'graph-{index}')
            return
        start('sensor', sensor, index)
        start('controller', controller, index)
        runner.wait_for_service(NODE_NAMES['sensor'], 30.0)
        runner.wait_for_service(NODE_NAMES['controller'], 30.0)
        start('plant', plant, index)

    def stop_loop_nodes():
        for role in ('graph', 'plant', 'controller', 'sensor'):
            if role in procs:
                procs.pop(role).stop()

    try:
        # The loop nodes start beside the recorder: they publish nothing before it reads every
        # topic (ReaderGate), so its start-up overlaps theirs.
        start('recorder', {
            'scenario': scenario.name, 'seed': scenario.seed, 'params_file': params_file,
            'output_dir': str(bag), 'segments': json.dumps(plan),
            'git_commit': git_commit_of(install_base().parent),
        })
        restarts = 0
        for index, (step, kind, item) in enumerate(points):
            if kind == 'end':
                break
            next_pause = points[index + 1][0]
            budget = 30.0 + timeout_factor * (next_pause - step) * max(dt, REFERENCE_PERIOD)
            if kind == 'segment' and (index == 0 or item.reset):
                if index:
                    stop_loop_nodes()
                    lap('stop')
                runner.forget_clock()
                start_loop_nodes(item, step, next_pause, restarts)
                restarts += 1
                say(f'  {scenario.name}: t={step * dt:6.3f} s  start {item.label}'
                    + (' (reset)' if index else ''))
                # the plant's first /clock: every node is up and the recorder reads every topic
                runner.wait_clock(int(round(step * dt * 1e9)), 60.0 + budget, procs.values())
                lap('start')
            else:
                if kind == 'segment':
                    runner.set_parameters(NODE_NAMES['controller'],
                                          dict(item.controller, strategy=item.strategy))
                    say(f'  {scenario.name}: t={step * dt:6.3f} s  switch to {item.label}')
                else:
                    runner.set_parameters(NODE_NAMES['controller'], item.controller)
                    say(f'  {scenario.name}: t={step * dt:6.3f} s  event {dict(item.plant)}')
                runner.set_parameters(NODE_NAMES['sensor'], item.sensor)
                runner.set_parameters(NODE_NAMES['plant'], dict(item.plant, max_steps=next_pause))
                lap('params')
            runner.wait_clock(int(round(next_pause * dt * 1e9)), budget, procs.values())
            lap('step')
        # The loop nodes' stop waits until the recorder has acknowledged every message
        # (msbs_ros_common.node_main.flush_publishers); the recorder's stop takes what it has
        # not written yet before it closes the bag.
        stop_loop_nodes()
        lap('stop')
        code = procs.pop('recorder').stop(timeout=30.0)
        if code != 0:
            raise ScenarioRunError(f'recorder exited with {code}')
        lap('close')
    finally:
        for proc in list(procs.values()):
            proc.stop()
        runner.close()
    wall = time.monotonic() - started
    return RunResult(name=scenario.name, bag=bag, steps=total_steps,
                     simulated_seconds=total_steps * dt, wall_seconds=wall, phases=phases)


def format_phases(result: RunResult) -> str:
    """Return ``result.phases`` as one line: ``check 0.0 s, start 2.1 s, ...``."""
    return ', '.join(f'{name} {result.phases.get(name, 0.0):.1f} s' for name in PHASES)


def resolve_domain(explicit: Optional[int] = None, *, say=print) -> int:
    """
    Return the ROS domain of a run and print it: named (checked for msbs nodes) or private.

    Raises
    ------
    DomainInUseError
        The named domain holds msbs nodes, or no private domain is free.

    """
    named = requested_domain(explicit)
    domain_id = choose_domain(named)
    how = 'named' if named is not None else 'private, chosen free'
    say(f'ROS domain {domain_id} ({how}; to watch the run: export ROS_DOMAIN_ID={domain_id})')
    return domain_id


def add_graph_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of how the graph runs: ``--domain-id`` and ``--separate``."""
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS domain of the runs (default: MSBS_ROS_DOMAIN_ID, else a free '
                             'private one)')
    parser.add_argument('--separate', action='store_true',
                        help='plant, sensor and controller as three processes (default: the '
                             'composed graph executable, one process)')


def main(argv=None) -> int:
    """Run the scenarios named on the command line (all by default)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--scenarios', type=Path, default=None, help='scenario YAML file')
    parser.add_argument('--only', nargs='*', default=None, help='scenario names to run')
    parser.add_argument('--out', type=Path, default=Path('results/bags'), help='bag directory')
    parser.add_argument('--params-file', default=None,
                        help='physical parameter YAML of scenarios without their own params_file')
    add_graph_arguments(parser)
    args = parser.parse_args(argv)
    scenarios = load_scenarios(args.scenarios)
    names = args.only or list(scenarios)
    unknown = [n for n in names if n not in scenarios]
    if unknown:
        print(f'unknown scenario(s): {", ".join(unknown)}; known: {", ".join(scenarios)}',
              file=sys.stderr)
        return 2
    try:
        domain_id = resolve_domain(args.domain_id)
        for i, name in enumerate(names, 1):
            scenario = scenarios[name]
            print(f'[{i}/{len(names)}] {name}: {scenario.title} '
                  f'({scenario.duration:.1f} s simulated)', flush=True)
            result = run_scenario(scenario, out_dir=args.out, domain_id=domain_id,
                                  params_file=args.params_file,
                                  progress=lambda line: print(line, flush=True),
                                  composed=not args.separate, check_domain=False)
            rtf = result.simulated_seconds / result.wall_seconds if result.wall_seconds \
                else math.nan
            print(f'[{i}/{len(names)}] {name}: {result.steps} steps in '
                  f'{result.wall_seconds:.1f} s wall (real-time factor {rtf:.2f}; '
                  f'{format_phases(result)}) -> {result.bag}', flush=True)
    except DomainInUseError as error:
        print(f'run_scenarios: error: {error}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""
Every performance figure of msbs in one command (``make bench``; docs/performance.md).

Run from the repository root in the workspace shell (``source scripts/env.sh``)::

    python benchmarks/run_all.py --quick            # about 3 minutes
    python benchmarks/run_all.py                    # full mode, about 10 minutes
    python benchmarks/run_all.py --only offline analysis --json results/perf.json

It prints the full table, writes every raw figure to ``--json`` (default
``results/performance.json``) and both tables (benchmarks/performance_table.py) to the Markdown
file beside it (``--markdown``, default the JSON's name with ``.md``); with ``--update-readme
README.md`` (what ``make bench`` passes) it also rewrites the README's generated block with
the short table.

Sections (``--only``):

``lockstep``
    The graph in lockstep at 2 kHz: plant, sensor and controller in the one process of the
    composed ``graph`` executable (``--separate``: three processes), the recorder in another,
    all started from their installed executables. Wall time per control step and real-time
    factor from the progress of ``/clock`` between two instants after start-up, CPU per process
    from ``/proc/<pid>/stat`` (utime + stime), and in the same run the floors of
    ``benchmarks/relay_floor.py`` (three processes; composed, with a process reading the
    relays' record taps) and the ratios to them. The recorder reads the loop nodes' record
    taps (20 steps per RecordBatch, ``--record-batch-steps``), and the floor's tap process
    reads the relays' taps the same way. The ratio to the composed floor is the median of
    seven pairs (full mode; quick: three) of alternate windows of a recorded graph and a
    composed floor, both started once and kept side by side, each resting while the other
    runs its window; the runner watching ``/clock`` reads it from the plant's record tap
    (``--runner-on-clock``: from ``/clock``, every step). The recorded run is repeated with
    the loop nodes under SCHED_FIFO (``--realtime-priority``, recorder 10 below). One more
    run takes the composed graph and the recorder as a user starts them, with their default
    parameters: the graph with none at all (it runs free from its start, no ``max_steps``:
    its real-time factor comes from ``/clock`` between two instants, and the run ends by
    stopping it), the recorder with ``output_dir`` and ``scenario`` only.
``realtime``
    The graph with the plant in ``mode: realtime`` (a 2 kHz wall-clock timer): the plant's
    ``commands_missed`` (``command_timeout`` set to one period), its late ticks, and the command
    latency the plant measures (PlantTruth.command_latency: publishing the measurement of step k
    to receiving the controller's command of step k), one sample per command step seen in the
    truth samples a probe in this process takes from the plant's record tap, and whether the
    model touched a stop. Runs:
    2 kHz with the recorder under normal scheduling, the same with the loop nodes under
    SCHED_FIFO (``realtime_priority``, ``--realtime-priority``, default 20; the probe stays
    under normal scheduling), both starting with ``pid`` and switched live to ``geometric``
    after a sixth of the run, and 1 kHz under SCHED_FIFO with ``estimator.latency_steps`` 2,
    geometric, without recorder. In these the recorder (``cpu_affinity``) and this process
    run on one CPU (``--observer-cpu``, default the last), the graph on any; the 2 kHz run
    under normal scheduling is repeated with the recorder and this process on any CPU. The
    runs with priority are skipped where SCHED_FIFO is refused.
``offline``
    The ROS-free core: real-time factor of one ``simulate`` run with the compiled loop
    (``engine='compiled'``, msbs_core.fast_loop) and with the Python loop over the same
    kernels (``engine='python'``), cost of each module's step from Python per step, batch
    throughput of a robustness sweep through Dask (``msbs_analysis.sweep``; the LocalCluster
    start reported apart), and
    python-control ``nlsys`` + ``input_output_response`` on the same continuous closed loop
    (``state_derivative`` under a continuous LQR state feedback) against the core's RK4.
``analysis``
    ``msbs_analysis`` ``load_run`` + ``run_metrics`` + ``write_report`` of a recorded bag, in
    a subprocess: wall time of each and peak RSS.
``memory``
    RSS of each node (``/proc/<pid>/status`` VmRSS, VmHWM) over a long lockstep run with
    recording: start, end, peak and slope.
``demo``
    What ``make demo`` runs after its setup, ``python -m msbs_bringup.demo`` (every scenario
    through the composed graph, the analysis and ``report.md``), into a directory of its own:
    wall time and the CPU time of it and its children. The same in both modes.

Every process is started in a process group of its own and stopped with SIGINT to the group,
SIGKILL after a timeout. Five consecutive ROS domains of their own: from ``--domain-base`` (or
``MSBS_ROS_DOMAIN_ID``), else a free block of the private ones (msbs_bringup.domain), printed.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from msbs_core.parameter_spec import RECORD_BATCH_STEPS  # noqa: E402
from performance_table import (  # noqa: E402
    format_rows, full_markdown, median_pair, table_rows, update_readme)

SECTIONS = ('lockstep', 'realtime', 'offline', 'analysis', 'memory', 'demo')
#: record_batch_steps of the loop nodes: steps per RecordBatch of their record taps, which the
#: recorder reads (the nodes' default).
DEFAULT_RECORD_BATCH_STEPS = RECORD_BATCH_STEPS.default
#: Consecutive ROS domains the sections use (domain base + 0 ... + 4).
DOMAINS_USED = 5
CLK_TCK = os.sysconf('SC_CLK_TCK')

#: Durations per mode: quick / full.
MODES = {
    'quick': dict(lockstep=3.0, floor_steps=3000, ratio_pairs=3, realtime=5.0, offline_run=0.5,
                  batch_runs=4, batch_duration=0.25, pyctrl=0.2, analysis_bag=None,
                  memory=10.0),
    'full': dict(lockstep=10.0, floor_steps=10000, ratio_pairs=7, realtime=60.0, offline_run=2.0,
                 batch_runs=200, batch_duration=1.0, pyctrl=1.0, analysis_bag=60.0,
                 memory=600.0),
}


# ---------------------------------------------------------------------------- helpers
def load_average() -> float:
    """Return the 1-minute load average."""
    return float(os.getloadavg()[0])


def cpu_times() -> tuple:
    """
    Return (steal, total) CPU time of the machine in clock ticks (/proc/stat ``cpu`` line).

    Steal is time the hypervisor ran something else while this VM's CPUs wanted to run: a
    tick served late with steal beside it was delayed outside the machine.
    """
    with open('/proc/stat') as f:
        values = [int(v) for v in f.readline().split()[1:9]]
    return values[7], sum(values)


def cpu_seconds(pid: int) -> float:
    """Return utime + stime of a process [s] (/proc/<pid>/stat fields 14 and 15)."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def rss_kib(pid: int):
    """Return (VmRSS, VmHWM) of a process [KiB]."""
    out = {}
    with open(f'/proc/{pid}/status') as f:
        for line in f:
            if line.startswith(('VmRSS:', 'VmHWM:')):
                key, value = line.split(':')
                out[key] = int(value.split()[0])
    return out.get('VmRSS', 0), out.get('VmHWM', 0)


class Graph:
    """The msbs node processes of one benchmark run, and the runner client watching /clock."""

    ROLES = {
        'plant': ('msbs_plant_node', 'plant_node'),
        'sensor': ('msbs_sensor_node', 'sensor_node'),
        'controller': ('msbs_controller_node', 'controller_node'),
        'recorder': ('msbs_bringup', 'recorder_node'),
    }

    #: Plant, sensor and controller in the one process of the composed ``graph`` executable
    #: (``--separate``: False, three processes).
    composed = True
    #: Steps per RecordBatch of the loop nodes' record taps, read by the recorder.
    record_batch_steps = DEFAULT_RECORD_BATCH_STEPS
    #: The runner reads the plant's /clock from its record tap (``--runner-on-clock``: from
    #: ``/clock``, one message per step to the runner's process).
    runner_from_tap = True

    def __init__(self, *, domain_id: int, out_dir: Path, name: str,
                 control_period: float | None = None):
        """Start the /clock-watching runner client of domain ``domain_id``."""
        from msbs_bringup.processes import ros_environment
        from msbs_bringup.run_scenarios import ScenarioRunner
        from msbs_core.params import default_params_path, load_params, override_params, \
            save_params
        self.out_dir = Path(out_dir)
        self.params_file = str(default_params_path())
        if control_period is not None:           # a copy of the parameter file, another period
            self.out_dir.mkdir(parents=True, exist_ok=True)
            self.params_file = str(save_params(override_params(
                load_params(), {'timing.control_period': float(control_period)}),
                self.out_dir / f'{name}.params.yaml'))
        self.dt = float(load_params(self.params_file).timing.control_period)
        self.name = name
        self.bag = self.out_dir / name
        if self.bag.exists():
            shutil.rmtree(self.bag)
        self.log_dir = self.out_dir / f'{name}.logs'
        self.env = ros_environment(domain_id)
        # /clock from the plant's record tap (or from /clock)
        self.runner = ScenarioRunner(domain_id, from_tap=self.runner_from_tap)
        self.procs = {}

    def start(self, role: str, parameters: dict):
        """Start one node from its installed executable."""
        from msbs_bringup.processes import start_node
        package, exe = self.ROLES[role]
        proc = start_node(package, exe, name=exe, parameters=parameters, env=self.env,
                          log_dir=self.log_dir / role)
        self.procs[role] = proc
        return proc

    def start_graph(self, *, mode: str, record: bool, max_steps: int, strategy='geometric',
                    plant_extra=None, loop_extra=None, controller_extra=None,
                    recorder_extra=None):
        """Start recorder (optional), sensor, controller, then the plant (+ loop_extra each)."""
        loop_extra = dict(loop_extra or {})
        loop_extra['record_batch_steps'] = self.record_batch_steps
        if record:            # nothing published before the recorder reads every topic
            loop_extra['wait_for_reader'] = '/recorder_node'
        if record:
            plan = [{'label': strategy, 'strategy': strategy, 'reset': False, 'start': 0.0,
                     'duration': max_steps * self.dt}]
            self.start('recorder', {'scenario': self.name, 'seed': 1,
                                    'params_file': self.params_file,
                                    'output_dir': str(self.bag), 'segments': json.dumps(plan),
                                    **(recorder_extra or {})})
            self.runner.wait_for_service('recorder_node', 60.0)
        sensor = {'seed': 1, 'control_period': self.dt, 'sample_period': self.dt, **loop_extra}
        controller = {'strategy': strategy, 'use_sim_time': True,
                      'params_file': self.params_file, **loop_extra, **(controller_extra or {})}
        plant = {'params_file': self.params_file, 'mode': mode, 'variant': 'nonlinear',
                 'initial_pitch_deg': 0.57, 'max_steps': int(max_steps)}
        plant.update(plant_extra or {})
        plant.update(loop_extra)
        if self.composed:
            from msbs_bringup.processes import start_graph
            self.procs['graph'] = start_graph(
                {'sensor_node': sensor, 'controller_node': controller, 'plant_node': plant},
                env=self.env, log_dir=self.log_dir / 'graph')
            return
        self.start('sensor', sensor)
        self.start('controller', controller)
        self.runner.wait_for_service('sensor_node', 60.0)
        self.runner.wait_for_service('controller_node', 60.0)
        self.start('plant', plant)

    def pids(self):
        """Return role -> pid of the running nodes."""
        return {role: p.pid for role, p in self.procs.items() if p.alive()}

    def check_alive(self):
        """Raise if a node died, or KeyboardInterrupt once rclpy's SIGINT handler fired."""
        if not self.runner._rclpy.ok(context=self.runner.context):
            raise KeyboardInterrupt('interrupted')
        for role, p in self.procs.items():
            if not p.alive():
                raise RuntimeError(f'{role} exited with {p.popen.returncode}:\n'
                                   f'{p.log()[-2000:]}')

    def snapshot(self):
        """Return (wall [s], /clock [s], {role: cpu seconds}, {role: (rss, hwm) KiB})."""
        wall = time.perf_counter()
        clock = self.runner.clock_ns * 1e-9
        cpu, mem = {}, {}
        for role, pid in self.pids().items():
            try:
                cpu[role] = cpu_seconds(pid)
                mem[role] = rss_kib(pid)
            except (FileNotFoundError, ProcessLookupError):
                pass
        return wall, clock, cpu, mem

    def close(self):
        """Stop every node (recorder last, so it closes the bag) and the runner."""
        try:
            for role in ('graph', 'plant', 'controller', 'sensor'):
                if role in self.procs:
                    self.procs.pop(role).stop()
            if 'recorder' in self.procs:
                time.sleep(0.3)
                self.procs.pop('recorder').stop(timeout=60.0)
        finally:
            for p in self.procs.values():
                p.stop()
            self.procs.clear()
            self.runner.close()


def _observer_cpu(asked: int | None) -> int | None:
    """Return the observers' CPU of the real-time runs: ``asked``, else the last (None: any)."""
    cpus = sorted(os.sched_getaffinity(0))
    if asked is None:
        return cpus[-1] if len(cpus) > 1 else None
    if asked < 0:
        return None
    if asked not in cpus:
        raise SystemExit(f'--observer-cpu {asked}: this process may use CPUs {cpus}')
    return asked


def _granted(priority: int) -> int:
    """Return ``priority`` if this machine grants SCHED_FIFO at it, else 0 (and say why)."""
    from msbs_ros_common.priority import realtime_priority_refusal
    refusal = realtime_priority_refusal(priority) if priority else ''
    if refusal:
        print(f'[bench] SCHED_FIFO refused ({refusal}); measuring without priority',
              file=sys.stderr)
        return 0
    return int(priority)


def _lockstep_run(duration: float, *, domain_id: int, out_dir: Path, name: str,
                  record: bool = True, warmup: float = 0.25, sample_period: float = 1.0,
                  priority: int = 0):
    """
    Run the lockstep graph for ``duration`` simulated s; return timing, CPU and RSS.

    ``priority`` > 0: the loop nodes under SCHED_FIFO at ``priority``, the recorder 10 below.
    """
    graph = Graph(domain_id=domain_id, out_dir=out_dir, name=name)
    total = int(round(duration / graph.dt))
    try:
        # nothing waits for the runner's subscription (the plant waits for the recorder only,
        # and a short run can end before the runner matches): the plant starts paused at
        # step 1 (its /clock repeated until seen) and is released from there
        graph.start_graph(mode='lockstep', record=record, max_steps=1,
                          loop_extra={'realtime_priority': int(priority)},
                          recorder_extra={'realtime_priority': max(int(priority) - 10, 0)})
        graph.runner.wait_clock(int(round(graph.dt * 1e9)), 120.0, graph.procs.values())
        graph.runner.set_parameters('plant_node', {'max_steps': total})
        budget = 120.0 + 30.0 * duration
        started = time.monotonic()
        graph.runner.wait_clock(int(warmup * 1e9), 120.0, graph.procs.values())
        first = graph.snapshot()
        times_first = cpu_times()
        samples = [first]
        end_ns = int(round(total * graph.dt * 1e9))
        next_sample = time.perf_counter() + sample_period
        while graph.runner.clock_ns < end_ns:
            if time.monotonic() - started > budget:
                raise RuntimeError(f'lockstep run stalled at {graph.runner.clock_ns * 1e-9} s')
            graph.check_alive()
            if time.perf_counter() >= next_sample:
                samples.append(graph.snapshot())
                next_sample += sample_period
            time.sleep(0.002)
        last = graph.snapshot()
        times_last = cpu_times()
        samples.append(last)
    finally:
        graph.close()
    wall = last[0] - first[0]
    sim = last[1] - first[1]
    steps = sim / graph.dt
    cpu = {role: (last[2][role] - first[2][role]) / wall
           for role in first[2] if role in last[2]}
    return dict(duration=duration, steps=int(round(steps)), wall=wall,
                realtime_priority=int(priority), wall_per_step_s=wall / steps,
                real_time_factor=sim / wall,
                steal_fraction=(times_last[0] - times_first[0])
                / max(times_last[1] - times_first[1], 1),
                cpu_fraction=cpu, samples=samples, bag=str(graph.bag) if record else None)


def _default_parameters_run(duration: float, *, domain_id: int, out_dir: Path, name: str,
                            warmup: float = 0.25):
    """
    Run the composed graph and the recorder with their default parameters; return the timing.

    The recorder is given ``output_dir`` and ``scenario`` only, the composed ``graph``
    executable no parameter at all: the plant runs free from its start (lockstep, no
    ``max_steps``) and publishes at once (no ``wait_for_reader``): the recorder may miss the
    steps published before it matched every tap. Wall time per step and real-time factor come
    from the progress of ``/clock`` over ``duration`` simulated s, from the first value the
    runner sees at or past ``warmup`` [s]; then both are stopped.
    """
    from msbs_bringup.processes import start_graph
    graph = Graph(domain_id=domain_id, out_dir=out_dir, name=name)
    recorder = {'output_dir': str(graph.bag), 'scenario': name}
    try:
        graph.start('recorder', recorder)
        graph.runner.wait_for_service('recorder_node', 60.0)
        graph.procs['graph'] = start_graph({}, env=graph.env, log_dir=graph.log_dir / 'graph')
        graph.runner.wait_clock(int(round(warmup * 1e9)), 120.0, graph.procs.values())
        first, times_first = graph.snapshot(), cpu_times()
        graph.runner.wait_clock(int(round((first[1] + duration) * 1e9)),
                                120.0 + 30.0 * duration, graph.procs.values())
        last, times_last = graph.snapshot(), cpu_times()
    finally:
        graph.close()
        shutil.rmtree(graph.bag, ignore_errors=True)
    wall, sim = last[0] - first[0], last[1] - first[1]
    steps = sim / graph.dt
    return dict(duration=duration, steps=int(round(steps)), wall=wall,
                wall_per_step_s=wall / steps, real_time_factor=sim / wall,
                parameters=dict(graph={}, recorder=recorder),
                steal_fraction=(times_last[0] - times_first[0])
                / max(times_last[1] - times_first[1], 1),
                cpu_fraction={role: (last[2][role] - first[2][role]) / wall
                              for role in first[2] if role in last[2]})


def _graph_window(graph, start: int, steps: int, warmup: int) -> float:
    """
    Release the lockstep graph paused at step ``start`` for ``warmup`` + ``steps`` steps.

    Returns the wall time per step [s] of the last ``steps`` (from the progress of ``/clock``);
    the plant is paused again at the end (``max_steps``).
    """
    dt_ns = graph.dt * 1e9
    end = start + warmup + steps
    graph.runner.set_parameters('plant_node', {'max_steps': end})
    graph.runner.wait_clock(int(round((start + warmup) * dt_ns)), 120.0,
                            graph.procs.values())
    first = graph.snapshot()
    graph.runner.wait_clock(int(round(end * dt_ns)), 120.0 + steps * 0.01,
                            graph.procs.values())
    last = graph.snapshot()
    return (last[0] - first[0]) / ((last[1] - first[1]) / graph.dt)


def _ratio_pairs(pairs: int, steps: int, *, domain_base: int, out_dir: Path,
                 warmup: int = 200):
    """
    Return ``pairs`` (graph, floor) wall times per step, measured in alternating windows.

    The recorded lockstep graph (domain ``domain_base``) and the composed floor with the
    reader of its record taps (:class:`relay_floor.RelayFloor`, domain ``domain_base`` + 1)
    are started once and kept side by side; each rests while the other runs a window of
    ``warmup`` + ``steps`` steps (the graph paused by ``max_steps``, the floor publishing
    nothing). A pair is one window of each, the graph first in pairs 1, 3, 5 ... and the floor
    first in pairs 2, 4 ... (a drift of the machine's speed favours neither): the two figures
    of a pair are measured within about a second of each other, whatever the machine's speed
    does over a run.
    """
    from relay_floor import RelayFloor
    graph = Graph(domain_id=domain_base, out_dir=out_dir, name='bench_lockstep_pairs')
    out = []
    try:
        graph.start_graph(mode='lockstep', record=True, max_steps=1)
        graph.runner.wait_clock(int(round(graph.dt * 1e9)), 120.0, graph.procs.values())
        with RelayFloor(domain_id=domain_base + 1, composed=True, with_tap=True,
                        record_batch=Graph.record_batch_steps, dt=graph.dt) as floor:
            def floor_window():
                return floor.run(steps, warmup=warmup)['wall_per_step_s']
            for index in range(pairs):
                start = 1 + index * (warmup + steps)       # the step the graph is paused at
                if index % 2:                               # pairs 2, 4 ...: the floor first
                    floor_s = floor_window()
                    graph_s = _graph_window(graph, start, steps, warmup)
                else:
                    graph_s = _graph_window(graph, start, steps, warmup)
                    floor_s = floor_window()
                out.append((graph_s, floor_s))
    finally:
        graph.close()
        shutil.rmtree(graph.bag, ignore_errors=True)
    return out


def _rss_summary(samples):
    """Return role -> start/end/peak RSS [MiB] and slope [MiB per simulated minute]."""
    out = {}
    roles = samples[0][3].keys()
    for role in roles:
        rows = [(s[1], s[3][role][0]) for s in samples if role in s[3]]
        sim = np.array([r[0] for r in rows])
        rss = np.array([r[1] for r in rows]) / 1024.0
        hwm = max(s[3][role][1] for s in samples if role in s[3]) / 1024.0
        slope = float(np.polyfit(sim, rss, 1)[0] * 60.0) if np.ptp(sim) > 0 else math.nan
        half = sim >= sim[0] + 0.5 * np.ptp(sim)
        late = float(np.polyfit(sim[half], rss[half], 1)[0] * 60.0) \
            if half.sum() >= 3 and np.ptp(sim[half]) > 0 else math.nan
        out[role] = dict(start_mib=float(rss[0]), end_mib=float(rss[-1]), peak_mib=hwm,
                         slope_mib_per_sim_min=slope, second_half_slope_mib_per_sim_min=late,
                         samples=len(rows))
    return out


# ---------------------------------------------------------------------------- sections
def bench_lockstep(cfg, *, domain_base: int, out_dir: Path, priority: int = 0):
    """
    Section a: lockstep graph with recording, and the relay floor in the same run.

    With ``priority`` > 0 (granted: :func:`_granted`), also the graph with recording with the
    loop nodes under SCHED_FIFO at ``priority`` and the recorder 10 below. The composed graph
    and the recorder with their default parameters run ``cfg['lockstep']`` s too
    (:func:`_default_parameters_run`, ``graph_default_parameters``).

    The ratio to the composed floor is the median of ``cfg['ratio_pairs']`` pairs of windows
    of ``cfg['floor_steps']`` steps (:func:`_ratio_pairs`): the graph with recording and the
    composed floor, started once each and run alternately. The machine's speed drifts over
    seconds, and the two windows of a pair see the same speed. The recorded run of
    ``cfg['lockstep']`` s (the real-time factor) and the composed floor run at once after it
    give one more ratio, ``ratio_run_then_floor``.
    """
    from relay_floor import measure_floor
    load = load_average()
    record_batch = Graph.record_batch_steps
    run = _lockstep_run(cfg['lockstep'], domain_id=domain_base, out_dir=out_dir,
                        name='bench_lockstep')
    shutil.rmtree(run['bag'], ignore_errors=True)
    run.pop('samples')
    composed_tap = measure_floor(cfg['floor_steps'], domain_id=domain_base + 1, composed=True,
                                 with_tap=True, record_batch=record_batch)
    defaults = _default_parameters_run(cfg['lockstep'], domain_id=domain_base, out_dir=out_dir,
                                       name='bench_lockstep_defaults')
    fifo = None
    if priority:
        fifo = _lockstep_run(cfg['lockstep'], domain_id=domain_base, out_dir=out_dir,
                             name='bench_lockstep_fifo', priority=priority)
        shutil.rmtree(fifo['bag'], ignore_errors=True)
        fifo.pop('samples')
    bare = _lockstep_run(cfg['lockstep'], domain_id=domain_base, out_dir=out_dir,
                         name='bench_lockstep_norec', record=False)
    bare.pop('samples')
    floor_load = load_average()
    floor = measure_floor(cfg['floor_steps'], domain_id=domain_base + 1,
                          record_batch=record_batch)
    lean = measure_floor(cfg['floor_steps'], domain_id=domain_base + 1, lean=True,
                         record_batch=record_batch)
    lean_tap = measure_floor(cfg['floor_steps'], domain_id=domain_base + 1, lean=True,
                             with_tap=True, record_batch=record_batch)
    pairs = _ratio_pairs(cfg['ratio_pairs'], cfg['floor_steps'], domain_base=domain_base,
                         out_dir=out_dir)
    graph_s, floor_s = median_pair(pairs)
    return dict(graph=run, graph_default_parameters=defaults, graph_without_recorder=bare,
                graph_fifo=fifo, floor=floor,
                lean_floor=lean, lean_floor_with_tap=lean_tap,
                composed_floor_with_tap=composed_tap,
                ratio_pairs=[dict(graph_wall_per_step_s=g, floor_wall_per_step_s=f)
                             for g, f in pairs],
                ratio_to_composed_floor_with_tap=graph_s / floor_s,
                ratio_run_then_floor=run['wall_per_step_s'] / composed_tap['wall_per_step_s'],
                ratio_pair=dict(graph_wall_per_step_s=graph_s, floor_wall_per_step_s=floor_s),
                ratio_to_floor_fifo=None if fifo is None else
                fifo['wall_per_step_s'] / floor['wall_per_step_s'],
                ratio_to_lean_floor=bare['wall_per_step_s'] / lean['wall_per_step_s'],
                ratio_to_lean_floor_with_tap=run['wall_per_step_s']
                / lean_tap['wall_per_step_s'],
                ratio_to_floor=run['wall_per_step_s'] / floor['wall_per_step_s'],
                ratio_to_floor_without_recorder=bare['wall_per_step_s']
                / floor['wall_per_step_s'],
                load_average=load, floor_load_average=floor_load,
                load_average_end=load_average())


def bench_realtime(cfg, *, domain_base: int, out_dir: Path, priority: int = 0,
                   control_period: float | None = None, latency_steps: int | None = None,
                   record: bool = False, switch_at: float | None = None,
                   observer_cpu: int | None = None):
    """
    Section b: realtime plant; commands_missed, late ticks and the plant's command latency.

    With ``priority`` > 0 (granted: :func:`_granted`) the loop nodes run under SCHED_FIFO at
    ``priority``. ``record``: with the recorder (its bag is deleted after). ``switch_at``: the
    controller starts with ``pid`` and is switched live to ``geometric`` (``ros2 param set``'s
    SetParameters) this many seconds into the measured window. The probe stays under normal
    scheduling and takes the plant's record tap best effort (its PlantTruth messages, one
    RecordBatch per ``record_batch_steps`` steps, as the recorder takes them): it may see only
    part of the samples, but every figure but the CPU comes from the plant itself.
    ``observer_cpu``: the recorder
    (``cpu_affinity``) and this benchmark process, the probe's, run on this CPU only, so that
    their work does not land on the loop's CPU (:mod:`msbs_ros_common.affinity`).
    """
    from msbs_bringup.recorder_node import tapped_messages
    from msbs_interfaces.msg import RecordBatch
    from msbs_ros_common.affinity import set_cpu_affinity
    from msbs_ros_common.priority import process_threads
    from msbs_ros_common.record_tap import RECORD_BATCH
    from msbs_ros_common.wire import installed
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    load = load_average()
    name = 'bench_realtime' + (f'_fifo{priority}' if priority else '') + (
        f'_{control_period * 1e3:g}ms' if control_period else '') + ('_rec' if record else '') \
        + (f'_cpu{observer_cpu}' if observer_cpu is not None else '')
    graph = Graph(domain_id=domain_base + 2, out_dir=out_dir, name=name,
                  control_period=control_period)
    truth = {}
    latency = {}
    held = dict(samples=0, contact=0, max_abs_z=0.0, fresh=0)

    def on_truth(msg):
        truth['last'] = (msg.step, msg.commands_missed, msg.failsafe_active, msg.late_ticks)
        if truth.get('measuring'):
            held['samples'] += 1
            # a fresh command: the plant integrated this step with the answer to the
            # measurement it published one tick before (PlantTruth.command_step)
            held['fresh'] += msg.command_step == msg.step - 1
            held['contact'] += bool(msg.contact_front or msg.contact_rear)
            held['max_abs_z'] = max(held['max_abs_z'], abs(msg.z_front), abs(msg.z_rear))
            if msg.command_latency >= 0.0:
                latency.setdefault(msg.command_step, msg.command_latency)

    messages = installed()
    read_batch = messages.layout(RECORD_BATCH).unpacker()
    read_truth = messages.layout('msbs_interfaces/msg/PlantTruth').unpacker()

    def on_tap(data):
        batch = read_batch(data)
        index = batch.topic_names.index('/msbs/plant/truth')
        for topic, raw in tapped_messages(batch):
            if topic == index:
                on_truth(read_truth(raw))

    node = graph.runner.node
    probe_qos = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                           history=HistoryPolicy.KEEP_LAST, depth=100)
    node.create_subscription(RecordBatch, 'msbs/record/plant_node', on_tap, probe_qos, raw=True)
    duration = cfg['realtime']
    own_cpus = os.sched_getaffinity(0)
    observers = {} if observer_cpu is None else {'cpu_affinity': [int(observer_cpu)]}
    try:
        graph.start_graph(mode='realtime', record=record, max_steps=0,
                          strategy='geometric' if switch_at is None else 'pid',
                          plant_extra={'command_timeout': graph.dt},
                          loop_extra={'realtime_priority': int(priority)},
                          recorder_extra=observers,
                          controller_extra={} if latency_steps is None else {
                              'estimator.latency_steps': int(latency_steps)})
        if observer_cpu is not None:
            # every thread of this process, the probe's; once the graph is started (a child
            # process inherits the CPUs of its parent)
            set_cpu_affinity([int(observer_cpu)])
        deadline = time.monotonic() + 120.0
        while not truth and time.monotonic() < deadline:
            graph.check_alive()
            time.sleep(0.01)
        if not truth:
            raise RuntimeError('realtime graph: no truth at the probe within 120 s')
        time.sleep(1.0)                       # let the loop settle
        start = graph.snapshot()
        times_start = cpu_times()
        first_truth = truth.get('last')
        truth['measuring'] = True
        t_start = time.perf_counter()
        switched = None
        while time.perf_counter() - t_start < duration:
            graph.check_alive()
            if switch_at is not None and switched is None \
                    and time.perf_counter() - t_start >= switch_at:
                graph.runner.set_parameters('controller_node', {'strategy': 'geometric'})
                switched = time.perf_counter() - t_start
            time.sleep(0.05)
        truth['measuring'] = False
        end = graph.snapshot()
        times_end = cpu_times()
        last_truth = truth.get('last')
    finally:
        graph.close()
        if observer_cpu is not None:              # back to every CPU it had
            for tid in process_threads():
                os.sched_setaffinity(tid, own_cpus)
        if record:
            shutil.rmtree(graph.bag, ignore_errors=True)
    lat = np.array(list(latency.values()))
    if not lat.size:
        raise RuntimeError('realtime graph: no command latency in the truth samples')
    wall = end[0] - start[0]
    missed = last_truth[1] - first_truth[1]
    plant_steps = last_truth[0] - first_truth[0]
    return dict(
        duration=wall, plant_steps=int(plant_steps),
        tick_rate_hz=plant_steps / wall, real_time_factor=plant_steps * graph.dt / wall,
        commands_missed=int(missed), missed_fraction=missed / max(plant_steps, 1),
        late_ticks=int(last_truth[3] - first_truth[3]),
        latency_samples=int(lat.size), latency_p50_s=float(np.percentile(lat, 50)),
        latency_p99_s=float(np.percentile(lat, 99)), latency_max_s=float(lat.max()),
        latency_over_one_period_fraction=float(np.mean(lat > graph.dt)),
        cpu_fraction={r: (end[2][r] - start[2][r]) / wall for r in start[2] if r in end[2]},
        failsafe_at_end=bool(last_truth[2]), load_average=load, realtime_priority=int(priority),
        control_period=graph.dt, latency_steps=latency_steps,
        truth_samples=held['samples'],
        contact_fraction=held['contact'] / max(held['samples'], 1),
        stale_command_fraction=1.0 - held['fresh'] / max(held['samples'], 1),
        max_abs_end_height=held['max_abs_z'], recorded=record,
        switch_pid_to_geometric_at_s=switched, observer_cpu=observer_cpu,
        steal_fraction=(times_end[0] - times_start[0]) / max(times_end[1] - times_start[1], 1))


def _continuous_loop(params):
    """Return (x0, control(x), law) of the LQR closed loop; law = (K, x_op, u_op, v_max)."""
    from msbs_core.linearization import analytic_linear_model
    from msbs_core.physics import xv_from_state
    from msbs_core.plant import Plant
    from scipy.linalg import solve_continuous_are
    lin = analytic_linear_model(params)
    q = np.diag([1e6, 1.0, 0.0, 1e6, 1.0, 0.0])
    gain = lin.B.T @ solve_continuous_are(lin.A, lin.B, q, np.eye(2))
    v_max = params.coils.v_max
    x0 = Plant(params, z_cm0=0.004, pitch0=math.radians(0.57)).state

    def control(x):
        return np.clip(lin.u_op - gain @ (xv_from_state(x, params) - lin.x_op), -v_max, v_max)
    law = (np.ascontiguousarray(gain), np.array(lin.x_op, dtype=float),
           np.array(lin.u_op, dtype=float), float(v_max))
    return x0, control, law


def _core_rk4(params, x0, control, n_samples, dt, substeps):
    """
    Integrate the continuous closed loop with the core's vector field by fixed-step RK4.

    ``substeps`` steps per ``dt``; the control law is evaluated at every RK4 stage (the same
    continuous closed loop as the python-control system). Returns the states at the
    ``n_samples`` sample times k dt, shape (n_samples, 6).
    """
    from msbs_core.physics import fast_model
    fm = fast_model(params)
    q = params.aero.dynamic_pressure
    h = dt / substeps

    def f(x):
        u = control(x)
        return np.array(fm.deriv(*x, float(u[0]), float(u[1]), q))
    x = np.array(x0, dtype=float)
    out = [x]
    for _ in range(n_samples - 1):
        for _ in range(substeps):
            k1 = f(x)
            k2 = f(x + 0.5 * h * k1)
            k3 = f(x + 0.5 * h * k2)
            k4 = f(x + h * k3)
            x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x)
    return np.array(out)


def bench_offline(cfg, *, workers: int = 2):
    """Section c: offline core RTF, per-module cost, Dask batch, python-control comparison."""
    import control as ct
    from msbs_core.control.controller import Controller
    from msbs_core.params import load_params
    from msbs_core.physics import end_positions, state_derivative
    from msbs_core.plant import Plant
    from msbs_core.sensor import SensorModel, SensorParams
    from msbs_core.simulation import simulate
    from msbs_analysis.sweep import run_sweep
    params = load_params()
    dt = params.timing.control_period
    out = dict(load_average=load_average())
    # one run per strategy
    # (the kernels are compiled or loaded from numba's cache by a first short run, not timed)
    out['single_run'] = {}
    for engine in ('compiled', 'python'):
        for strategy in ('geometric', 'pid', 'feedback_decoupling'):
            simulate(params, strategy=strategy, duration=0.01, engine=engine)
            t0 = time.perf_counter()
            simulate(params, strategy=strategy, duration=cfg['offline_run'], pitch0_deg=0.57,
                     seed=1, engine=engine)
            wall = time.perf_counter() - t0
            out['single_run'][f'{strategy}, {engine} loop'] = dict(
                duration=cfg['offline_run'], wall=wall, engine=engine,
                real_time_factor=cfg['offline_run'] / wall,
                us_per_step=wall / (cfg['offline_run'] / dt) * 1e6)
    # cost per module per step
    n = 2000
    plant = Plant(params, pitch0=math.radians(0.57))
    s = plant.sample()
    u = (s.voltage_front, s.voltage_rear)
    t0 = time.perf_counter()
    for _ in range(n):
        plant.step(u)
    plant_us = (time.perf_counter() - t0) / n * 1e6
    sensor = SensorModel(SensorParams().replace(seed=1), control_period=dt)
    t0 = time.perf_counter()
    for k in range(n):
        sensor.sample(k, k * dt, 0.0, 0.0, s.current_front, s.current_rear)
    sensor_us = (time.perf_counter() - t0) / n * 1e6
    ctrl_us = {}
    for strategy in ('geometric', 'pid', 'feedback_decoupling'):
        ctl = Controller(params, strategy=strategy)
        t0 = time.perf_counter()
        for k in range(n):
            ctl.update(k, k * dt, (1e-4, -1e-4), (s.current_front, s.current_rear),
                       (True, True, True, True))
        ctrl_us[strategy] = (time.perf_counter() - t0) / n * 1e6
    out['us_per_step'] = dict(plant=plant_us, sensor=sensor_us, controller=ctrl_us)
    # batch through Dask
    n_runs = cfg['batch_runs']
    t0 = time.perf_counter()
    sweep = run_sweep(strategies=('geometric', 'pid', 'feedback_decoupling'), n_runs=n_runs,
                      perturbation=0.1, duration=cfg['batch_duration'], seed=0,
                      n_workers=workers)
    wall = time.perf_counter() - t0
    runs = len(sweep.runs)
    compute = sum(r.wall_seconds for r in sweep.runs)
    busy = wall - sweep.startup_seconds
    out['batch'] = dict(runs=runs, duration=cfg['batch_duration'], workers=sweep.workers,
                        wall=wall, runs_per_s=runs / wall,
                        simulated_s_per_wall_s=runs * cfg['batch_duration'] / wall,
                        startup_s=sweep.startup_seconds, tasks=sweep.tasks,
                        runs_per_s_after_startup=runs / busy,
                        simulated_s_per_wall_s_after_startup=runs * cfg['batch_duration']
                        / busy,
                        serial_compute_s=compute, parallel_speedup=compute / busy,
                        fraction_stable={x.strategy: x.fraction_stable for x in sweep.summary})
    # python-control against the core on the same continuous closed loop
    x0, control, law = _continuous_loop(params)
    duration = cfg['pyctrl']
    h = dt / params.timing.substeps
    pc_evals = [0]

    def updfcn(t, x, u, p):
        pc_evals[0] += 1
        return state_derivative(x, control(x), params)

    def outfcn(t, x, u, p):
        return end_positions(x, params)

    sys_cl = ct.nlsys(updfcn, outfcn, states=6, inputs=0, outputs=2, name='msbs_lqr')
    t_eval = np.arange(int(round(duration / dt)) + 1) * dt
    t0 = time.perf_counter()
    resp = ct.input_output_response(sys_cl, t_eval, 0, x0, solve_ivp_method='RK45',
                                    solve_ivp_kwargs=dict(rtol=1e-9, atol=1e-12))
    pc_wall = time.perf_counter() - t0
    t0 = time.perf_counter()
    x_core = _core_rk4(params, x0, control, len(t_eval), dt, params.timing.substeps)
    core_wall = time.perf_counter() - t0
    # the same RK4 over the compiled vector field, the LQR law compiled with it
    # (benchmarks/lqr_loop.py; the first call compiles or loads the cache, the second is timed)
    from lqr_loop import lqr_rk4 as rk4
    from msbs_core.physics import fast_model
    args = (fast_model(params).config, *law, params.aero.dynamic_pressure,
            np.array(x0, dtype=float), len(t_eval), h, params.timing.substeps)
    rk4(*args)
    t0 = time.perf_counter()
    x_compiled = rk4(*args)
    compiled_wall = time.perf_counter() - t0
    # the core's own sampled loop (Plant, ZOH at the control period) with the same law
    t0 = time.perf_counter()
    zoh = Plant(params, z_cm0=0.004, pitch0=math.radians(0.57))
    zoh_traj = [zoh.state]
    for _ in range(len(t_eval) - 1):
        zoh_traj.append(zoh.step(control(zoh_traj[-1])).state)
    zoh_wall = time.perf_counter() - t0
    y_pc = np.asarray(resp.outputs).T
    y_zoh = end_positions(np.array(zoh_traj), params)
    out['python_control'] = dict(
        duration=duration, method='RK45 rtol 1e-9 atol 1e-12',
        python_control_wall=pc_wall, core_rk4_wall=core_wall, core_rk4_step_s=h,
        compiled_rk4_wall=compiled_wall, compiled_speed_ratio=pc_wall / compiled_wall,
        max_end_difference_compiled_m=float(np.max(np.abs(
            end_positions(x_compiled, params) - y_pc))),
        max_difference_compiled_vs_numpy_rk4=float(np.max(np.abs(x_compiled - x_core))),
        speed_ratio=pc_wall / core_wall, python_control_evaluations=pc_evals[0],
        core_rk4_evaluations=4 * params.timing.substeps * (len(t_eval) - 1),
        max_end_difference_m=float(np.max(np.abs(end_positions(x_core, params) - y_pc))),
        final_end_difference_m=float(np.max(np.abs(end_positions(x_core[-1], params)
                                                   - y_pc[-1]))),
        max_end_excursion_m=float(np.max(np.abs(y_pc))),
        core_sampled_wall=zoh_wall, sampled_speed_ratio=pc_wall / zoh_wall,
        max_end_difference_sampled_m=float(np.max(np.abs(y_zoh - y_pc))))
    return out


ANALYSIS_SCRIPT = textwrap.dedent('''
    import json, sys, time
    def status_kib(key):
        # VmRSS / VmHWM of this process (getrusage's ru_maxrss would include the parent's RSS
        # at the fork that started this interpreter)
        for line in open('/proc/self/status'):
            if line.startswith(key + ':'):
                return int(line.split()[1])
    t0 = time.perf_counter()
    from msbs_analysis.evaluate import run_metrics
    from msbs_analysis.report import write_report
    from msbs_analysis.run import load_run
    t_import = time.perf_counter() - t0
    base = status_kib('VmRSS')
    t0 = time.perf_counter(); run = load_run(sys.argv[1]); t_load = time.perf_counter() - t0
    t0 = time.perf_counter(); rows = run_metrics(run); t_metrics = time.perf_counter() - t0
    t0 = time.perf_counter()
    write_report([run], sys.argv[2], plots_enabled=sys.argv[3] == '1')
    t_report = time.perf_counter() - t0
    peak = status_kib('VmHWM')
    print(json.dumps(dict(import_s=t_import, load_run_s=t_load, run_metrics_s=t_metrics,
                          write_report_s=t_report, total_s=t_load + t_metrics + t_report,
                          rss_after_import_mib=base / 1024, peak_rss_mib=peak / 1024)))
''')


def bench_analysis(bag: Path, out_dir: Path):
    """Section d: analysis of a bag in a fresh interpreter; with and without plots."""
    out = dict(bag=str(bag), load_average=load_average(),
               bag_mib=sum(f.stat().st_size for f in Path(bag).rglob('*') if f.is_file())
               / 2 ** 20)
    for plots in ('1', '0'):
        proc = subprocess.run([sys.executable, '-c', ANALYSIS_SCRIPT, str(bag),
                               str(out_dir / f'report_plots{plots}'), plots],
                              capture_output=True, text=True, timeout=600)
        if proc.returncode:
            raise RuntimeError(f'analysis failed:\n{proc.stderr[-3000:]}')
        out['with_plots' if plots == '1' else 'without_plots'] = json.loads(
            proc.stdout.strip().splitlines()[-1])
    return out


def bench_demo(*, domain_base: int, out_dir: Path):
    """
    Section f: ``python -m msbs_bringup.demo`` (what ``make demo`` runs) into ``out_dir``/demo.

    Its scenarios run in the domains from ``domain_base`` on (two at a time on two CPUs).
    """
    import resource
    out = out_dir / 'demo'
    shutil.rmtree(out, ignore_errors=True)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    result = subprocess.run(
        [sys.executable, '-m', 'msbs_bringup.demo', '--out', str(out), '--domain-id',
         str(domain_base)], capture_output=True, text=True, timeout=1800,
        start_new_session=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if result.returncode != 0 or not (out / 'report.md').is_file():
        raise RuntimeError(f'the demo failed ({result.returncode}):\n{result.stderr[-2000:]}')
    bags = sorted(p for p in (out / 'bags').iterdir() if (p / 'metadata.yaml').is_file())
    return dict(wall_s=wall, scenarios=len(bags),
                cpu_s=(after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime))


def bench_memory(cfg, *, domain_base: int, out_dir: Path, keep_bag: bool):
    """Section e: RSS of every node over a long lockstep run with recording."""
    load = load_average()
    duration = cfg['memory']
    run = _lockstep_run(duration, domain_id=domain_base + 3, out_dir=out_dir,
                        name='bench_memory', sample_period=max(0.1, duration / 600.0))
    samples = run.pop('samples')
    return dict(run=run, rss=_rss_summary(samples), load_average=load,
                load_average_end=load_average()), run['bag']


def main(argv=None) -> int:
    """Run the sections, print the table and write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true', help='short runs (CI)')
    parser.add_argument('--only', nargs='+', choices=SECTIONS, default=list(SECTIONS))
    parser.add_argument('--json', type=Path, default=Path('results/performance.json'))
    parser.add_argument('--markdown', type=Path, default=None,
                        help='both tables (default: the --json path with .md)')
    parser.add_argument('--update-readme', type=Path, default=None, metavar='README',
                        help="rewrite this file's generated block with the short table")
    parser.add_argument('--out', type=Path, default=None, help='bags and logs (default tmp)')
    parser.add_argument('--domain-base', type=int, default=None,
                        help='first of the five ROS domains of the runs (default: '
                             'MSBS_ROS_DOMAIN_ID, else a free private block)')
    parser.add_argument('--workers', type=int, default=2, help='Dask workers (offline)')
    parser.add_argument('--realtime-priority', type=int, default=20,
                        help='SCHED_FIFO priority of the loop nodes in the lockstep run with '
                             'priority and the realtime runs with priority (0: skip them)')
    parser.add_argument('--observer-cpu', type=int, default=None,
                        help='CPU of the recorder and of this process (the probe) in the '
                             'real-time runs (default: the last CPU when there are two or more; '
                             '-1: any CPU). The 2 kHz run under normal scheduling is also made '
                             'with them on any CPU')
    parser.add_argument('--keep-bags', action='store_true')
    parser.add_argument('--separate', action='store_true',
                        help='plant, sensor and controller as three processes (default: the '
                             'composed graph executable, one process)')
    parser.add_argument('--record-batch-steps', type=int, default=DEFAULT_RECORD_BATCH_STEPS,
                        help='record_batch_steps of the loop nodes: steps per RecordBatch of '
                             'the record taps the recorder reads (default %(default)s; the run '
                             'with default parameters keeps the default)')
    parser.add_argument('--runner-on-clock', action='store_true',
                        help="the runner subscribes to /clock, not to the plant's record tap")
    parser.add_argument('--memory-seconds', type=float, default=None,
                        help='simulated length of the memory run (default: 10 quick, 600 full)')
    args = parser.parse_args(argv)
    mode = 'quick' if args.quick else 'full'
    Graph.composed = not args.separate
    Graph.record_batch_steps = int(args.record_batch_steps)
    Graph.runner_from_tap = not args.runner_on_clock
    cfg = dict(MODES[mode])
    if args.memory_seconds:
        cfg['memory'] = float(args.memory_seconds)
    out_dir = args.out or Path(tempfile.mkdtemp(prefix='msbs-bench-'))
    out_dir.mkdir(parents=True, exist_ok=True)
    results = dict(mode=mode, command=' '.join(['python', 'benchmarks/run_all.py']
                                               + (argv if argv is not None else sys.argv[1:])),
                   started=time.strftime('%Y-%m-%d %H:%M:%S'), load_average_start=load_average(),
                   cpus=os.cpu_count(), composed=Graph.composed,
                   record_batch_steps=Graph.record_batch_steps,
                   runner_from_tap=Graph.runner_from_tap)
    t_all = time.perf_counter()
    sections = [s for s in SECTIONS if s in args.only]
    from msbs_bringup.domain import choose_domain_block, requested_domain
    args.domain_base = choose_domain_block(DOMAINS_USED, requested_domain(args.domain_base))
    print(f'ROS domains {args.domain_base}-{args.domain_base + DOMAINS_USED - 1}', flush=True)
    memory_bag = None
    # asked once: 0 when the machine refuses SCHED_FIFO (then the runs with priority are skipped)
    priority = _granted(args.realtime_priority) if {'lockstep', 'realtime'} & set(sections) \
        else 0
    for section in sections:
        t0 = time.perf_counter()
        print(f'[{section}] running (load average {load_average():.2f}) ...', flush=True)
        if section == 'lockstep':
            results[section] = bench_lockstep(cfg, domain_base=args.domain_base,
                                              out_dir=out_dir, priority=priority)
        elif section == 'realtime':
            # 2 kHz with the recorder, pid switched live to geometric after 1/6 of the run
            switch_at = cfg['realtime'] / 6.0
            observer = _observer_cpu(args.observer_cpu)
            recorded = dict(record=True, switch_at=switch_at)
            results[section] = bench_realtime(cfg, domain_base=args.domain_base,
                                              out_dir=out_dir, observer_cpu=observer,
                                              **recorded)
            if observer is not None:
                results['realtime_any_cpu'] = bench_realtime(
                    cfg, domain_base=args.domain_base, out_dir=out_dir, **recorded)
            if priority:
                results['realtime_fifo'] = bench_realtime(
                    cfg, domain_base=args.domain_base, out_dir=out_dir, priority=priority,
                    observer_cpu=observer, **recorded)
                results['realtime_fifo_1khz'] = bench_realtime(
                    cfg, domain_base=args.domain_base, out_dir=out_dir, priority=priority,
                    control_period=0.001, latency_steps=2, observer_cpu=observer)
        elif section == 'offline':
            results[section] = bench_offline(cfg, workers=args.workers)
        elif section == 'demo':
            results[section] = bench_demo(domain_base=args.domain_base, out_dir=out_dir)
        elif section == 'memory':
            results[section], memory_bag = bench_memory(
                cfg, domain_base=args.domain_base, out_dir=out_dir, keep_bag=args.keep_bags)
        elif section == 'analysis':
            seconds = cfg['analysis_bag']
            if seconds is None:       # quick: analyse the memory run's bag (made below first)
                continue
            run = _lockstep_run(seconds, domain_id=args.domain_base + 4, out_dir=out_dir,
                                name='bench_analysis')
            results[section] = bench_analysis(Path(run['bag']), out_dir)
            results[section]['bag_seconds'] = seconds
            results[section]['bag_run_real_time_factor'] = run['real_time_factor']
            if not args.keep_bags:
                shutil.rmtree(run['bag'], ignore_errors=True)
        print(f'[{section}] done in {time.perf_counter() - t0:.1f} s', flush=True)
    if 'analysis' in sections and 'analysis' not in results and memory_bag:
        t0 = time.perf_counter()
        results['analysis'] = bench_analysis(Path(memory_bag), out_dir)
        results['analysis']['bag_seconds'] = cfg['memory']
        print(f'[analysis] (bag of the memory run) done in {time.perf_counter() - t0:.1f} s',
              flush=True)
    if memory_bag and not args.keep_bags:
        shutil.rmtree(memory_bag, ignore_errors=True)
    results['wall_seconds'] = time.perf_counter() - t_all
    results['load_average_end'] = load_average()
    results['table'] = [list(r) for r in table_rows(results)]
    print()
    print(format_rows(table_rows(results)))
    print(f'\nmode {mode}, {results["wall_seconds"]:.0f} s, load average '
          f'{results["load_average_start"]:.2f} -> {results["load_average_end"]:.2f} '
          f'on {results["cpus"]} CPUs')
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(results, indent=2, default=str))
    print(f'JSON: {args.json}')
    markdown = args.markdown or args.json.with_suffix('.md')
    markdown.parent.mkdir(parents=True, exist_ok=True)
    markdown.write_text(full_markdown(json.loads(args.json.read_text())))
    print(f'Markdown: {markdown}')
    if args.update_readme:
        update_readme(args.update_readme, json.loads(args.json.read_text()))
        print(f'README block: {args.update_readme}')
    if args.out is None and not args.keep_bags:
        shutil.rmtree(out_dir, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())

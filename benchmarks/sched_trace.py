"""
What keeps the real-time loop from running when its tick is due? A kernel scheduler trace.

Starts the composed graph in real time at 2 kHz with the recorder (as ``run_all.py --only
realtime`` does), records the kernel's ``sched_switch`` and ``sched_wakeup`` events through
tracefs for ``--seconds``, and reports, for the loop's thread (the graph process's main thread),
every wake-up it waited for longer than ``--threshold`` before it ran, and which threads ran on
its CPU meanwhile (by name, with the time they took):

    python benchmarks/sched_trace.py                      # recorder on any CPU
    python benchmarks/sched_trace.py --observer-cpu 1     # recorder on CPU 1 (cpu_affinity)

Needs root (tracefs at /sys/kernel/tracing, mounted if it is not). Linux only. Every process
is stopped with SIGINT to its process group; ROS domain ``--domain-id``.
"""

import argparse
import collections
from pathlib import Path
import re
import sys
import tempfile
import time

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

TRACEFS = Path('/sys/kernel/tracing')
EVENTS = ('sched:sched_switch', 'sched:sched_wakeup')
_SWITCH = re.compile(r'\[(\d+)\].*?\s([\d.]+): sched_switch: prev_comm=(.*?) prev_pid=(\d+) '
                     r'.*?prev_state=(\S+) ==> next_comm=(.*?) next_pid=(\d+)')
_WAKEUP = re.compile(r'\s([\d.]+): sched_wakeup: comm=(.*?) pid=(\d+) .*?target_cpu=(\d+)')


def _tracefs():
    """Return the tracefs directory, mounting it if needed (SystemExit with the reason)."""
    import subprocess
    if not (TRACEFS / 'trace').exists():
        result = subprocess.run(['mount', '-t', 'tracefs', 'nodev', str(TRACEFS)],
                                capture_output=True, text=True)
        if result.returncode != 0:
            raise SystemExit(f'tracefs not available at {TRACEFS}: {result.stderr.strip()} '
                             '(root is needed)')
    return TRACEFS


def _write(path, text):
    Path(path).write_text(text)


def trace(seconds: float) -> str:
    """Record the scheduler events for ``seconds`` [s]; return what tracefs holds (mono clock)."""
    fs = _tracefs()
    _write(fs / 'tracing_on', '0')
    _write(fs / 'trace_clock', 'mono')          # the same clock as time.monotonic
    _write(fs / 'buffer_size_kb', '65536')
    _write(fs / 'set_event', '\n'.join(EVENTS))
    _write(fs / 'trace', '')
    try:
        _write(fs / 'tracing_on', '1')
        time.sleep(seconds)
        _write(fs / 'tracing_on', '0')
        return (fs / 'trace').read_text()
    finally:
        _write(fs / 'set_event', '')
        _write(fs / 'trace_clock', 'local')


def waits_of(text: str, tid: int, threshold: float):
    """
    Return the waits of thread ``tid`` from wake-up to running, and who ran meanwhile.

    Returns
    -------
    delays : list of float
        Every wake-up's wait [s].
    long : list of (float, dict)
        The waits longer than ``threshold`` [s], each with {thread name: time it ran on the
        CPU the thread was then switched in on, during the wait [s]}.

    """
    woken = None
    running = {}                        # cpu -> (comm, since)
    occupied = collections.defaultdict(list)        # cpu -> [(comm, start, end)]
    delays, long = [], []
    for line in text.splitlines():
        m = _SWITCH.search(line)
        if m:
            cpu, t = int(m.group(1)), float(m.group(2))
            prev = running.get(cpu)
            if prev is not None:
                occupied[cpu].append((prev[0], prev[1], t))
            running[cpu] = (m.group(6), t)
            if int(m.group(7)) == tid and woken is not None:
                delays.append(t - woken)
                if t - woken > threshold:
                    spent = collections.Counter()
                    for comm, start, end in occupied[cpu]:
                        overlap = min(end, t) - max(start, woken)
                        if overlap > 0 and comm != 'swapper/%d' % cpu:
                            spent[comm] += overlap
                    long.append((t - woken, dict(spent)))
                woken = None
            continue
        m = _WAKEUP.search(line)
        if m and int(m.group(3)) == tid:
            woken = float(m.group(1))
    return delays, long


def main(argv=None) -> int:
    """Start the graph, trace it, print the loop's long waits and what ran meanwhile."""
    import numpy as np
    import run_all
    from msbs_bringup.domain import choose_domain_block, requested_domain
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=3.0, help='traced time [s]')
    parser.add_argument('--settle', type=float, default=3.0,
                        help='real time run before the trace starts [s]')
    parser.add_argument('--threshold', type=float, default=0.25e-3,
                        help='a wait longer than this is reported [s] (half a period)')
    parser.add_argument('--observer-cpu', type=int, default=-1,
                        help="CPU of the recorder (cpu_affinity); -1: any")
    parser.add_argument('--priority', type=int, default=0,
                        help='realtime_priority of the loop nodes (SCHED_FIFO)')
    parser.add_argument('--domain-id', type=int, default=None)
    args = parser.parse_args(argv)
    _tracefs()
    domain = choose_domain_block(1, requested_domain(args.domain_id))
    out = Path(tempfile.mkdtemp(prefix='msbs-sched-trace-'))
    graph = run_all.Graph(domain_id=domain, out_dir=out, name='sched_trace')
    recorder = {} if args.observer_cpu < 0 else {'cpu_affinity': [args.observer_cpu]}
    try:
        graph.start_graph(mode='realtime', record=True, max_steps=0,
                          plant_extra={'command_timeout': graph.dt},
                          loop_extra={'realtime_priority': args.priority},
                          recorder_extra=recorder)
        deadline = time.monotonic() + 120.0
        while graph.runner.clock_ns == 0 and time.monotonic() < deadline:
            graph.check_alive()
            time.sleep(0.05)
        time.sleep(args.settle)
        graph.check_alive()
        loop_tid = graph.procs['graph'].pid          # the main thread serves the loop
        text = trace(args.seconds)
    finally:
        graph.close()
    delays, long = waits_of(text, loop_tid, args.threshold)
    if not delays:
        print('no wake-up of the loop thread in the trace')
        return 1
    d = np.array(delays)
    where = 'any CPU' if args.observer_cpu < 0 else f'CPU {args.observer_cpu}'
    print(f'recorder on {where}, realtime_priority {args.priority}, {args.seconds:g} s traced')
    print(f'loop thread wake-ups: {d.size}; wait p50 {np.median(d) * 1e3:.3f} ms, '
          f'p99 {np.percentile(d, 99) * 1e3:.3f} ms, max {d.max() * 1e3:.3f} ms')
    print(f'waits over {args.threshold * 1e3:g} ms: {len(long)} '
          f'({len(long) / d.size * 100:.2f} % of the wake-ups)')
    total = collections.Counter()
    count = collections.Counter()
    for _, spent in long:
        total.update(spent)
        count.update(spent.keys())
    print('\n| thread on the loop\'s CPU during those waits | waits | time [ms] | per wait [ms] |')
    print('|---|---|---|---|')
    for comm, seconds in total.most_common(10):
        print(f'| {comm} | {count[comm]} | {seconds * 1e3:.2f} | '
              f'{seconds / count[comm] * 1e3:.3f} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""
Where the loop nodes spend their time: py-spy on each process of a lockstep run with recording.

Run from the repository root (py-spy is in the virtualenv's bin):

    source scripts/env.sh && python benchmarks/profile_nodes.py [--seconds 6] [--rate 400]

Starts the graph of ``run_all``'s lockstep section (the composed ``graph`` process and the
recorder; ``--separate``: plant, sensor, controller and recorder), lets it run 0.5 s simulated,
records each process with ``py-spy record -f raw`` for ``--seconds`` and prints, per process,
the functions with the largest share of the samples (inclusive, then own).
"""

import argparse
import collections
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import run_all  # noqa: E402


def summarise(path: Path, top: int):
    """Return (samples, inclusive shares, own shares) of a py-spy raw profile."""
    own, inclusive, total = collections.Counter(), collections.Counter(), 0
    for line in path.read_text().splitlines():
        stack, _, count = line.rpartition(' ')
        if not stack:
            continue
        n = int(count)
        total += n
        frames = stack.split(';')
        own[frames[-1]] += n
        for name in {frame.split(' (')[0] + ' (' + frame.split(' (')[1].split(':')[0]
                     .split('/')[-1] if ' (' in frame else frame for frame in frames}:
            inclusive[name] += n
    share = (lambda counter: [(100.0 * v / max(total, 1), k) for k, v in counter.most_common(top)])
    return total, share(inclusive), share(own)


def main(argv=None) -> int:
    """Profile the nodes and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--seconds', type=int, default=6, help='py-spy duration [s]')
    parser.add_argument('--rate', type=int, default=400, help='py-spy samples per second')
    parser.add_argument('--top', type=int, default=15, help='rows per table')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS domain (default: MSBS_ROS_DOMAIN_ID, else a free private one)')
    parser.add_argument('--separate', action='store_true',
                        help='plant, sensor and controller as three processes')
    args = parser.parse_args(argv)
    run_all.Graph.composed = not args.separate
    from msbs_bringup.domain import choose_domain, requested_domain
    args.domain_id = choose_domain(requested_domain(args.domain_id))
    print(f'ROS domain {args.domain_id}', file=sys.stderr, flush=True)
    from msbs_bringup.processes import ros_environment
    spy = shutil.which('py-spy') or str(Path(sys.executable).parent / 'py-spy')
    out = Path(tempfile.mkdtemp(prefix='msbs-profile-'))
    # the graph's nodes run in ros_environment(domain_id) (run_all.Graph); so does py-spy, as
    # every process the project starts
    env = ros_environment(args.domain_id)
    graph = run_all.Graph(domain_id=args.domain_id, out_dir=out, name='profile')
    try:
        graph.start_graph(mode='lockstep', record=True, max_steps=1_000_000)
        graph.runner.wait_clock(int(0.5e9), 120.0, graph.procs.values())
        pids = graph.pids()
        roles = sorted(pids)
        spies = [subprocess.Popen([spy, 'record', '--pid', str(pids[role]), '-d',
                                   str(args.seconds), '-r', str(args.rate), '-f', 'raw',
                                   '-o', str(out / f'{role}.txt'), '--nonblocking'],
                                  env=env, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
                 for role in roles]
        for process in spies:
            process.wait()
    finally:
        graph.close()
    for role in roles:
        total, inclusive, own = summarise(out / f'{role}.txt', args.top)
        print(f'\n## {role} ({total} samples)\n\ninclusive:')
        for pct, name in inclusive:
            print(f'{pct:5.1f} % {name}')
        print('own:')
        for pct, name in own:
            print(f'{pct:5.1f} % {name[:140]}')
    shutil.rmtree(out, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""
The main job of msbs (``make demo``): the strategy comparison.

It runs every scenario through the ROS graph, analyses the bags and writes
``results/report.md``. The graph runs in a ROS domain of its own (named with ``--domain-id`` or
``MSBS_ROS_DOMAIN_ID``, else a free private one: :mod:`msbs_bringup.domain`), printed at the
start, so it neither drives nor records another graph on the same host. ``--jobs N`` (default 2,
1 on a one-CPU machine) runs N scenarios at a time, each alone in one of N consecutive domains
(the first one named, or a free private block), and computes the report in N processes
(nice +10) from the start: the loop margins at once, each bag's figures and
describing functions as soon as the bag is closed, while the other scenarios still run
(:class:`msbs_analysis.report.ReportWork`). A lockstep run does not depend on the others, so
the bags and the report are the same for any N. Each scenario's line gives where its wall
time went (process start and discovery, stepping, stops:
:attr:`msbs_bringup.run_scenarios.RunResult.phases`). Each scenario of
``scenarios/scenarios.yaml`` runs in lockstep (plant, sensor and controller in the one process
of the composed ``graph`` executable, or with ``--separate`` in three, and the recorder in its
own, all from their installed executables) and writes one MCAP bag under
``results/bags/``; the analysis (msbs_analysis) reads only the bags and writes the report with
tables, plots, the paper's claims (``scenarios/paper_claims.yaml``) beside the measured values,
the degradation of feedback decoupling under model mismatch, the voltage bump of the live switch,
the balance estimate of the wind-on scenario and the loop margins per mode (computed from the
parameter set, compared with the pid oscillation in the bags).

    python -m msbs_bringup.demo [--out results] [--only NAME ...] [--skip-runs] [--domain-id N]
                              [--separate] [--jobs N] [--no-plots]
"""

import argparse
from concurrent.futures import as_completed, ThreadPoolExecutor
import os
from pathlib import Path
import queue
import sys
import time

from msbs_bringup.domain import choose_domain_block, DomainInUseError, requested_domain
from msbs_bringup.run_scenarios import (
    add_graph_arguments, format_phases, resolve_domain, run_scenario)
from msbs_bringup.scenario import default_scenarios_path, load_scenarios
from msbs_ros_common.environment import apply_ros_defaults
from msbs_core.params import default_params_path, load_params

__all__ = ['main']

MISMATCH_SCENARIO = 's3_nonlinear_feedback_decoupling_mismatch'
#: Nice increment of the report's processes (they run beside the scenarios).
REPORT_NICE = 10


def _comparison_sections(runs, rows, v_max):
    from msbs_analysis.comparisons import degradation, switch_bumps
    from msbs_analysis.report import format_value
    lines = []
    names = {run.name for run in runs}
    if MISMATCH_SCENARIO in names:
        lines += ['', '## Feedback decoupling: exact vs mismatched controller model', '',
                  'Scenario `%s`: segment 0 uses the plant\'s own parameters, segment 1 a '
                  'deliberately wrong copy (the parameters of the segment in the scenario '
                  'file). "worse" = larger magnitude in the mismatched segment.'
                  % MISMATCH_SCENARIO, '',
                  '| metric | exact | mismatched | ratio | worse |', '|---|---|---|---|---|']
        for item in degradation(rows, scenario=MISMATCH_SCENARIO):
            lines.append('| %s | %s | %s | %s | %s |' % (
                item['metric'], format_value(item['reference'], item['metric']),
                format_value(item['candidate'], item['metric']),
                format_value(item['ratio']), item['worse']))
    bump_lines = []
    for run in runs:
        for bump in switch_bumps(run, v_max=v_max):
            bump_lines.append('| %s | %.4f | %s -> %s | %.4g / %.4g | %.4g / %.4g | %.4g / %.4g '
                              '| %.3g |' % (
                                  run.name, bump.t, bump.from_strategy, bump.to_strategy,
                                  bump.jump_front, bump.jump_rear, bump.typical_front,
                                  bump.typical_rear, bump.largest_front, bump.largest_rear,
                                  bump.jump_percent_of_v_max))
    if bump_lines:
        lines += ['', '## Live strategy switches: voltage bump', '',
                  'Step of the commanded voltage at the first command of the new strategy, '
                  'next to the median and the largest step-to-step change over the 0.1 s '
                  'before (the outgoing strategy\'s own activity: a strategy switched out of '
                  'a saturated limit cycle moves between the limits by itself). The transfer '
                  'is exact at the switch step (docs/control.md); what the table shows is how '
                  'much the outgoing command itself was moving. V_max = %g V.' % v_max, '',
                  '| run | t [s] | switch | jump front / rear [V] | median step before [V] '
                  '| largest step before [V] | jump [% V_max] |', '|---|---|---|---|---|---|---|']
        lines += bump_lines
    return lines


def _run_one(scenario, bags_dir, params_file, composed, domains):
    """Run one scenario in a domain taken from ``domains`` (a queue) and give it back."""
    domain_id = domains.get()
    try:
        return run_scenario(scenario, out_dir=bags_dir, domain_id=domain_id,
                            params_file=params_file,   # a scenario's own variant wins
                            composed=composed, check_domain=False)
    finally:
        domains.put(domain_id)


def _run_all(scenarios, names, bags_dir, params_file, args, on_bag=lambda name, bag: None):
    """
    Run the named scenarios, ``args.jobs`` at a time, and return their bags in ``names`` order.

    ``on_bag(name, bag)`` is called in this thread with each bag as soon as it is closed (in
    the order the scenarios finish), while the other scenarios still run.

    Each scenario runs alone in its domain: with one job in the domain of
    :func:`resolve_domain`, with N in a block of N domains (:func:`choose_domain_block`), each
    scenario in one that no other scenario uses meanwhile. The domains are checked for msbs
    nodes once, here. A lockstep run does not depend on what else runs on the machine: the
    bags are the same for any number of jobs.
    """
    jobs = max(1, min(args.jobs, len(names)))
    if jobs == 1:
        domains = [resolve_domain(args.domain_id)]
    else:
        named = requested_domain(args.domain_id)
        first = choose_domain_block(jobs, named)
        domains = list(range(first, first + jobs))
        how = 'named' if named is not None else 'private, chosen free'
        print(f'ROS domains {first}-{first + jobs - 1} ({how}; {jobs} scenarios at a time; '
              f'to watch one: export ROS_DOMAIN_ID=<domain>)', flush=True)
    free = queue.Queue()
    for domain in domains:
        free.put(domain)
    bags = {}
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {}
        for i, name in enumerate(names, 1):
            scenario = scenarios[name]
            print(f'[{i}/{len(names)}] {name}: {scenario.title} '
                  f'({scenario.duration:.1f} s simulated) ...', flush=True)
            futures[pool.submit(_run_one, scenario, bags_dir, params_file,
                                not args.separate, free)] = (i, name)
        for future in as_completed(futures):
            i, name = futures[future]
            result = future.result()
            print(f'[{i}/{len(names)}] {name}: {result.steps} steps in '
                  f'{result.wall_seconds:.1f} s wall ({format_phases(result)}) -> '
                  f'{result.bag}', flush=True)
            bags[name] = result.bag
            on_bag(name, result.bag)
    return [bags[name] for name in names]


def _report_work(args, params):
    """Return the :class:`msbs_analysis.report.ReportWork` of the demo, its margins started."""
    from msbs_analysis.loop_margins import margins_config_from_params
    from msbs_analysis.report import balance_config_from_params, ReportWork
    return ReportWork(args.out, plots_enabled=not args.no_plots,
                      balance=balance_config_from_params(params),
                      margins=margins_config_from_params(params), jobs=args.jobs,
                      nice=REPORT_NICE)


def main(argv=None) -> int:
    """Run the scenarios, analyse the bags and write the report; print where it is."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--out', type=Path, default=Path('results'))
    parser.add_argument('--only', nargs='*', default=None, help='scenario names (default all)')
    parser.add_argument('--skip-runs', action='store_true',
                        help='analyse the bags already in OUT/bags')
    parser.add_argument('--no-plots', action='store_true')
    parser.add_argument('--jobs', type=int, default=min(os.cpu_count() or 1, 2),
                        help='scenarios run at once, each in a ROS domain of its own, and '
                             'processes of the report (default: 2, 1 on one CPU)')
    add_graph_arguments(parser)
    args = parser.parse_args(argv)
    apply_ros_defaults()
    scenarios_path = default_scenarios_path()
    scenarios = load_scenarios(scenarios_path)
    names = args.only or list(scenarios)
    params_file = str(default_params_path())
    bags_dir = args.out / 'bags'
    started = time.monotonic()
    params = load_params(params_file)
    # The report's work starts now, beside the domain check and the first scenarios (the
    # analysis' imports take about 2 s): the loop margins need the parameters only, and each
    # bag's figures and describing functions start as soon as the bag is closed, in processes
    # that give way to this one's (msbs_analysis.executors).
    starter = ThreadPoolExecutor(max_workers=1)
    starting = starter.submit(_report_work, args, params)
    runs = {}

    def analyse(name, bag):
        from msbs_analysis.run import load_run
        runs[name] = load_run(bag)
        starting.result().add_run(runs[name])

    try:
        if args.skip_runs:
            bags = [bags_dir / name for name in names]
        else:
            try:
                bags = _run_all(scenarios, names, bags_dir, params_file, args, on_bag=analyse)
            except DomainInUseError as error:
                print(f'demo: error: {error}', file=sys.stderr)
                return 2
        print('analysing %d bag(s) ...' % len(bags), flush=True)
        from msbs_analysis.claims import load_claims
        from msbs_analysis.run import load_run
        work = starting.result()
        runs = [runs[name] if name in runs else load_run(bag) for name, bag in zip(names, bags)]
        claims = load_claims(scenarios_path.parent / 'paper_claims.yaml')
        report = work.write(runs, claims=claims,
                            title='msbs: strategy comparison on the nonlinear MSBS model')
    finally:
        starter.shutdown()
        starting.result().close()
    extra = _comparison_sections(runs, report.rows, params.coils.v_max)
    if extra:
        with open(report.path, 'a', encoding='utf-8') as handle:
            handle.write('\n'.join(extra) + '\n')
    print(f'report: {report.path} ({time.monotonic() - started:.0f} s)', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())

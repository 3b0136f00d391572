"""
Command line: ``msbs_analyse BAG... --out DIR`` writes the report and prints a summary table.

Exit codes: 0 success, 2 a bag is missing or unreadable (or a bad claims/params file).

"""

import argparse
import sys
from typing import List, Optional

from .claims import ClaimError, load_claims
from .evaluate import MetricOptions
from .loop_margins import margins_config_from_params
from .report import (
    BalanceConfig, balance_config_from_params, format_value, SUMMARY_COLUMNS, write_report)
from .run import BagReadError, load_run

__all__ = ['build_parser', 'main']

_PRINTED = ('run', 'segment', 'strategy', 'steady_state_error_front',
            'steady_state_error_rear', 'peak_front', 'vibration_frequency_front',
            'vibration_amplitude_front', 'phase_difference', 'pitch_amplitude_deg')


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``msbs_analyse``."""
    parser = argparse.ArgumentParser(
        prog='msbs_analyse',
        description='Analyse recorded msbs bags: metrics per strategy segment, balance '
                    'estimate, Markdown report with plots.')
    parser.add_argument('bags', nargs='+', metavar='BAG', help='rosbag2 bag directories')
    parser.add_argument('--out', required=True, help='output directory of the report')
    parser.add_argument('--claims', help='YAML with the paper claims to put beside results')
    parser.add_argument('--no-plots', action='store_true', help='skip the PNG figures')
    parser.add_argument('--reference-front', type=float, default=0.0,
                        help='front end setpoint [m] (default 0)')
    parser.add_argument('--reference-rear', type=float, default=0.0,
                        help='rear end setpoint [m] (default 0)')
    parser.add_argument('--spectrum-window', type=float, default=1.0,
                        help='window at the end of each segment for spectra [s]')
    parser.add_argument('--position-threshold', type=float, default=1e-5,
                        help='vibration amplitude threshold of the ends [m]')
    parser.add_argument('--pitch-threshold', type=float, default=1e-4,
                        help='vibration amplitude threshold of the pitch [rad]')
    parser.add_argument('--balance', action='store_true',
                        help='estimate aerodynamic loads with the msbs_core force law')
    parser.add_argument('--model-params',
                        help='msbs_core parameter YAML for --balance and --margins (default: '
                             'msbs_core\'s)')
    parser.add_argument('--margins', action='store_true',
                        help='add the loop margins per mode (python-control, default gains) '
                             'and compare the pid pitch instability with the bags')
    return parser


def _balance_config(path: Optional[str]) -> BalanceConfig:
    from msbs_core.params import load_params

    return balance_config_from_params(load_params(path))


def main(argv: Optional[List[str]] = None) -> int:
    """Run the command line; return the exit code."""
    args = build_parser().parse_args(argv)
    runs = []
    for bag in args.bags:
        try:
            runs.append(load_run(bag))
        except BagReadError as exc:
            print(f'msbs_analyse: error: {exc}', file=sys.stderr)
            return 2
    claims = []
    if args.claims:
        try:
            claims = load_claims(args.claims)
        except ClaimError as exc:
            print(f'msbs_analyse: error: {exc}', file=sys.stderr)
            return 2
    balance = None
    if args.balance:
        try:
            balance = _balance_config(args.model_params)
        except (ImportError, OSError, ValueError) as exc:
            print(f'msbs_analyse: error: cannot set up the balance estimate: {exc}',
                  file=sys.stderr)
            return 2
    margins = None
    if args.margins:
        try:
            from msbs_core.params import load_params
            margins = margins_config_from_params(load_params(args.model_params))
        except (ImportError, OSError, ValueError) as exc:
            print(f'msbs_analyse: error: cannot set up the loop margins: {exc}',
                  file=sys.stderr)
            return 2
    options = MetricOptions(reference_front=args.reference_front,
                            reference_rear=args.reference_rear,
                            spectrum_window=args.spectrum_window,
                            position_threshold=args.position_threshold,
                            pitch_threshold=args.pitch_threshold)
    report = write_report(runs, args.out, claims=claims, options=options, balance=balance,
                          plots_enabled=not args.no_plots, margins=margins)
    columns = [c for c in _PRINTED if c in SUMMARY_COLUMNS]
    cells = [[c for c in columns]] + [[format_value(r.get(c), c) for c in columns]
                                      for r in report.rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(columns))]
    for row in cells:
        print('  '.join(v.ljust(w) for v, w in zip(row, widths)).rstrip())
    print(f'report: {report.path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

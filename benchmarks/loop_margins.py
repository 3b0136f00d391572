"""
Loop margins per mode of every strategy (docs/control.md, "Loop margins").

Run from the repository root:

    PYTHONPATH=src/msbs_core .venv/bin/python benchmarks/loop_margins.py

Prints the table of :mod:`msbs_core.control.margins` (the same as
``python -m msbs_core.control.margins``): the discrete loop the nodes run (ZOH plant,
sensor latency, current loop, the strategy's law), broken at the current demand and at the
coil voltage of each mode.
"""

import sys

from msbs_core.control.margins import main

if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))

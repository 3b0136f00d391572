"""Fixtures of the fault-injection suite (docs/reliability.md); helpers in fault_tools.py."""

from pathlib import Path
import sys

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fault_tools import Graph, next_domain_id, Probe  # noqa: E402


@pytest.fixture
def graph(tmp_path):
    """Yield an empty :class:`Graph` on a fresh domain id; stop all its processes afterwards."""
    g = Graph(next_domain_id(), tmp_path)
    try:
        yield g
    finally:
        g.stop_all()


@pytest.fixture
def probe(graph):
    """Yield a :class:`Probe` on the graph's domain."""
    p = Probe(graph.domain_id)
    try:
        yield p
    finally:
        p.close()

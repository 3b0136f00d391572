"""Shared fixtures of the cross-package tests."""

import itertools
import os
from pathlib import Path
import sys

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'tests' / 'helpers'))

# Cross-package tests use ROS domain ids 60..99, one per test, so concurrent runs of different
# tests never see each other's graphs (package tests use their own ranges below 60); the cycle
# starts at an id derived from the process id, so two test runs at once start apart.
_domain_ids = itertools.islice(itertools.cycle(range(60, 100)), os.getpid() % 40, None)


@pytest.fixture
def ros_domain_id():
    """Return a ROS domain id for this test alone, with discovery confined to this host."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return next(_domain_ids)


@pytest.fixture
def install_base():
    """Return the colcon install base the tests run against."""
    return Path(os.environ.get('MSBS_INSTALL_BASE', REPO / 'install'))

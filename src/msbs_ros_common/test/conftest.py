"""Fixtures of the msbs_ros_common tests: rclpy contexts, the wire tests' definitions."""

import os
from pathlib import Path
import sys

from msbs_ros_common.environment import apply_ros_defaults
import pytest
import rclpy

#: Domain of the nodes of these tests (one per test process).
DOMAIN_ID = 160 + os.getpid() % 20


@pytest.fixture
def context():
    """Yield an initialised rclpy context of its own on :data:`DOMAIN_ID`, localhost only."""
    apply_ros_defaults()                   # discovery confined to this host
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    yield ctx
    rclpy.try_shutdown(context=ctx)


sys.path.insert(0, str(Path(__file__).resolve().parent))
from wire_values import kinds_set  # noqa: E402


@pytest.fixture(scope='module')
def kinds(tmp_path_factory):
    """Return the MessageSet of :data:`wire_values.KINDS`."""
    return kinds_set(tmp_path_factory.mktemp('kinds'))

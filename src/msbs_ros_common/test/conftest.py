"""Fixtures of the msbs_ros_common tests that create rclpy nodes."""

import os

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

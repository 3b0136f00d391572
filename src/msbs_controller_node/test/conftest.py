"""Fixtures of the controller node's in-process tests."""

import os

import pytest


@pytest.fixture
def ros_context(request):
    """
    Yield an rclpy context of its own, on the test module's ``DOMAIN_ID``, host-only.

    The context is shut down after the test (its nodes must be destroyed by then).
    """
    rclpy = pytest.importorskip('rclpy')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=request.module.DOMAIN_ID)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)

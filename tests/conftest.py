"""Test-session set-up: localhost-only discovery, one ROS domain per session, fresh contexts."""

from __future__ import annotations

import os

# Before anything imports rclpy: never leave the machine, never share a domain with another run.
# The session reserves a block of 16 domain ids (flock'ed, see reserve_domain_ids); tests that
# start extra runs use ROS_DOMAIN_ID + 1 .. + 15. A user-chosen ROS_DOMAIN_ID is kept as the base.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
if 'ROS_DOMAIN_ID' not in os.environ:
    from delay_plant.ros_common import reserve_domain_ids
    os.environ['ROS_DOMAIN_ID'] = str(reserve_domain_ids(16, first=32, last=223))

import pytest  # noqa: E402


@pytest.fixture
def ros_context():
    """A fresh, initialised rclpy Context, shut down after the test."""
    import rclpy
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)

"""Test-session set-up: localhost-only discovery, one ROS domain per session, fresh contexts."""

from __future__ import annotations

import os

# Before anything imports rclpy: never leave the machine, never share a domain with another run.
# The session reserves a block of 16 domain ids (flock'ed, see reserve_domain_ids); tests that
# start extra runs use ROS_DOMAIN_ID + 1 .. + 15. A user-chosen ROS_DOMAIN_ID is kept as the base.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
if 'ROS_DOMAIN_ID' not in os.environ:
    from delay_tools.launch.domains import reserve_domain_ids
    os.environ['ROS_DOMAIN_ID'] = str(reserve_domain_ids(16, first=32, last=223))

import ctypes  # noqa: E402
import glob  # noqa: E402
from typing import Iterator  # noqa: E402

import numpy as np  # noqa: E402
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


@pytest.fixture(scope='module')
def single_threaded_openblas() -> Iterator[None]:
    """Run numpy's OpenBLAS single-threaded in this module (restored afterwards).

    The collocation eigenproblems are small (~50-400); on the shared 2-core test machine a
    multi-threaded dgeev of that size was measured 5-10x slower than a single-threaded one
    (oversubscription), which made this file take ~45 s instead of ~6 s. No-op when numpy's
    bundled scipy-openblas is not found.
    """
    libdir = os.path.join(os.path.dirname(os.path.dirname(np.__file__)), 'numpy.libs')
    lib = None
    for path in glob.glob(os.path.join(libdir, 'libscipy_openblas64_*.so')):
        try:
            lib = ctypes.CDLL(path)
            get, put = lib.scipy_openblas_get_num_threads64_, lib.scipy_openblas_set_num_threads64_
        except (OSError, AttributeError):
            lib = None
        break
    if lib is None:
        yield
        return
    before = int(get())
    put(1)
    try:
        yield
    finally:
        put(before)

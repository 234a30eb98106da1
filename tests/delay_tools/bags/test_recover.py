"""Recorder SIGKILL -> ``python -m delay_tools recover`` saves every flushed message."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rclpy.duration import Duration
from sensor_msgs.msg import JointState

from delay_plant.ros_common import loop_qos, stamp_from_ns

pytestmark = [pytest.mark.multiprocess, pytest.mark.timeout(120)]


def test_sigkill_then_recover_keeps_everything_flushed(tmp_path: Path, ros_context) -> None:
    import rclpy
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    bag = tmp_path / 'killed'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'delay_tools.recorder_node', '--ros-args', '-p', f'output:={bag}',
         '-p', 'require_publishers:=false', '-p', 'flush_period:=0.2'],
        env=dict(os.environ), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    node = rclpy.create_node('kill_test_publisher', context=ros_context)
    pub = node.create_publisher(JointState, '/joint_states', loop_qos())
    try:
        end = time.monotonic() + 30
        while pub.get_subscription_count() < 1:
            assert time.monotonic() < end, 'recorder never subscribed'
            time.sleep(0.05)
        for k in range(300):
            msg = JointState(name=['joint1', 'joint2'], position=[k * 1.0, 0.0],
                             velocity=[0.0, 0.0], effort=[0.0, 0.0])
            msg.header.stamp = stamp_from_ns(k * 1_000_000)
            pub.publish(msg)
        assert pub.wait_for_all_acked(Duration(seconds=10))
        time.sleep(1.5)  # several flush periods: every message is on disk
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
        node.destroy_node()
    assert not (bag / 'metadata.yaml').exists()  # killed: no clean close
    with pytest.raises(Exception):
        with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)):
            pass
    out = tmp_path / 'saved'
    result = subprocess.run([sys.executable, '-m', 'delay_tools', 'recover', str(bag), '--out',
                             str(out), '--json'], capture_output=True, text=True, timeout=60,
                            check=False)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report['messages']['/joint_states'] == 300
    assert report['source_was_complete'] is False
    assert report['metadata_records'] >= 1  # the manifest
    with AnyReader([out], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic == '/joint_states']
        positions = [reader.deserialize(raw, c.msgtype).position[0]
                     for c, _, raw in reader.messages(connections=conns)]
    assert positions == [float(k) for k in range(300)]
    from delay_tools.bags.reader import read_manifest
    assert read_manifest(out) is not None


def test_recover_refuses_what_is_not_mcap(tmp_path: Path) -> None:
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'not an mcap file at all' * 10)
    result = subprocess.run([sys.executable, '-m', 'delay_tools', 'recover', str(junk)],
                            capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 1
    assert 'recover:' in result.stderr

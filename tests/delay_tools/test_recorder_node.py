"""The recorder closes a valid bag on SIGINT and SIGTERM, with everything it received."""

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


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_signal_closes_the_bag_with_every_message(signum, tmp_path: Path, ros_context) -> None:
    import rclpy
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    bag = tmp_path / f'sig{int(signum)}'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'delay_tools.recorder_node', '--ros-args',
         '-p', f'output:={bag}', '-p', 'require_publishers:=false'],
        env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    node = rclpy.create_node('signal_test_publisher', context=ros_context)
    pub = node.create_publisher(JointState, '/joint_states', loop_qos())
    try:
        end = time.monotonic() + 30
        while pub.get_subscription_count() < 1:
            assert time.monotonic() < end, 'recorder never subscribed'
            time.sleep(0.05)
        for k in range(50):
            msg = JointState(name=['joint1', 'joint2'], position=[k * 0.1, -k * 0.1],
                             velocity=[0.0, 0.0], effort=[0.0, 0.0])
            msg.header.stamp = stamp_from_ns(k * 1_000_000)
            pub.publish(msg)
        assert pub.wait_for_all_acked(Duration(seconds=10))
        proc.send_signal(signum)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        node.destroy_node()
    assert proc.returncode == 1, out  # valid bag, but the count check says "interrupted"
    assert 'never reported finished' in out
    assert (bag / 'metadata.yaml').is_file()
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic == '/joint_states']
        positions = [reader.deserialize(raw, c.msgtype).position[0]
                     for c, _, raw in reader.messages(connections=conns)]
    assert positions == pytest.approx([k * 0.1 for k in range(50)])
    from delay_tools.bags.reader import read_metadata_records
    check = read_metadata_records(bag)['delay_loop_check']
    assert json.loads(check['ok']) is False

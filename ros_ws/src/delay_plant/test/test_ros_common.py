"""The shared ROS helpers: JointState name check and reorder, stamps, diagnostics."""

from __future__ import annotations

import pytest

from delay_plant.errors import CommandError, JointStateError
from delay_plant.ros_common import (
    check_unique_names,
    diagnostic_array,
    ns_from_stamp,
    reorder_to_joints,
    stamp_from_ns,
)

JOINTS = ['joint1', 'joint2']


def test_unique_names_pass_and_duplicates_are_refused_with_the_callers_error() -> None:
    check_unique_names(JOINTS)
    with pytest.raises(JointStateError, match=r"^duplicate joint names \['joint1', 'joint1'\]$"):
        check_unique_names(['joint1', 'joint1'])
    with pytest.raises(CommandError, match=r"^/joint_command has duplicate joint names"):
        check_unique_names(('joint1', 'joint1'), topic='/joint_command', error=CommandError)


def test_reorder_to_the_models_order() -> None:
    assert reorder_to_joints(JOINTS, JOINTS, [1.0, 2.0]) == [[1.0, 2.0]]
    assert reorder_to_joints(['joint2', 'joint1'], JOINTS, [1.0, 2.0], [3.0, 4.0]) == \
        [[2.0, 1.0], [4.0, 3.0]]


def test_foreign_or_missing_names_are_refused() -> None:
    with pytest.raises(JointStateError, match=r"^joint names \['joint1', 'elbow'\] do not match "
                                              r"the model's \['joint1', 'joint2'\]$"):
        reorder_to_joints(['joint1', 'elbow'], JOINTS, [1.0, 2.0])
    with pytest.raises(CommandError, match=r"^/joint_command names \[\] do not match"):
        reorder_to_joints([], JOINTS, [1.0, 2.0], topic='/joint_command', error=CommandError)


def test_stamps_round_trip_and_diagnostics() -> None:
    for t_ns in (0, 1, 999_999_999, 1_000_000_000, 12 * 10**9 + 345):
        assert ns_from_stamp(stamp_from_ns(t_ns)) == t_ns
    diag = diagnostic_array('plant', 'ok', {'a': 1, 'b': 'x'}, level=b'\x02',
                            stamp_ns=1_500_000_000)
    status = diag.status[0]
    assert (status.name, status.message, status.level, status.hardware_id) == \
        ('plant', 'ok', b'\x02', 'sim')
    assert [(kv.key, kv.value) for kv in status.values] == [('a', '1'), ('b', 'x')]
    assert (diag.header.stamp.sec, diag.header.stamp.nanosec) == (1, 500_000_000)

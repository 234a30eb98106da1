"""The launcher end to end: four node processes over DDS, the bag read back by two readers."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

pytestmark = [pytest.mark.multiprocess, pytest.mark.slow, pytest.mark.timeout(400)]

DURATION = 1.0
DELAY = 0.05
TICKS = int(DURATION * 1000) + 1
TICK_TOPICS = ('/clock', '/joint_states', '/joint_states/delayed', '/joint_command', '/reference')


@pytest.fixture(scope='module')
def launched(tmp_path_factory) -> tuple[Path, dict, subprocess.CompletedProcess]:
    bag = tmp_path_factory.mktemp('launch') / 'mp_run'
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(int(env.get('ROS_DOMAIN_ID', '100')) + 1)
    proc = subprocess.run(
        [sys.executable, '-m', 'delay_tools', 'run', '--duration', str(DURATION),
         '--delay', str(DELAY), '--out', str(bag), '--json'],
        capture_output=True, text=True, timeout=360, env=env, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(proc.stdout)
    return bag, summary, proc


def test_launcher_exits_cleanly_and_prints_the_summary(launched) -> None:
    bag, summary, proc = launched
    assert (bag / 'metadata.yaml').is_file()
    assert (bag / f'{bag.name}_0.mcap').is_file()
    assert summary['loop']['ticks'] == TICKS
    assert summary['loop']['dt'] == pytest.approx(1e-3)
    assert summary['loop']['steps_per_second'] > 10
    for joint in ('joint1', 'joint2'):
        row = summary['joints'][joint]
        assert 0 < row['rms_error'] < 1.0
        assert row['max_error'] <= 1.0 + 1e-9  # q_r(0) = [0, 1], q(0) = 0
        assert 0 < row['effort_peak'] <= 50.0
    assert 'count check ok' in proc.stderr
    # run ends with the analysis of the bag it wrote
    report = Path(summary['report'])
    assert report == bag.parent / f'{bag.name}_analysis' / 'report.md' and report.is_file()
    assert summary['verdict']['verdict'] == 'stable'
    assert (report.parent / 'positions.png').stat().st_size > 10_000


def test_every_tick_topic_has_one_message_per_tick(launched) -> None:
    bag, summary, _ = launched
    for topic in TICK_TOPICS:
        assert summary['counts'][topic] == TICKS, topic


def test_delayed_stamps_lag_by_d(launched) -> None:
    from delay_tools.bags.signals import load_signals
    signals = load_signals(launched[0])
    states = signals.series['/joint_states'].stamp_ns
    delayed = signals.series['/joint_states/delayed'].stamp_ns
    np.testing.assert_array_equal(delayed, np.maximum(states - int(DELAY * 1e9), 0))


def test_bag_reads_identically_with_rosbags_and_mcap_ros2(launched) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    bag = launched[0]
    by_rosbags: dict[str, list] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        types_rosbags = {c.topic: c.msgtype for c in reader.connections}
        for conn, _, raw in reader.messages():
            by_rosbags.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    by_mcap: dict[str, list] = {}
    types_mcap = {}
    with open(bag / f'{bag.name}_0.mcap', 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == 'ros2'
        summary = reader.get_summary()
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert 'offered_qos_profiles' in channel.metadata
            schema = summary.schemas[channel.schema_id]
            assert schema.encoding == 'ros2msg'
            types_mcap[channel.topic] = schema.name
        for _, channel, _, decoded in reader.iter_decoded_messages():
            by_mcap.setdefault(channel.topic, []).append(decoded)
    assert types_rosbags == types_mcap
    assert {t: len(v) for t, v in by_rosbags.items()} == {t: len(v) for t, v in by_mcap.items()}
    for topic in TICK_TOPICS:
        if types_mcap[topic] != 'sensor_msgs/msg/JointState':
            a = [m.clock.sec * 10**9 + m.clock.nanosec for m in by_rosbags[topic]]
            b = [m.clock.sec * 10**9 + m.clock.nanosec for m in by_mcap[topic]]
            assert a == b
            continue
        for x, y in zip(by_rosbags[topic], by_mcap[topic]):
            assert list(x.name) == list(y.name)
            assert (x.header.stamp.sec, x.header.stamp.nanosec) == \
                (y.header.stamp.sec, y.header.stamp.nanosec)
            assert list(x.position) == list(y.position)
            assert list(x.velocity) == list(y.velocity)
            assert list(x.effort) == list(y.effort)


def test_metadata_yaml_is_version_9_and_matches_the_file(launched) -> None:
    bag = launched[0]
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9
    assert meta['storage_identifier'] == 'mcap'
    assert meta['relative_file_paths'] == [f'{bag.name}_0.mcap']
    from delay_tools.bags.reader import topic_counts
    counts = topic_counts(bag)
    assert meta['message_count'] == sum(counts.values())
    listed = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    assert listed == counts
    assert meta['files'][0]['message_count'] == sum(counts.values())


def test_manifest_records_the_scenario(launched) -> None:
    from delay_tools.bags.signals import load_signals
    manifest = load_signals(launched[0]).manifest()
    assert manifest['scenario']['delay'] == DELAY
    assert manifest['scenario']['duration'] == DURATION
    assert manifest['delay_model']['kind'] == 'constant'
    assert manifest['delay_model']['delay'] == DELAY
    assert manifest['delay_model']['seed'] == 0
    assert 'numpy' in manifest['package_versions']
    check = load_signals(launched[0]).metadata['delay_loop_check']
    assert json.loads(check['ok']) is True


def test_refuses_to_overwrite_an_existing_bag(launched) -> None:
    proc = subprocess.run([sys.executable, '-m', 'delay_tools', 'run', '--duration', '0.1',
                           '--out', str(launched[0])], capture_output=True, text=True,
                          timeout=60, check=False)
    assert proc.returncode == 2
    assert 'exists' in proc.stderr


def test_bad_arguments_exit_2_with_the_parameter_named(tmp_path) -> None:
    proc = subprocess.run([sys.executable, '-m', 'delay_tools', 'run', '--delay', '-1',
                           '--out', str(tmp_path / 'x')], capture_output=True, text=True,
                          timeout=60, check=False)
    assert proc.returncode == 2
    assert 'delay' in proc.stderr


def test_bag_reads_with_the_javascript_mcap_libraries_foxglove_uses(launched) -> None:
    """@mcap/core + @foxglove/rosmsg2-serialization decode every message like rosbags does."""
    import shutil

    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    node = shutil.which('node')
    js_dir = Path(__file__).resolve().parents[2] / 'js'  # tests/js
    assert node, 'node is required for the viewer-compatibility test'
    assert (js_dir / 'node_modules' / '@mcap' / 'core').is_dir(), 'run scripts/test.sh (npm ci)'
    bag = launched[0]
    proc = subprocess.run([node, str(js_dir / 'read_bag.mjs'), str(bag / f'{bag.name}_0.mcap')],
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    js = json.loads(proc.stdout)
    assert js['profile'] == 'ros2'
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        expected: dict[str, list] = {}
        for conn, _, raw in reader.messages():
            expected.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
        types = {c.topic: c.msgtype for c in reader.connections}
    assert {t: c['schema'] for t, c in js['channels'].items()} == types
    assert {t: len(v) for t, v in js['messages'].items()} == {t: len(v) for t, v in expected.items()}
    compared = 0
    for topic, msgs in expected.items():
        for ours, theirs in zip(msgs, js['messages'][topic]):
            if types[topic] == 'sensor_msgs/msg/JointState':
                assert theirs['header']['stamp'] == {'sec': ours.header.stamp.sec,
                                                     'nanosec': ours.header.stamp.nanosec}
                assert theirs['name'] == list(ours.name)
                assert theirs['position'] == list(ours.position)
                assert theirs['velocity'] == list(ours.velocity)
                assert theirs['effort'] == list(ours.effort)
            elif types[topic] == 'rosgraph_msgs/msg/Clock':
                assert theirs['clock'] == {'sec': ours.clock.sec, 'nanosec': ours.clock.nanosec}
            else:
                assert [s['name'] for s in theirs['status']] == [s.name for s in ours.status]
                assert [[kv['value'] for kv in s['values']] for s in theirs['status']] == \
                    [[kv.value for kv in s.values] for s in ours.status]
            compared += 1
    assert compared == sum(len(v) for v in expected.values()) > 5 * TICKS

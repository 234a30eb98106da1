"""Bag conformance of delay_tools.bags.writer.BagWriter (no ROS needed).

A bag with /clock, /joint_states, /joint_states/delayed and /joint_command is written from CDR
bytes serialized by rosbags' Jazzy typestore, then read back with rosbags' AnyReader, with
mcap + mcap_ros2, and with the project's own reader; counts, times and decoded values must agree
with what was written.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosHistory, QosReliability
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_typestore

from delay_tools.bags.reader import (
    mcap_files,
    read_manifest,
    read_messages,
    read_metadata_records,
    topic_counts,
    topic_types,
)
from delay_tools.bags.writer import DEFAULT_QOS_YAML, MANIFEST_NAME, BagWriter, qos_yaml
from delay_tools.errors import BagError

JS = 'sensor_msgs/msg/JointState'
CLOCK = 'rosgraph_msgs/msg/Clock'
NAMES = ['joint1', 'joint2']
N_TICKS = 300
T0_NS = 1_000_000_000  # sim time of tick 0
DT_NS = 1_000_000  # 1 kHz
DELAY_TICKS = 5
RECV_LAG_NS = 20_000  # receive time minus stamp

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types


def _time(ns: int) -> Any:  # a rosbags message object
    return T['builtin_interfaces/msg/Time'](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def joint_state_cdr(
    stamp_ns: int,
    position: list[float],
    velocity: list[float],
    effort: list[float],
) -> bytes:
    """Serialize a JointState of joint1, joint2 with rosbags (the wire layout)."""
    msg = T[JS](
        header=T['std_msgs/msg/Header'](stamp=_time(stamp_ns), frame_id=''),
        name=list(NAMES),
        position=np.array(position, dtype=np.float64),
        velocity=np.array(velocity, dtype=np.float64),
        effort=np.array(effort, dtype=np.float64),
    )
    return bytes(TS.serialize_cdr(msg, JS))


def clock_cdr(stamp_ns: int) -> bytes:
    """Serialize a rosgraph_msgs/Clock."""
    return bytes(TS.serialize_cdr(T[CLOCK](clock=_time(stamp_ns)), CLOCK))


@dataclass(frozen=True)
class Sent:
    """One message as written: where, when, its bytes and the values it carries."""

    topic: str
    msgtype: str
    log_time: int
    publish_time: int
    data: bytes
    stamp_ns: int
    position: tuple[float, ...] = ()
    velocity: tuple[float, ...] = ()
    effort: tuple[float, ...] = ()


def _state(k: int) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    # Values that are exact in binary and distinct per tick and joint.
    return (
        (0.5 + k / 64, -0.25 - k / 128),
        (k / 32, -k / 16),
        (0.125 * k, -0.0625 * k),
    )


MANIFEST = {
    'scenario': 'arm2dof_lmi',
    'delay_model': 'constant d=0.005 s',
    'seed': '12345',
    'gains_sha256': 'ab' * 32,
    'note': 'unicode ok: τ = Jᵀ(q)…',
}


def write_loop_bag(path: Path, **writer_options: object) -> list[Sent]:
    """Write a lockstep-shaped run: clock, state, delayed state, command per tick."""
    sent: list[Sent] = []
    with BagWriter(path, **writer_options) as bag:  # type: ignore[arg-type]
        bag.add_topic('/clock', CLOCK)
        bag.add_topic('/joint_states', JS)
        bag.add_topic('/joint_states/delayed', JS)
        bag.add_topic(
            '/joint_command', JS, offered_qos_profiles=qos_yaml(history='keep_all', depth=0)
        )
        bag.add_metadata(MANIFEST_NAME, MANIFEST)
        bag.set_custom_data('delay_loop.scenario', 'arm2dof_lmi')
        for k in range(N_TICKS):
            t = T0_NS + k * DT_NS
            recv = t + RECV_LAG_NS
            data = clock_cdr(t)
            bag.write('/clock', data, recv)
            sent.append(Sent('/clock', CLOCK, recv, recv, data, t))

            pos, vel, eff = _state(k)
            data = joint_state_cdr(t, list(pos), list(vel), list(eff))
            bag.write('/joint_states', data, recv + 1, t)
            sent.append(Sent('/joint_states', JS, recv + 1, t, data, t, pos, vel, eff))

            j = max(k - DELAY_TICKS, 0)  # the relay releases the sample of tick k - d
            tj = T0_NS + j * DT_NS
            pos, vel, eff = _state(j)
            data = joint_state_cdr(tj, list(pos), list(vel), list(eff))
            bag.write('/joint_states/delayed', data, recv + 2, tj)
            sent.append(Sent('/joint_states/delayed', JS, recv + 2, tj, data, tj, pos, vel, eff))

            cmd = (-1.5 * k, 0.75 * k)
            data = joint_state_cdr(t, [], [], list(cmd))
            bag.write('/joint_command', data, recv + 3, t)
            sent.append(Sent('/joint_command', JS, recv + 3, t, data, t, effort=cmd))
        assert bag.message_counts == {
            '/clock': N_TICKS,
            '/joint_states': N_TICKS,
            '/joint_states/delayed': N_TICKS,
            '/joint_command': N_TICKS,
        }
    return sent


@pytest.fixture(scope='module')
def loop_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Sent]]:
    """Write the reference bag once, in small chunks so that the file has several."""
    path = tmp_path_factory.mktemp('bags') / 'run1'
    sent = write_loop_bag(path, chunk_size=16 * 1024)
    return path, sent


def _by_topic(sent: list[Sent]) -> dict[str, list[Sent]]:
    out: dict[str, list[Sent]] = {}
    for s in sent:
        out.setdefault(s.topic, []).append(s)
    return out


def _stamp_ns(stamp: Any) -> int:  # builtin_interfaces/Time of either reader
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _check_values(expected: Sent, decoded: Any) -> None:  # either reader's
    """Compare a decoded message (rosbags or mcap_ros2 object) with what was written."""
    if expected.msgtype == CLOCK:
        assert _stamp_ns(decoded.clock) == expected.stamp_ns
        return
    assert _stamp_ns(decoded.header.stamp) == expected.stamp_ns
    assert list(decoded.name) == NAMES
    assert tuple(decoded.position) == expected.position
    assert tuple(decoded.velocity) == expected.velocity
    assert tuple(decoded.effort) == expected.effort


def test_layout_and_bytes_unchanged(loop_bag: tuple[Path, list[Sent]]) -> None:
    path, sent = loop_bag
    assert sorted(p.name for p in path.iterdir()) == ['metadata.yaml', 'run1_0.mcap']
    assert mcap_files(path) == [path / 'run1_0.mcap']
    got = list(read_messages(path))
    assert len(got) == len(sent)
    # Written in log-time order, so the order is the same; the CDR bytes are unchanged.
    for msg, exp in zip(got, sent, strict=True):
        assert (msg.topic, msg.msgtype, msg.log_time_ns, msg.publish_time_ns) == (
            exp.topic,
            exp.msgtype,
            exp.log_time,
            exp.publish_time,
        )
        assert msg.data == exp.data
    # A lone .mcap file reads the same.
    assert list(read_messages(path / 'run1_0.mcap')) == got
    only = list(read_messages(path, topics=['/joint_command']))
    assert [m.data for m in only] == [s.data for s in sent if s.topic == '/joint_command']


def test_rosbags_anyreader(loop_bag: tuple[Path, list[Sent]]) -> None:
    path, sent = loop_bag
    expected = _by_topic(sent)
    with AnyReader([path], default_typestore=TS) as reader:
        assert {t: i.msgtype for t, i in reader.topics.items()} == {
            '/clock': CLOCK,
            '/joint_states': JS,
            '/joint_states/delayed': JS,
            '/joint_command': JS,
        }
        assert {t: i.msgcount for t, i in reader.topics.items()} == {
            t: len(v) for t, v in expected.items()
        }
        assert reader.message_count == len(sent)
        assert reader.start_time == sent[0].log_time
        assert reader.end_time == sent[-1].log_time + 1  # rosbags: end is exclusive

        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}  # type: ignore[union-attr]
        (state_qos,) = qos['/joint_states']
        assert state_qos.reliability == QosReliability.RELIABLE
        assert state_qos.durability == QosDurability.VOLATILE
        assert state_qos.history == QosHistory.KEEP_LAST
        assert state_qos.depth == 1000
        assert qos['/joint_command'][0].history == QosHistory.KEEP_ALL
        assert {c.topic: c.digest for c in reader.connections}['/joint_states'] == (
            TS.hash_rihs01(JS)
        )

        seen: dict[str, list[Sent]] = {t: [] for t in expected}
        for conn, timestamp, raw in reader.messages():
            index = len(seen[conn.topic])
            exp = expected[conn.topic][index]
            assert timestamp == exp.log_time
            assert bytes(raw) == exp.data
            _check_values(exp, reader.deserialize(raw, conn.msgtype))
            seen[conn.topic].append(exp)
        assert {t: len(v) for t, v in seen.items()} == {t: len(v) for t, v in expected.items()}


def test_mcap_ros2_reader(loop_bag: tuple[Path, list[Sent]]) -> None:
    path, sent = loop_bag
    expected = _by_topic(sent)
    with (path / 'run1_0.mcap').open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary is not None
        assert summary.statistics is not None
        assert summary.statistics.message_count == len(sent)
        assert summary.statistics.chunk_count > 1  # small chunk_size: several chunks
        assert {s.name for s in summary.schemas.values()} == {CLOCK, JS}  # one schema per type
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        channels = {c.topic: c for c in summary.channels.values()}
        assert set(channels) == set(expected)
        for topic, channel in channels.items():
            assert channel.message_encoding == 'cdr'
            assert summary.schemas[channel.schema_id].name == expected[topic][0].msgtype
            assert summary.statistics.channel_message_counts[channel.id] == len(expected[topic])
            type_hash = TS.hash_rihs01(expected[topic][0].msgtype)
            assert channel.metadata['topic_type_hash'] == type_hash
        assert channels['/joint_states'].metadata['offered_qos_profiles'] == DEFAULT_QOS_YAML
        assert channels['/joint_command'].metadata['offered_qos_profiles'] == qos_yaml(
            history='keep_all', depth=0
        )

        seen: dict[str, int] = {t: 0 for t in expected}
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            index = seen[channel.topic]
            exp = expected[channel.topic][index]
            assert schema is not None
            assert schema.name == exp.msgtype
            assert message.log_time == exp.log_time
            assert message.publish_time == exp.publish_time
            assert message.sequence == index  # per-channel counter
            assert message.data == exp.data
            _check_values(exp, decoded)
            seen[channel.topic] += 1
        assert seen == {t: len(v) for t, v in expected.items()}


def test_metadata_yaml(loop_bag: tuple[Path, list[Sent]]) -> None:
    path, sent = loop_bag
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['compression_format'] == ''
    assert info['compression_mode'] == ''
    assert info['relative_file_paths'] == ['run1_0.mcap']
    assert (path / info['relative_file_paths'][0]).is_file()
    start = min(s.log_time for s in sent)
    duration = max(s.log_time for s in sent) - start
    assert info['message_count'] == len(sent)
    assert info['starting_time'] == {'nanoseconds_since_epoch': start}
    assert info['duration'] == {'nanoseconds': duration}
    assert info['files'] == [
        {
            'path': 'run1_0.mcap',
            'starting_time': {'nanoseconds_since_epoch': start},
            'duration': {'nanoseconds': duration},
            'message_count': len(sent),
        }
    ]
    assert info['custom_data'] == {'delay_loop.scenario': 'arm2dof_lmi'}

    per_topic = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    file_counts = topic_counts(path)
    assert {name: t['message_count'] for name, t in per_topic.items()} == file_counts
    assert file_counts == {t: len(v) for t, v in _by_topic(sent).items()}
    assert topic_types(path) == {t: v[0].msgtype for t, v in _by_topic(sent).items()}
    for name, t in per_topic.items():
        meta = t['topic_metadata']
        assert meta['serialization_format'] == 'cdr'
        assert meta['type'] == topic_types(path)[name]
        assert meta['type_description_hash'] == TS.hash_rihs01(meta['type'])
        # v9 stores the profiles as a YAML list (not a string), as Jazzy does.
        assert isinstance(meta['offered_qos_profiles'], list)
    assert per_topic['/clock']['topic_metadata']['offered_qos_profiles'] == yaml.safe_load(
        DEFAULT_QOS_YAML
    )

    # rosbag2's MCAP plugin mirrors metadata.yaml into a 'rosbag2' metadata record.
    records = read_metadata_records(path)
    assert yaml.safe_load(records['rosbag2']['serialized_metadata']) == info


def test_manifest_round_trip(loop_bag: tuple[Path, list[Sent]], tmp_path: Path) -> None:
    path, _ = loop_bag
    assert read_manifest(path) == MANIFEST
    assert read_manifest(path / 'run1_0.mcap') == MANIFEST
    with (path / 'run1_0.mcap').open('rb') as stream:
        records = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}
    assert records[MANIFEST_NAME] == MANIFEST

    with BagWriter(tmp_path / 'plain') as bag:
        bag.add_topic('/clock', CLOCK)
        bag.write('/clock', clock_cdr(5), 5)
    assert read_manifest(tmp_path / 'plain') is None


@pytest.mark.parametrize('compression', ['lz4', 'none'])
def test_other_compressions_read_back(tmp_path: Path, compression: str) -> None:
    path = tmp_path / f'bag_{compression}'
    with BagWriter(path, compression=compression, chunk_size=2048) as bag:
        bag.add_topic('/clock', CLOCK)
        for k in range(50):
            bag.write('/clock', clock_cdr(T0_NS + k * DT_NS), T0_NS + k * DT_NS)
    with (path / f'bag_{compression}_0.mcap').open('rb') as stream:
        summary = make_reader(stream).get_summary()
        assert summary is not None
        assert {c.compression for c in summary.chunk_indexes} == {
            '' if compression == 'none' else compression
        }
    with AnyReader([path], default_typestore=TS) as reader:
        stamps = [
            _stamp_ns(reader.deserialize(raw, conn.msgtype).clock)  # type: ignore[attr-defined]
            for conn, _, raw in reader.messages()
        ]
    assert stamps == [T0_NS + k * DT_NS for k in range(50)]


def test_read_messages_sorts_by_log_time(tmp_path: Path) -> None:
    path = tmp_path / 'unordered'
    with BagWriter(path) as bag:
        bag.add_topic('/a', CLOCK)
        bag.add_topic('/b', CLOCK)
        for t in (30, 10, 20):
            bag.write('/a', clock_cdr(t), t)
        bag.write('/b', clock_cdr(15), 15)
        bag.write('/b', clock_cdr(10), 10)  # same log time as /a's: keeps file order
    got = [(m.topic, m.log_time_ns) for m in read_messages(path)]
    assert got == [('/a', 10), ('/b', 10), ('/b', 15), ('/a', 20), ('/a', 30)]
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['starting_time']['nanoseconds_since_epoch'] == 10
    assert info['duration']['nanoseconds'] == 20


def test_overwrite_refused_and_allowed(tmp_path: Path) -> None:
    path = tmp_path / 'run'
    write_loop_bag(path)
    before = (path / 'run_0.mcap').read_bytes()
    with pytest.raises(BagError, match='not empty'):
        BagWriter(path)
    assert (path / 'run_0.mcap').read_bytes() == before  # untouched

    (path / 'stray.txt').write_text('old run')  # not a bag of ours any more: never replaced
    with pytest.raises(BagError, match='not a bag this project wrote'):
        BagWriter(path, overwrite=True)
    assert (path / 'stray.txt').read_text() == 'old run'
    (path / 'stray.txt').unlink()
    with BagWriter(path, overwrite=True) as bag:
        bag.add_topic('/clock', CLOCK)
        bag.write('/clock', clock_cdr(7), 7)
    assert sorted(p.name for p in path.iterdir()) == ['metadata.yaml', 'run_0.mcap']
    assert topic_counts(path) == {'/clock': 1}

    empty = tmp_path / 'empty'
    empty.mkdir()
    BagWriter(empty).close()  # an empty directory is fine
    assert topic_counts(empty) == {}

    afile = tmp_path / 'afile'
    afile.write_text('x')
    with pytest.raises(BagError, match='not a directory'):
        BagWriter(afile, overwrite=True)


def test_errors_name_the_problem(tmp_path: Path) -> None:
    bag = BagWriter(tmp_path / 'errs')
    with pytest.raises(BagError, match='foo_msgs/msg/Bar'):
        bag.add_topic('/x', 'foo_msgs/msg/Bar')
    bag.add_topic('/joint_states', JS)
    bag.add_topic('/joint_states', JS)  # same type again: no-op
    with pytest.raises(BagError, match=r"'/joint_states'.*sensor_msgs/msg/JointState"):
        bag.add_topic('/joint_states', CLOCK)
    with pytest.raises(BagError, match="'/nope'"):
        bag.write('/nope', b'\x00\x01\x00\x00', 1)
    with pytest.raises(BagError, match='out of range'):
        bag.write('/joint_states', joint_state_cdr(0, [0, 0], [0, 0], [0, 0]), -1)
    with pytest.raises(BagError, match='reserved'):
        bag.add_metadata('rosbag2', {})
    with pytest.raises(BagError, match='str'):
        bag.add_metadata(MANIFEST_NAME, {'seed': 3})  # type: ignore[dict-item]
    with pytest.raises(BagError, match='compression'):
        BagWriter(tmp_path / 'c', compression='gzip')
    with pytest.raises(BagError, match='depth'):
        qos_yaml(depth=-1)
    with pytest.raises(BagError, match='reliability'):
        qos_yaml(reliability='sometimes')

    bag.write('/joint_states', joint_state_cdr(0, [1, 2], [3, 4], [5, 6]), 9)
    bag.close()
    bag.close()  # idempotent
    assert bag.closed
    with pytest.raises(BagError, match='closed'):
        bag.write('/joint_states', b'', 10)
    with pytest.raises(BagError, match='closed'):
        bag.add_topic('/clock', CLOCK)
    assert topic_counts(tmp_path / 'errs') == {'/joint_states': 1}


def test_exception_in_with_leaves_readable_bag(tmp_path: Path) -> None:
    path = tmp_path / 'crashed'

    class Boom(RuntimeError):
        pass

    with pytest.raises(Boom), BagWriter(path) as bag:
        bag.add_topic('/joint_states', JS)
        for k in range(10):
            pos, vel, eff = _state(k)
            bag.write('/joint_states', joint_state_cdr(k, list(pos), list(vel), list(eff)), k)
        raise Boom

    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == 10
    with AnyReader([path], default_typestore=TS) as reader:
        positions = [
            tuple(reader.deserialize(raw, conn.msgtype).position)  # type: ignore[attr-defined]
            for conn, _, raw in reader.messages()
        ]
    assert positions == [_state(k)[0] for k in range(10)]


def test_qos_yaml_parses_like_rosbag2(tmp_path: Path) -> None:
    (profile,) = parse_qos(
        qos_yaml(reliability='best_effort', durability='transient_local', depth=7)
    )
    assert profile.reliability == QosReliability.BEST_EFFORT
    assert profile.durability == QosDurability.TRANSIENT_LOCAL
    assert profile.history == QosHistory.KEEP_LAST
    assert profile.depth == 7
    assert profile.deadline.sec == 9223372036
    assert profile.deadline.nsec == 854775807
    assert not profile.avoid_ros_namespace_conventions
    assert DEFAULT_QOS_YAML.startswith('- history: keep_last\n  depth: 1000\n')
    assert not DEFAULT_QOS_YAML.endswith('\n')  # as yaml-cpp's Dump leaves it

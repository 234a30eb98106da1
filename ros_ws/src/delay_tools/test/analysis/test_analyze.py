"""Offline analysis of recorded runs: bags with known content -> hand-computed metrics.

Every bag here is written from hand-made values (serialised by rosbags, an encoder independent of
the project's decoders) by the project's BagWriter, by rosbags' own rosbag2 Writer (MCAP and
sqlite3 storage) or by the plain mcap Writer (unchunked, unindexed, lz4), and read back by
``load_signals`` / ``analyze``; the expected numbers are computed in plain Python below.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as RosbagsWriter
from rosbags.typesys import Stores, get_typestore

from delay_tools.analysis.analyze import analyze, analyze_bag, parse_window
from delay_tools.analysis.summary import format_summary, summarize
from delay_tools.bags import signals as signals_module
from delay_tools.bags.cdr import decode_clock, decode_diagnostic_array, decode_joint_state
from delay_tools.bags.signals import load_signals
from delay_tools.bags.writer import MANIFEST_NAME, BagWriter
from delay_tools.cli.analyze import add_parsers, main, manifest_differences
from delay_tools.errors import BagError

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
JS = 'sensor_msgs/msg/JointState'
CLOCK = 'rosgraph_msgs/msg/Clock'
DIAG = 'diagnostic_msgs/msg/DiagnosticArray'
NAMES = ('joint1', 'joint2')
DT_NS = 10_000_000  # 10 ms ticks
WALL0 = 1_800_000_000_000_000_000
TOPICS = {'/clock': CLOCK, '/joint_states': JS, '/joint_states/delayed': JS,
          '/joint_command': JS, '/reference': JS, '/diagnostics': DIAG}


# ---------------------------------------------------------------------------------- encoders


def _time(ns: int) -> Any:
    return T['builtin_interfaces/msg/Time'](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def js_cdr(stamp_ns: int, names: Any, position: Any, velocity: Any, effort: Any, *,
           frame_id: str = '', little_endian: bool = True) -> bytes:
    msg = T[JS](header=T['std_msgs/msg/Header'](stamp=_time(stamp_ns), frame_id=frame_id),
                name=list(names), position=np.array(position, dtype=np.float64),
                velocity=np.array(velocity, dtype=np.float64),
                effort=np.array(effort, dtype=np.float64))
    return bytes(TS.serialize_cdr(msg, JS, little_endian=little_endian))


def clock_cdr(stamp_ns: int) -> bytes:
    return bytes(TS.serialize_cdr(T[CLOCK](clock=_time(stamp_ns)), CLOCK))


def diag_cdr(stamp_ns: int, statuses: list[tuple[int, str, str, str, dict[str, str]]]) -> bytes:
    kv = T['diagnostic_msgs/msg/KeyValue']
    msg = T[DIAG](header=T['std_msgs/msg/Header'](stamp=_time(stamp_ns), frame_id=''),
                  status=[T['diagnostic_msgs/msg/DiagnosticStatus'](
                      level=level, name=name, message=message, hardware_id=hw,
                      values=[kv(key=k, value=v) for k, v in values.items()])
                      for level, name, message, hw, values in statuses])
    return bytes(TS.serialize_cdr(msg, DIAG))


# ---------------------------------------------------------------------------------- the run


def e1(k: int) -> float:  # tracking error of joint1, rad
    return 0.25 if k < 20 else 0.125 * (-1) ** k


def e2(k: int) -> float:
    return -0.5 if k < 10 else 0.0625


def u1(k: int) -> float:  # applied effort, N m (limit 2)
    return 2.0 if k % 10 == 0 else 1.0


def u2(k: int) -> float:  # (limit 3)
    return -3.0 if 50 <= k < 60 else 0.5


@dataclass
class Spec:
    """A lockstep-shaped run of hand-made values."""

    ticks: int = 101
    delay_ticks: int = 3
    e: tuple[Callable[[int], float], Callable[[int], float]] = (e1, e2)
    u: tuple[Callable[[int], float], Callable[[int], float]] = (u1, u2)
    nan_at: int | None = None
    released: list[int] | None = None  # release sequence (tick of the stamp) on the delayed topic
    manifest: dict[str, Any] | None = field(default_factory=lambda: {
        'scenario': {'controller': 'computed_torque', 'delay': 0.03, 'duration': 1.0,
                     'rate_hz': 100.0, 'effort_limit': [2.0, 3.0]},
        'delay_model': {'kind': 'constant', 'delay': 0.03}, 'mode': 'lockstep',
        'created_unix_ns': '1'})
    stall_after: int = 70  # a 50 ms wall-clock gap before this tick

    def q(self, k: int) -> tuple[float, float]:
        q2 = float('nan') if k == self.nan_at else -k / 128
        return (k / 64, q2)

    def release(self, k: int) -> int:
        if self.released is not None:
            return self.released[k]
        return max(k - self.delay_ticks, 0)

    def log(self, k: int) -> int:
        return WALL0 + k * 1_000_000 + (50_000_000 if k >= self.stall_after else 0)


def messages(spec: Spec) -> list[tuple[str, int, int, bytes]]:
    """(topic, log_time, publish_time, cdr) of the whole run, in receive order."""
    out = []
    for k in range(spec.ticks):
        s = k * DT_NS
        log = spec.log(k)
        q = spec.q(k)
        qr = tuple(qi - ei(k) for qi, ei in zip(q, spec.e))
        out.append(('/clock', log - 100, log - 100, clock_cdr(s)))
        out.append(('/joint_states', log, s, js_cdr(s, NAMES, q, (0.5, -0.5),
                                                    (spec.u[0](k), spec.u[1](k)))))
        j = spec.release(k)
        out.append(('/joint_states/delayed', log + 200_000, s,
                    js_cdr(j * DT_NS, NAMES, spec.q(j), (0.5, -0.5),
                           (spec.u[0](j), spec.u[1](j)))))
        out.append(('/joint_command', log + 300_000, s, js_cdr(s, NAMES, (), (), (4.0, -6.0))))
        out.append(('/reference', log + 400_000, s, js_cdr(s, NAMES, qr, (1.0, 2.0), (0.0, 0.0))))
    last = (spec.ticks - 1) * DT_NS
    out.append(('/diagnostics', spec.log(spec.ticks - 1) + 500_000, last, diag_cdr(last, [
        (0, 'plant', 'finished', 'sim', {'ticks_published': str(spec.ticks),
                                         'commands_rejected': '0', 'wall_seconds': '0.500000',
                                         'sim_seconds': f'{last / 1e9:.9f}'})])))
    return out


def manifest_record(spec: Spec) -> dict[str, str]:
    assert spec.manifest is not None
    return {k: v if isinstance(v, str) else json.dumps(v) for k, v in spec.manifest.items()}


def write_bag(path: Path, spec: Spec | None = None, **options: Any) -> Path:
    spec = spec or Spec()
    with BagWriter(path, **options) as bag:
        for topic, msgtype in TOPICS.items():
            bag.add_topic(topic, msgtype)
        if spec.manifest is not None:
            bag.add_metadata(MANIFEST_NAME, manifest_record(spec))
        for topic, log, pub, data in messages(spec):
            bag.write(topic, data, log, pub)
    return path


def write_rosbags_bag(path: Path, storage: StoragePlugin, spec: Spec | None = None) -> Path:
    spec = spec or Spec()
    with RosbagsWriter(path, version=9, storage_plugin=storage) as bag:
        conns = {t: bag.add_connection(t, m, typestore=TS) for t, m in TOPICS.items()}
        for topic, log, _pub, data in messages(spec):
            bag.write(conns[topic], log, data)
    return path


def write_plain_mcap(path: Path, spec: Spec | None = None, **options: Any) -> Path:
    """A lone .mcap written by the mcap library itself with the given Writer options."""
    spec = spec or Spec()
    with path.open('wb') as stream:
        writer = McapWriter(stream, **options)
        writer.start(profile='ros2', library='test')
        schemas: dict[str, int] = {}
        channels = {}
        for topic, msgtype in TOPICS.items():
            if msgtype not in schemas:
                msgdef, _ = TS.generate_msgdef(msgtype, ros_version=2)
                schemas[msgtype] = writer.register_schema(msgtype, 'ros2msg', msgdef.encode())
            channels[topic] = writer.register_channel(topic, 'cdr', schemas[msgtype])
        if spec.manifest is not None:
            writer.add_metadata(MANIFEST_NAME, manifest_record(spec))
        for seq, (topic, log, pub, data) in enumerate(messages(spec)):
            writer.add_message(channels[topic], log, data, pub, seq)
        writer.finish()
    return path


@pytest.fixture(scope='module')
def run_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_bag(tmp_path_factory.mktemp('bags') / 'hand_made', chunk_size=8 * 1024)


# ---------------------------------------------------------------------------------- expected


def rms(values: list[float]) -> float:
    return math.sqrt(sum(v * v for v in values) / len(values))


def expected_joints(spec: Spec) -> dict[str, dict[str, float]]:
    ks = range(spec.ticks)
    final = [k for k in ks if k * DT_NS >= (spec.ticks - 1) * DT_NS * 0.8]
    out = {}
    for j, name in enumerate(NAMES):
        err = [spec.e[j](k) for k in ks]
        eff = [spec.u[j](k) for k in ks]
        limit = (2.0, 3.0)[j]
        out[name] = {'rms_error': rms(err), 'max_error': max(abs(v) for v in err),
                     'final_rms_error': rms([spec.e[j](k) for k in final]),
                     'effort_rms': rms(eff), 'effort_peak': max(abs(v) for v in eff),
                     'saturation_time': sum(abs(v) >= limit for v in eff) * DT_NS / 1e9}
    return out


# ---------------------------------------------------------------------------------- decoders


def test_decoders_equal_rosbags_deserialize_cdr() -> None:
    rng = np.random.default_rng(5)
    for i in range(300):
        n = int(rng.integers(0, 5))
        names = [''.join(chr(97 + int(c)) for c in rng.integers(0, 26, int(rng.integers(0, 9))))
                 for _ in range(n)]
        arrays = [rng.normal(size=n if rng.random() < 0.7 else int(rng.integers(0, 4)))
                  for _ in range(3)]
        frame = 'f' * int(rng.integers(0, 7))
        stamp = int(rng.integers(-(2**31), 2**31)) * 1_000_000_000 + int(rng.integers(0, 10**9))
        data = js_cdr(stamp, names, *arrays, frame_id=frame, little_endian=bool(i % 2))
        ref = TS.deserialize_cdr(data, JS)
        got = decode_joint_state(data)
        assert got['stamp_ns'] == ref.header.stamp.sec * 1_000_000_000 + ref.header.stamp.nanosec
        assert got['frame_id'] == ref.header.frame_id
        assert list(got['name']) == list(ref.name)
        for key in ('position', 'velocity', 'effort'):
            np.testing.assert_array_equal(got[key], getattr(ref, key))
    assert decode_clock(clock_cdr(12_345_678_901)) == 12_345_678_901
    statuses = [(2, 'plant', 'stopped: τ', 'sim', {'a': '1', 'long key': 'x' * 13}),
                (0, 'relay', '', '', {})]
    stamp, got_st = decode_diagnostic_array(diag_cdr(7_000_000_001, statuses))
    ref = TS.deserialize_cdr(diag_cdr(7_000_000_001, statuses), DIAG)
    assert stamp == 7_000_000_001
    assert [(s['level'], s['name'], s['message'], s['hardware_id'], s['values'])
            for s in got_st] == [(int(s.level), s.name, s.message, s.hardware_id,
                                  {kv.key: kv.value for kv in s.values}) for s in ref.status]
    with pytest.raises(ValueError, match='encapsulation'):
        decode_joint_state(b'\x07\x07\x00\x00' + bytes(20))
    with pytest.raises(ValueError, match='ends'):
        decode_joint_state(js_cdr(0, NAMES, (1.0, 2.0), (), ())[:-3])


def test_vectorised_decoding_of_mixed_layouts_equals_rosbags(tmp_path: Path) -> None:
    """One topic whose messages differ in frame_id, missing fields, byte order and padding."""
    rng = np.random.default_rng(7)
    names5 = ('a', 'bb', 'ccc', 'dddd', 'eeeee')
    path = tmp_path / 'mixed'
    written = []
    with BagWriter(path, chunk_size=4096) as bag:
        bag.add_topic('/joint_states', JS)
        bag.add_topic('/five', JS)
        for k in range(400):
            pos = rng.normal(size=2)
            vel = rng.normal(size=2) if k % 3 else ()
            frame = ('', 'base', 'world_frame')[k % 3 if k % 7 else 0]
            data = js_cdr(k * 1000, NAMES, pos, vel, (k, -k), frame_id=frame,
                          little_endian=k % 5 != 0)
            if frame == '' and k % 5:  # padding after the frame_id's NUL: never looked at
                data = data[:17] + b'\xff\xff\xff' + data[20:]
            bag.write('/joint_states', data, k)
            written.append(data)
            bag.write('/five', js_cdr(k, names5, rng.normal(size=5), (), rng.normal(size=5)),
                      k)
    signals = load_signals(path)
    with AnyReader([path], default_typestore=TS) as reader:
        decoded: dict[str, list[Any]] = {}
        for conn, _, raw in reader.messages():
            decoded.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    for topic, msgs in decoded.items():
        series = signals.series[topic]
        assert series.names == tuple(msgs[0].name)
        n = len(series.names)
        for key in ('position', 'velocity', 'effort'):
            expected = np.array([getattr(m, key) if len(getattr(m, key)) == n
                                 else np.full(n, np.nan) for m in msgs])
            np.testing.assert_array_equal(getattr(series, key), expected)
        np.testing.assert_array_equal(
            series.stamp_ns, [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs])
    assert signals.counts == {'/joint_states': 400, '/five': 400}


def test_joint_names_changing_mid_topic_is_an_error(tmp_path: Path) -> None:
    with BagWriter(tmp_path / 'names') as bag:
        bag.add_topic('/joint_states', JS)
        bag.write('/joint_states', js_cdr(0, NAMES, (0, 0), (0, 0), (0, 0)), 1)
        bag.write('/joint_states', js_cdr(1, NAMES[::-1], (0, 0), (0, 0), (0, 0)), 2)
    with pytest.raises(BagError, match='joint names change'):
        load_signals(tmp_path / 'names')


# ---------------------------------------------------------------------------------- metrics


def test_metrics_equal_hand_computed_values(run_bag: Path) -> None:
    result = analyze_bag(run_bag).summary
    expected = expected_joints(Spec())
    for name, row in expected.items():
        got = result['joints'][name]
        for key, value in row.items():
            assert got[key] == pytest.approx(value, rel=1e-12, abs=1e-15), (name, key)
        assert got['effort_limit'] == (2.0, 3.0)[NAMES.index(name)]
        assert got['command_peak'] == (4.0, 6.0)[NAMES.index(name)]
    assert result['joints']['joint1']['saturation_time'] == pytest.approx(0.11)
    assert result['joints']['joint2']['saturation_time'] == pytest.approx(0.10)
    loop = result['loop']
    assert (loop['ticks'], loop['dt'], loop['realtime_factor']) == (101, 0.01, 2.0)
    assert loop['steps_per_second'] == 202.0
    assert loop['stalls']['count'] == 1
    assert loop['stalls']['longest_gap_s'] == pytest.approx(0.051)
    assert loop['missing_ticks'] == 0
    assert loop['plant_status'] == 'finished'
    assert result['verdict']['verdict'] == 'stable', result['verdict']


def test_windows(run_bag: Path) -> None:
    spec = Spec()
    result = analyze_bag(run_bag, windows=[parse_window('0.2:0.6'), parse_window(':0.1')])
    win, head = result.summary['windows']
    assert (win['window'], win['start'], win['end'], win['samples']) == ('0.2:0.6', 0.2, 0.6, 41)
    ks = range(20, 61)
    final = [k for k in ks if k >= 52]  # last 20 % of 0.2 .. 0.6 s: t >= 0.52 s
    assert win['joints']['joint1']['rms_error'] == pytest.approx(rms([e1(k) for k in ks]))
    assert win['joints']['joint2']['final_rms_error'] == pytest.approx(
        rms([e2(k) for k in final]))
    assert win['joints']['joint2']['saturation_time'] == pytest.approx(0.10)
    assert win['joints']['joint1']['effort_peak'] == 2.0
    assert head['samples'] == 11
    assert head['joints']['joint2']['max_error'] == 0.5
    assert spec.ticks == result.summary['loop']['ticks']
    with pytest.raises(ValueError, match='START:END'):
        parse_window('3')
    with pytest.raises(ValueError, match='before'):
        parse_window('5:2')
    with pytest.raises(ValueError, match='number'):
        parse_window('a:2')


@pytest.mark.parametrize(('spec', 'pattern'), [
    (Spec(e=(lambda k: 0.01 * 1.05 ** k, e2)), r'joint1 \|e\| reaches 1.3.* above the 1 rad'),
    (Spec(e=(lambda k: 0.001 * 1.03 ** k, e2)), 'joint1 error envelope grows'),
    (Spec(nan_at=90), 'non-finite position of joint2 at t = 0.9 s'),
])
def test_unstable_verdicts_state_the_reason(tmp_path: Path, spec: Spec, pattern: str) -> None:
    verdict = analyze_bag(write_bag(tmp_path / 'bad', spec)).summary['verdict']
    assert verdict['verdict'] == 'unstable'
    assert re.search(pattern, verdict['reason']), verdict['reason']


# ---------------------------------------------------------------------------------- channel


def test_delays_equal_the_relays_delay_to_the_sample(run_bag: Path) -> None:
    delay = analyze_bag(run_bag).summary['delay']
    # 101 releases: ticks 0, 1, 2 repeat the first sample before it is due (initial history);
    # tick 3 releases it as due; every later tick k releases the sample of tick k - 3.
    assert delay['history_releases'] == 3
    assert delay['count'] == 98
    assert (delay['mean'], delay['p50'], delay['p95'], delay['max'], delay['min']) == \
        (0.03, 0.03, 0.03, 0.03, 0.03)
    assert (delay['dropped'], delay['in_flight'], delay['reorderings'], delay['repeats']) == \
        (0, 3, 0, 0)
    assert delay['expected'] == 0.03
    assert delay['matches_model'] is True
    assert delay['histogram']['counts'] == [98]
    assert delay['histogram']['edges'] == pytest.approx([0.025, 0.035])
    hop, receipt = delay['wall']['hop'], delay['wall']['receipt']
    assert (hop['mean'], hop['max'], hop['min']) == (0.0002, 0.0002, 0.0002)  # wall clock
    assert receipt['p50'] == pytest.approx(0.0032)  # 3 ticks of 1 ms wall + the 0.2 ms hop
    assert receipt['max'] == pytest.approx(0.0532)  # across the 50 ms stall


def test_drops_reorderings_and_repeats(tmp_path: Path) -> None:
    released = [0, 0, 0, 0, 0, 1, 2, 4, 3, 5, 5, 7, 8, 9, 10, 11, 12, 13, 14, 15]
    spec = Spec(ticks=20, released=released, stall_after=10**6)
    spec.manifest['delay_model'] = {'kind': 'constant', 'delay': 0.04}  # type: ignore[index]
    delay = analyze_bag(write_bag(tmp_path / 'chan', spec)).summary['delay']
    assert delay['history_releases'] == 4  # ticks 0..3; tick 4 releases sample 0 when due
    assert delay['repeats'] == 1  # sample 5 released twice
    assert delay['count'] == 15
    assert delay['reorderings'] == 1  # sample 3 after sample 4
    assert delay['dropped'] == 1  # sample 6 was due (6 + 4 <= 19) but never released
    assert delay['in_flight'] == 4  # samples 16..19 not due by the last tick
    ticks = [4, 4, 4, 3, 5, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4]
    assert delay['mean'] == pytest.approx(sum(ticks) / 15 * 0.01)
    assert (delay['min'], delay['max'], delay['p50']) == (0.03, 0.05, 0.04)
    assert delay['p95'] == pytest.approx(0.043)  # linear between 4 and 5 ticks at 13.3 / 14
    assert delay['matches_model'] is False
    assert delay['max_deviation'] == pytest.approx(0.01)


def test_realtime_runs_take_the_release_from_the_clock(tmp_path: Path) -> None:
    spec = Spec()
    spec.manifest['mode'] = 'realtime'  # type: ignore[index]
    delay = analyze_bag(write_bag(tmp_path / 'rt', spec)).summary['delay']
    assert delay['method'].startswith('approximate')
    assert (delay['mean'], delay['max'], delay['count']) == (0.03, 0.03, 98)


# ---------------------------------------------------------------------------------- other writers


@pytest.mark.parametrize('storage', [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_bag_from_rosbags_writer_is_read(tmp_path: Path, run_bag: Path,
                                         storage: StoragePlugin) -> None:
    bag = write_rosbags_bag(tmp_path / f'rosbags_{storage.name.lower()}', storage)
    ours = load_signals(run_bag)
    theirs = load_signals(bag)
    assert theirs.counts == ours.counts
    assert theirs.storage == ('mcap' if storage == StoragePlugin.MCAP else 'sqlite3')
    for topic, series in ours.series.items():
        other = theirs.series[topic]
        for key in ('stamp_ns', 'log_time_ns', 'position', 'velocity', 'effort'):
            np.testing.assert_array_equal(getattr(other, key), getattr(series, key))
    result = analyze(theirs).summary
    expected = expected_joints(Spec())
    for name, row in expected.items():
        assert result['joints'][name]['rms_error'] == pytest.approx(row['rms_error'])
        assert result['joints'][name]['saturation_time'] is None  # no manifest, no limit
    assert (result['delay']['mean'], result['delay']['max']) == (0.03, 0.03)
    assert result['delay']['model'] is None
    assert result['loop']['realtime_factor'] == 2.0


@pytest.mark.parametrize('options', [
    {'use_chunking': False},
    {'index_types': IndexType.NONE, 'chunk_size': 5000, 'compression': CompressionType.LZ4},
    {'compression': CompressionType.NONE, 'chunk_size': 3000},
])
def test_plain_mcap_files_are_read(tmp_path: Path, run_bag: Path, options: dict) -> None:
    mcap = write_plain_mcap(tmp_path / 'plain.mcap', **options)
    ours = load_signals(run_bag)
    theirs = load_signals(mcap)
    assert theirs.counts == ours.counts
    assert theirs.manifest() == ours.manifest()
    for topic, series in ours.series.items():
        np.testing.assert_array_equal(theirs.series[topic].position, series.position)
        np.testing.assert_array_equal(theirs.series[topic].publish_time_ns,
                                      series.publish_time_ns)
    np.testing.assert_array_equal(theirs.clock.stamp_ns, ours.clock.stamp_ns)


def test_lone_mcap_small_batches_and_compressions_agree(tmp_path: Path, run_bag: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    base = analyze_bag(run_bag).summary
    lone = analyze_bag(run_bag / f'{run_bag.name}_0.mcap').summary
    assert lone['joints'] == base['joints'] and lone['delay'] == base['delay']
    monkeypatch.setattr(signals_module, '_BATCH_BYTES', 1)  # decode after every chunk
    for compression in ('lz4', 'none'):
        bag = write_bag(tmp_path / compression, compression=compression, chunk_size=2048)
        other = analyze_bag(bag).summary
        assert other['joints'] == base['joints']
        assert other['delay'] == base['delay']


# ---------------------------------------------------------------------------------- bad bags


def test_truncated_and_corrupt_bags_give_a_clear_error(tmp_path: Path, run_bag: Path) -> None:
    bag = tmp_path / 'cut'
    shutil.copytree(run_bag, bag)
    mcap = bag / f'{run_bag.name}_0.mcap'
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) * 6 // 10])
    with pytest.raises(BagError, match='truncated'):
        load_signals(bag)
    mcap.write_bytes(data[:len(data) - 200])  # the footer and part of the summary cut off
    with pytest.raises(BagError, match='truncated|corrupt'):
        load_signals(bag)
    # A few flipped bytes inside the first chunk's compressed data.
    first_chunk = data.index(b'zstd') + 12 + 100
    broken = bytearray(data)
    broken[first_chunk:first_chunk + 8] = bytes(b ^ 0x5A for b in broken[first_chunk:
                                                                          first_chunk + 8])
    mcap.write_bytes(bytes(broken))
    with pytest.raises(BagError, match='corrupt|CRC|decompress'):
        load_signals(bag)
    mcap.write_bytes(b'not an mcap file at all' * 10)
    with pytest.raises(BagError, match='not an MCAP'):
        load_signals(bag)
    mcap.unlink()
    with pytest.raises(BagError, match='missing'):
        load_signals(bag)
    with pytest.raises(BagError, match='does not exist'):
        load_signals(tmp_path / 'nothing')


# ---------------------------------------------------------------------------------- plots


def test_plots_render_headless(tmp_path: Path, run_bag: Path) -> None:
    from PIL import Image

    from delay_tools.analysis.plots import write_compare_plots, write_plots

    analysis = analyze_bag(run_bag)
    files = write_plots(analysis, tmp_path / 'plots')
    assert sorted(files) == ['delay_histogram', 'effort', 'error', 'positions']
    for path in files.values():
        assert path.is_file() and path.stat().st_size > 15_000, path
        with Image.open(path) as image:
            assert image.size == (800, 500), path  # 8 in x 100 dpi; 2 joints x 2.5 in
            assert image.format == 'PNG'
    other = analyze_bag(write_bag(tmp_path / 'b', Spec(e=(e2, e1))))
    overlays = write_compare_plots([analysis, other], tmp_path / 'cmp')
    for path in overlays.values():
        assert path.name.startswith('compare_') and path.stat().st_size > 15_000
        with Image.open(path) as image:
            assert image.size == (800, 500)


# ---------------------------------------------------------------------------------- command line


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='python -m delay_tools')
    add_parsers(parser.add_subparsers(dest='command', required=True))
    return parser


def _cli(argv: list[str]) -> int:
    return main(_parser().parse_args(argv))


def test_cli_analyze_json_contract(run_bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _cli(['analyze', str(run_bag), '--json', '--window', '0.2:0.6']) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out['joints']) == set(NAMES)
    for row in out['joints'].values():
        assert {'rms_error', 'max_error', 'final_rms_error', 'effort_rms',
                'effort_peak'} <= set(row)
    assert {'mean', 'p50', 'p95', 'max', 'dropped'} <= set(out['delay'])
    assert {'ticks', 'dt', 'realtime_factor'} <= set(out['loop'])
    assert out['verdict']['verdict'] in ('stable', 'unstable') and out['verdict']['reason']
    assert out['delay']['mean'] == 0.03
    assert out['joints']['joint1']['rms_error'] == pytest.approx(
        expected_joints(Spec())['joint1']['rms_error'])
    assert out['windows'][0]['window'] == '0.2:0.6'


def test_cli_analyze_table_csv_report(tmp_path: Path, run_bag: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    assert _cli(['analyze', str(run_bag), '--csv', str(tmp_path / 'csv'),
                 '--report', str(tmp_path / 'rep')]) == 0
    captured = capsys.readouterr()
    assert 'joint1' in captured.out and 'verdict: STABLE' in captured.out
    assert 'WALL CLOCK' in captured.out
    table = np.genfromtxt(tmp_path / 'csv' / 'signals.csv', delimiter=',', names=True)
    assert len(table) == 101
    np.testing.assert_array_equal(table['e_joint1'], [e1(k) for k in range(101)])
    np.testing.assert_array_equal(table['stamp_ns'], np.arange(101) * DT_NS)
    delays = np.genfromtxt(tmp_path / 'csv' / 'delays.csv', delimiter=',', names=True)
    assert delays['delay_s'][delays['counted'] == 1].tolist() == [0.03] * 98
    assert delays['history'].sum() == 3
    report = (tmp_path / 'rep' / 'report.md').read_text()
    assert report.startswith('# Run report: hand_made')
    for name in ('positions', 'error', 'effort', 'delay_histogram'):
        assert f'({name}.png)' in report
        assert (tmp_path / 'rep' / f'{name}.png').is_file()
    assert '**stable**' in report


def test_cli_default_report_goes_beside_the_bag(tmp_path: Path, run_bag: Path) -> None:
    bag = tmp_path / 'beside'
    shutil.copytree(run_bag, bag)
    assert _cli(['analyze', str(bag), '--report']) == 0
    assert (tmp_path / 'beside_analysis' / 'report.md').is_file()


def test_cli_compare(tmp_path: Path, run_bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = Spec(delay_ticks=5)
    spec.manifest['scenario']['delay'] = 0.05  # type: ignore[index]
    spec.manifest['delay_model'] = {'kind': 'constant', 'delay': 0.05}  # type: ignore[index]
    spec.manifest['created_unix_ns'] = '2'  # type: ignore[index]
    other = write_bag(tmp_path / 'slower', spec)
    assert _cli(['compare', str(run_bag), str(other), '--json',
                 '--plots', str(tmp_path / 'p')]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r[0] for r in out['table']] == ['hand_made', 'slower']
    col = out['columns'].index('delay p50 [ms]')
    assert [r[col] for r in out['table']] == pytest.approx([30.0, 50.0])
    assert out['manifest_differences'] == {'scenario.delay': [0.03, 0.05],
                                           'delay_model.delay': [0.03, 0.05]}
    assert (tmp_path / 'p' / 'compare_positions.png').is_file()
    assert _cli(['compare', str(run_bag), str(other)]) == 0
    text = capsys.readouterr().out
    assert 'manifest differences:' in text and 'scenario.delay' in text
    assert manifest_differences([{'a': {'b': 1}}, {'a': {'b': 1}}]) == {}


def test_cli_errors_and_exit_codes(tmp_path: Path, run_bag: Path,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    # one rule: a bag that cannot be used (missing, corrupt, empty) exits 1
    assert _cli(['analyze', str(tmp_path / 'missing')]) == 1
    assert 'does not exist' in capsys.readouterr().err
    assert _cli(['compare', str(tmp_path / 'missing'), str(run_bag)]) == 1
    assert 'do not exist' in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        _parser().parse_args(['analyze', str(run_bag), '--window', '5:1'])
    assert exc.value.code == 2
    assert 'before' in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        _parser().parse_args(['analyze', str(run_bag), '--final-fraction', '0'])
    assert exc.value.code == 2
    assert _cli(['compare', str(run_bag)]) == 2
    cut = tmp_path / 'cut.mcap'
    data = (run_bag / f'{run_bag.name}_0.mcap').read_bytes()
    cut.write_bytes(data[:len(data) // 2])
    assert _cli(['analyze', str(cut), '--json']) == 1
    captured = capsys.readouterr()
    assert captured.out == ''
    assert 'analyze: ' in captured.err and 'truncated' in captured.err
    with BagWriter(tmp_path / 'empty') as bag:
        bag.add_topic('/clock', CLOCK)
    assert _cli(['analyze', str(tmp_path / 'empty')]) == 1
    assert 'no /joint_states' in capsys.readouterr().err
    help_text = _parser().format_help()
    assert 'analyze' in help_text and 'compare' in help_text


def test_help_states_units_and_defaults(capsys: pytest.CaptureFixture[str]) -> None:
    for command in ('analyze', 'compare'):
        with pytest.raises(SystemExit) as exc:
            _parser().parse_args([command, '--help'])
        assert exc.value.code == 0
        text = capsys.readouterr().out
        assert 'rad' in text and 'default' in text and 'final_window' in text


# ---------------------------------------------------------------------------------- others


def test_summary_still_works(run_bag: Path) -> None:
    summary = summarize(run_bag)
    assert summary['loop']['ticks'] == 101
    assert summary['joints']['joint1']['rms_error'] == pytest.approx(
        expected_joints(Spec())['joint1']['rms_error'])
    assert summary['counts']['/joint_states'] == 101
    assert 'joint1' in format_summary(summary)


def test_benchmark_script_runs(capsys: pytest.CaptureFixture[str]) -> None:
    from delay_tools.bags.cdr import joint_state_cdr
    from delay_tools.bench.analysis import main as bench_main

    data = joint_state_cdr(3_000_000_001, NAMES, (1.0, 2.0), (), (3.0, -4.0), frame_id='ab')
    assert data == js_cdr(3_000_000_001, NAMES, (1.0, 2.0), (), (3.0, -4.0), frame_id='ab')
    assert bench_main(['--ticks', '2000', '--repeats', '1', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['messages'] == 10_001 and out['result_ok'] is True


def test_progress_bar_only_on_a_terminal() -> None:
    import io

    from delay_tools.cli import analyze as analyze_cli

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    stream = Tty()
    bar = analyze_cli._ProgressBar(stream, 'reading run', delay=0.0)
    bar(5_000_000, 10_000_000)
    assert 'reading run [###############' in stream.getvalue() and '50%' in stream.getvalue()
    bar.close()
    assert stream.getvalue().endswith('\r')
    quiet = analyze_cli._ProgressBar(Tty(), 'x', delay=60.0)
    quiet(1, 2)  # fast reads never show a bar
    assert quiet.stream.getvalue() == ''
    assert analyze_cli._progress('x') is None  # pytest's stderr is not a terminal


def test_empty_window_has_no_verdict(run_bag: Path) -> None:
    win = analyze_bag(run_bag, windows=[parse_window('5:6')]).summary['windows'][0]
    assert win['samples'] == 0 and win['verdict']['verdict'] is None
    assert win['joints']['joint1']['rms_error'] is None

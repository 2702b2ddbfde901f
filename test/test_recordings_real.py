"""
Recordings written by real tools and by us: every rosbag2 version, vendor CAN logs, standard bags.

The real files are copies in test/data (see test/data/NOTICE): rosbag2's own
test bags (none of our topics) and python-can's vendor logs (ids not in
rig.dbc). Each must give one clear line naming what it holds, never a
traceback; bags we write must decode with stock readers.
"""
import gzip
import json
from pathlib import Path
import sqlite3
import time

import can
from helpers import assembled, same_records, traffic
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
from rotor_monitor.cli import main as cli_main
from rotor_monitor.ingest.block_assembler import BlockAssembler
from rotor_monitor.ingest.pump import FAILED, FINISHED, IngestPump
from rotor_monitor.ingest.sources import (
    BagSource,
    frame_typestore,
    JOINT_STATE,
    LogSource,
    open_source,
    POINT_CLOUD,
    SourceError,
)
from rotor_monitor.records import SpeedSample, VibrationBlock
from rotor_monitor.ros.bag_writer import BagRecorder, to_rosbags
from rotor_monitor.shipped import config_path

DATA = Path(__file__).parent / 'data'
RIG = config_path('example_rig.yaml')
TYPES = frame_typestore()
bag_types = {'/speed': JOINT_STATE, '/vibration': POINT_CLOUD}
# What BagRecorder writes: the typed vibration block.
recorded_types = {'/speed': JOINT_STATE, '/vibration': 'rotor_monitor_msgs/msg/VibrationBlock'}
BAGS = sorted(p for p in (DATA / 'rosbag2').iterdir() if p.is_dir())
LOGS = sorted((DATA / 'canlogs').iterdir())
# What each real file holds, as the one line must say it (topic (type, count) / ids seen).
EXPECTED = {
    'mcap_cdr_test': ['/test_topic (test_msgs/msg/BasicTypes, 3 messages)',
                      '/array_topic (test_msgs/msg/Arrays, 4 messages)'],
    'sqlite3_cdr_test': ['/test_topic (test_msgs/msg/BasicTypes, 3 messages)',
                         '/array_topic (test_msgs/msg/Arrays, 4 messages)'],
    'mcap_talker': ['/topic (std_msgs/msg/String, 10 messages)',
                    '/rosout (rcl_interfaces/msg/Log, 10 messages)'],
    'sqlite3_talker': ['/topic (std_msgs/msg/String, 10 messages)',
                       '/rosout (rcl_interfaces/msg/Log, 10 messages)'],
    'sqlite3_wbag': [f'{name} (std_msgs/msg/String, {n} messages)' for name, n in (
        ('AAA', 804), ('BBB', 742), ('CCC', 742), ('DDD', 753), ('EEE', 804), ('FFF', 772),
        ('GGG', 731), ('HHH', 726))],
    'logfile.asc': ['20 frames (10 classic, 4 error, 4 remote, 2 fd)', '0x18EBFF00 (8)',
                    'unknown_id 12', 'error_frame 4', 'remote_frame 4'],
    'test_CanMessage.blf': ['2 frames (2 classic)', '0x4444444 (2)', 'unknown_id 2'],
    'test_CanFdMessage64.blf': ['2 frames (2 remote)', '0x15555555 (2)', 'remote_frame 2'],
    'test_CanMessage_V2_1.trc': ['11 frames (10 classic, 1 remote)', '0x00000100 (7)',
                                 '0x704 (1)'],
}


def replay_cli(path, outdir, *extra):
    """Run ``rotor-monitor replay`` in this process; return its exit status."""
    return cli_main(['replay', str(path), '--config', RIG, '--report', str(outdir),
                     '--no-rerun', '--quiet', '--no-catalog', '--single-process', *extra])


def one_error_line(err):
    """Return the single 'rotor-monitor replay: error:' line of stderr (asserting one)."""
    assert 'Traceback' not in err, err
    lines = [line for line in err.splitlines() if line.startswith('rotor-monitor replay: error:')]
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize('path', BAGS + LOGS, ids=lambda p: p.name)
def test_every_real_recording_gives_one_line_naming_what_it_holds(path, tmp_path, capsys):
    """No topic or id of ours: exit 2, one line listing the contents and what was looked for."""
    assert replay_cli(path, tmp_path / 'report') == 2
    line = one_error_line(capsys.readouterr().err)
    for text in EXPECTED[path.name]:
        assert text in line, line
    if path in BAGS:
        assert "sensor_msgs/msg/JointState on 'speed'" in line
        assert "sensor_msgs/msg/PointCloud2 on 'vibration'" in line
    else:
        assert 'the channel map reads TACH_1 0x101' in line
    assert not (tmp_path / 'report').exists()


def strip_definitions(bag):
    """Make a sqlite3 bag like one from a release before Iron: no message_definitions table."""
    db3 = next(bag.glob('*.db3'))
    with sqlite3.connect(db3) as db:
        db.execute('DROP TABLE message_definitions')
    metadata = bag / 'metadata.yaml'
    metadata.write_text(metadata.read_text().replace('version: 9', 'version: 4'))


def test_a_bag_without_stored_definitions_reads_with_the_ros2_types(tmp_path):
    """sqlite3_wbag's kind of bag (no message_definitions): records as written, not 'damaged'."""
    codec, msgs = traffic()
    records = assembled(codec, msgs)
    with BagRecorder(tmp_path / 'old', 'sqlite3') as bag:
        for record in records:
            bag.write(record)
    strip_definitions(tmp_path / 'old')
    with BagSource(tmp_path / 'old', rate=0.0) as source:
        replayed = list(source)
    same_records(replayed, records)
    # The real one opens too: its eight String topics are listed from its five split files.
    with pytest.raises(SourceError, match=r'AAA \(std_msgs/msg/String, 804 messages\)'):
        list(BagSource(DATA / 'rosbag2' / 'sqlite3_wbag', rate=0.0))


# rosbag2 (Jazzy) stores a service event topic's raw .srv text, which no msg parser reads.
SERVICE_DEFINITION = ('=' * 80 + '\nSRV: example_interfaces/srv/AddTwoInts\nint64 a\nint64 b\n'
                      '---\nint64 sum\n')


def write_mixed_bag(path, storage, records, faults=()):
    """
    Write our records beside a service event topic and a String topic (as ros2 bag record -a).

    ``faults`` (topic, time_ns, raw bytes) messages written as they are.
    """
    typestore = get_typestore(Stores.ROS2_KILTED)
    with BagRecorder(path, storage) as bag:
        for record in records:
            bag.write(record)
        writer = bag._writer
        service = writer.add_connection(
            '/add_two_ints/_service_event', 'example_interfaces/srv/AddTwoInts_Event',
            msgdef=SERVICE_DEFINITION, rihs01='RIHS01_' + '0' * 64)
        chatter = writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=typestore)
        for k in range(5):
            writer.write(service, records[0].stamp_ns + k, bytes(48))
            writer.write(chatter, records[0].stamp_ns + k, typestore.serialize_cdr(
                typestore.types['std_msgs/msg/String'](data=f'hello {k}'), 'std_msgs/msg/String'))
        for topic, time_ns, raw in faults:
            writer.write(bag._connections[(topic, recorded_types[topic])], time_ns, raw)
    return path


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_foreign_and_service_event_topics_are_ignored_and_listed(tmp_path, storage):
    """Our topics are read in full; the service event and String topics are counted as ignored."""
    codec, msgs = traffic()
    records = assembled(codec, msgs)
    write_mixed_bag(tmp_path / 'mixed', storage, records)
    with BagSource(tmp_path / 'mixed', rate=0.0) as source:
        replayed = list(source)
    same_records(replayed, records)
    assert source.report()['ignored_topics'] == {
        '/add_two_ints/_service_event': {'type': 'example_interfaces/srv/AddTwoInts_Event',
                                         'messages': 5},
        '/chatter': {'type': 'std_msgs/msg/String', 'messages': 5}}
    assert source.faults == {}


def vibration_raw(block):
    """Return a VibrationBlock as the CDR bytes our bags hold."""
    from rotor_monitor.ros import messages
    msgtype = recorded_types['/vibration']
    msg = to_rosbags(messages.encode_vibration_typed(block), msgtype, TYPES)
    return TYPES.serialize_cdr(msg, msgtype)


def test_rejected_duplicated_backwards_and_undecodable_messages_are_counted(tmp_path):
    """Each skipped message is counted by kind with its first case; the good ones are read."""
    codec, msgs = traffic()
    records = assembled(codec, msgs)
    blocks = [r for r in records if isinstance(r, VibrationBlock)]
    first, last = blocks[0], blocks[-1]
    # Two channels of one name: the topic contract refuses the block.
    twice = vibration_raw(VibrationBlock(last.stamp_ns + 10**9, 4096.0, ('de_y', 'de_y'),
                                         np.zeros((64, 2), np.float32)))
    faults = ([('/vibration', last.stamp_ns + 10**9 + k, twice) for k in range(80)]
              + [('/vibration', last.stamp_ns + 2 * 10**9, vibration_raw(last))] * 2
              + [('/vibration', last.stamp_ns + 3 * 10**9, vibration_raw(first))]
              + [('/vibration', last.stamp_ns + 4 * 10**9, b'\x00\x01\x00\x00garbage')] * 3)
    write_mixed_bag(tmp_path / 'faults', 'mcap', records, faults)
    with BagSource(tmp_path / 'faults', rate=0.0) as source:
        replayed = list(source)
    same_records(replayed, records)
    assert source.faults == {'rejected_message': 80, 'duplicate_message': 2,
                             'time_backwards': 1, 'undecodable_message': 3}
    assert 'repeat a channel' in source.first_fault['rejected_message']
    assert source.first_fault['rejected_message'].startswith('/vibration message ')


def test_all_undecodable_or_empty_bags_exit_2_with_one_line(tmp_path, capsys):
    """100 % undecodable vibration, an empty bag, a bag of no topic: exit 2, one line each."""
    writer_types = get_typestore(Stores.ROS2_KILTED)
    cases = {}
    for name, count in (('undecodable', 20), ('empty', 0)):
        writer = Writer(tmp_path / name, version=9, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        connection = writer.add_connection('/vibration', bag_types['/vibration'],
                                           typestore=writer_types)
        for k in range(count):
            writer.write(connection, 10**9 + k * 10**6, b'\x00\x01\x00\x00' + bytes(7))
        writer.close()
        cases[name] = tmp_path / name
    writer = Writer(tmp_path / 'no_topic', version=9, storage_plugin=StoragePlugin.SQLITE3)
    writer.open()
    writer.close()
    cases['no_topic'] = tmp_path / 'no_topic'
    expected = {'undecodable': '20 undecodable_message (first: /vibration message 1',
                'empty': 'messages read none; not one speed sample or vibration block',
                'no_topic': 'holds no topic (an empty bag)'}
    for name, path in cases.items():
        assert replay_cli(path, tmp_path / f'report_{name}') == 2
        assert expected[name] in one_error_line(capsys.readouterr().err)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_bags_we_write_decode_with_stock_readers_and_store_qos(tmp_path, storage):
    """Stock rosbags deserialises every message (no size mismatch); offered QoS is stored."""
    codec, msgs = traffic()
    records = assembled(codec, msgs)
    with BagRecorder(tmp_path / 'ours', storage) as bag:
        for item in records + msgs[:20]:
            bag.write(item)
    with AnyReader([tmp_path / 'ours']) as reader:
        decoded = [(c.topic, reader.deserialize(raw, c.msgtype))
                   for c, _, raw in reader.messages()]
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert len(decoded) == len(records) + 20
    speeds = [m for topic, m in decoded if topic == '/speed']
    assert [float(m.velocity[0]) for m in speeds] == \
        [float(r.velocity_rad_s[0]) for r in records if isinstance(r, SpeedSample)]
    assert {topic: (q[0].depth, q[0].reliability.name, q[0].durability.name)
            for topic, q in qos.items()} == {
        '/speed': (50, 'RELIABLE', 'VOLATILE'), '/vibration': (100, 'RELIABLE', 'VOLATILE'),
        '/from_can_bus': (10, 'RELIABLE', 'VOLATILE'),
        '/from_can_bus_fd': (10, 'RELIABLE', 'VOLATILE')}


def test_mcap_we_write_decodes_with_mcap_ros2_support(tmp_path):
    """The mcap-ros2-support decoder (Foxglove's) reads every message of our MCAP bags."""
    mcap_ros2_reader = pytest.importorskip('mcap_ros2.reader')
    codec, msgs = traffic()
    records = assembled(codec, msgs)
    with BagRecorder(tmp_path / 'ours', 'mcap') as bag:
        for item in records + msgs[:20]:
            bag.write(item)
    path = next((tmp_path / 'ours').glob('*.mcap'))
    decoded = list(mcap_ros2_reader.read_ros2_messages(str(path)))
    assert len(decoded) == len(records) + 20
    blocks = [d.ros_msg for d in decoded if d.channel.topic == '/vibration']
    first = next(r for r in records if isinstance(r, VibrationBlock))
    np.testing.assert_array_equal(
        np.asarray(blocks[0].samples, np.float32).reshape(first.samples.shape), first.samples)


def test_older_padded_bags_we_wrote_still_read(tmp_path):
    """Bags written with rclpy's serialize_message (4 extra bytes on /speed) still replay."""
    serialization = pytest.importorskip('rclpy.serialization')
    from rotor_monitor.ros import messages
    codec, msgs = traffic()
    records = [r for r in assembled(codec, msgs) if isinstance(r, SpeedSample)]
    typestore = get_typestore(Stores.ROS2_KILTED)
    writer = Writer(tmp_path / 'old', version=8, storage_plugin=StoragePlugin.SQLITE3)
    writer.open()
    connection = writer.add_connection('/speed', bag_types['/speed'], typestore=typestore)
    for record in records:
        writer.write(connection, record.stamp_ns,
                     serialization.serialize_message(messages.encode_speed(record)))
    writer.close()
    with AnyReader([tmp_path / 'old']) as reader:  # the padding stock rosbags refuses
        c, _, raw = next(reader.messages())
        with pytest.raises(Exception, match='size mismatch'):
            reader.deserialize(raw, c.msgtype)
    with BagSource(tmp_path / 'old', rate=0.0) as source:
        same_records(list(source), records)


@pytest.mark.parametrize('suffix', ['.asc', '.blf', '.log', '.trc'])
def test_gzipped_logs_replay_like_the_plain_ones(tmp_path, suffix):
    """run.asc.gz (and .blf.gz, .log.gz, .trc.gz) give the frames of the uncompressed log."""
    codec, msgs = traffic(200, 'nde_y') if suffix == '.trc' else traffic(200)
    plain = tmp_path / f'run{suffix}'
    with can.Logger(str(plain)) as logger:
        for msg in msgs:
            logger.on_message_received(msg)
    packed = tmp_path / f'run{suffix}.gz'
    packed.write_bytes(gzip.compress(plain.read_bytes()))
    with open_source('auto', str(plain), rate=0.0) as source:
        expected = list(source)
    with open_source('auto', str(packed), rate=0.0) as source:
        assert isinstance(source, LogSource)
        got = list(source)
    assert [(m.timestamp, m.arbitration_id, bytes(m.data)) for m in got] == \
        [(m.timestamp, m.arbitration_id, bytes(m.data)) for m in expected]
    assert len(got) == len(msgs)


def test_a_real_vector_log_among_rig_frames_is_counted_by_kind(tmp_path):
    """Remote, error, FD and unknown frames of CANalyzer between ours: counted, ours decoded."""
    codec, msgs = traffic(200)
    vector = list(can.ASCReader(str(DATA / 'canlogs' / 'logfile.asc'), relative_timestamp=False))
    offset = msgs[0].timestamp - vector[0].timestamp + 0.001
    for msg in vector:
        msg.timestamp += offset
    path = tmp_path / 'mixed.log'
    with can.Logger(str(path)) as logger:
        for msg in sorted(msgs + vector, key=lambda m: m.timestamp):
            logger.on_message_received(msg)
    records, opened = [], []

    def source():
        opened.append(open_source('auto', str(path), rate=0.0))
        return opened[-1]
    pump = IngestPump(source, BlockAssembler(codec, block_size=512), records.append,
                      records.append)
    while pump.step(timeout=0.0):
        pass
    assert pump.state == FINISHED
    counters = pump.counters
    assert (counters.unknown_id, counters.error_frame, counters.remote_frame) == (12, 4, 4)
    report = opened[0].report()
    assert report['kinds']['error'] == 4 and report['kinds']['remote'] == 4
    assert report['kinds']['fd'] == 2 + sum(m.is_fd for m in msgs)
    assert report['ids']['0x18EBFF00'] == 8
    same_records(records, assembled(codec, msgs))


@pytest.mark.ros
def test_ingest_node_reports_an_unreadable_blf_and_exits_at_the_end(tmp_path, dds_env):
    """A .blf with a smashed header: ERROR on /diagnostics naming the file; shutdown_at_end."""
    rclpy = pytest.importorskip('rclpy')
    from rclpy.parameter import Parameter
    from rotor_monitor.records import ERROR
    from rotor_monitor.ros.ingest_node import IngestNode
    path = tmp_path / 'smashed.blf'
    data = bytearray((DATA / 'canlogs' / 'test_CanMessage.blf').read_bytes())
    data[4:68] = bytes(64)
    path.write_bytes(bytes(data))
    rclpy.init()
    try:
        node = IngestNode(namespace='h3_blf', parameter_overrides=[
            Parameter('source', value='auto'), Parameter('path', value=str(path)),
            Parameter('shutdown_at_end', value=True), Parameter('diagnostics_period', value=0.2)])
        try:
            deadline = time.monotonic() + 20.0
            while not node.finished and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.05)
            assert node.finished and node.pump.state == FAILED
            health = node.health()
            assert health.level == ERROR and 'smashed.blf' in health.message
            assert 'damaged' in health.message and '\n' not in health.message
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown()


@pytest.mark.slow
def test_replay_summary_lists_ignored_topics_and_skipped_messages(tmp_path, capsys):
    """A bag with foreign topics and bad messages: report written, counters and lines say so."""
    codec, msgs = traffic(400)
    records = assembled(codec, msgs)
    first = next(r for r in records if isinstance(r, VibrationBlock))
    faults = [('/vibration', first.stamp_ns, vibration_raw(first))]
    write_mixed_bag(tmp_path / 'mixed', 'sqlite3', records, faults)
    rc = replay_cli(tmp_path / 'mixed', tmp_path / 'report')
    out = capsys.readouterr().out
    assert rc == 0
    summary = json.loads((tmp_path / 'report' / 'summary.json').read_text())
    source = summary['counters']['source']
    assert set(source['ignored_topics']) == {'/add_two_ints/_service_event', '/chatter'}
    assert source['faults'] == {'duplicate_message': 1}
    assert 'ignored topics (2): /add_two_ints/_service_event' in out
    assert 'skipped: 1 duplicate_message' in out


def test_a_log_whose_rig_frames_all_fail_to_decode_says_so_in_one_line(tmp_path, capsys):
    """Every TACH_1 frame 3 bytes short (100 % undecodable): exit 2, the drop kinds named."""
    codec, msgs = traffic(40)
    path = tmp_path / 'short.log'
    with can.Logger(str(path)) as logger:
        for msg in msgs:
            if msg.arbitration_id == 0x101:
                logger.on_message_received(can.Message(
                    timestamp=msg.timestamp, arbitration_id=0x101, is_extended_id=False,
                    data=bytes(msg.data)[:5]))
    assert replay_cli(path, tmp_path / 'report') == 2
    line = one_error_line(capsys.readouterr().err)
    assert 'not one frame of the DBC gave data (wrong_dlc ' in line
    assert 'ids seen: 0x101 (' in line

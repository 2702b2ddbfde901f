"""
The direct CDR decoders of the bag replay (ingest/fast_cdr) against rosbags + the codecs.

Every message either decodes to the very record (same values, dtypes, shapes,
read-only flags) or the very contract error of rosbags' deserialisation and
``decode_speed`` / ``decode_vibration``, or the fast decoder declines
(None) and the replay asks rosbags. The messages our own writers produce are
never declined; hypothesis draws fields, paddings, byte flips and cuts.
"""
from pathlib import Path

from helpers import write_bag
from hypothesis import given
from hypothesis import strategies as st
import numpy as np
import pytest
from rosbags.serde import SerdeError
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
from rotor_monitor.ingest import bag_source
from rotor_monitor.ingest.bag_types import (
    deserialize,
    frame_typestore,
    JOINT_STATE,
    POINT_CLOUD,
)
from rotor_monitor.ingest.fast_cdr import fast_decoder
from rotor_monitor.ingest.sources import BagSource, SourceError
from rotor_monitor.records import SpeedSample, VibrationBlock
from rotor_monitor.ros.encoding import decode_speed, decode_vibration
from rotor_monitor.ros.messages import MessageFormatError, TOPIC_TYPES, TOPIC_VIBRATION

TYPED = TOPIC_TYPES[TOPIC_VIBRATION]
STORE = frame_typestore()
T = STORE.types
REJECTED = (MessageFormatError, AttributeError, TypeError, ValueError, OverflowError)
DATA = Path(__file__).resolve().parent / 'data' / 'rosbag2'
BAGS = sorted(p for p in DATA.iterdir() if p.is_dir())

FLOATS = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                   st.sampled_from([0.0, -0.0, 1.5, np.nan]))
NAMES = st.lists(st.text(max_size=6), max_size=3)
STAMPS = st.tuples(st.integers(-2**31, 2**31 - 1), st.integers(0, 2**32 - 1))


def header(stamp=(1_767_225_600, 5), frame_id=''):
    """Return a std_msgs/Header (rosbags) of (sec, nanosec) and ``frame_id``."""
    return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](*stamp),
                                    frame_id=frame_id)


def joint_state(names=('engine',), velocity=(104.7,), position=(), effort=(), **kw):
    """Return a sensor_msgs/JointState (rosbags)."""
    return T[JOINT_STATE](header=header(**kw), name=list(names),
                          position=np.array(position, np.float64),
                          velocity=np.array(velocity, np.float64),
                          effort=np.array(effort, np.float64))


def typed_block(channels=('de_y', 'de_z'), units=('m/s^2', 'm/s^2'), n_samples=3,
                samples=None, rate=5120.0, frames=None, **kw):
    """Return a rotor_monitor_msgs/VibrationBlock (rosbags)."""
    if samples is None:
        samples = np.arange(n_samples * len(channels), dtype=np.float32) - 2.5
    with np.errstate(over='ignore'):  # drawn float64 beyond float32: inf, as rclpy would
        samples = np.asarray(samples, np.float32)
    return T[TYPED](header=header(**kw), sample_rate_hz=rate, channels=list(channels),
                    units=list(units), sensor_frames=list(frames or [''] * len(channels)),
                    n_samples=n_samples, samples=samples, sequence=7)


def point_field(name, offset, datatype=7, count=1):
    """Return a sensor_msgs/PointField (rosbags)."""
    return T['sensor_msgs/msg/PointField'](name=name, offset=offset, datatype=datatype,
                                           count=count)


def cloud(channels=('de_y', 'de_z'), width=3, big=False, frame_id='rig;sample_rate_hz=5120.0',
          fields=None, data=None, **kw):
    """Return a legacy PointCloud2 sample block (rosbags)."""
    samples = np.arange(width * len(channels), dtype='>f4' if big else '<f4') / 8.0
    return T[POINT_CLOUD](
        header=header(frame_id=frame_id, **kw), height=1, width=width,
        fields=fields if fields is not None else [point_field(c, 4 * i)
                                                  for i, c in enumerate(channels)],
        is_bigendian=big, point_step=4 * len(channels), row_step=4 * len(channels) * width,
        data=np.frombuffer(samples.tobytes() if data is None else data, np.uint8),
        is_dense=True)


def cdr(msg, msgtype, pad=0, little_endian=True):
    """Return ``msg`` as CDR bytes (rosbags), with ``pad`` zero bytes appended."""
    return bytes(STORE.serialize_cdr(msg, msgtype, little_endian=little_endian)) + b'\0' * pad


def rosbags_outcome(raw, msgtype, topic='t'):
    """Return what rosbags + the codec make of ``raw``: a record or ('kind', message)."""
    try:
        msg = deserialize(STORE, raw, msgtype)
    except SerdeError:
        return ('undecodable',)
    try:
        return decode_speed(msg, topic) if msgtype == JOINT_STATE else decode_vibration(msg, topic)
    except REJECTED as err:
        return ('rejected', type(err), str(err))


def fast_outcome(decoder, raw, topic='t'):
    """Return what the fast decoder makes of ``raw``: a record, ('rejected', ...) or None."""
    try:
        return decoder(raw, topic)
    except REJECTED as err:
        return ('rejected', type(err), str(err))


def assert_same(got, expected):
    """Assert two outcomes are identical: records field by field, arrays byte by byte."""
    assert type(got) is type(expected), (got, expected)
    if not isinstance(got, (SpeedSample, VibrationBlock)):
        assert got == expected
        return
    for name, value in vars(expected).items():
        mine = getattr(got, name)
        if isinstance(value, np.ndarray):
            assert isinstance(mine, np.ndarray), name
            assert (mine.dtype, mine.shape, mine.flags.writeable) == \
                (value.dtype, value.shape, value.flags.writeable), name
            assert mine.tobytes() == value.tobytes(), name
        else:
            assert type(mine) is type(value) and mine == value, (name, mine, value)


def decoder_of(msgtype):
    """Return the fast decoder of ``msgtype`` (asserting there is one)."""
    decoder = fast_decoder(STORE, msgtype)
    assert decoder is not None, msgtype
    return decoder


# Messages of every shape our writers and older recordings produce; the frame_id lengths
# move every later field across the 8-byte alignment of float64 values.
GOOD = [
    *[(JOINT_STATE, joint_state(frame_id='x' * n)) for n in range(9)],
    (JOINT_STATE, joint_state(('engine', 'dyno'), (104.7, -3.5), (0.5, np.nan))),
    (JOINT_STATE, joint_state(('e',), (1.0,), (2.0,), (3.0, 4.0))),
    (JOINT_STATE, joint_state(('µ-shaft',), (np.inf,), frame_id='rig/ü')),
    *[(TYPED, typed_block(frame_id='y' * n)) for n in range(9)],
    (TYPED, typed_block(units=('g', 'm/s^2'), frames=('de', 'de_bearing'))),
    (TYPED, typed_block(('a',), ('m/s^2',), n_samples=4096)),
    *[(POINT_CLOUD, cloud(frame_id='z' * n + ';sample_rate_hz=2048')) for n in range(9)],
    (POINT_CLOUD, cloud(big=True)),
    (POINT_CLOUD, cloud(('a', 'b', 'c', 'd'), width=4096)),
]
# Messages that break the topic contract: rejected with the same words either way.
BROKEN = [
    (JOINT_STATE, joint_state((), ())),
    (JOINT_STATE, joint_state(('a', 'b'), (1.0,))),
    (JOINT_STATE, joint_state(('a',), (1.0,), (1.0, 2.0))),
    (TYPED, typed_block(rate=0.0)),
    (TYPED, typed_block(('a', 'a'))),
    (TYPED, typed_block(units=('furlong', 'g'))),
    (TYPED, typed_block(n_samples=2, samples=np.zeros(5))),
    (TYPED, typed_block((), (), n_samples=0, samples=np.zeros(0))),
    (POINT_CLOUD, cloud(frame_id='rig')),
    (POINT_CLOUD, cloud(fields=[point_field('a', 0, datatype=8)])),
    (POINT_CLOUD, cloud(fields=[])),
    (POINT_CLOUD, cloud(data=b'\0' * 5)),
]


@pytest.mark.parametrize('pad', [0, 3, 7])
@pytest.mark.parametrize('msgtype,msg', GOOD + BROKEN)
def test_our_messages_decode_to_the_very_record_or_error_of_rosbags(msgtype, msg, pad):
    """Every shape we write (and rclpy's padding to 8) is decoded directly, identically."""
    raw = cdr(msg, msgtype, pad)
    expected = rosbags_outcome(raw, msgtype)
    got = fast_outcome(decoder_of(msgtype), raw)
    if pad == 7 and msgtype == TYPED:  # rosbags refuses it: the fast decoder declines
        assert got is None and expected == ('undecodable',)
        return
    assert got is not None, expected
    assert_same(got, expected)


@pytest.mark.parametrize('msgtype,msg', GOOD[::4])
def test_big_endian_and_foreign_bytes_are_left_to_rosbags(msgtype, msg):
    """Big-endian CDR, too much padding, a cut or another type's bytes: the decoder declines."""
    decoder = decoder_of(msgtype)
    big = cdr(msg, msgtype, little_endian=False)
    assert decoder(big, 't') is None
    assert isinstance(rosbags_outcome(big, msgtype), (SpeedSample, VibrationBlock))
    raw = cdr(msg, msgtype)
    for bad in (raw + b'\0' * 8, raw[:-9], raw[:3], b'', b'\0\1\0\0' + b'\xff' * 12):
        assert decoder(bad, 't') is None, bad
    other_type, other = next((t, m) for t, m in GOOD if t != msgtype)
    assert decoder(cdr(other, other_type), 't') is None


@st.composite
def damaged(draw):
    """Draw one of our messages with random fields, then padded, flipped or cut."""
    kind = draw(st.sampled_from([JOINT_STATE, TYPED, POINT_CLOUD]))
    stamp, frame_id = draw(STAMPS), draw(st.text(max_size=9))
    if kind == JOINT_STATE:
        msg = joint_state(draw(NAMES), draw(st.lists(FLOATS, max_size=3)),
                          draw(st.lists(FLOATS, max_size=3)), draw(st.lists(FLOATS, max_size=2)),
                          stamp=stamp, frame_id=frame_id)
    elif kind == TYPED:
        channels = draw(NAMES)
        n_samples = draw(st.integers(0, 3))
        msg = typed_block(channels, draw(st.lists(st.sampled_from(['m/s^2', 'g', '']),
                                                  max_size=3)),
                          n_samples, draw(st.lists(FLOATS, max_size=7)),
                          draw(FLOATS), stamp=stamp, frame_id=frame_id)
    else:
        channels = draw(NAMES)
        fields = [point_field(c, draw(st.sampled_from([4 * i, 1])),
                              draw(st.sampled_from([7, 8])), draw(st.sampled_from([1, 2])))
                  for i, c in enumerate(channels)]
        width = draw(st.integers(0, 3))
        msg = cloud(channels, width, draw(st.booleans()),
                    draw(st.sampled_from(['r;sample_rate_hz=100', 'r', frame_id])), fields,
                    draw(st.binary(max_size=4 * len(channels) * width + 4)), stamp=stamp)
    raw = bytearray(cdr(msg, kind, draw(st.integers(0, 9))))
    for _ in range(draw(st.integers(0, 2))):
        raw[draw(st.integers(0, len(raw) - 1))] = draw(st.integers(0, 255))
    return kind, bytes(raw[:draw(st.integers(0, len(raw)))] if draw(st.booleans()) else raw)


@given(damaged())
def test_any_bytes_decode_as_rosbags_decodes_them_or_are_declined(case):
    """Whatever the bytes, a fast decode is rosbags' outcome; declined bytes go to rosbags."""
    msgtype, raw = case
    got = fast_outcome(decoder_of(msgtype), raw)
    if got is not None:
        assert_same(got, rosbags_outcome(raw, msgtype))


@given(st.lists(st.tuples(NAMES, st.lists(FLOATS, max_size=2), st.lists(FLOATS, max_size=2),
                          st.text(max_size=2)), min_size=2, max_size=6))
def test_one_speed_topic_decoder_follows_every_change_of_layout(specs):
    """A topic's decoder remembers the last layout; a message of another one is parsed anew."""
    decoder = decoder_of(JOINT_STATE)
    for names, velocity, position, frame_id in specs:
        raw = cdr(joint_state(names, velocity, position, frame_id=frame_id), JOINT_STATE)
        got = fast_outcome(decoder, raw)
        assert got is not None
        assert_same(got, rosbags_outcome(raw, JOINT_STATE))


@pytest.mark.parametrize('specs', [
    [(('a',), '', (0, 2, 0)), (('a',), '', (1, 1, 0))],
    [(('a',), '', (1, 0, 0)), (('a',), '', (0, 0, 1))],
    [(('a',), '', (0, 1, 2)), (('a',), '', (1, 1, 1)), (('a',), '', (2, 0, 2))],
    [(('ab',), '', (1, 1, 0)), (('cd',), '', (1, 1, 0))],
    [(('a', 'b'), 'x', (0, 2, 0)), (('a', 'b'), 'y', (0, 2, 0))],
])
def test_messages_of_one_size_and_another_layout_are_parsed_anew(specs):
    """Same size, other names, frame_id or sequence lengths: other values or offsets."""
    decoder = decoder_of(JOINT_STATE)
    raws = [cdr(joint_state(names, [1.0] * v, [2.0] * p, [3.0] * e, frame_id=frame_id),
                JOINT_STATE) for names, frame_id, (p, v, e) in specs]
    assert len({len(raw) for raw in raws}) == 1
    for raw in raws:
        assert_same(fast_outcome(decoder, raw), rosbags_outcome(raw, JOINT_STATE))


def test_a_definition_of_another_layout_gets_no_fast_decoder():
    """A bag storing other JointState/VibrationBlock fields, or bounding sequences: rosbags."""
    assert fast_decoder(STORE, 'std_msgs/msg/String') is None
    other = get_typestore(Stores.EMPTY)
    for text, name in (('int32 sec\nuint32 nanosec', 'builtin_interfaces/msg/Time'),
                       ('builtin_interfaces/Time stamp\nstring frame_id', 'std_msgs/msg/Header'),
                       ('std_msgs/Header header\nstring[] name\nfloat32[] position\n'
                        'float64[] velocity\nfloat64[] effort', JOINT_STATE)):
        other.register(get_types_from_msg(text, name))
    assert fast_decoder(other, JOINT_STATE) is None
    bounded = get_typestore(Stores.ROS2_KILTED)
    bounded.max_sequence_length = 16  # rosbags would refuse longer sequences
    assert fast_decoder(bounded, JOINT_STATE) is None
    assert fast_decoder(get_typestore(Stores.ROS2_KILTED), JOINT_STATE) is not None


def read_bag(path, monkeypatch, fast):
    """Return (records, report) of BagSource over ``path`` (rosbags only unless ``fast``)."""
    with monkeypatch.context() as patch:
        if not fast:  # rosbags reads and deserialises every message
            patch.setattr(bag_source, 'fast_decoder', lambda store, msgtype: None)
            patch.setattr(BagSource, '_chunk_messages', staticmethod(lambda *args: None))
        try:
            with BagSource(path, rate=0.0) as source:
                return list(source), source.report()
        except SourceError as err:
            return 'error', str(err)


def assert_same_reading(fast, slow):
    """Assert two BagSource readings are identical (records, counts, fault texts)."""
    assert type(fast[0]) is type(slow[0]) and fast[1] == slow[1]
    if isinstance(fast[0], list):
        assert len(fast[0]) == len(slow[0])
        for got, expected in zip(*(fast[0], slow[0])):
            assert_same(got, expected)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_bag_reads_the_same_with_and_without_the_fast_decoders(tmp_path, monkeypatch, storage):
    """Records, faults and their first texts of a bag with broken messages are the same."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    path = tmp_path / 'bag'
    writer = Writer(path, version=9, storage_plugin=StoragePlugin[storage.upper()])
    writer.open()
    speed = writer.add_connection('/speed', JOINT_STATE, typestore=STORE)
    vibration = writer.add_connection('/vibration', TYPED, typestore=STORE)
    legacy = writer.add_connection('/rig/vibration', POINT_CLOUD, typestore=STORE)
    t0 = 1_767_225_600 * 10**9
    for i in range(300):
        sec, nanosec = divmod(t0 + i * 10**7, 10**9)
        stamp = (sec, nanosec) if i != 40 else (sec - 1, nanosec)  # one time_backwards
        msg = joint_state(('engine',), (100.0 + i,), (0.1 * i,), stamp=stamp) \
            if i % 50 != 7 else joint_state((), ())  # rejected
        raw = cdr(msg, JOINT_STATE) if i != 99 else b'\0\1\0\0\1'  # undecodable
        writer.write(speed, t0 + i * 10**7, raw)
        if i % 30 == 0:
            block = typed_block(stamp=(sec, nanosec), units=('g', 'm/s^2') if i % 60 else
                                ('m/s^2', 'm/s^2'))
            writer.write(vibration, t0 + i * 10**7, cdr(block, TYPED, 4 if i == 90 else 0))
        if i % 40 == 5:  # older recordings: big-endian, rclpy-padded and broken clouds
            block = cloud(big=i % 80 == 5, stamp=(sec, nanosec),
                          frame_id='rig' if i == 205 else 'rig;sample_rate_hz=5120.0')
            writer.write(legacy, t0 + i * 10**7, cdr(block, POINT_CLOUD, 4 * (i % 3)))
    writer.close()
    fast, slow = read_bag(path, monkeypatch, True), read_bag(path, monkeypatch, False)
    assert set(fast[1]['faults']) == {'rejected_message', 'undecodable_message',
                                      'time_backwards'}
    assert fast[1]['messages_read']['/rig/vibration'] == 8
    # 8 clouds: 3 with 8 bytes of padding (undecodable), 1 without a rate (rejected)
    assert sum(isinstance(r, VibrationBlock) and r.frame_id == 'rig' for r in fast[0]) == 4
    assert_same_reading(fast, slow)


def test_our_writers_bag_is_read_by_the_fast_decoders(tmp_path, monkeypatch):
    """A bag of BagRecorder: every message decoded directly (rosbags is never asked)."""
    records = [SpeedSample(10**18 + i * 10**7, ('engine', 'dyno'),
                           np.array([10.0 + i, 5.0]), np.array([0.1 * i, np.nan]))
               for i in range(50)]
    records += [VibrationBlock(10**18 + i * 10**8, 2048.0, ('de_y',),
                               np.full((256, 1), i, np.float32)) for i in range(5)]
    path = write_bag(tmp_path / 'ours', sorted(records, key=lambda r: r.stamp_ns))
    fast = read_bag(path, monkeypatch, True)

    def refuse(*args):
        raise AssertionError(f'rosbags asked to deserialise {args[2]}')
    with monkeypatch.context() as patch:
        patch.setattr(bag_source, 'deserialize', refuse)
        assert_same_reading(read_bag(path, monkeypatch, True), fast)
    assert_same_reading(fast, read_bag(path, monkeypatch, False))
    assert len(fast[0]) == 55 and not fast[1]['faults']


@pytest.mark.parametrize('bag', BAGS, ids=lambda p: p.name)
def test_every_recorded_bag_reads_the_same_with_and_without_the_fast_decoders(bag, monkeypatch):
    """The bags rosbag2 recorded (test/data): the same reading or the same error."""
    assert_same_reading(read_bag(bag, monkeypatch, True), read_bag(bag, monkeypatch, False))

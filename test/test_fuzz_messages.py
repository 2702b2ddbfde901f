"""
Property-based fuzz of the topic contract's decoders (hypothesis; profile ``ci`` is derandomized).

Every decoder, fed any message of its ROS type (empty, wrong sizes, NaN/inf
in every cell, wrong encodings and labels), either returns a record that
obeys the contract or raises MessageFormatError naming the topic; nothing
else ever escapes (an OverflowError on an infinite mode index used to kill
comparator_node).
"""
import math

from helpers import sample_prediction
from hypothesis import given
from hypothesis import strategies as st
import numpy as np
import pytest
from rotor_model.results import FAMILIES, WHIRLS
from rotor_monitor.records import VibrationBlock
from rotor_monitor.ros import messages
from sensor_msgs.msg import JointState, PointCloud2, PointField
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

SPECIALS = st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 0.0, -0.0, 2.0 ** 63])
FLOATS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), SPECIALS)
LABEL_TEXT = st.one_of(st.text(max_size=40), st.sampled_from(
    ['critical_speed', 'campbell_point', 'mode', 'campbell_point;orders=1,x',
     'campbell_point;operating_range_rpm=1', ','.join(messages.CRITICAL_SPEED_COLUMNS),
     ','.join(messages.CAMPBELL_COLUMNS)]))
TABLES = (('critical_speed', messages.CRITICAL_SPEED_COLUMNS, messages.decode_critical_speeds,
           messages.TOPIC_CRITICAL_SPEEDS),
          ('campbell_point', messages.CAMPBELL_COLUMNS, messages.decode_campbell,
           messages.TOPIC_CAMPBELL),
          ('mode', messages.CAMPBELL_COLUMNS, messages.decode_modes, messages.TOPIC_MODES))


def decodes_or_refuses(decode, msg, topic):
    """Return the decoded value, or None if MessageFormatError named the topic."""
    try:
        return decode(msg, topic)
    except messages.MessageFormatError as err:
        assert str(err).startswith(topic), err
        return None


@st.composite
def tables(draw):
    """Draw a Float64MultiArray near the contract: cells, sizes or labels broken."""
    index = draw(st.integers(0, len(TABLES) - 1))
    row_kind, columns, decode, topic = TABLES[index]
    n_rows = draw(st.integers(0, 4))
    table = np.zeros((n_rows, len(columns)))
    table[:, 0] = 1000.0
    table[:, 1] = 1.0
    for _ in range(draw(st.integers(0, 3))):
        if n_rows:
            table[draw(st.integers(0, n_rows - 1)), draw(st.integers(0, len(columns) - 1))] = \
                draw(FLOATS)
    msg = Float64MultiArray()
    label_rows = draw(st.one_of(st.just(row_kind), LABEL_TEXT))
    label_cols = draw(st.one_of(st.just(','.join(columns)), LABEL_TEXT))
    rows = draw(st.one_of(st.just(n_rows), st.integers(0, 2 ** 32 - 1)))
    cols = draw(st.one_of(st.just(len(columns)), st.integers(0, 2 ** 32 - 1)))
    dims = [MultiArrayDimension(label=label_rows, size=rows, stride=0),
            MultiArrayDimension(label=label_cols, size=cols, stride=0)]
    msg.layout.dim = dims[:draw(st.integers(0, 2))] if draw(st.booleans()) else dims
    msg.layout.data_offset = draw(st.one_of(st.just(0), st.integers(0, 2 ** 32 - 1)))
    data = table.ravel().tolist()
    cut = draw(st.one_of(st.just(len(data)), st.integers(0, len(data) + 3)))
    msg.data = (data + [0.0] * 3)[:cut]
    return msg, decode, topic, columns


@given(tables())
def test_table_decoders_return_valid_records_or_refuse(case):
    """model/* tables: a decoded row has finite mode indices and known codes, else one error."""
    msg, decode, topic, _ = case
    value = decodes_or_refuses(decode, msg, topic)
    if value is None:
        return
    if decode is messages.decode_critical_speeds:
        for cs in value:
            assert isinstance(cs.mode_index, int) and math.isfinite(cs.rpm)
            assert cs.family in FAMILIES and cs.whirl in WHIRLS
    elif decode is messages.decode_campbell:
        campbell, _ = value
        for mode in campbell.modes:
            assert isinstance(mode.index, int) and mode.family in FAMILIES
            assert mode.frequency_hz.shape == campbell.speeds_rpm.shape
    else:
        assert value.mode_index.dtype.kind == 'i'
        assert all(f in FAMILIES for f in value.family)


@st.composite
def point_clouds(draw):
    """Draw a PointCloud2 near the contract: fields, sizes, encodings or rate broken."""
    n_channels = draw(st.integers(0, 3))
    width = draw(st.integers(0, 8))
    block = VibrationBlock(10 ** 18, 1000.0, tuple(f'c{i}' for i in range(max(n_channels, 1))),
                           np.ones((max(width, 1), max(n_channels, 1)), np.float32))
    msg = messages.encode_vibration(block)
    mutation = draw(st.sampled_from(
        ['none', 'fields', 'datatype', 'offset', 'width', 'height', 'point_step', 'data',
         'frame_id', 'bigendian', 'names']))
    if mutation == 'fields':
        msg.fields = msg.fields[:n_channels]
    elif mutation == 'datatype':
        msg.fields[0].datatype = draw(st.integers(0, 255))
    elif mutation == 'offset':
        msg.fields[0].offset = draw(st.integers(0, 2 ** 32 - 1))
    elif mutation == 'width':
        msg.width = draw(st.integers(0, 2 ** 32 - 1))
    elif mutation == 'height':
        msg.height = draw(st.integers(0, 2 ** 32 - 1))
    elif mutation == 'point_step':
        msg.point_step = draw(st.integers(0, 2 ** 32 - 1))
    elif mutation == 'data':
        msg.data = bytes(draw(st.binary(max_size=64)))
    elif mutation == 'frame_id':
        msg.header.frame_id = draw(st.one_of(st.text(max_size=40), st.sampled_from([
            'rig;sample_rate_hz=nan', 'rig;sample_rate_hz=inf', 'rig;sample_rate_hz=-1',
            'rig;sample_rate_hz=1e300', 'rig;sample_rate_hz=', 'rig'])))
    elif mutation == 'bigendian':
        msg.is_bigendian = True
    elif mutation == 'names':
        for f in msg.fields:
            f.name = 'same'
    return msg


@given(point_clouds())
def test_vibration_decoder_returns_a_valid_block_or_refuses(msg):
    """vibration: a decoded block matches its fields and rate bounds, else one error."""
    block = decodes_or_refuses(messages.decode_vibration, msg, messages.TOPIC_VIBRATION)
    if block is None:
        return
    assert block.samples.shape == (int(msg.width), len(block.channels)) and block.samples.size
    assert 0 < block.sample_rate_hz <= messages.MAX_SAMPLE_RATE_HZ
    assert len(set(block.channels)) == len(block.channels)


@given(st.lists(st.text(max_size=8), max_size=3), st.lists(FLOATS, max_size=4),
       st.lists(FLOATS, max_size=4))
def test_speed_decoder_returns_a_valid_sample_or_refuses(names, velocity, position):
    """speed: one velocity per name (0 or one position each), never an empty sample."""
    msg = JointState(name=names, velocity=velocity, position=position)
    sample = decodes_or_refuses(messages.decode_speed, msg, messages.TOPIC_SPEED)
    if sample is not None:
        assert sample.names and sample.velocity_rad_s.size == len(sample.names)
        assert sample.position_rad is None or sample.position_rad.size == len(sample.names)


def test_an_empty_critical_speed_table_is_a_valid_prediction():
    """No critical speed in range is a prediction, not an error."""
    prediction = sample_prediction()
    empty = messages.encode_critical_speeds([])
    decoded = messages.decode_prediction(empty, messages.encode_campbell(prediction.campbell))
    assert decoded.critical_speeds == [] and len(decoded.campbell.modes) == 1


@pytest.mark.parametrize('column, value', [('mode_index', math.inf), ('mode_index', math.nan),
                                           ('family', math.nan), ('whirl', math.inf),
                                           ('rpm', math.nan), ('mode_index', 1e300)])
def test_a_non_finite_critical_speed_cell_is_refused_naming_it(column, value):
    """The rows that killed comparator_node (OverflowError) are one MessageFormatError."""
    msg = messages.encode_critical_speeds(sample_prediction().critical_speeds)
    msg.data[messages.CRITICAL_SPEED_COLUMNS.index(column)] = value
    with pytest.raises(messages.MessageFormatError, match=rf'model/critical_speeds: {column}'):
        messages.decode_critical_speeds(msg)


def test_a_campbell_row_with_a_nan_family_or_infinite_mode_is_refused():
    """model/campbell: family NaN and mode index inf name the column."""
    for column, value in (('family', math.nan), ('mode_index', math.inf)):
        msg = messages.encode_campbell(sample_prediction().campbell)
        msg.data[messages.CAMPBELL_COLUMNS.index(column)] = value
        with pytest.raises(messages.MessageFormatError, match=f'model/campbell: {column}'):
            messages.decode_campbell(msg)


def test_empty_and_absurd_vibration_messages_are_refused():
    """An empty PointCloud2, zero samples, repeated names, a 1e300 Hz rate: one error each."""
    with pytest.raises(messages.MessageFormatError, match='sample_rate_hz'):
        messages.decode_vibration(PointCloud2())
    block = VibrationBlock(0, 1000.0, ('a', 'b'), np.ones((4, 2), np.float32))
    msg = messages.encode_vibration(block)
    msg.width, msg.row_step, msg.data = 0, 0, b''
    with pytest.raises(messages.MessageFormatError, match='width=0'):
        messages.decode_vibration(msg)
    msg = messages.encode_vibration(block)
    msg.fields = [PointField(name='a', offset=4 * i, datatype=7, count=1) for i in range(2)]
    with pytest.raises(messages.MessageFormatError, match='repeat'):
        messages.decode_vibration(msg)
    msg = messages.encode_vibration(block)
    msg.header.frame_id = 'rig;sample_rate_hz=1e300'
    with pytest.raises(messages.MessageFormatError, match='allowed'):
        messages.decode_vibration(msg)
    with pytest.raises(messages.MessageFormatError, match='name is empty'):
        messages.decode_speed(JointState())

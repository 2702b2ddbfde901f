"""
The split of ros/messages.py and ingest/sources.py (issue 16): one contract, one interface.

``messages`` is the contract module and imports none of its codecs (they import it), yet
every codec stays reachable as ``messages.<name>``; ``sources`` is the one place a caller
imports a source from, and :class:`Source` is an abstract interface.
"""
import importlib
import subprocess
import sys
import textwrap

import can
import pytest
from rotor_monitor.ingest import bag_source, bag_types, can_sources, source_base, sources
from rotor_monitor.ros import messages


def run_child(body):
    """Run ``body`` in a fresh interpreter (nothing imported yet); return the process."""
    return subprocess.run([sys.executable, '-c', textwrap.dedent(body)], capture_output=True,
                          text=True, timeout=120)


def test_contract_module_imports_no_codec_and_numpy():
    """Importing the contract loads neither the codecs nor numpy: it is the leaf they import."""
    done = run_child("""
        import sys
        import rotor_monitor.ros.messages
        loaded = sorted(m for m in sys.modules
                        if m == 'numpy' or m.startswith('rotor_monitor.ros.'))
        print(loaded)
        assert loaded == ['rotor_monitor.ros.messages'], loaded
    """)
    assert done.returncode == 0, done.stdout + done.stderr


def test_a_codec_module_imported_first_has_no_import_cycle():
    """Importing a codec module before the contract works, and both name the same function."""
    done = run_child("""
        from rotor_monitor.ros import prediction_encoding
        from rotor_monitor.ros import messages
        assert messages.decode_prediction is prediction_encoding.decode_prediction
        from rotor_monitor.ros.messages import decode_speed, TOPIC_SPEED
        from rotor_monitor.ros.encoding import decode_speed as direct
        assert decode_speed is direct and TOPIC_SPEED == 'speed'
    """)
    assert done.returncode == 0, done.stdout + done.stderr


def test_every_codec_is_reachable_from_the_contract_module():
    """``messages.<name>`` is the codec module's own object for every exported name."""
    names = 0
    for module_name in messages.CODEC_MODULES:
        module = importlib.import_module(module_name)
        for name in module.__all__:
            assert getattr(messages, name) is getattr(module, name), name
            names += 1
    # 10 stream codecs + stamps, 12 model/* codecs, 2 typestore helpers (and RosMessage)
    assert names >= 26
    assert messages.encode_vibration_typed.__module__ == 'rotor_monitor.ros.encoding'


def test_an_unknown_name_of_the_contract_module_is_an_attribute_error():
    """A typo is an AttributeError naming the module and the name (hasattr works)."""
    with pytest.raises(AttributeError, match="'rotor_monitor.ros.messages' has no attribute "
                                             "'decode_sped'"):
        messages.decode_sped
    assert not hasattr(messages, '_decode_vibration_typed'), 'private names stay private'


def test_source_is_an_abstract_interface():
    """Source cannot be instantiated, nor can a source without recv (python-can BusABC)."""
    with pytest.raises(TypeError, match='abstract'):
        sources.Source()

    class NoRecv(sources.Source):
        pass

    with pytest.raises(TypeError, match='recv'):
        NoRecv()

    class NoRecords(sources.ReplaySource):
        pass

    with pytest.raises(TypeError, match='_records'):
        NoRecords('x.log', 1.0)


def test_every_source_name_is_importable_from_sources():
    """``sources`` re-exports the implementations themselves, not copies."""
    homes = (source_base, can_sources, bag_source, bag_types)
    for name in sources.__all__:
        value = getattr(sources, name)
        defined = [m for m in homes if name in vars(m)]
        if not defined:  # the registry itself lives in sources
            assert name in ('open_source', 'SOURCE_KINDS'), f'{name} not in a source module'
        assert all(vars(m)[name] is value for m in defined), name
    assert sources.JOINT_STATE == messages.TOPIC_TYPES[messages.TOPIC_SPEED]
    assert sources.POINT_CLOUD == messages.LEGACY_TYPES[messages.TOPIC_VIBRATION]


def test_open_source_opens_every_kind_it_lists(tmp_path):
    """Each of SOURCE_KINDS gives its implementation ('auto' from the path); others are refused."""
    log = tmp_path / 'run.log'
    log.write_text('(1700000000.000000) can0 101#0102\n')
    expected = {'bus': sources.BusSource, 'log': sources.LogSource, 'auto': sources.LogSource}
    for kind in sources.SOURCE_KINDS:
        if kind == 'bag':
            with pytest.raises(sources.SourceError, match='no_bag: no such file or directory'):
                sources.open_source(kind, tmp_path / 'no_bag')
            continue
        with sources.open_source(kind, log, rate=0.0, interface='virtual',
                                 channel='r4-split') as source:
            assert type(source) is expected[kind] and source.replay == (kind != 'bus')
            if source.replay:
                frame = source.recv()
                assert isinstance(frame, can.Message) and frame.arbitration_id == 0x101
                assert source.recv() is None and source.finished
    with pytest.raises(sources.SourceError, match="source 'serial': allowed bus, log, bag, auto"):
        sources.open_source('serial')

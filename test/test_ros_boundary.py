"""
The ROS boundary: rotor_model and the offline parts of rotor_monitor import and run without ROS.

A child interpreter refuses every ROS Python package (rclpy, rosidl, *_msgs,
builtin_interfaces, launch, ament_index) through a meta-path finder, then imports the
offline modules and replays a small bag. Only the node modules, the bag writer and
``up``/``demo`` may need ROS.
"""
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from rotor_monitor.records import SpeedSample, VibrationBlock
from rotor_monitor.ros.bag_writer import BagRecorder
from rotor_monitor.shipped import config_path

OFFLINE_MODULES = (
    'rotor_model.cli', 'rotor_model.assembly', 'rotor_model.campbell', 'rotor_model.forced',
    'rotor_monitor.cli', 'rotor_monitor.ingest.sources', 'rotor_monitor.ingest.source_base',
    'rotor_monitor.ingest.can_sources', 'rotor_monitor.ingest.bag_source',
    'rotor_monitor.ingest.bag_types', 'rotor_monitor.ingest.can_codec',
    'rotor_monitor.ingest.block_assembler', 'rotor_monitor.analysis.dsp',
    'rotor_monitor.analysis.order_tracking', 'rotor_monitor.alarms',
    'rotor_monitor.analysis.comparator', 'rotor_monitor.analysis.prediction',
    'rotor_monitor.analysis.resonance', 'rotor_monitor.offline.replay',
    'rotor_monitor.commands.replay', 'rotor_monitor.offline.report', 'rotor_monitor.sim.simulator',
    'rotor_monitor.ros.messages', 'rotor_monitor.ros.encoding',
    'rotor_monitor.ros.prediction_encoding', 'rotor_monitor.ros.msg_definitions',
    'rotor_monitor.views.rerun_view',
)

BLOCKER = textwrap.dedent("""
    import importlib.abc
    import sys

    ROS = ('rclpy', 'rosidl', 'rpyutils', 'builtin_interfaces', 'launch', 'ament_index_python',
           'rcl_interfaces', 'rosgraph_msgs')

    class NoRos(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            top = name.split('.')[0]
            if top in ROS or top.startswith(ROS) or top.endswith('_msgs'):
                raise ImportError(f'ROS package {name!r} imported on the offline path')
            return None

    sys.meta_path.insert(0, NoRos())
""")


def run_blocked(body, *args):
    """Run ``body`` in a child interpreter that refuses every ROS package; return it."""
    code = BLOCKER + textwrap.dedent(body)
    return subprocess.run([sys.executable, '-c', code, *args], capture_output=True, text=True,
                          timeout=300)


@pytest.mark.slow
def test_offline_modules_import_without_ros():
    """Every offline module imports with rclpy and the message packages refused."""
    done = run_blocked("""
        import importlib
        import sys
        for name in sys.argv[1:]:
            importlib.import_module(name)
        leaked = sorted(m for m in sys.modules if m.startswith('rclpy') or m.endswith('_msgs'))
        assert not leaked, leaked
        print('imported', len(sys.argv) - 1)
    """, *OFFLINE_MODULES)
    assert done.returncode == 0, done.stderr[-3000:]
    assert f'imported {len(OFFLINE_MODULES)}' in done.stdout


@pytest.mark.slow
def test_a_small_replay_runs_without_ros(tmp_path):
    """A bag written here (with ROS) replays into a report in a child without ROS."""
    fs, block, seconds = 2048.0, 1024, 12.0
    rng = np.random.default_rng(0)
    start = 1_767_225_600 * 1_000_000_000
    bag = tmp_path / 'bag'
    with BagRecorder(str(bag), 'mcap') as recorder:
        for i in range(int(seconds * 100)):
            t = i / 100.0
            w = 2 * np.pi * (500.0 + 100.0 * t) / 60.0
            recorder.write(SpeedSample(start + int(t * 1e9), ('xhd',), np.array([w]),
                                       np.array([(w * t) % (2 * np.pi)])))
        sensors = ('pb_y', 'pb_z')
        for k in range(int(seconds * fs / block)):
            samples = rng.normal(0.0, 0.1, (block, len(sensors)))
            recorder.write(VibrationBlock(start + int(k * block / fs * 1e9), fs, sensors,
                                          samples))
    report = tmp_path / 'report'
    done = run_blocked("""
        import sys
        from rotor_monitor.cli import main
        code = main(['replay', sys.argv[1], '--config', sys.argv[2], '--report', sys.argv[3],
                     '--no-rerun', '--quiet', '--single-process'])
        leaked = sorted(m for m in sys.modules if m.startswith('rclpy') or m.endswith('_msgs'))
        assert not leaked, leaked
        sys.exit(code)
    """, str(bag), config_path('example_rig.yaml'), str(report))
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
    assert (report / 'summary.json').exists() and (report / 'report.html').exists()

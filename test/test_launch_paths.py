"""
Every shipped launch path publishes predictions with the shipped parameter files.

- ``rotor-monitor up`` with every shipped params file (model, comparator, ingest);
- the standalone ``model_node`` executable with ``config/model_node.yaml``;
- ``launch/monitor.launch.py``: loaded (with the real ``launch`` packages where a ROS
  install has them, else through recording stand-ins, since no launch wheels exist on
  PyPI) and every node description checked against the console scripts and the files.

A subscriber in this process must receive the latched model/critical_speeds and
model/campbell tables from the other process.
"""
import ast
import importlib.util
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
import types

from diagnostic_msgs.msg import DiagnosticArray
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rotor_monitor.ros import messages
import yaml

pytestmark = [pytest.mark.ros, pytest.mark.slow]
ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / 'config'
PARAMS = sorted(CONFIG.glob('*_node.yaml'))
BIN = Path(sys.executable).parent


def test_no_shipped_params_file_holds_an_empty_list():
    """Ship no empty list: rcl hands an empty YAML list over as an unset parameter."""
    assert {p.name for p in PARAMS} == {'comparator_node.yaml', 'ingest_node.yaml',
                                        'model_node.yaml'}
    for path in PARAMS:
        document = yaml.safe_load(path.read_text())
        for section in document.values():
            for name, value in section['ros__parameters'].items():
                assert value != [], f'{path.name}: {name} is an empty list'


def latched_predictions(namespace, process, timeout_s=600.0):
    """
    Return (critical_speeds, campbell, diagnostics names) received under ``namespace``.

    Waits while the child ``process`` runs (a loaded machine solves the model slowly), at
    most ``timeout_s``, a safety net: a child that died ends the wait at once.
    """
    got = {'critical': [], 'campbell': [], 'diagnostics': set()}
    node = rclpy.create_node('launch_path_listener')
    prefix = f'/{namespace}/' if namespace else '/'
    for key, topic in (('critical', messages.TOPIC_CRITICAL_SPEEDS),
                       ('campbell', messages.TOPIC_CAMPBELL)):
        node.create_subscription(messages.topic_class(topic), prefix + topic, got[key].append,
                                 messages.PREDICTION_QOS)
    node.create_subscription(
        DiagnosticArray, messages.TOPIC_DIAGNOSTICS,
        lambda m: got['diagnostics'].update(s.name for s in m.status), 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    end = time.monotonic() + timeout_s
    try:
        while time.monotonic() < end and process.poll() is None and not (
                got['critical'] and got['campbell']):
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()
        node.destroy_node()
    return got


@pytest.fixture
def ros(dds_env):
    """Initialise rclpy for the listener of this test."""
    rclpy.init()
    yield
    rclpy.try_shutdown()


def stop(process):
    """SIGINT ``process`` and return (exit code, stderr)."""
    process.send_signal(signal.SIGINT)
    try:
        _, err = process.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        process.kill()
        _, err = process.communicate()
    return process.returncode, err


def check_prediction(got):
    """Check that the latched tables decode and hold the example rig's critical speeds."""
    assert got['critical'] and got['campbell'], 'no latched prediction received'
    critical = messages.decode_critical_speeds(got['critical'][-1])
    campbell, rig = messages.decode_campbell(got['campbell'][-1])
    assert critical and campbell.modes and rig
    assert all(c.rpm > 0 for c in critical)


def test_up_with_every_shipped_params_file_publishes_predictions(ros, tmp_path):
    """`rotor-monitor up --ingest` with the three shipped params files: predictions arrive."""
    namespace = 'cell_up'
    argv = [str(BIN / 'rotor-monitor'), 'up', '--config', str(CONFIG / 'example_rig.yaml'),
            '--namespace', namespace, '--ingest', '--duration', '900']  # stopped below
    for path in PARAMS:
        argv += ['--params-file', str(path)]
    process = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    try:
        got = latched_predictions(namespace, process)
    finally:
        code, err = stop(process)
    check_prediction(got)
    assert code == 0, err[-2000:]
    assert 'Traceback' not in err


def test_model_node_executable_with_the_shipped_params_file(ros):
    """`model_node --ros-args --params-file config/model_node.yaml` publishes a prediction."""
    namespace = 'cell_model'
    process = subprocess.Popen(
        [str(BIN / 'model_node'), '--ros-args', '-r', f'__ns:=/{namespace}',
         '--params-file', str(CONFIG / 'model_node.yaml')],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        got = latched_predictions(namespace, process)
    finally:
        code, err = stop(process)
    check_prediction(got)
    assert 'Traceback' not in err, err[-3000:]


class _Recorder:
    """A stand-in for a launch class: keeps its constructor's arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _Configuration(_Recorder):
    """Stand-in for LaunchConfiguration (its first argument is the launch argument's name)."""


def _configurations(item):
    """Return the launch argument names that ``item`` (any nesting of stand-ins) reads."""
    if isinstance(item, _Configuration):
        return {item.args[0]}
    if isinstance(item, _Recorder):
        return set().union(*map(_configurations, [*item.args, *item.kwargs.values()]))
    if isinstance(item, dict):
        return set().union(*map(_configurations, item.values()))
    if isinstance(item, (list, tuple)):
        return set().union(*map(_configurations, item))
    return set()


def _load_launch_description():
    """Return (description, stand-ins used) of launch/monitor.launch.py."""
    try:
        import launch  # noqa: F401 - a ROS install: use the real packages
        import launch_ros  # noqa: F401
        stand_ins = {}
    except ImportError:
        classes = {
            'launch': {'LaunchDescription': _Recorder},
            'launch.actions': {'DeclareLaunchArgument': _Recorder},
            'launch.conditions': {'IfCondition': _Recorder},
            'launch.substitutions': {'LaunchConfiguration': _Configuration},
            'launch_ros': {},
            'launch_ros.actions': {'Node': _Recorder},
            'launch_ros.parameter_descriptions': {'ParameterValue': _Recorder},
        }
        stand_ins = {name: types.SimpleNamespace(**members) for name, members in classes.items()}
    share = types.SimpleNamespace(get_package_share_directory=lambda package: str(ROOT))
    saved = {name: sys.modules.get(name) for name in [*stand_ins, 'ament_index_python.packages']}
    try:
        sys.modules.update(stand_ins)
        sys.modules['ament_index_python.packages'] = share
        spec = importlib.util.spec_from_file_location('monitor_launch',
                                                      ROOT / 'launch' / 'monitor.launch.py')
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        description = module.generate_launch_description()
    finally:
        for name, old in saved.items():
            if old is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = old
    return description, bool(stand_ins)


def _console_scripts():
    """Return the console script names of setup.py."""
    tree = ast.parse((ROOT / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                    return {ast.literal_eval(e).split('=')[0].strip() for e in value.elts}
    raise AssertionError('setup.py has no console_scripts')


def test_launch_file_nodes_match_executables_and_files():
    """Every node of the launch file is a console script; every default file exists."""
    description, stand_in = _load_launch_description()
    if not stand_in:
        pytest.skip('real launch packages: `ros2 launch --show-args` covers this on ROS')
    entities = description.args[0]
    arguments = {e.args[0] if e.args else e.kwargs['name']: e.kwargs
                 for e in entities if 'default_value' in e.kwargs or 'description' in e.kwargs}
    nodes = [e for e in entities if 'executable' in e.kwargs]
    scripts = _console_scripts()
    assert {n.kwargs['executable'] for n in nodes} >= {'model_node', 'comparator_node'}
    for node in nodes:
        assert node.kwargs['package'] == 'rotor_monitor'
        assert node.kwargs['executable'] in scripts, node.kwargs['executable']
    for name, spec in arguments.items():
        assert spec.get('description'), f'launch argument {name} has no description'
        default = spec.get('default_value', '')
        if isinstance(default, str) and default.endswith(('.yaml', '.dbc')):
            assert os.path.isfile(default), f'launch argument {name}: {default} missing'
    # Each LaunchConfiguration a node reads (parameters, condition) is a declared argument.
    used = _configurations(nodes)
    assert used and used <= set(arguments), used - set(arguments)
    ingest = [n for n in nodes if n.kwargs['executable'] == 'ingest_node']
    assert ingest and _configurations(ingest[0].kwargs['condition']) == {'ingest'}
    for node in nodes:
        files = [f'{node.kwargs["executable"]}_params'.replace('_node', '')]
        assert _configurations(node.kwargs['parameters']) >= set(files)

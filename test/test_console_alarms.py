"""
``rotor-monitor alarms``: the operator console, as its state and as a process on DDS.

The state (:class:`AlarmBoard`) is fed decoded statuses; the process tests
publish alarm and overall arrays from this process and read what the
console prints (``--once``, and the one-line changes of a piped run).
"""
import os
import shutil
import subprocess
import sys
import time

import pytest
from rotor_monitor.alarms.console import AlarmBoard, format_change, render
from rotor_monitor.records import AlarmStatus, ERROR, OK, OverallLevel, STALE, WARN

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NS = 1_000_000_000
T0 = 1_767_225_600 * NS


def critical(level, message, rpm='1700', **extra):
    """Return a critical_speed status with the comparator's value keys."""
    return AlarmStatus('critical_speed', level, message, {
        'speed_rpm': rpm, 'nearest_critical_rpm': '1747', 'nearest_mode': '3',
        'separation_pct': '-2.7', 'required_margin_pct': '16.2', **extra})


def overall_level(sensor, stamp_ns, value, velocity_rms_mm_s, amplitude_1x_mm_s):
    """Return an OverallLevel at 1700 rpm."""
    return OverallLevel(sensor, stamp_ns, velocity_rms_mm_s, 1.0, amplitude_1x_mm_s, 0.0,
                        1700.0, value)


def level(source, value, message='ok'):
    """Return a plain status."""
    return AlarmStatus(source, value, message, {})


def test_board_first_out_changes_and_stale_periods():
    """First out is the first to leave OK (kept until all are OK); STALE periods after data."""
    board = AlarmBoard()
    start = board.on_alarms(T0, [critical(STALE, 'no speed data', rpm='nan'),
                                 level('vibration_level/de_y', STALE)])
    assert [c.level for c in start] == [STALE, STALE]  # the first state is a change ...
    board.on_alarms(T0 + 1 * NS, [critical(OK, 'clear'), level('vibration_level/de_y', OK)])
    changes = board.on_alarms(T0 + 2 * NS, [
        critical(WARN, 'inside 16.2 % margin of critical speed 1747 rpm',
                 last_event='run-up into the margin'),
        level('vibration_level/de_y', OK)])
    assert [(c.source, c.level) for c in changes] == [
        ('critical_speed', WARN), ('critical_speed', None)]
    board.on_alarms(T0 + 3 * NS, [critical(WARN, 'inside'),
                                  level('vibration_level/de_y', ERROR, '12.1 mm/s')])
    assert board.first_out == ('critical_speed', WARN, T0 + 2 * NS)
    assert board.worst == {'critical_speed': WARN, 'vibration_level/de_y': ERROR}
    # ... but no STALE period: the sources had not been live yet. Now one goes stale twice.
    board.on_alarms(T0 + 4 * NS, [critical(OK, 'clear'), level('vibration_level/de_y', STALE)])
    assert board.first_out is None  # nothing in WARN/ERROR: cleared
    board.on_alarms(T0 + 6 * NS, [critical(OK, 'clear'), level('vibration_level/de_y', OK)])
    board.on_alarms(T0 + 7 * NS, [critical(OK, 'clear'), level('vibration_level/de_y', STALE)])
    board.finish(T0 + 7 * NS + NS // 2)
    periods = board.stale['vibration_level/de_y']
    assert (periods.count, periods.total_s, periods.longest_s) == (2, 2.5, 2.0)
    assert board.stale_summary() == [
        'vibration_level/de_y: STALE 2 times, 2.5 s in all, longest 2.0 s']
    assert board.changes == 10
    assert board.nearest_critical() == ('mode 3 at 1747 rpm: -2.7 % away at 1700 rpm '
                                        '(margin required 16.2 %)')


def test_board_takes_the_comparators_first_out_mark():
    """The comparator's 'first_out' value names the source even if one array showed both."""
    board = AlarmBoard()
    board.on_alarms(T0, [critical(WARN, 'inside'),
                         AlarmStatus('vibration_level/de_y', ERROR, 'danger',
                                     {'first_out': 'alert,danger'})])
    assert board.first_out[0] == 'vibration_level/de_y'


def test_change_line_and_rendered_view():
    """One line per change (time, level, source, speed, message); the view shows all parts."""
    board = AlarmBoard()
    board.on_alarms(T0 + 3_723 * NS, [critical(WARN, 'inside 16.2 % margin')])
    board.on_overall([overall_level('de_y', T0, OK, 4.25, 3.5)])
    line = format_change(board.events[0])
    assert line == '[01:02:03.0] WARN  critical_speed at 1700 rpm: inside 16.2 % margin'
    assert format_change(board.events[0], T0 + 3_700 * NS).startswith('[  23.0 s] WARN')
    from rich.console import Console
    console = Console(width=120, record=True, color_system=None)
    console.print(render(board, 'cell3'))
    text = console.export_text()
    for part in ('first out: critical_speed WARN at 01:02:03.0', 'mode 3 at 1747 rpm',
                 'de_y', '4.25', '3.50', 'events:', line):
        assert part in text, (part, text)


# -- the console as a process on DDS ----------------------------------------------------------

@pytest.fixture
def publisher(dds_env):
    """Yield a node in /cell7 publishing alarm and overall arrays (latched alarms)."""
    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rotor_monitor.ros import messages
    rclpy.init()
    node = rclpy.create_node('test_alarm_source', namespace='/cell7')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    pubs = (node.create_publisher(DiagnosticArray, messages.TOPIC_ALARMS, messages.ALARM_QOS),
            node.create_publisher(DiagnosticArray, messages.TOPIC_OVERALL, messages.OVERALL_QOS))
    yield node, executor, pubs
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


def console_cmd(*args):
    """Return the argv of the console in a child process."""
    return [sys.executable, '-m', 'rotor_monitor.cli', 'alarms', '--namespace', 'cell7', *args]


@pytest.mark.ros
def test_console_once_shows_a_published_alarm_array(publisher):
    """A latched alarm array published before the console starts is shown, with first out."""
    from rotor_monitor.ros import messages
    node, executor, (alarms, _) = publisher
    now = node.get_clock().now().nanoseconds
    alarms.publish(messages.encode_alarms([
        critical(WARN, 'inside 16.2 % margin of critical speed 1747 rpm (mode 3 lateral)',
                 first_out='alert'),
        level('vibration_level/de_y', ERROR, '12.3 mm/s RMS above danger 11.2 mm/s')], now))
    proc = subprocess.Popen(console_cmd('--once', '--timeout', '60'), cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, COLUMNS='160'))
    end = time.monotonic() + 90.0
    while proc.poll() is None and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.1)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert 'rotor-monitor alarms /cell7' in out
    assert 'first out: critical_speed WARN' in out
    assert 'mode 3 at 1747 rpm: -2.7 % away at 1700 rpm (margin required 16.2 %)' in out
    assert '12.3 mm/s RMS above danger 11.2 mm/s' in out and 'ERROR' in out


@pytest.mark.ros
def test_console_prints_each_change_as_it_comes(publisher):
    """Piped (no terminal): one line per level change and event while arrays arrive."""
    from rotor_monitor.ros import messages
    node, executor, (alarms, overall) = publisher
    proc = subprocess.Popen(console_cmd('--duration', '40'), cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    script = [[critical(OK, 'clear of all critical speeds')],
              [critical(WARN, 'inside margin', last_event='entered the margin of 1747 rpm')],
              [critical(ERROR, 'dwelling')], [critical(OK, 'clear of all critical speeds')]]
    try:
        end = time.monotonic() + 60.0
        while node.count_subscribers(messages.TOPIC_ALARMS) < 1 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
        assert node.count_subscribers(messages.TOPIC_ALARMS) >= 1, 'the console never subscribed'
        for statuses in script:
            stamp = node.get_clock().now().nanoseconds
            alarms.publish(messages.encode_alarms(statuses, stamp))
            overall.publish(messages.encode_overall(
                [overall_level('de_y', stamp, OK, 2.0, 1.5)], stamp))
            executor.spin_once(timeout_sec=0.5)
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=30)
    lines = [line.split('] ', 1)[1] for line in out.splitlines() if line.startswith('[')]
    assert lines[:5] == ['OK    critical_speed at 1700 rpm: clear of all critical speeds',
                         'WARN  critical_speed at 1700 rpm: inside margin',
                         'EVENT entered the margin of 1747 rpm',
                         'ERROR critical_speed at 1700 rpm: dwelling',
                         'OK    critical_speed at 1700 rpm: clear of all critical speeds'], out


@pytest.mark.ros
@pytest.mark.skipif(not shutil.which('tmux'), reason='tmux is not installed '
                    '(apt-get install -y tmux)')
def test_console_live_view_in_a_terminal(publisher, tmp_path):
    """In a real terminal (tmux) the live table shows the level and the overall vibration."""
    from rotor_monitor.ros import messages
    node, executor, (alarms, overall) = publisher
    session = f'rotor-console-{os.getpid()}'
    env = ' '.join(f'{k}={os.environ[k]}' for k in (
        'ROS_DOMAIN_ID', 'FASTDDS_BUILTIN_TRANSPORTS', 'ROS_AUTOMATIC_DISCOVERY_RANGE')
        if k in os.environ)
    command = f'env {env} ' + ' '.join(console_cmd('--duration', '60'))
    subprocess.run(['tmux', 'new-session', '-d', '-s', session, '-x', '150', '-y', '40',
                    '-c', ROOT, command], check=True)
    try:
        end = time.monotonic() + 60.0
        screen = ''
        while time.monotonic() < end:
            stamp = node.get_clock().now().nanoseconds
            alarms.publish(messages.encode_alarms([
                critical(ERROR, 'dwelling 11.0 s quasi-steady', first_out='alert,danger')],
                stamp))
            overall.publish(messages.encode_overall(
                [overall_level('block_y', stamp, WARN, 7.75, 6.5)], stamp))
            executor.spin_once(timeout_sec=0.5)
            screen = subprocess.run(['tmux', 'capture-pane', '-p', '-t', session],
                                    capture_output=True, text=True).stdout
            if 'block_y' in screen and 'dwelling 11.0 s' in screen:
                break
        assert 'first out: critical_speed ERROR' in screen, screen
        assert 'dwelling 11.0 s quasi-steady' in screen and '7.75' in screen, screen
    finally:
        subprocess.run(['tmux', 'kill-session', '-t', session], capture_output=True)

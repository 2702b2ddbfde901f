"""
comparator_node's parameters: one table of name, default, description and range.

The live node declares them with these descriptors; the offline replay
(``--params-file``) reads the same table and applies the same ranges.
No ROS here.
"""
from typing import Any

from rotor_model.errors import ConfigError
from rotor_monitor.alarms import (
    CriticalSpeedConfig,
    ModelDriftConfig,
    SensorHealthConfig,
    SetpointConfig,
)
from rotor_monitor.analysis.comparator import ComparatorConfig
from rotor_monitor.analysis.dsp import SpectrumConfig

# name: (default, description, (low, high) or None); all read-only after start.
PARAMETERS = {
    'reference_shaft': ('', "JointState name of the reference shaft ('' = first entry)", None),
    'orders': ([0.0], 'Orders tracked besides 1x and the prediction orders (0 = none)', None),
    'order_tracks': (True, 'Compute order amplitudes (1x amplitude/phase, dashboard order '
                     'tracks); no alarm uses them', None),
    'nperseg': (4096, 'Samples per FFT segment', (16, 1 << 20)),
    'overlap': (0.5, 'Fraction of a segment shared with the next', (0.0, 0.95)),
    'window': ('hann', 'scipy.signal window name', None),
    'averages': (4, 'Segments in the PSD average', (1, 1000)),
    'band_low_hz': (10.0, 'Low edge of the overall-level band, Hz (ISO 20816: 10)', (0.0, 1e5)),
    'band_high_hz': (1000.0, 'High edge of the overall-level band, Hz', (0.1, 1e5)),
    'dwell_time_s': (10.0, 'Quasi-steady time inside a critical-speed margin before ERROR, s',
                     (0.0, 1e4)),
    'steady_rate_rpm_s': (20.0, 'Speed rate below which the machine dwells (quasi-steady); '
                          'faster is a run-up/coast-down pass, rpm/s', (0.0, 1e5)),
    'max_inside_time_s': (60.0, 'Time inside a critical-speed margin before ERROR at any '
                          'rate, s', (0.1, 1e5)),
    'critical_hysteresis_pct': (1.0, 'Margin exit hysteresis, % of the critical speed',
                                (0.0, 50.0)),
    'critical_off_delay_s': (0.5, 'Time outside before a critical WARN clears, s', (0.0, 1e3)),
    'default_margin_pct': (15.0, 'Margin when the prediction has none, %', (0.0, 100.0)),
    'max_acceleration_rpm_s': (10000.0, 'Faster speed changes are implausible, rpm/s',
                               (1.0, 1e7)),
    'stale_timeout_s': (1.0, 'No data for longer -> STALE, s', (0.01, 1e3)),
    'alert_mm_s': (4.5, 'Vibration alert setpoint, mm/s RMS (ISO 20816-3 zone B/C)',
                   (0.0, 1e4)),
    'danger_mm_s': (7.1, 'Vibration danger setpoint, mm/s RMS (zone C/D)', (0.0, 1e4)),
    'level_hysteresis': (0.05, 'Vibration level hysteresis, fraction of setpoint', (0.0, 0.9)),
    'level_on_delay_s': (1.0, 'Vibration alarm on-delay, s', (0.0, 1e3)),
    'level_off_delay_s': (2.0, 'Vibration alarm off-delay, s', (0.0, 1e3)),
    'passing_multiplier': (2.0, 'Setpoint multiplier inside a critical margin', (1.0, 10.0)),
    'drift_tolerance_pct': (5.0, 'Allowed mode frequency error, %', (0.1, 100.0)),
    'drift_on_delay_s': (10.0, 'Sustained mismatch before model_drift WARN, s', (0.0, 1e4)),
    'full_scale_m_s2': (490.3, 'Accelerometer input range (clipping), m/s^2', (1e-3, 1e7)),
    'flat_ptp_m_s2': (1e-4, 'Peak-to-peak at or below this is flat-lined, m/s^2', (0.0, 1e3)),
    'alarm_period_s': (1.0, 'Heartbeat period of the alarms topic, s', (0.01, 3600.0)),
    'overall_period_s': (0.5, 'Message time between vibration/overall messages, s',
                         (0.0, 3600.0)),
    'rerun_spawn': (False, 'Spawn a local Rerun viewer', None),
    'rerun_serve_grpc': (False, 'Serve the dashboard over gRPC on 127.0.0.1', None),
    'rerun_grpc_port': (9876, 'gRPC port of the Rerun server', (1, 65535)),
    'rerun_save_path': ('', "Save the dashboard to this .rrd file ('' = no)", None),
    'rerun_waterfall_period_s': (2.0, 'Message time between waterfall image updates on the '
                                 'dashboard, s (each one grows a saved .rrd)', (0.0, 3600.0)),
}


def check_ranges(values: dict[str, Any]) -> None:
    """
    Raise ValueError naming the first parameter whose type or value breaks its table entry.

    The node gets the same check from its ParameterDescriptors; the replay calls this.
    """
    for name, (default, _, bounds) in PARAMETERS.items():
        if name not in values:
            continue
        value = values[name]
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise ConfigError(f'{name}={value!r}: expected true or false')
            continue
        if isinstance(default, (int, float)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or (
                    isinstance(default, int) and not isinstance(value, int)):
                kind = 'an integer' if isinstance(default, int) else 'a number'
                raise ConfigError(f'{name}={value!r}: expected {kind}')
            if bounds and not bounds[0] <= value <= bounds[1]:
                raise ConfigError(f'{name}={value!r}: allowed {bounds[0]} .. {bounds[1]}')


def comparator_config(p: dict[str, Any]) -> ComparatorConfig:
    """Return the ComparatorConfig of a {parameter: value} dict (raises ValueError naming it)."""
    return ComparatorConfig(
        reference_shaft=p['reference_shaft'],
        orders=tuple(float(o) for o in p['orders'] if o > 0),
        spectrum=SpectrumConfig(p['nperseg'], p['overlap'], p['window'], p['averages'],
                                (p['band_low_hz'], p['band_high_hz'])),
        critical=CriticalSpeedConfig(
            dwell_time_s=p['dwell_time_s'], hysteresis_pct=p['critical_hysteresis_pct'],
            off_delay_s=p['critical_off_delay_s'], default_margin_pct=p['default_margin_pct'],
            max_acceleration_rpm_s=p['max_acceleration_rpm_s'],
            stale_timeout_s=p['stale_timeout_s'], steady_rate_rpm_s=p['steady_rate_rpm_s'],
            max_inside_time_s=p['max_inside_time_s']),
        level=SetpointConfig(p['alert_mm_s'], p['danger_mm_s'], hysteresis=p['level_hysteresis'],
                             on_delay_s=p['level_on_delay_s'],
                             off_delay_s=p['level_off_delay_s']),
        passing_multiplier=p['passing_multiplier'],
        order_tracks=bool(p['order_tracks']),
        drift=ModelDriftConfig(tolerance_pct=p['drift_tolerance_pct'],
                               on_delay_s=p['drift_on_delay_s']),
        health=SensorHealthConfig(stale_timeout_s=p['stale_timeout_s'],
                                  full_scale_m_s2=p['full_scale_m_s2'],
                                  flat_ptp_m_s2=p['flat_ptp_m_s2']))

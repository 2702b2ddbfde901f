"""
The settings of an offline replay (:func:`rotor_monitor.offline.replay.replay`).

One frozen dataclass, built with keywords; the live node's comparator
config rides in it unchanged, so the replay alarms as the node would. Beside
it what both sides of a replay derive from the settings and the prediction:
the orders tracked and the top of the speed grid.
"""
from dataclasses import dataclass

import numpy as np
from rotor_monitor.analysis.comparator import ComparatorConfig
from rotor_monitor.analysis.order_tracking import OrderTrackingConfig
from rotor_monitor.analysis.resonance import ResonanceConfig
from rotor_monitor.records import Prediction


@dataclass(frozen=True)
class ReplaySettings:
    """
    Settings of a replay.

    ``comparator`` the live node's ComparatorConfig (from its parameters);
    ``order_tracking`` / ``resonance`` the offline analyses; ``n_modes``
    tracked modes of the prediction; ``tick_period_s`` the comparator node's
    timer (0.1 s); ``speed_bin_pct`` width of the order-track speed bins;
    ``cascade_bins`` speed rows of the cascade and ``cascade_max_hz`` its top
    frequency (0 = from the Campbell diagram); ``dbc`` / ``speed_channels``
    / ``vibration_channels`` / ``sample_rate_hz`` decode raw CAN frames
    (defaults: config/rig.dbc and the simulator's map for the rig);
    ``speed_topic`` / ``vibration_topic`` our topics in the bag;
    ``rerun_path`` write the dashboard .rrd there ('' = none);
    ``progress`` show a tqdm bar on stderr; ``parallel`` track orders in a
    second (forked) process reading the bag alongside (same results, two
    cores; a campaign worker, whose siblings already use the cores, sets it
    False); ``max_speed_factor`` a reference speed above this many times
    the top of the prediction's speed grid is implausible and rejected.
    """

    comparator: ComparatorConfig = ComparatorConfig()
    order_tracking: OrderTrackingConfig = OrderTrackingConfig()
    resonance: ResonanceConfig = ResonanceConfig()
    n_modes: int = 16
    tick_period_s: float = 0.1
    speed_bin_pct: float = 0.25
    cascade_bins: int = 150
    cascade_max_hz: float = 0.0
    dbc: str = ''
    speed_channels: tuple[str, ...] = ()
    vibration_channels: tuple[str, ...] = ()
    sample_rate_hz: float = 0.0
    speed_topic: str = 'speed'
    vibration_topic: str = 'vibration'
    rerun_path: str = ''
    progress: bool = True
    parallel: bool = True
    max_speed_factor: float = 10.0


def tracked_orders(prediction: Prediction, settings: ReplaySettings) -> list[float]:
    """Orders tracked offline: 1x, the prediction's and the configured, up to max_order."""
    orders = sorted({1.0, *(float(o) for o in prediction.campbell.orders),
                     *settings.comparator.orders})
    return [o for o in orders if o <= settings.order_tracking.max_order]


def top_rpm(prediction: Prediction) -> float:
    """Return the highest speed (rpm) of the Campbell grid and the operating range."""
    campbell = prediction.campbell
    return max(float(np.max(campbell.speeds_rpm)), campbell.operating_range_rpm[1])

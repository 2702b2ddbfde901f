# comparator_node parameters (read-only after start). Doubles need a decimal point.
/**/comparator_node:
  ros__parameters:
    reference_shaft: ''          # JointState name of the reference shaft ('' = first entry)
    orders: [0.0]                # extra orders to track besides 1x and the prediction's (0 = none)
    order_tracks: true           # order amplitudes per segment (1x, dashboard); no alarm uses them
    # Spectra (Welch): segment, overlap, window, averaged segments; overall-level band (ISO 20816).
    nperseg: 4096
    overlap: 0.5
    window: hann
    averages: 4
    band_low_hz: 10.0
    band_high_hz: 1000.0
    # Critical-speed proximity (API 684 margins from the prediction).
    dwell_time_s: 10.0           # quasi-steady inside a margin longer than this (in all) -> ERROR
    steady_rate_rpm_s: 20.0      # |dN/dt| below this (over ~1 s) is quasi-steady; faster = a pass
    max_inside_time_s: 60.0      # inside a margin longer than this -> ERROR whatever the rate
    critical_hysteresis_pct: 1.0 # leave the margin by this much (% of the critical) to clear
    critical_off_delay_s: 0.5
    default_margin_pct: 15.0     # when the prediction has no required margin
    max_acceleration_rpm_s: 10000.0  # faster speed changes are implausible (counted, ignored)
    stale_timeout_s: 1.0         # no data for longer -> STALE
    # Vibration level per sensor, mm/s RMS (ISO 20816-3 group 2, flexible: B/C 4.5, C/D 7.1).
    alert_mm_s: 4.5
    danger_mm_s: 7.1
    level_hysteresis: 0.05
    level_on_delay_s: 1.0
    level_off_delay_s: 2.0
    passing_multiplier: 2.0      # setpoints x this while inside a critical-speed margin
    # Model drift and sensor health.
    drift_tolerance_pct: 5.0
    drift_on_delay_s: 10.0
    full_scale_m_s2: 490.3       # accelerometer range (50 g), for clipping
    flat_ptp_m_s2: 0.0001
    # Outputs.
    alarm_period_s: 1.0          # alarms heartbeat (plus at once on every level change)
    overall_period_s: 0.5
    rerun_spawn: false
    rerun_serve_grpc: false      # 127.0.0.1 only
    rerun_grpc_port: 9876
    rerun_save_path: ''
    rerun_waterfall_period_s: 2.0  # waterfall images at most this often (each one grows the .rrd)

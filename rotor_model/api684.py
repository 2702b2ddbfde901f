"""
API 684 / API 617 amplification factor and separation margins.

Margins are percentages of the critical speed's distance to the operating
range: below the range (N_min − N_c)/N_min, above it (N_c − N_max)/N_max, and
negative inside it (the smaller distance to an edge, over N_c).
"""
import math

MIN_AF_FOR_MARGIN = 2.5
MAX_MARGIN_BELOW_PCT = 16.0   # the largest required margin of a critical below the range
MAX_MARGIN_ABOVE_PCT = 26.0   # ... above (or inside) it
UNDAMPED = 1e-9    # |ζ| below this is numerically zero: an undamped mode


def amplification_factor(damping_ratio: float) -> float:
    """Amplification factor AF ≈ 1/(2ζ) of a mode (half-power); inf when undamped or unstable."""
    if damping_ratio <= UNDAMPED:
        return math.inf
    return 1.0 / (2.0 * damping_ratio)


def required_margin_pct(af: float, critical_rpm: float, op_min_rpm: float,
                        op_max_rpm: float) -> float:
    """
    Return the API 617 required separation margin (%) of a critical at ``critical_rpm``.

    No margin for AF < 2.5 (critically damped). Below the operating range:
    17 (1 − 1/(AF − 1.5)), at most 16 %; above it (or inside):
    10 + 17 (1 − 1/(AF − 1.5)), at most 26 %.
    """
    if af < MIN_AF_FOR_MARGIN:
        return 0.0
    growth = 17.0 * (1.0 - 1.0 / (af - 1.5)) if math.isfinite(af) else 17.0
    if critical_rpm < op_min_rpm:
        return min(MAX_MARGIN_BELOW_PCT, growth)
    return min(MAX_MARGIN_ABOVE_PCT, 10.0 + growth)


def actual_margin_pct(critical_rpm: float, op_min_rpm: float, op_max_rpm: float) -> float:
    """Actual separation margin (%) of ``critical_rpm`` from [op_min, op_max]; < 0 inside."""
    if critical_rpm < op_min_rpm:
        return 100.0 * (op_min_rpm - critical_rpm) / op_min_rpm
    if critical_rpm > op_max_rpm:
        return 100.0 * (critical_rpm - op_max_rpm) / op_max_rpm
    return -100.0 * min(critical_rpm - op_min_rpm, op_max_rpm - critical_rpm) / critical_rpm

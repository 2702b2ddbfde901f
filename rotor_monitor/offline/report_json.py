"""
Strict JSON for the report documents: numpy values as Python, NaN/inf as null.

``summary.json`` (:mod:`rotor_monitor.offline.report`), the campaign
catalog and ``trends.json`` store what :func:`jsonable` returns, so they load
in any JSON reader (``json.dump(..., allow_nan=False)`` accepts it).
"""
import math
from typing import Any

import numpy as np


def finite(value: Any) -> float | None:
    """Return ``value`` as float, or None for NaN/inf/None or a non-number (JSON has no NaN)."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def jsonable(value: Any) -> Any:
    """Return ``value`` with numpy scalars/arrays as Python and NaN/inf as None (strict JSON)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return finite(value)
    return value

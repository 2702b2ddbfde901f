"""The Campbell diagram runs its small linear algebra on one BLAS thread, tracking included."""
from pathlib import Path

import numpy as np
from rotor_model import campbell as campbell_module
from rotor_model.assembly import build_model
from rotor_model.config import load_config
from threadpoolctl import threadpool_info, threadpool_limits

TINY_RIG = Path(__file__).parent / 'data' / 'h4_tiny_rig.yaml'


def _blas_threads() -> set[int]:
    """Return the thread counts of every loaded BLAS library now."""
    return {int(lib['num_threads']) for lib in threadpool_info() if lib['user_api'] == 'blas'}


def test_mode_tracking_runs_on_one_blas_thread(monkeypatch):
    """Every MAC product of the tracking and the crossing refinement: one thread, not two."""
    seen = []
    real_mac = campbell_module.mac

    def recording_mac(a, b):
        seen.append(_blas_threads())
        return real_mac(a, b)
    monkeypatch.setattr(campbell_module, 'mac', recording_mac)
    model = build_model(load_config(TINY_RIG))
    with threadpool_limits(limits=2, user_api='blas'):   # the caller's BLAS has two threads
        result = campbell_module.campbell(model, np.linspace(0.0, 700.0, 8), count=4)
        assert _blas_threads() == {2}, 'restored for the caller afterwards'
    assert result.critical_speeds and seen
    assert all(threads == {1} for threads in seen), seen

"""
The replay report and the campaign trend page change no global state (issue 16).

Each check runs in a fresh interpreter whose caller chose the 'svg' matplotlib
backend first: importing the report modules and drawing trend figures must
leave that backend in place and never load pyplot (figures are
``matplotlib.figure.Figure`` objects, PNGs come from their own Agg canvas).
"""
import os
import subprocess
import sys
import textwrap

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run_fresh(code: str) -> str:
    """Run ``code`` in a new interpreter (no MPLBACKEND); return its last stdout line."""
    env = {k: v for k, v in os.environ.items() if k != 'MPLBACKEND'}
    done = subprocess.run([sys.executable, '-c', textwrap.dedent(code)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout.strip().splitlines()[-1]


@pytest.mark.slow
def test_importing_the_report_and_trends_keeps_the_callers_backend():
    """No matplotlib.use at import: a caller's backend survives, pyplot stays unloaded."""
    out = run_fresh("""
        import sys
        import matplotlib
        matplotlib.use('svg')
        import rotor_monitor.offline.report
        import rotor_monitor.campaign.trends
        print(matplotlib.get_backend(), 'matplotlib.pyplot' in sys.modules)
        """)
    assert out == 'svg False'


@pytest.mark.slow
def test_trend_figures_are_drawn_without_pyplot_and_become_pngs():
    """drift/runs/critical figures: Figure objects with no pyplot manager, valid PNGs."""
    out = run_fresh("""
        import base64
        import sys
        import matplotlib
        matplotlib.use('svg')
        from rotor_monitor.campaign.trends import critical_figure, drift_figure, runs_figure
        from rotor_monitor.offline.report_figures import png_base64
        points = [{'x': x, 'predicted_rpm': 3000.0, 'measured_rpm': 3000.0 * (1 + 0.01 * x),
                   'predicted_af': 8.0, 'measured_af': 9.0, 'required_margin_pct': 15.0}
                  for x in (1.0, 2.0, 3.0)]
        critical = {'order': 1.0, 'mode_index': 3, 'family': 'lateral', 'whirl': 'forward',
                    'points': points}
        doc = {'x_label': 'run number (test)', 'drift_tolerance_pct': 1.0, 'drift_sigmas': 2.0,
               'modes': [{'mode_index': 3, 'family': 'lateral', 'verdict': 'drifting up',
                          'drifting': True}],
               'criticals': [critical],
               'runs': [{'x': x, 'alarm_counts': {'WARN': 1, 'ERROR': 0, 'STALE': 0},
                         'time_within_margin_s': {'1x mode 3': 2.0}} for x in (1.0, 2.0, 3.0)]}
        figures = [drift_figure(doc), runs_figure(doc), critical_figure(doc, critical)]
        assert all(fig.canvas.manager is None for fig in figures)
        pngs = [base64.b64decode(png_base64(fig)) for fig in figures]
        assert all(png.startswith(b'\\x89PNG') and len(png) > 5000 for png in pngs)
        labels = [t.get_text() for t in figures[0].axes[0].get_legend().get_texts()]
        assert labels == ['mode 3 lateral: drifting up'], labels
        print(matplotlib.get_backend(), 'matplotlib.pyplot' in sys.modules)
        """)
    assert out == 'svg False'

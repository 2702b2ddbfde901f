"""
The docs site builds offline with ``mkdocs build --strict``, and its generated pages are complete.

One build (module fixture, ~1 min on a loaded 2-core machine) into a temporary
directory; the checks then read the HTML. The expected names come from the code
(the CLIs' COMMANDS, comparator_params.PARAMETERS, the pydantic models, the
TOPIC_* constants), so a generator that drops or garbles anything fails here.
"""
import html
import importlib
import os
from pathlib import Path
import re
import subprocess
import sys

import pytest
from rotor_model.cli import command_name
from rotor_model.config import RigConfig
from rotor_monitor.analysis.comparator_params import PARAMETERS

ROOT = Path(__file__).resolve().parent.parent
MKDOCS = Path(sys.executable).with_name('mkdocs')

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]


def _text(path: Path) -> str:
    """Return the visible text of an HTML page, tags dropped and entities decoded."""
    return html.unescape(re.sub(r'<[^>]+>', '', path.read_text()))


@pytest.fixture(scope='module')
def site(tmp_path_factory) -> Path:
    """Build the site with --strict into a temporary directory and return it."""
    if not MKDOCS.exists():
        pytest.skip('mkdocs is not installed (the docs extra)')
    out = tmp_path_factory.mktemp('site')
    env = dict(os.environ, NO_MKDOCS_2_WARNING='1')
    proc = subprocess.run([str(MKDOCS), 'build', '--strict', '--quiet', '-d', str(out)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f'mkdocs build --strict failed:\n{proc.stderr[-4000:]}'
    return out


def test_every_cli_subcommand_has_its_help(site):
    text = _text(site / 'cli.html')
    for cli, prog in (('rotor_model.cli', 'rotor-model'), ('rotor_monitor.cli', 'rotor-monitor')):
        for module in importlib.import_module(cli).COMMANDS:
            name = command_name(module)
            # the rendered argparse usage line of that subcommand
            assert f'usage: {prog} {name}' in text, f'{prog} {name} missing from cli.html'


def test_every_comparator_parameter_is_in_the_table(site):
    text = _text(site / 'ros-contract.html')
    for name, (default, description, _) in PARAMETERS.items():
        assert name in text, f'comparator parameter {name} missing'
        assert ' '.join(description.split()) in ' '.join(text.split()), description


def test_model_and_ingest_node_parameters_are_read_from_their_modules(site):
    text = _text(site / 'ros-contract.html')
    # declared one by one in model_node; from the PARAMETERS table in ingest_node
    for name in ('speed_max_rpm', 'n_modes', 'watch_period_s', 'replay_rate',
                 'vibration_channels', 'resync_tolerance'):
        assert name in text
    assert '1 … 60' in text, 'the n_modes integer range of model_node'


def test_every_topic_constant_is_in_the_contract(site):
    messages = importlib.import_module('rotor_monitor.ros.messages')
    text = _text(site / 'ros-contract.html')
    topics = {k: v for k, v in vars(messages).items()
              if k.startswith('TOPIC_') and isinstance(v, str)}
    assert len(topics) >= 8
    for constant, topic in topics.items():
        assert constant in text and topic in text
    assert 'transient_local' in text.lower(), 'QoS of the latched prediction topics'
    assert 'VibrationBlock' in text, 'the typed interface files'


def test_config_reference_has_every_model_and_field(site):
    text = _text(site / 'config-reference.html')
    schema = RigConfig.model_json_schema()
    for name, model in {'RigConfig': schema, **schema['$defs']}.items():
        assert name in text
        for field in model.get('properties', {}):
            assert field in text, f'{name}.{field} missing'
    # the SI unit each quantity converts to
    assert re.search(r'outer_diameter\s*number\s*m\b', text), 'unit column of Section'


def test_api_reference_documents_offline_modules_without_ros(site):
    api = site / 'api'
    assert (api / 'rotor_model.modal.html').is_file()
    assert (api / 'rotor_monitor.analysis.dsp.html').is_file()
    # node modules import rclpy: not in the offline API reference
    assert not (api / 'rotor_monitor.ros.comparator_node.html').exists()
    text = _text(api / 'rotor_model.units.html')
    assert 'parse_quantity' in text


def test_site_is_offline(site):
    for page in site.rglob('*.html'):
        source = page.read_text()
        for url in re.findall(r'(?:src|href)="(https?://[^"]+)"', source):
            assert not re.search(r'\.(css|js)(\?|$)|fonts\.g', url), f'{page.name}: {url}'

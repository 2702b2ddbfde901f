"""
On-disk cache of solved predictions, shared by every process of a machine (no ROS).

A test cell replays many recordings of one rig, each in a fresh process; the
prediction (a Campbell diagram of tens of eigen-solutions) costs seconds and
is the same every time. :func:`cached_prediction` keeps it in one JSON file
per question:

* the file name is the sha256 of the question (``parts``: the rig config's
  content hash, the number of modes, ...) and of :func:`version_key` (the
  rotor_monitor, numpy and scipy versions and the sources of the model code),
  so another rig, another question or another model code is another file;
* the content is the prediction as the comparator node receives it: the
  legacy ``model/critical_speeds`` and ``model/campbell`` tables of
  :mod:`rotor_monitor.ros.prediction_encoding` (floats written by ``repr``:
  lossless) plus the instability onsets, decoded again by the contract's
  own decoder on load. No pickle: a file only carries numbers and strings;
* a file is written to a temporary name in the same folder and renamed
  (``os.replace``): concurrent workers and a killed run never leave a half
  file under the real name (an interrupted write removes its temporary file;
  one a killed process left is removed by a later write once it is
  STALE_TMP_S old); a file that does not load (damaged, another
  format, another version) is ignored with one warning and solved again.

Where: ``$ROTOR_MONITOR_CACHE_DIR`` if set, else
``$XDG_CACHE_HOME/rotor_monitor/predictions`` (default
``~/.cache/rotor_monitor/predictions``); ``ROTOR_MONITOR_CACHE_DIR=off``
turns the cache off (every process solves). Deleting the folder is always safe.
"""
import array
from collections.abc import Callable
import dataclasses
import functools
import hashlib
from importlib.metadata import PackageNotFoundError, version
import importlib.util
import json
import logging
import os
from pathlib import Path
import tempfile
import time
from typing import Any, Optional

import numpy as np
from rotor_model.config import RigConfig
from rotor_model.results import InstabilityOnset
from rotor_monitor.records import Prediction
import scipy

log = logging.getLogger(__name__)

CACHE_ENV = 'ROTOR_MONITOR_CACHE_DIR'
CACHE_OFF = 'off'
FORMAT = 'rotor_monitor.prediction_cache/1'
# The code whose answer a cached prediction is (modules and packages, all their sources): the
# whole model, and what turns it into the received prediction (solve arguments, codecs, the
# covering re-solve's choices, this file).
MODEL_SOURCES = (
    'rotor_model',
    'rotor_monitor.analysis.prediction',
    'rotor_monitor.analysis.prediction_cache',
    'rotor_monitor.analysis.resonance_pairing',
    'rotor_monitor.ros.prediction_encoding',
    'rotor_monitor.ros.messages',
)
# A temporary file older than this (s) is a killed writer's: a write takes milliseconds.
STALE_TMP_S = 3600.0


def cache_dir() -> Optional[Path]:
    """Return the cache folder (see the module docstring), or None when the cache is off."""
    given = os.environ.get(CACHE_ENV, '').strip()
    if given.lower() == CACHE_OFF:
        return None
    if given:
        return Path(given).expanduser()
    base = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
    return Path(base) / 'rotor_monitor' / 'predictions'


@functools.cache
def version_key() -> str:
    """
    Return the sha256 (hex) of everything that could give another prediction of one question.

    The rotor_monitor, numpy and scipy versions and the bytes of every
    source file of the :data:`MODEL_SOURCES` modules and packages; computed
    once per process (a few ms).
    """
    try:
        software = version('rotor_monitor')
    except PackageNotFoundError:
        software = 'unknown'
    digest = hashlib.sha256(f'{software};numpy {np.__version__};scipy {scipy.__version__}'
                            .encode())
    for name in MODEL_SOURCES:
        spec = importlib.util.find_spec(name)
        if spec is None or spec.origin is None:
            raise ImportError(f'prediction cache: no sources of {name} to hash')
        if spec.submodule_search_locations:   # a package: every source file below it
            files = [(str(path.relative_to(root)), path)
                     for root in map(Path, spec.submodule_search_locations)
                     for path in sorted(root.rglob('*.py'))]
        else:
            files = [(Path(spec.origin).name, Path(spec.origin))]
        for relative, path in files:
            digest.update(f'{name}/{relative}'.encode() + b'\0' + path.read_bytes())
    return digest.hexdigest()


def rig_sha256(rig: RigConfig) -> str:
    """Return the sha256 (hex) of a rig config's content (its JSON): any change is another rig."""
    return hashlib.sha256(rig.model_dump_json().encode()).hexdigest()


def _table_doc(msg: Any) -> dict[str, Any]:
    """Return a Float64MultiArray as a JSON-able dict (every float exact)."""
    return {'dims': [[str(d.label), int(d.size), int(d.stride)] for d in msg.layout.dim],
            'data_offset': int(msg.layout.data_offset),
            'data': np.asarray(msg.data, dtype=np.float64).tolist()}


def _table_msg(doc: dict[str, Any]) -> Any:
    """Return the Float64MultiArray of a :func:`_table_doc` dict."""
    from rotor_monitor.ros.encoding import ros_classes
    ros = ros_classes()
    return ros.Float64MultiArray(
        layout=ros.MultiArrayLayout(
            dim=[ros.MultiArrayDimension(label=str(label), size=int(size), stride=int(stride))
                 for label, size, stride in doc['dims']],
            data_offset=int(doc['data_offset'])),
        data=array.array('d', np.asarray(doc['data'], dtype=np.float64).tobytes()))


def encode(prediction: Prediction, parts: dict[str, Any]) -> str:
    """Return the cache file text of a received ``prediction`` answering ``parts``."""
    from rotor_monitor.ros import messages
    critical_speeds, campbell = messages.encode_prediction(prediction)
    return json.dumps({
        'format': FORMAT, 'version': version_key(), 'parts': parts,
        'critical_speeds': _table_doc(critical_speeds), 'campbell': _table_doc(campbell),
        'instability_onsets': [dataclasses.asdict(o)
                               for o in prediction.campbell.instability_onsets]})


def decode(text: str, parts: dict[str, Any]) -> Prediction:
    """
    Return the Prediction of a cache file's text.

    Raises ValueError saying why when it is not this format and version's
    answer to ``parts``, MessageFormatError when a table is damaged.
    """
    from rotor_monitor.ros import messages
    doc = json.loads(text)
    if not isinstance(doc, dict) or doc.get('format') != FORMAT:
        raise ValueError(f'not a {FORMAT} file')
    if doc.get('version') != version_key():
        raise ValueError('written by another version of the model code')
    if doc.get('parts') != parts:
        raise ValueError(f'answers {doc.get("parts")}, not {parts}')
    prediction = messages.decode_prediction(_table_msg(doc['critical_speeds']),
                                            _table_msg(doc['campbell']))
    prediction.campbell.instability_onsets = [InstabilityOnset(**o)
                                              for o in doc['instability_onsets']]
    return prediction


def cache_path(directory: Path, parts: dict[str, Any]) -> Path:
    """Return the file of the question ``parts`` in ``directory``."""
    question = json.dumps({'version': version_key(), 'parts': parts}, sort_keys=True)
    return directory / f'{hashlib.sha256(question.encode()).hexdigest()}.json'


def _load(path: Path, parts: dict[str, Any]) -> Optional[Prediction]:
    """Return the cached Prediction at ``path``, or None (missing; unusable: warned)."""
    try:
        text = path.read_text(encoding='utf-8')
    except (FileNotFoundError, NotADirectoryError):   # not cached (yet): no warning
        return None
    except (OSError, UnicodeDecodeError) as err:
        log.warning('prediction cache %s: unreadable (%s); solving again', path, err)
        return None
    from rotor_monitor.ros.messages import MessageFormatError
    try:
        return decode(text, parts)
    except (ValueError, KeyError, TypeError, MessageFormatError) as err:
        log.warning('prediction cache %s: not usable (%s: %s); solving again',
                    path, type(err).__name__, err)
        return None


def _sweep(directory: Path) -> None:
    """Remove the temporary files of killed writers from ``directory`` (older than STALE_TMP_S)."""
    limit = time.time() - STALE_TMP_S
    for tmp in directory.glob('.*.tmp'):
        try:
            if tmp.stat().st_mtime < limit:
                tmp.unlink()
        except OSError:
            pass  # swept by another process meanwhile, or not ours to remove


def _store(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (temporary file + rename); warn when it cannot."""
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _sweep(path.parent)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f'.{path.stem}.', suffix='.tmp')
        with os.fdopen(fd, 'w', encoding='utf-8') as out:
            out.write(text)
            out.flush()
            os.fsync(out.fileno())
        os.chmod(tmp, 0o644)   # mkstemp's 0600 would hide a shared cache from other users
        os.replace(tmp, path)
        tmp = None
    except OSError as err:
        log.warning('prediction cache %s: not written (%s); set %s=off to stop caching',
                    path, err, CACHE_ENV)
    finally:
        if tmp is not None:  # failed or interrupted (Ctrl-C) before the rename
            Path(tmp).unlink(missing_ok=True)


def cached_prediction(parts: dict[str, Any],
                      solve: Callable[[], Prediction]) -> tuple[Prediction, dict[str, Any]]:
    """
    Return (the received Prediction answering ``parts``, where it came from).

    ``parts`` a JSON-able dict naming the question completely (with the rig's
    :func:`rig_sha256`); ``solve()`` computes the answer as the comparator
    node receives it (``as_received``) when the cache has none, and it is
    stored. The origin is ``{'source': 'cache' | 'solved', 'cpu_s': CPU
    seconds of the load or the solve}``.
    """
    start = time.process_time()
    directory = cache_dir()
    path = None if directory is None else cache_path(directory, parts)
    prediction = None if path is None else _load(path, parts)
    source = 'cache'
    if prediction is None:
        prediction, source = solve(), 'solved'
        if path is not None:
            _store(path, encode(prediction, parts))
    return prediction, {'source': source, 'cpu_s': time.process_time() - start}

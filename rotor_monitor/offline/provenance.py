"""Where a replay's inputs came from: file hashes and a bag's own metadata."""
import hashlib
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import Reader
from rotor_monitor.ingest import sources


def sha256_of(path: str | Path) -> str:
    """Return the hex sha256 of a file."""
    digest = hashlib.sha256()
    with open(path, 'rb') as stream:
        for chunk in iter(lambda: stream.read(1 << 20), b''):
            digest.update(chunk)
    return digest.hexdigest()


def bag_provenance(path: str | Path) -> dict[str, Any]:
    """
    Return a dict describing a bag: files (name, bytes), topics, counts, time span.

    The bag's own metadata is read with rosbags; a bag too damaged for that
    says so in ``metadata_error`` (the replay then scans it record by record).
    A CAN log has no metadata: its frames are counted by the source.
    """
    path = Path(path)
    files = sorted(p for p in path.iterdir() if p.is_file()) if path.is_dir() else [path]
    info: dict[str, Any] = {
        'path': str(path), 'files': [{'name': p.name, 'bytes': p.stat().st_size} for p in files],
        'topics': [], 'start_ns': None, 'end_ns': None, 'message_count': None,
        'metadata_error': ''}
    if sources.log_suffix(path):
        return info
    try:
        with Reader(path) as reader:
            info['topics'] = [{'topic': c.topic, 'type': c.msgtype, 'messages': c.msgcount}
                              for c in reader.connections]
            info['start_ns'], info['end_ns'] = int(reader.start_time), int(reader.end_time)
            info['message_count'] = int(reader.message_count)
    except Exception as err:  # noqa: B902 - a damaged bag fails in its storage plugin's ways
        info['metadata_error'] = f'{type(err).__name__}: {err}'
    return info

"""
The rotor_monitor_msgs message definitions, for rosbags typestores and bag writers.

Read from the .msg files (installed or in the source tree), never by importing
the generated ROS package, so the offline replay needs no ROS.
"""
from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import TYPE_CHECKING

from rotor_monitor.ros.messages import MSGS_PACKAGE
from rotor_monitor.shipped import SOURCE_TREE

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = ['msg_definitions', 'register_msgs']


def msg_definitions() -> dict[str, str]:
    """
    Return {ROS 2 type name: .msg text} of every rotor_monitor_msgs message.

    From the installed package's share folder (``<prefix>/share``, beside its
    ``<prefix>/lib/python3.X/site-packages``: the venv or a colcon install),
    else from the source tree beside this package (the offline replay without
    the built package); bag writers store these definitions and rosbags
    typestores register them (see :func:`register_msgs`).
    """
    folders = [SOURCE_TREE / MSGS_PACKAGE / 'msg']
    try:  # where the package is installed, without importing it (no ROS needed)
        spec = importlib.util.find_spec(MSGS_PACKAGE)
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.origin:
        prefix = Path(spec.origin).resolve().parents[4]
        folders.insert(0, prefix / 'share' / MSGS_PACKAGE / 'msg')
    for folder in folders:
        files = sorted(folder.glob('*.msg'))
        if files:
            return {f'{MSGS_PACKAGE}/msg/{f.stem}': f.read_text() for f in files}
    raise FileNotFoundError(f'{MSGS_PACKAGE}: no msg/*.msg in {[str(f) for f in folders]}; '
                            'build it with `make msgs`')


def register_msgs(typestore: Typestore) -> Typestore:
    """Register the rotor_monitor_msgs types in a rosbags ``typestore``; return it."""
    from rosbags.typesys import get_types_from_msg
    missing = {name: text for name, text in msg_definitions().items()
               if name not in typestore.fielddefs}
    types_ = {}
    for name, text in missing.items():
        types_.update(get_types_from_msg(text, name))
    typestore.register(types_)
    return typestore

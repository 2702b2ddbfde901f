"""The ``main()`` every node console script shares: init, build, spin, clean up."""
import signal
import sys
import threading
from typing import Callable, Optional

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions


def spin_node(node_class: Callable[[], Node], args: Optional[list[str]] = None) -> int:
    """
    Run ``node_class()`` until Ctrl-C or shutdown; return the exit status.

    A node that refuses its parameters (ValueError, ParameterException) prints
    one line and returns 2 instead of a traceback.
    """
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = node_class()
        except (ValueError, ParameterException) as exc:
            print(f'{node_class.__name__}: error: {exc}', file=sys.stderr)
            return 2
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        # Ctrl-C may come while the node is still being built (model_node computes its
        # first prediction in the constructor): a clean stop either way.
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def init_with_stop_event(args: Optional[list[str]] = None) -> threading.Event:
    """
    Initialise rclpy with our own SIGINT/SIGTERM handling; return the stop Event.

    rclpy's handlers invalidate the context at once, so node threads (the
    ingest pump) publishing at that moment die with RCLError. Here a signal
    only sets the Event; the caller stops its nodes, then shuts rclpy down.
    Call from the main thread.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, lambda *_: stop.set())
    return stop

"""The ``main()`` every node console script shares: init, build, spin, clean up."""
import sys

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException


def spin_node(node_class, args=None):
    """
    Run ``node_class()`` until Ctrl-C or shutdown; return the exit status.

    A node that refuses its parameters (ValueError, ParameterException) prints
    one line and returns 2 instead of a traceback.
    """
    rclpy.init(args=args)
    try:
        node = node_class()
    except (ValueError, ParameterException) as exc:
        print(f'{node_class.__name__}: error: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0

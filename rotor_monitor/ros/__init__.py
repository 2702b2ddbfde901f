"""
ROS 2: the wire contract, QoS, bag writing, diagnostics and the three nodes.

Only this package (and the live commands) imports rclpy.
"""

"""ROS 2 nodes and pure-Python cores that watch a running rig against its model."""

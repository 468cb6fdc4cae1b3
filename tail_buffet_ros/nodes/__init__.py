"""ROS 2 adapters over the numerical core (the only package that imports rclpy and messages).

Import :mod:`tail_buffet_ros.nodes.ros_env` first: it keeps DDS discovery on this machine
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless the user set it) and points the ament index at
the installed package before rclpy starts.
"""

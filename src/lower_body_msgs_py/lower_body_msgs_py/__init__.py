"""The contract every node of the lower-body stack shares.

* :mod:`.joints` — the joint table (names, the paper's numbering, legs).
* :mod:`.topics` — every topic and service name.
* :mod:`.qos` — the QoS profile of each topic.
* :mod:`.conversions` — standard ROS messages <-> plain Python values.
* :mod:`.errors` — the exception family of the project.

Nothing here but :mod:`.conversions` and :mod:`.qos` imports rclpy or message packages.
"""

"""geo_dmp_ros.clients: ROS clients of a running cell (``geo-dmp grind``, ``tools.reproduce_in_cell``)."""

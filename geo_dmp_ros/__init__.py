"""geo_dmp_ros: learning-from-demonstration robotic grinding with arc-length and geodesic-length DMPs."""
__version__ = "0.1.0"

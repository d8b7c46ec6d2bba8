"""geo_dmp_ros.cli"""

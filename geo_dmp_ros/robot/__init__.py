"""geo_dmp_ros.robot"""

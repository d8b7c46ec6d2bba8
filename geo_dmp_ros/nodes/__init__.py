"""geo_dmp_ros.nodes"""

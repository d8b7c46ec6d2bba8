"""geo_dmp_ros.sim"""

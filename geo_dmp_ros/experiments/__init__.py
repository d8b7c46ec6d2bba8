"""geo_dmp_ros.experiments"""
